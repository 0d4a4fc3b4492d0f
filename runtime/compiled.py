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
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from ..derive.codegen import compile_library

_INT = ctypes.c_longlong          # casadi_int in generated code
_DBL_P = ctypes.POINTER(ctypes.c_double)


def build_library(name: str, functions: list[ca.Function]) -> Path:
    """C for the functions (and nothing else), compiled into the cache."""
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        for f in functions:
            cg.add(f)
        cg.generate(tmp + "/")
        src = Path(tmp) / f"{name}.c"
        return compile_library(src)


class CFunction:
    """A CasADi-generated C function with dense inputs and outputs, called through ctypes."""

    def __init__(self, library: Path, f: ca.Function):
        self._lib = ctypes.CDLL(str(library))
        name = f.name()
        self._fn = getattr(self._lib, name)
        self._fn.restype = ctypes.c_int
        work = getattr(self._lib, name + "_work")
        sz = [_INT() for _ in range(4)]
        work(*[ctypes.byref(s) for s in sz])
        n_arg, n_res, n_iw, n_w = (int(s.value) for s in sz)
        self.inputs = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self.outputs = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        self._shapes = [f.size_out(i) for i in range(f.n_out())]
        for i in range(f.n_out()):
            if not f.sparsity_out(i).is_dense():
                raise ValueError(f"{name}: output {i} is sparse; densify it before binding")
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
            buf[...] = a
        if self._fn(self._arg, self._res, self._iw, self._w, 0):
            raise RuntimeError("generated function reported an error")
        # CasADi stores dense matrices column-major
        return [r.reshape(s[1], s[0]).T if s[1] > 1 else r for r, s in zip(self.outputs, self._shapes)]
