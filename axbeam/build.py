"""Compile C into the user cache; both stages use it (derive writes models, runtime builds glue).

Libraries are keyed by the hash of their source, compiler and flags, written to a
temporary name and renamed into place, so a half-written library is never loaded.
"""
from __future__ import annotations

import hashlib
import os
import platform
import subprocess
from pathlib import Path

from .errors import BuildError

CC = os.environ.get("CC", "gcc")
CFLAGS = ["-O2", "-fPIC", "-shared"]


def cache_dir() -> Path:
    root = os.environ.get("AXBEAM_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "axbeam")
    return Path(root)


def compile_library(c_file: Path, link: tuple[Path, ...] = ()) -> Path:
    """Compile a C file into cache/<stem>-<hash>.so, linked against `link` (other cached libraries)."""
    source = Path(c_file).read_bytes()
    extra = [str(p) for p in link] + [f"-Wl,-rpath,{Path(p).parent}" for p in link]
    digest = hashlib.sha256(source + " ".join([CC, *CFLAGS, *extra, platform.machine()]).encode()).hexdigest()[:16]
    out = cache_dir() / f"{Path(c_file).stem}-{digest}.so"
    if out.exists():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(f".{os.getpid()}.tmp")
    cmd = [CC, *CFLAGS, str(c_file), "-o", str(tmp), *extra, "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        tmp.unlink(missing_ok=True)
        raise BuildError(f"compiling {Path(c_file).name} failed: {' '.join(cmd)}\n{res.stderr.strip()}")
    os.replace(tmp, out)
    return out
