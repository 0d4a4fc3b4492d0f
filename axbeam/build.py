"""Compile C into the user cache; both stages use it (derive writes models, runtime builds glue).

Libraries are keyed by the hash of their source, compiler and flags, written to a
temporary name and renamed into place, so a half-written library is never loaded.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import platform
import re
import shutil
import signal
import stat
import subprocess
import tempfile
from pathlib import Path

from .errors import BuildError

CC = os.environ.get("CC", "gcc")
CFLAGS = ["-O2", "-fPIC", "-shared"]


def cache_dir() -> Path:
    root = os.environ.get("AXBEAM_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "axbeam"
    )
    return Path(root)


# The file axbeam writes when it creates the cache folder (or first uses an empty one): what proves
# that the folder's leftovers (staging files, compiler scratch, locks) are ours to remove.
MARKER = ".axbeam-cache"
MARKER_TEXT = "axbeam cache folder: everything here is rebuilt on demand (`axbeam cache --clear`).\n"


class CacheError(BuildError):
    """The cache folder cannot be created, read or written (read-only, full, under a file)."""


def cache_failure(path, exc: OSError, doing: str = "write") -> CacheError:
    """One line for an OSError met in the cache, naming the path and what to do."""
    why = os.strerror(exc.errno) if exc.errno else type(exc).__name__
    hint = {
        errno.ENOSPC: "free some space",
        errno.EDQUOT: "free some space",
        errno.EROFS: "set AXBEAM_CACHE to a writable folder",
        errno.EACCES: "set AXBEAM_CACHE to a writable folder",
        errno.EPERM: "set AXBEAM_CACHE to a writable folder",
        errno.ENOTDIR: "set AXBEAM_CACHE to a folder's path",
        errno.EEXIST: "set AXBEAM_CACHE to a folder's path",
    }.get(exc.errno, "set AXBEAM_CACHE to a writable folder")
    return CacheError(f"cannot {doing} the axbeam cache at {path}: {why} ({hint})")


def cache_root() -> Path:
    """The cache folder, created (with its marker) if it does not exist; a CacheError (one line)
    when it cannot be: a path under a file, a read-only or full file system."""
    root = cache_dir()
    try:
        if root.is_symlink() or (root.exists() and not root.is_dir()):
            raise CacheError(f"the axbeam cache {root} is not a folder (set AXBEAM_CACHE to a folder's path)")
        root.mkdir(parents=True, exist_ok=True)
        marker = root / MARKER
        if not marker.is_file() and not any(root.iterdir()):
            tmp = root / f"{MARKER}.{os.getpid()}.tmp"
            tmp.write_text(MARKER_TEXT)
            os.replace(tmp, marker)
    except OSError as exc:
        raise cache_failure(root, exc, "create") from None
    return root


def cache_subdir(name: str) -> Path:
    """cache_root()/name, created; a CacheError when it cannot be."""
    folder = cache_root() / name
    try:
        if folder.is_symlink():
            raise CacheError(f"{folder} is a symbolic link; axbeam's cache folders are real folders")
        folder.mkdir(exist_ok=True)
    except OSError as exc:
        raise cache_failure(folder, exc, "create") from None
    return folder


def _cpu() -> str:
    """What -march=native compiles for: the CPU's feature flags (a cache shared by machines with
    other CPUs must not load a library built for this one)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith(("flags", "Features")):
                return line
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _compile(cmd: list[str], env: dict) -> subprocess.CompletedProcess:
    """Run the compiler in a process group of its own; on a signal (or any error) the whole group
    (the driver and its cc1, as) is killed, so that no compiler outlives the command."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, process_group=0)
    try:
        out, err = proc.communicate()
    except BaseException:
        with contextlib.suppress(OSError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        raise
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)


def compile_library(c_file: Path, link: tuple[Path, ...] = (), native: bool = False) -> Path:
    """Compile a C file into cache/<stem>-<hash>.so, linked against `link` (other cached libraries).
    native: -O3 -march=native, for hand-written kernels with small dense loops (the adiabatic step:
    20 % faster); the key then includes this CPU."""
    source = Path(c_file).read_bytes()
    flags = CFLAGS + (["-O3", "-march=native"] if native else [])
    extra = [str(p) for p in link] + [f"-Wl,-rpath,{Path(p).parent}" for p in link]
    key = [CC, *flags, *extra, platform.machine()] + ([_cpu()] if native else [])
    digest = hashlib.sha256(source + " ".join(key).encode()).hexdigest()[:16]
    out = cache_dir() / f"{Path(c_file).stem}-{digest}.so"
    if verified(out):
        try:
            os.utime(out)  # marks it used, for `axbeam cache --older-than`
        except OSError:  # a read-only cache still serves what it holds
            pass
        return out
    root = cache_root()
    tmp = out.with_suffix(f".{os.getpid()}.tmp")
    cmd = [CC, *flags, str(c_file), "-o", str(tmp), *extra, "-lm"]
    # the compiler's temp files go into a folder of ours, removed whatever happens (SIGTERM included)
    try:
        with tempfile.TemporaryDirectory(prefix=".cc-", dir=root) as scratch:
            try:
                res = _compile(cmd, {**os.environ, "TMPDIR": scratch})
            except BaseException:
                tmp.unlink(missing_ok=True)
                raise
    except OSError as exc:
        if exc.filename == CC or shutil.which(CC) is None:
            raise BuildError(
                f"no C compiler: `{CC}` cannot be run ({os.strerror(exc.errno or errno.ENOENT)}); "
                f"install gcc or set CC to a C compiler"
            ) from None
        raise cache_failure(root, exc) from None
    if res.returncode != 0:
        tmp.unlink(missing_ok=True)
        raise BuildError(f"compiling {Path(c_file).name} failed: {' '.join(cmd)}\n{res.stderr.strip()}")
    try:
        seal(tmp, out)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise cache_failure(root, exc) from None
    return out


def file_hash(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def seal(tmp: Path, out: Path) -> None:
    """Move a finished library into place with a record of its hash (written first, so a library
    without a matching record is never trusted)."""
    record = Path(f"{out}.sha256")
    record_tmp = Path(f"{record}.{os.getpid()}.tmp")
    record_tmp.write_text(file_hash(tmp))
    os.replace(record_tmp, record)
    os.replace(tmp, out)


def verified(out: Path) -> bool:
    """A cached library exists and matches its recorded hash (a truncated or altered library,
    which would crash the process when loaded, is removed and rebuilt instead). Only a file of
    our naming directly in the cache folder is ever removed: a path from anywhere else (an index
    file names one) is only refused."""
    out = Path(out)
    record = Path(f"{out}.sha256")
    try:
        if out.is_symlink() or not out.is_file():
            return False
        if record.is_file() and not record.is_symlink() and record.read_text().strip() == file_hash(out):
            return True
    except (OSError, UnicodeDecodeError):
        return False
    if _ours_by_name(out, LIBRARY):
        try:
            out.unlink()
        except OSError:  # a read-only cache: it is rebuilt elsewhere or the build fails
            pass
    return False


# ----------------------------------------------------------------------------- what the cache holds
# Every name axbeam writes into the cache. `axbeam cache --clear` (and the integrity check) removes
# a path only if it is directly where we write it, named by this scheme, not a symbolic link, and
# accounted for by our own record: a library by its .sha256 record, a model folder by its
# manifest's file hashes, an index or timing file by its format; staging leftovers (a name that
# carries a process id) and compiler scratch only in a folder that carries our MARKER.
LIBRARY = re.compile(r"[A-Za-z0-9_+-]+-[0-9a-f]{16}\.so")
RECORD = re.compile(r"[A-Za-z0-9_+-]+-[0-9a-f]{16}\.so\.sha256")
STAGING = re.compile(r"[A-Za-z0-9_+-]+-[0-9a-f]{10,16}(\.so\.sha256|\.json)?\.[0-9]+\.tmp")
SCRATCH = re.compile(r"\.cc-[A-Za-z0-9_]{6,12}")
MODEL = re.compile(r"[a-z0-9-]+-n[0-9]+-[0-9a-f]{10}")
MODEL_STAGING = re.compile(r"\.gen-([A-Za-z0-9_]{6,12}|[a-z0-9-]+-n[0-9]+-[0-9a-f]{10}-[0-9]+)")
INDEX = re.compile(r"[A-Za-z0-9_+-]+-[0-9a-f]{10}")
TIMING = re.compile(r"[a-z0-9-]+-n[0-9]+-[0-9a-f]{10}\.json")
LOCK = re.compile(r"[a-z0-9-]+-n[0-9]+-[0-9a-f]{10}\.lock")
INDEX_HEADER = "axbeam index 1"


def _ours_by_name(path: Path, pattern: re.Pattern, folder: str | None = None) -> bool:
    """path is cache_dir()[/folder]/<a name matching pattern> (compared without resolving links)."""
    root = cache_dir()
    parent = root / folder if folder else root
    return (
        Path(os.path.abspath(path)).parent == Path(os.path.abspath(parent))
        and pattern.fullmatch(Path(path).name) is not None
    )


def _regular(path: Path, most: int | None = None) -> bool:
    try:
        st = path.lstat()
    except OSError:
        return False
    return stat.S_ISREG(st.st_mode) and (most is None or st.st_size <= most)


def _real_dir(path: Path) -> bool:
    try:
        return stat.S_ISDIR(path.lstat().st_mode)
    except OSError:
        return False


def index_text(library: Path) -> str:
    """What an index file holds: our header and the library's name (in this cache folder)."""
    return f"{INDEX_HEADER}\n{Path(library).name}\n"


def index_library(index: Path) -> Path | None:
    """The library an index file of ours names (cache_dir()/<library name>), or None when the file
    is missing, damaged or not ours: an index never names a path outside the cache."""
    if not _regular(index, 4096):
        return None
    try:
        lines = index.read_text().splitlines()
    except (OSError, UnicodeDecodeError):
        return None
    if len(lines) == 2 and lines[0] == INDEX_HEADER and LIBRARY.fullmatch(lines[1]):
        return cache_dir() / lines[1]
    return None


def _record_ok(path: Path) -> bool:
    """A .sha256 record of ours: 64 hex digits."""
    if not _regular(path, 200):
        return False
    try:
        return re.fullmatch(r"[0-9a-f]{64}\n?", path.read_text()) is not None
    except (OSError, UnicodeDecodeError):
        return False


def _library_ok(path: Path) -> bool:
    record = Path(f"{path}.sha256")
    if not (_regular(path) and _record_ok(record)):
        return False
    try:
        return record.read_text().strip() == file_hash(path)
    except OSError:
        return False


def _timing_ok(path: Path) -> bool:
    if not _regular(path, 4096):
        return False
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and all(
        isinstance(k, str) and k.endswith("_s") and isinstance(v, (int, float)) for k, v in data.items()
    )


def _model_files(folder: Path) -> list[Path] | None:
    """The files of a model folder of ours (its manifest and every file it lists with a matching
    hash), or None when the folder holds anything else or its manifest is not ours."""
    try:
        manifest = json.loads((folder / "manifest.json").read_text())
        files = manifest["files"]
        if manifest.get("key") != folder.name or not isinstance(files, dict):
            return None
        names = set(files) | {"manifest.json"}
        present = {p.name for p in folder.iterdir()}
        if present != names or not all(re.fullmatch(r"[A-Za-z0-9_.-]+", n) and not n.startswith(".") for n in names):
            return None
        for name, digest in files.items():
            if not _regular(folder / name) or file_hash(folder / name) != digest:
                return None
        if not _regular(folder / "manifest.json"):
            return None
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None
    return [folder / n for n in sorted(names)]


def _staging_files(folder: Path) -> list[Path] | None:
    """The files of a staging or compiler-scratch folder (regular files only, none hidden)."""
    try:
        files = list(folder.iterdir())
    except OSError:
        return None
    if all(_regular(f) and re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.-]*", f.name) for f in files):
        return files
    return None


def _entries() -> list[tuple[Path, list[Path]]]:
    """(entry, the files to remove for it, the folder last) for every entry we can prove is ours."""
    root = cache_dir()
    if not _real_dir(root):
        return []
    marked = _regular(root / MARKER, 4096)
    found: list[tuple[Path, list[Path]]] = []

    def listing(folder: Path) -> list[Path]:
        try:
            return sorted(folder.iterdir()) if _real_dir(folder) else []
        except OSError:
            return []

    for p in listing(root):
        name = p.name
        if LIBRARY.fullmatch(name) and _library_ok(p):
            found.append((p, [p, Path(f"{p}.sha256")]))
        elif RECORD.fullmatch(name) and not os.path.lexists(str(p)[: -len(".sha256")]) and _record_ok(p):
            found.append((p, [p]))  # a record whose library is gone
        elif marked and STAGING.fullmatch(name) and _regular(p):
            found.append((p, [p]))
        elif marked and SCRATCH.fullmatch(name) and _real_dir(p):
            files = _staging_files(p)
            if files is not None:
                found.append((p, files + [p]))
    for p in listing(root / "models"):
        if MODEL.fullmatch(p.name) and _real_dir(p):
            files = _model_files(p)
            if files is not None:
                found.append((p, files + [p]))
        elif marked and MODEL_STAGING.fullmatch(p.name) and _real_dir(p):
            files = _staging_files(p)
            if files is not None:
                found.append((p, files + [p]))
    for p in listing(root / "index"):
        if INDEX.fullmatch(p.name) and index_library(p) is not None:
            found.append((p, [p]))
        elif marked and re.fullmatch(r"[A-Za-z0-9_+-]+-[0-9a-f]{10}\.[0-9]+\.tmp", p.name) and _regular(p, 4096):
            found.append((p, [p]))
    for p in listing(root / "timings"):
        if TIMING.fullmatch(p.name) and _timing_ok(p):
            found.append((p, [p]))
        elif marked and re.fullmatch(TIMING.pattern + r"\.[0-9]+\.tmp", p.name) and _regular(p, 4096):
            found.append((p, [p]))
    for p in listing(root / "locks"):
        if LOCK.fullmatch(p.name) and _regular(p, 0):
            found.append((p, [p]))
    return found


def cache_entries() -> list[Path]:
    """The cache's entries that axbeam can prove it wrote (see LIBRARY ... LOCK above)."""
    return sorted(entry for entry, _ in _entries())


def entry_size(path: Path) -> int:
    if _real_dir(path):
        return sum(f.lstat().st_size for f in path.iterdir() if _regular(f))
    return path.lstat().st_size


def prune_cache(older_than_days: float | None = None) -> tuple[int, int]:
    """Remove axbeam's cache entries (all, or those unused for `older_than_days`); returns
    (entries removed, bytes freed). Only entries proven ours are touched, file by file (a folder
    is removed only once it is empty); symbolic links are never followed; anything else stays."""
    import time

    cutoff = None if older_than_days is None else time.time() - 86400.0 * older_than_days
    removed = freed = 0
    for entry, files in _entries():
        try:
            if cutoff is not None and entry.lstat().st_mtime > cutoff:
                continue
            size = entry_size(entry) + sum(
                f.lstat().st_size for f in files if f != entry and f.parent == entry.parent and _regular(f)
            )
        except FileNotFoundError:  # another process removed or replaced it meanwhile
            continue
        except OSError as exc:
            raise cache_failure(entry, exc, "read") from None
        for f in files:
            try:
                if _real_dir(f):
                    f.rmdir()
                elif _regular(f):
                    f.unlink()
            except FileNotFoundError:
                continue
            except OSError as exc:
                if exc.errno == errno.ENOTEMPTY:  # something appeared in it meanwhile: it stays
                    continue
                raise cache_failure(f, exc, "remove from") from None
        removed, freed = removed + 1, freed + size
    return removed, freed
