"""Compile CasADi Functions to a cached shared library; call them from CasADi or ctypes.

The runtime's right-hand side (coefficient table + generated mechanics, a few
thousand operations) is emitted as C once per scene and compiled with the
system compiler into the cache, keyed by the source's hash. CVODES calls it
through casadi.external (which finds the generated Jacobian `jac_<name>` in
the same library); scipy calls the dense `rhs`/`jac` through ctypes, so no
Python or CasADi evaluation sits in the per-step path beyond one C call.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from axbeam.errors import BuildError
from axbeam.build import CC, CFLAGS, cache_dir, cache_subdir, compile_library, index_library, index_text, verified

_INT = ctypes.c_longlong  # casadi_int in generated code
_DBL_P = ctypes.POINTER(ctypes.c_double)


def graph_digest(f: ca.Function, size: int = 8) -> str:
    """A short hash of a CasADi graph, naming the library compiled from it in the cache."""
    return hashlib.sha256(f.serialize().encode()).hexdigest()[:size]


def _index(name: str, link) -> Path:
    return (
        cache_dir()
        / "index"
        / (name + "-" + hashlib.sha256(" ".join([CC, *CFLAGS, *map(str, link)]).encode()).hexdigest()[:10])
    )


def cached_library(name: str, link=()) -> Path | None:
    """The library built earlier under this name and link set, if it is still there."""
    built = index_library(_index(name, link))  # None for a missing, damaged or foreign index
    if built is not None and verified(built):
        return built
    return None


def build_library(name: str, functions: list[ca.Function], link=()) -> Path:
    """C for the functions (and nothing else), compiled into the cache (linked against `link`).

    `name` must identify the functions (the runtime puts a digest of their graph in it): a
    library already built under that name and link set is reused without generating C."""
    found = cached_library(name, link)
    if found:
        return found
    index = _index(name, link)
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        for f in functions:
            cg.add(f)
        cg.generate(tmp + "/")
        src = Path(tmp) / f"{name}.c"
        built = compile_library(src, link=tuple(link))
    tmp_index = index.parent / f"{index.name}.{os.getpid()}.tmp"
    try:
        cache_subdir("index")
        tmp_index.write_text(index_text(built))
        os.replace(tmp_index, index)
    except (OSError, BuildError):  # the index only saves regenerating the C next time (a read-only cache)
        tmp_index.unlink(missing_ok=True)
    return built


class CFunction:
    """A CasADi-generated C function called through ctypes: dense inputs in, dense arrays out.

    `symbol` is the exported name when it differs from f.name() (the committed models export
    <prefix><name>); sparse outputs are scattered from their sparsity pattern."""

    def __init__(self, library: Path, f: ca.Function, symbol: str | None = None):
        self._lib = lib = ctypes.CDLL(str(library))  # dlopen again is cheap: same handle
        self.name = symbol or f.name()
        self._fn = getattr(lib, self.name)
        self._fn.restype = ctypes.c_int
        sz = [_INT() for _ in range(4)]
        getattr(lib, self.name + "_work")(*[ctypes.byref(s) for s in sz])
        n_arg, n_res, n_iw, n_w = (int(s.value) for s in sz)
        self.inputs = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self.outputs = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        self._dense = [f.sparsity_out(i).is_dense() for i in range(f.n_out())]
        self._pattern = [
            (f.size_out(i), np.array(f.sparsity_out(i).row(), int), np.array(f.sparsity_out(i).get_col(), int))
            for i in range(f.n_out())
        ]
        self._arg = (_DBL_P * max(n_arg, 1))()
        self._res = (_DBL_P * max(n_res, 1))()
        for i, a in enumerate(self.inputs):
            self._arg[i] = a.ctypes.data_as(_DBL_P) if a.size else None
        for i, r in enumerate(self.outputs):
            self._res[i] = r.ctypes.data_as(_DBL_P) if r.size else None
        self._iw = (_INT * max(n_iw, 1))()
        self._w = (ctypes.c_double * max(n_w, 1))()

    def __call__(self, *args) -> list[np.ndarray]:
        for buf, a in zip(self.inputs, args):
            buf[...] = np.asarray(a, float).ravel(order="F")  # CasADi stores column-major
        if self._fn(self._arg, self._res, self._iw, self._w, 0):
            raise RuntimeError(f"{self.name} reported an error")
        out = []
        for r, dense, ((n1, n2), row, col) in zip(self.outputs, self._dense, self._pattern):
            if dense:
                out.append(r.reshape(n2, n1).T if n2 > 1 else r)
            else:
                D = np.zeros((n1, n2))
                D[row, col] = r
                out.append(D)
        return out
