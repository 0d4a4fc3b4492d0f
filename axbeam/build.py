"""Compile C into the user cache; both stages use it (derive writes models, runtime builds glue).

Libraries are keyed by the hash of their source, compiler and flags, written to a
temporary name and renamed into place, so a half-written library is never loaded.
"""
from __future__ import annotations

import hashlib
import os
import platform
import subprocess
import tempfile
from pathlib import Path

from .errors import BuildError

CC = os.environ.get("CC", "gcc")
CFLAGS = ["-O2", "-fPIC", "-shared"]


def cache_dir() -> Path:
    root = os.environ.get("AXBEAM_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "axbeam")
    return Path(root)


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
        os.utime(out)                    # marks it used, for `axbeam cache --older-than`
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(f".{os.getpid()}.tmp")
    cmd = [CC, *flags, str(c_file), "-o", str(tmp), *extra, "-lm"]
    # the compiler's temp files go into a folder of ours, removed whatever happens (SIGTERM included)
    with tempfile.TemporaryDirectory(prefix=".cc-", dir=out.parent) as scratch:
        try:
            res = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "TMPDIR": scratch})
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
    if res.returncode != 0:
        tmp.unlink(missing_ok=True)
        raise BuildError(f"compiling {Path(c_file).name} failed: {' '.join(cmd)}\n{res.stderr.strip()}")
    seal(tmp, out)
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
    which would crash the process when loaded, is removed and rebuilt instead)."""
    record = Path(f"{out}.sha256")
    if not out.exists():
        return False
    if record.exists() and record.read_text().strip() == file_hash(out):
        return True
    out.unlink(missing_ok=True)
    return False


# What axbeam writes into the cache (and all that `axbeam cache --clear` may remove): compiled
# libraries with their hash records, model folders, the glue index, timings, staging leftovers.
CACHE_ENTRIES = ("*.so", "*.so.sha256", "*.tmp", ".cc-*", "models/*", "index/*", "timings/*")


def cache_entries() -> list[Path]:
    root = cache_dir()
    return sorted({p for pattern in CACHE_ENTRIES for p in root.glob(pattern)})


def entry_size(path: Path) -> int:
    if path.is_dir() and not path.is_symlink():
        return sum(f.stat().st_size for f in path.rglob("*") if f.is_file() and not f.is_symlink())
    return path.lstat().st_size


def prune_cache(older_than_days: float | None = None) -> tuple[int, int]:
    """Remove axbeam's cache entries (all, or those unused for `older_than_days`); returns
    (entries removed, bytes freed). Files in the cache folder that axbeam did not write stay."""
    import shutil
    import time
    cutoff = None if older_than_days is None else time.time() - 86400.0 * older_than_days
    removed = freed = 0
    for path in cache_entries():
        try:
            if cutoff is not None and path.lstat().st_mtime > cutoff:
                continue
            size = entry_size(path)
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            else:
                path.unlink()
        except FileNotFoundError:          # another process removed or replaced it meanwhile
            continue
        removed, freed = removed + 1, freed + size
    return removed, freed
