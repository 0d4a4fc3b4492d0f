"""Coefficient tables: a model's coefficients as Chebyshev interpolants in ln l, for one beam.

The table is data: its Chebyshev coefficients (and the range) enter the compiled
right-hand side as the integrator's parameter vector, so new beam numbers,
length ranges or tolerances compile nothing. In s = ln l the singularity of
M = M_L/(rho_A l) and of the powers 1/l^k at l = 0 moves to s = -inf, which
keeps the degree low (17 on the paper's range at 1e-12).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from axbeam.modes import ChebTable

TABLE_TOL = 1e-12  # relative to the size of each coefficient entry's terms
DEGREE_STEP = 8  # compiled right-hand sides exist per degree rounded up to this
BLOCK = 16  # table nodes per mapped call of the coefficient functions


def _columns(stacked: np.ndarray, N: int) -> np.ndarray:
    """An atom at N lengths ((n, N) or (n, n, N)) as CasADi map() wants it: N column-major blocks
    side by side."""
    if stacked.ndim == 2:
        return stacked
    n1, n2, _ = stacked.shape
    return stacked.transpose(0, 2, 1).reshape(n1, N * n2)


_MAPS: dict = {}


def _mapped(key: str, fn: ca.Function, N: int) -> ca.Function:
    """fn.map(N), kept per model key (building a map costs up to 0.3 s at n = 60, and a scene
    with new numbers needs the same maps again)."""
    k = (key, fn.name(), N)
    f = _MAPS.get(k)
    if f is None:
        if len(_MAPS) > 256:
            _MAPS.clear()
        f = _MAPS[k] = fn.map(N)
    return f


MAP_BLOCK = 1024  # instances per map() of a per-output-row function (see map_chunks)


def _chunks(fn: ca.Function, args, N: int, block: int):
    """(k, chunk): N instances' inputs in chunks of `block` (each input (rows, N * width), or given
    once), the last padded; an input given once is passed as it is (the map repeats it)."""
    arrays = [np.atleast_2d(np.asarray(a, float)) for a in args]
    widths = [fn.size_in(i)[1] for i in range(fn.n_in())]
    for i in range(0, N, block):
        k = min(block, N - i)
        yield (
            k,
            [
                a if a.shape[1] == w else np.pad(a[:, i * w : (i + k) * w], ((0, 0), (0, (block - k) * w)), mode="edge")
                for a, w in zip(arrays, widths)
            ],
        )


def map_chunks(fn: ca.Function, args, N: int, key: str | None = None, block: int = MAP_BLOCK) -> list[np.ndarray]:
    """fn's outputs at N instances (as fn.map(N) gives them: N blocks side by side), through one
    map of at most `block` instances reused per chunk: a map of 8e5 instances (a long run's output
    rows) took over 10 s to build, in one C call that a signal cannot interrupt. key: keep the map
    per model key (_mapped); the first output only, through a FunctionBuffer (_call)."""
    size = min(N, block)
    f = _mapped(key, fn, size) if key else fn.map(size)
    pieces = []
    for k, chunk in _chunks(fn, args, N, size):
        outs = [_call(f, chunk)] if key else f(*chunk)
        outs = outs if isinstance(outs, (list, tuple)) else [outs]
        pieces.append([np.asarray(o)[:, : k * fn.size_out(j)[1]] for j, o in enumerate(outs)])
    return [np.concatenate(col, axis=1) for col in zip(*pieces)]


def _call(fn: ca.Function, args) -> np.ndarray:
    """The first output of fn at dense numpy inputs, as a numpy array, through CasADi's
    FunctionBuffer: the outputs are written into numpy memory (a DM's conversion to numpy goes
    through a Python list: 2 s for the 7e6 numbers of a clamped-mass n = 60 table)."""
    if not (all(fn.sparsity_in(i).is_dense() for i in range(fn.n_in())) and fn.sparsity_out(0).is_dense()):
        return np.asarray(fn(*args))

    def dense(a, shape):  # column-major nonzeros; an input given once is repeated (as CasADi does)
        a = np.asarray(a, float).reshape(shape[0], -1, order="F")
        return np.ascontiguousarray(np.tile(a, (1, shape[1] // a.shape[1])).ravel(order="F"))

    outs = buffer_call(fn, [dense(a, fn.size_in(i)) for i, a in enumerate(args)])
    return outs[0].reshape(fn.size_out(0), order="F")


def buffer_call(fn: ca.Function, ins: list[np.ndarray]) -> list[np.ndarray]:
    """fn's output nonzeros for its inputs' nonzeros (contiguous float arrays), written by CasADi
    into numpy memory through a FunctionBuffer."""
    outs = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
    buf, run = fn.buffer()
    for i, a in enumerate(ins):
        buf.set_arg(i, memoryview(a))
    for i, r in enumerate(outs):
        buf.set_res(i, memoryview(r))
    run()
    return outs


@dataclass
class CoefficientTable:
    """Chebyshev interpolant in s = ln l over [ln a, ln b] of every coefficient nonzero."""

    table: ChebTable  # rows in the model's coef order, one common degree

    @classmethod
    def build(cls, model, basis, params, a: float, b: float, tol: float = TABLE_TOL):
        f, fs = model["coefficients"], model["coefficient_scales"]

        def values(ls):
            """Coefficients and their term sizes at the lengths ls: two arrays (len(ls), n_coef)."""
            ls = np.atleast_1d(np.asarray(ls, float))
            atoms = model.atoms_and_bounds_many(basis, ls)  # every node in one vectorised pass
            N = ls.size

            def cols(fn, which):
                # one map of BLOCK nodes for every batch (building a map costs up to 0.45 s at
                # n = 60): blocks of nodes, the last one padded by repeating its last node
                mapped, out = _mapped(model.key, fn, BLOCK), []
                for i in range(0, N, BLOCK):
                    idx = np.minimum(np.arange(i, i + BLOCK), N - 1)
                    args = [ls[idx], params, *[_columns(v[..., idx], BLOCK) for v in atoms[which]]]
                    out.append(_call(mapped, args)[:, : min(BLOCK, N - i)])
                return np.hstack(out).T

            return cols(f, 0), cols(fs, 1)

        if b - a < 1e-9 * b:  # fixed length: a constant table
            vals, _ = values([a])
            return cls(ChebTable(np.log(a), np.log(a) + 1.0, vals.T))
        scale = {}

        def func(s):
            v, size = values(np.exp(s))
            scale["max"] = np.maximum(scale.get("max", 0), size.max(axis=0))
            return v

        # No per-entry chopping: interpolation at common nodes is linear, so every entry's
        # polynomial is the same combination of its atoms' polynomials as the exact entry is.
        # Entry-wise chopping broke that coherence, and for hermite-fe (large stiffness entries
        # that cancel on smooth shapes) it cost 1.4e-8 of energy balance at n = 16.
        return cls(ChebTable.fit(func, np.log(a), np.log(b), tol=tol, scale=lambda: scale["max"]))

    @property
    def a(self) -> float:
        return float(np.exp(self.table.a))

    @property
    def b(self) -> float:
        return float(np.exp(self.table.b))

    @property
    def degree(self) -> int:
        return self.table.degree

    @property
    def l_range(self) -> tuple[float, float]:
        """The lengths the table is valid for: [a, b], or [a, a] for a fixed-length table (stored
        as a constant over [ln a, ln a + 1])."""
        fixed = self.table.degree == 0 and self.table.b - self.table.a == 1.0
        return (self.a, self.a) if fixed else (self.a, self.b)

    def _checked(self, l) -> np.ndarray:
        """ln l, after checking that l lies in the table's range (a slack of 1e-9 of the range):
        a Chebyshev interpolant extrapolates without a word (1.1e-4 relative error at l = 0.2 on
        a table built for [0.5, 2.5]), so outside the range is an error, not a number."""
        l = np.asarray(l, float)
        lo, hi = self.l_range
        slack = 1e-9 * max(hi - lo, hi)
        outside = (l < lo - slack) | (l > hi + slack)  # NaN passes through as NaN
        if np.any(outside):
            bad = np.atleast_1d(l)[np.atleast_1d(outside)]
            worst = bad[np.argmax(np.maximum(lo - bad, bad - hi))]
            where = f"[{lo:.10g}, {hi:.10g}] m" if hi > lo else f"l = {lo:.10g} m only (a fixed-length table)"
            raise ValueError(
                f"coefficient table asked for l = {worst:.10g} m, outside its range {where}; "
                f"build a table for the lengths you need (CoefficientTable.build(..., a, b))"
            )
        return np.log(l)

    def __call__(self, l) -> np.ndarray:
        """Every coefficient nonzero at l (shape (n_coef,) or (n_coef, len(l))); ValueError outside
        the table's range."""
        return self.table(self._checked(l))

    def d_l(self, l) -> np.ndarray:
        """d coef / dl; ValueError outside the table's range."""
        return self.table(self._checked(l), deriv=1) / np.asarray(l)

    def data(self, rows: int, degree: int | None = None) -> np.ndarray:
        """The parameter vector a compiled right-hand side reads: (ln a, ln b, first `rows`
        coefficients' Chebyshev coefficients padded to `degree`, column-major)."""
        degree = self.padded_degree if degree is None else degree
        c = np.zeros((rows, degree + 1))
        c[:, : self.degree + 1] = self.table.coefficients[:rows]
        return np.concatenate([[self.table.a, self.table.b], c.ravel(order="F")])

    @property
    def padded_degree(self) -> int:
        return -(-(self.degree + 1) // DEGREE_STEP) * DEGREE_STEP - 1

    def expression(self, l):
        """Every coefficient at l as a CasADi expression with the table's numbers as constants
        (for optimal control and Floquet analysis, where the graph is built once per scene)."""
        rows = self.table.coefficients.shape[0]
        return self.casadi(l, ca.DM(self.data(rows, self.degree)), rows, self.degree)

    @staticmethod
    def casadi(l, data, rows: int, degree: int, d_l: bool = False):
        """The table at l as a CasADi expression of the parameter vector `data` (see data()),
        and with d_l=True also d coef/dl (Chebyshev recurrences for T_k and T_k')."""
        sa, sb = data[0], data[1]
        C = ca.reshape(data[2:], rows, degree + 1)
        x = (2 * ca.log(l) - sa - sb) / (sb - sa)
        T, dT = [1, x], [0, 1]
        for _ in range(2, degree + 1):
            T.append(2 * x * T[-1] - T[-2])
            dT.append(2 * T[-2] + 2 * x * dT[-1] - dT[-2])
        value = ca.mtimes(C, ca.vertcat(*T[: degree + 1]))
        if not d_l:
            return value
        dx_dl = 2 / ((sb - sa) * l)
        return value, ca.mtimes(C, ca.vertcat(*dT[: degree + 1])) * dx_dl
