"""Prescribed motion without a step per oscillation: a Magnus-Filon integrator in the adiabatic frame.

With l(t) given the flexible rows are y' = A(t) y + g(t), y = (xi, xi'), A = [[0, I], [-A_p, -A_v]],
g = (0, -b) (the model's `linearized`), with coefficients that vary slowly through l, U, U'.
Frozen eigen-decomposition A V = V Lambda (V gauged so that one fixed component of each
eigenvector is 1; conjugate pairs for the real system), modal amplitudes y = V w, and the phases
Phi' = d = diag(Lambda) - diag(C), C = V^-1 V' (C_jk = (V^-1 A' V)_jk / (lambda_k - lambda_j) off the
diagonal, the gauge fixes the diagonal). With w = exp(Phi) z the slow amplitudes obey

    z' = B(t) z,   B_jk = -C_jk exp(Phi_k - Phi_j)   (plus a column for g, with phase -Phi_j)

whose entries are slowly varying amplitudes times fast exponentials (Lorenz, Jahnke & Lubich, BIT
45 (2005); Iserles' modified Magnus and Filon quadrature). A step is the fourth-order Magnus
expansion exp(Omega_1 + Omega_2) of that system, where the oscillatory integrals are computed
exactly for amplitudes that are polynomials in time (cubic for Omega_1, linear for the double
integral Omega_2) and phases linear over the step (the rest of the phase goes into the amplitude):
the step is limited by how fast the amplitudes change (U/l), not by the frequencies.

W = ∫F U dt and D = ∫2𝒟 dt are quadratic forms of the state: they are integrated by the same
Magnus-Filon step applied to the lifted system (z z^T, W), of the same order, so the energy
balance E - E(0) = W - D checks the step as it does every other method. The frame carries
y - y_s, y_s = (xs, xs'), xs = -A_p^-1 b the quasi-static deflection (gravity): what is left of g is
-(A_v xs' + xs''), slow and small, where a static load in z would be a fast O(1) term.

The frame (eigen-decomposition, gauge, couplings, forms) is computed at the points of piecewise
Chebyshev interpolants in t (one panel of 40 points on the shipped scenes) from a CasADi graph of
A_p, A_v, b, their t-derivatives and the Hessians of F U and 2𝒟 (the table's values and t-rates
come from numpy), and interpolated to the steps. The
steps are built in batches (STEP_CHUNK at 9 states, fewer for more) by a C kernel
(adiabatic_kernels.c: moments, Omega_1 + Omega_2, its exponential, the forms, ~20 us a step at 9
states), which computes one mode of each conjugate pair and mirrors the other.

Error control (adiabatic_flow): two probes without the forms (one step per four and per two output
intervals) predict the step count; the run at that count (with the forms) is compared with a run
at half its steps (with the forms too), err ~ max|xi_s - xi_s/2| / (2^p - 1) with p the order the
runs show (at most 4), accepted at rtol max|xi| and, for W and D alike, at rtol max E, or refined:
the energy balance E - E(0) = W - D then checks the run at the requested tolerance.
"""

from __future__ import annotations

import ctypes
import math
import threading
from pathlib import Path

import casadi as ca
import numpy as np
from scipy.optimize import brentq

from axbeam.build import compile_library
from axbeam.errors import BuildError, SolverError
from axbeam.expr import kinematics
from axbeam.modes.table import serial_matmul
from axbeam.runtime.system.coefficients import buffer_call

NOISE_CAP = 1e-5  # Frame._fit: a rounding floor below this is accepted (see there)
ROUNDING_DIFF = 1e-4  # adiabatic_flow: differences below this that do not fall are rounding
K_NODES = 4  # Gauss-Legendre nodes per step (cubic amplitudes)
SMALL = 1.0  # |kappa h| below which the exponentials are treated as smooth
_gs, _gw = np.polynomial.legendre.leggauss(K_NODES)
S_NODES, S_WEIGHTS = _gs / 2, _gw / 2  # on [-1/2, 1/2]
_VAND_INV = np.linalg.inv(np.vander(S_NODES, K_NODES, increasing=True))  # values -> monomials


def _lagrange_integrals(nodes, lo, his):
    """M[i, r] = ∫_lo^{his[i]} L_r(s) ds for the Lagrange basis on `nodes`."""
    Vinv = np.linalg.inv(np.vander(nodes, len(nodes), increasing=True))
    p = np.arange(len(nodes)) + 1
    his = np.asarray(his, float)
    return ((his[:, None] ** p - lo**p) / p) @ Vinv


_PHASE_NODES = _lagrange_integrals(S_NODES, 0.0, S_NODES)  # midpoint -> nodes
_PHASE_HALF = _lagrange_integrals(S_NODES, -0.5, [0.0])[0]  # start -> midpoint
_MID = _VAND_INV[0]  # value at s = 0
_cs, _cw = np.polynomial.legendre.leggauss(8)
C_NODES, C_WEIGHTS = _cs / 2, _cw / 2
C_INT = _lagrange_integrals(C_NODES, -0.5, C_NODES)  # spectral integration matrix
assert np.array_equal(C_NODES, -C_NODES[::-1])  # the kernel's exp(-v x) are its exp(v x) reversed


def _moments(k: int) -> float:
    """∫_{-1/2}^{1/2} s^k ds."""
    return 0.0 if k % 2 else 1.0 / (2.0**k * (k + 1))


def _series_table(P: int) -> np.ndarray:
    """(24, P+1) Taylor coefficients of mu_p for |kappa| < SMALL: ∫ s^(p+j) ds / j!."""
    return np.array([[_moments(p + j) / math.factorial(j) for p in range(P + 1)] for j in range(24)])


# The per-step work is C (adiabatic_kernels.c, built once into the cache by axbeam.build): numpy
# batched over steps spent ~0.17 ms a step in many small 9x9 products and their temporaries.
# The kernel's constants come from here, in the layout of its Consts struct.
_CONSTS = np.concatenate(
    [
        S_NODES,
        _VAND_INV.ravel(),
        _PHASE_NODES.ravel(),
        _PHASE_HALF,
        _MID,
        S_WEIGHTS,
        C_NODES,
        C_WEIGHTS,
        C_INT.ravel(),
        _series_table(K_NODES - 1).ravel(),
        [SMALL],
    ]
)
_LIB = None


def _kernels():
    global _LIB
    if _LIB is None:
        source = Path(__file__).with_name("adiabatic_kernels.c")
        try:
            built = compile_library(source, native=True)
        except BuildError:  # a compiler without -march=native: the portable build
            built = compile_library(source)
        lib = ctypes.CDLL(str(built))
        lib.adiabatic_step_maps.restype = ctypes.c_int
        _LIB = lib
    return _LIB


def _ptr(a):
    return None if a is None else a.ctypes.data_as(ctypes.c_void_p)


def _c(a, dtype=complex):
    return np.ascontiguousarray(a, dtype)


def moments(u, w) -> np.ndarray:
    """mu_p(kappa) = ∫_{-1/2}^{1/2} s^p exp(kappa s) ds, p = 0..3, kappa_jk = u_j + w_k: (m, m, 4).
    Taylor series for |kappa| < SMALL, the upward recursion (stable for |kappa| >= p) otherwise."""
    u, w = _c(u), _c(w)
    out = np.empty((u.size, u.size, 4), complex)
    _kernels().adiabatic_moments(_ptr(_CONSTS), ctypes.c_int(u.size), _ptr(u), _ptr(w), _ptr(out))
    return out


def triple(L0, L1, uL, wL, R0, R1, uR, wR, uS, wS) -> np.ndarray:
    """Σ_k Σ_pq L_jk,p R_kl,q T_pq(kL_jk, kR_kl): the double integrals of Omega_2 for
    L_jk(s) = (L0 + L1 s) exp(kL s), R_kl(s) = (R0 + R1 s) exp(kR s) ((m, m) arrays), kL_jk = uL_j +
    wL_k, kR_kl = uR_k + wR_l, kL_jk + kR_kl = sigma_jl = uS_j + wS_l; T = 2 E - mu mu, E_pq =
    ∫∫_{s2<s1} s1^p e^{kL s1} s2^q e^{kR s2}. Closed forms (separable in k, so each is a matrix
    product) where the inner or the outer exponential is fast, 8-point spectral integration
    where both are smooth (the kernel the steps use, called on its own for the tests)."""
    args = [_c(a) for a in (L0, L1, uL, wL, R0, R1, uR, wR, uS, wS)]
    out = np.empty(args[0].shape, complex)
    _kernels().adiabatic_triple(_ptr(_CONSTS), ctypes.c_int(out.shape[0]), *map(_ptr, args), _ptr(out))
    return out


def _frame_function(problem) -> ca.Function:
    """(t, t0, c) -> A_p, A_v, b, dA_p/dt, dA_v/dt, the quadratic forms of F U and 2𝒟 in (xi, xi')
    and the quasi-static deflection with its rates, at t = t0. The table enters as its values and
    first two t-derivatives at t0 (c, rows x 3, from numpy: Frame.raw), through the quadratic
    coef(t) = c0 + c1 (t - t0) + c2 (t - t0)^2 / 2, exact to the second t-derivative, which is all
    the outputs use: the Chebyshev sums of the table in the graph took 60-80 % of its time. The
    graph depends on the model and the motion's expression only. It is not compiled: C saved
    2 ms a run (fit 5.2 -> 3.4 ms on the paper retraction) for 2.3 s of gcc per model and motion
    expression, which ~1000 runs would pay back."""
    n, m = problem.n, problem.model
    rows = m.n_dynamics
    t, t0 = ca.MX.sym("t"), ca.MX.sym("t0")
    c = ca.MX.sym("c", rows, 3)
    l, U, Ud = kinematics(problem.scene.motion.l(t, ca), t)
    tau = t - t0
    coef = ca.vertcat(c[:, 0] + c[:, 1] * tau + c[:, 2] * (tau**2 / 2), ca.MX(m.n_coef - rows, 1))
    A_p, A_v, b = m["linearized"](U, Ud, coef)
    # F U and 2𝒟 are quadratic in x = (xi, xi'): their Hessians are the x-Jacobians of the model's
    # own gradient rows (jac_rhs_prescribed, linear in x), not ca.hessian through the xi'' solve
    # (which took 80 % of the graph's time; they agree to 7e-15)
    x = ca.MX.sym("x", 2 * n)
    out = m["rhs_prescribed"](U, Ud, x[:n], x[n:], coef)
    jac = m["jac_rhs_prescribed"](U, Ud, x[:n], x[n:], coef)
    forms = []
    for row, f in ((2 * n, out[2]), (2 * n + 1, out[3])):
        g = jac[row, :].T
        H = ca.jacobian(g, x)
        forms += [(H + H.T) / 2, g, f]
    probe = ca.Function("probe", [t, t0, c, x], forms)
    forms = probe(t, t0, c, ca.DM.zeros(2 * n))
    # the quasi-static deflection xs = -A_p^-1 b and its rates: the frame carries y - (xs, xs')
    xs = -ca.solve(A_p, b)
    dxs = ca.jacobian(xs, t)
    ddxs = ca.jacobian(dxs, t)
    outs = [A_p, A_v, b, ca.jacobian(A_p, t), ca.jacobian(A_v, t), *forms, xs, dxs, ddxs]
    return ca.Function("adiabatic_frame", [t, t0, c], outs)


def _quadratic(H, g, c):
    """(P, m+1, m+1) symmetric Q with [y, 1]^T Q [y, 1] = y^T H y / 2 + g^T y + c."""
    P, m = H.shape[0], H.shape[1]
    Q = np.zeros((P, m + 1, m + 1))
    Q[:, :m, :m] = H / 2
    Q[:, :m, m] = Q[:, m, :m] = g / 2
    Q[:, m, m] = c
    return Q


def _real_times(A, X):
    """A @ X for real A and complex X (..., k, columns) as one real product on (re, im) pairs."""
    return (A @ np.ascontiguousarray(X, complex).view(float)).view(complex)


def _patterns(fn: ca.Function) -> list:
    """(shape, rows, columns) of each output's nonzeros."""
    sp = [fn.sparsity_out(i) for i in range(fn.n_out())]
    return [(s.shape, np.array(s.row(), int), np.array(s.get_col(), int)) for s in sp]


def _dense_outputs(fn: ca.Function, patterns, args) -> list[np.ndarray]:
    """fn's outputs at dense numpy inputs as dense numpy arrays, written by CasADi into numpy
    memory (a DM's conversion goes through Python lists: 2 ms a fit on the paper runs)."""
    outs = buffer_call(fn, [np.ascontiguousarray(np.asarray(a, float).ravel(order="F")) for a in args])
    dense = []
    for r, (shape, row, col) in zip(outs, patterns):
        D = np.zeros(shape)
        D[row, col] = r
        dense.append(D)
    return dense


_FRAMES: dict = {}  # (frame function, maps by size, their output patterns) by (model, motion expression)
_FRAME_LOCK = threading.Lock()  # simulate_many's threads share a Problem: one of them fits its frame


def frame_of(problem) -> "Frame":
    """The problem's fitted Frame, kept on it as CVODES' integrators are (problem.integrators): it
    depends on the model, the table, the motion and the span of the run only, not on rtol (its
    fit took 30-40 ms of a 0.3 s run on the paper retraction)."""
    key = ("adiabatic frame", float(problem.t_out[0]), float(problem.t_out[-1]))
    with _FRAME_LOCK:
        if key not in problem.integrators:
            frame = Frame(problem)
            if frame.span[1] > frame.span[0]:
                frame._fit()
            problem.integrators[key] = frame
        return problem.integrators[key]


class Frame:
    """The frozen eigen-decomposition and its couplings at any set of times."""

    CHUNK = 256

    def __init__(self, problem):
        self.n = problem.n
        # the graph and its maps depend on the model and the motion's expression only (the table
        # comes in as numbers): kept per process (building them took ~35 ms)
        motion = problem.scene.motion.l
        key = (problem.model.key, motion.text)
        if problem.motion_table is not None:  # a graph with the table's numbers in: not kept
            self.f, self.maps, self.patterns = _frame_function(problem), {}, {}
        else:
            if key not in _FRAMES:
                _FRAMES[key] = (_frame_function(problem), {}, {})
            self.f, self.maps, self.patterns = _FRAMES[key]
        self.motion, self.table, self.rows = problem.motion, problem.table, problem.model.n_dynamics
        self.component = None
        self.table_rows = None
        self.span = (float(problem.t_out[0]), float(problem.t_out[-1]))
        self.cheb = None
        self.shapes = None
        self.columns = {}  # entries(): the columns of each request
        self.kernel_rows = None  # _step_maps: the entries its kernel reads

    def raw(self, t: np.ndarray) -> np.ndarray:
        """The frame function's outputs at the times t, one row per time (fixed column layout)."""
        n, P = self.n, t.size
        if P > self.CHUNK:
            return np.concatenate([self.raw(t[i : i + self.CHUNK]) for i in range(0, P, self.CHUNK)])
        if P not in self.maps:  # building a map costs ~0.1-0.5 s: few sizes, kept
            self.maps[P] = self.f.map(P)
            self.patterns[P] = _patterns(self.maps[P])
        out = _dense_outputs(self.maps[P], self.patterns[P], [t, t, self._table_rates(t)])
        sq = lambda M, k: M.reshape(k, P, k).transpose(1, 0, 2).reshape(P, k * k)
        vec = lambda M, k: M.reshape(k, k, P, order="F").transpose(2, 0, 1).reshape(P, k * k)
        cols = [sq(out[0], n), sq(out[1], n), out[2].reshape(n, P).T, vec(out[3], n), vec(out[4], n)]
        for H, g, c in (out[5:8], out[8:11]):
            cols += [sq(H, 2 * n), g.reshape(2 * n, P).T, c.reshape(1, P).T]
        cols += [o.reshape(n, P).T for o in out[11:14]]
        return np.concatenate(cols, axis=1)

    def _table_rates(self, t: np.ndarray) -> np.ndarray:
        """The table's first rows and their first two t-derivatives at t, as the map's c input
        (rows, 3 P): with s = ln l, c' = c_s s', c'' = c_ss s'^2 + c_s s'', s' = U/l, s'' = U'/l - s'^2."""
        l, U, Ud = self.motion(t)
        if self.table_rows is None:  # the rows' Chebyshev coefficients in ln l and of their two derivatives
            cheb = self.table.table
            C = cheb.coefficients[: self.rows].T
            D = [np.polynomial.chebyshev.chebder(C, k) * (2.0 / (cheb.b - cheb.a)) ** k for k in (1, 2)]
            self.table_rows = np.concatenate([C] + [np.pad(d, ((0, C.shape[0] - d.shape[0]), (0, 0))) for d in D], 1)
        x = self.table.table.x(self.table._checked(l))  # (range-checked ln l)
        T = np.polynomial.chebyshev.chebvander(x, self.table_rows.shape[0] - 1)
        c0, cs, css = np.split((T @ self.table_rows).T, 3)  # (rows, P) each: value, d/ds, d2/ds2
        st = U / l
        c = np.stack([c0, cs * st, css * st**2 + cs * (Ud / l - st**2)], axis=2)
        return c.reshape(self.rows, 3 * t.size)

    def sizes(self) -> list[int]:
        """Columns of raw(): A_p, A_v, b, dA_p, dA_v, (H, g, c) of F U and of 2𝒟, xs, xs', xs''."""
        n = self.n
        return [n * n, n * n, n, n * n, n * n] + [4 * n * n, 2 * n, 1] * 2 + [n, n, n]

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        """process(raw(t)) packed into one complex row per time."""
        q = self.process(self.raw(t))
        self.shapes = {k: v.shape[1:] for k, v in q.items()}
        return np.concatenate([v.reshape(t.size, -1) for v in q.values()], axis=1)

    def _fit(self, degree=40, tol=1e-13, tail=3):
        """Piecewise Chebyshev interpolants in t of the frame (eigenvalues, gauged eigenvectors,
        couplings, forms; smooth along the run): panels doubled until the last `tail` Chebyshev
        coefficients of every panel are below tol of each quantity's size (for an analytic
        function they bound the interpolant's error, as chebfun uses them; points between the
        nodes, checked directly before, agreed: 14 more evaluations). Degree 40: one panel on
        the shipped scenes, 40 evaluations."""
        a, b = self.span
        x = np.cos(np.pi * (np.arange(degree) + 0.5) / degree)  # Chebyshev points, 1st kind
        inv = np.linalg.inv(np.polynomial.chebyshev.chebvander(x, degree - 1))
        previous = np.inf
        for panels in (1, 2, 4, 8, 16, 32, 64):
            edges = np.linspace(a, b, panels + 1)
            mid, half = (edges[1:] + edges[:-1]) / 2, np.diff(edges) / 2
            values = self.evaluate((mid[:, None] + half[:, None] * x).ravel()).reshape(panels, degree, -1)
            coef = _real_times(inv, values)
            # the tail relative to the size of each quantity (a block of columns: A_p, A_v, ...)
            last, size = np.abs(coef[:, -tail:]).max(axis=(0, 1)), np.abs(values).max(axis=(0, 1))
            blocks = np.cumsum([0] + [int(np.prod(v)) for v in self.shapes.values()])
            worst = max(last[a:b].max() / (size[a:b].max() or 1.0) for a, b in zip(blocks[:-1], blocks[1:]))
            # or at the rounding floor of the eigen-decomposition, which grows with the spread of the
            # frequencies (hermite-fe 4 / 16 / 32 / 64 elements: 1e-12 / 1e-9 / 2e-8 / 4e-7): the tail
            # stops falling as panels double, where a smooth fit gains ~2^degree; evaluating at every
            # node would carry the same rounding
            if worst < tol or (worst < NOISE_CAP and worst > previous / 4):
                self.cheb = (edges, coef)
                return
            previous = worst
        self.cheb = False  # not smooth enough at 64 panels: evaluate at every node

    def entries(self, t: np.ndarray, keys, wanted=None):
        """The given quantities at t as the columns of one complex array (t.size, k), with
        {key: (its first column, the flat indices of its entries)}. Entries that are identically
        zero (such as the dissipation form of an undamped beam) or not in wanted[key] (a mask of
        the quantity's shape) are left out: the interpolants are not evaluated for them."""
        if self.cheb is None and self.span[1] > self.span[0]:
            self._fit()
        if not self.cheb:  # evaluated directly
            q = self.process(self.raw(t))
            self.shapes = self.shapes or {k: v.shape[1:] for k, v in q.items()}
            return self._pick({k: q[k].reshape(t.size, -1) for k in keys}, keys, wanted)
        edges, coef = self.cheb
        k = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, len(edges) - 2)
        x = (2 * t - edges[k] - edges[k + 1]) / (edges[k + 1] - edges[k])
        T = np.polynomial.chebyshev.chebvander(x, coef.shape[1] - 1)
        tag = (tuple(keys), None if wanted is None else id(wanted))
        if tag not in self.columns:  # the same few requests every batch: kept
            starts = np.cumsum([0] + [int(np.prod(v)) for v in self.shapes.values()])
            blocks = {key: coef[:, :, a : a + int(np.prod(self.shapes[key]))] for key, a in zip(self.shapes, starts)}
            _, layout = self._pick(blocks, keys, wanted, axis=2)
            cols = np.concatenate([layout[key][1] + starts[list(self.shapes).index(key)] for key in keys])
            # the basis is real: one real product on the (re, im) pairs, not a complex one
            self.columns[tag] = (
                layout,
                [np.ascontiguousarray(c[:, cols], complex).view(float) for c in coef],
                wanted,
            )  # (wanted kept alive: its id is in the tag)
        layout, coefs, _ = self.columns[tag]
        out = np.empty((t.size, coefs[0].shape[1] // 2), complex)
        flat = out.view(float)
        cuts = np.r_[0, np.flatnonzero(np.diff(k)) + 1, t.size]  # runs of one panel
        for a, b in zip(cuts[:-1], cuts[1:]):
            serial_matmul(T[a:b], coefs[k[a]], out=flat[a:b])  # products BLAS keeps on one thread
        return out, layout

    @staticmethod
    def _pick(values: dict, keys, wanted, axis=1):
        """(the chosen columns of values[key] side by side, layout as entries() gives it): along
        `axis`, the entries not identically zero and in wanted[key]."""
        layout, parts, at = {}, [], 0
        for key in keys:
            v = values[key]
            mask = np.any(v != 0, axis=tuple(i for i in range(v.ndim) if i != axis))
            if wanted is not None and key in wanted:
                mask &= wanted[key].ravel()
            idx = np.flatnonzero(mask)
            layout[key] = (at, idx)
            parts.append(np.take(v, idx, axis=axis))
            at += idx.size
        return np.concatenate(parts, axis=axis).astype(complex), layout

    def __call__(self, t: np.ndarray, keys=("d", "B", "V", "W", "ys", "power", "dissipation"), wanted=None) -> dict:
        """The quantities at t, each (t.size, *shape); the entries left out by entries() are 0."""
        values, layout = self.entries(t, keys, wanted)
        result = {}
        for key in keys:
            at, idx = layout[key]
            r = np.zeros((t.size, int(np.prod(self.shapes[key]))), complex)
            r[:, idx] = values[:, at : at + idx.size]
            result[key] = r.reshape(t.size, *self.shapes[key])
        return result

    def process(self, r: np.ndarray) -> dict:
        """Eigen-decomposition, gauge, couplings and forms from raw() rows."""
        n, P = self.n, r.shape[0]
        parts = np.split(r, np.cumsum(self.sizes())[:-1], axis=1)
        A_p, A_v, dA_p, dA_v = (parts[i].reshape(P, n, n) for i in (0, 1, 3, 4))
        xs, dxs, ddxs = parts[-3:]
        ys = np.concatenate([xs, dxs], axis=1)  # quasi-static state
        forms = []
        for H, g, c in (parts[5:8], parts[8:11]):
            H = H.reshape(P, 2 * n, 2 * n)
            c = c.ravel()
            # the form in y - ys: H, g + H ys, c + g.ys + ys H ys / 2
            Hy = np.einsum("pij,pj->pi", H, ys)
            forms.append(_quadratic(H, g + Hy, c + np.einsum("pi,pi->p", g + Hy / 2, ys)))
        m = 2 * n
        A = np.zeros((P, m, m))
        A[:, :n, n:] = np.eye(n)
        A[:, n:, :n], A[:, n:, n:] = -A_p, -A_v
        dA = np.zeros((P, m, m))
        dA[:, n:, :n], dA[:, n:, n:] = -dA_p, -dA_v
        lam, V = np.linalg.eig(A)
        if np.min(np.abs(lam.imag)) < 1e-12 * np.max(np.abs(lam)):
            raise SolverError(
                "`solver.method` = \"adiabatic\" needs oscillatory modes (an eigenvalue of "
                "the flexible rows is real here): use \"auto\""
            )
        order = np.argsort(lam.imag, axis=1)
        order = np.concatenate([order[:, n:], order[:, :n][:, ::-1]], axis=1)  # +w_1..+w_n, -w_1..-w_n
        lam = np.take_along_axis(lam, order, 1)
        V = np.take_along_axis(V, order[:, None, :], 2)
        # the step kernel computes one mode of each pair and mirrors the other: they must pair up
        if np.max(np.abs(lam[:, n:] - lam[:, :n].conj())) > 1e-12 * np.max(np.abs(lam)):
            raise SolverError(
                "adiabatic: the modes' eigenvalues do not come in conjugate pairs ordered "
                "alike (two equal frequencies?): use \"auto\""
            )
        if self.component is None:
            self.component = np.argmax(np.abs(V[0]), axis=0)
        c = self.component
        pivot = V[:, c, np.arange(m)]
        if np.min(np.abs(pivot) / np.max(np.abs(V), axis=1)) < 1e-3:
            raise SolverError(
                "adiabatic: the modal frame lost its gauge component (a mode shape changed "
                "too much over the run): use \"auto\""
            )
        V = V / pivot[:, None, :]
        W = np.linalg.inv(V)
        G = W @ dA @ V
        gap = lam[:, None, :] - lam[:, :, None]  # lambda_k - lambda_j
        np.einsum("pjj->pj", gap)[:] = 1.0
        C = G / gap
        np.einsum("pjj->pj", C)[:] = 0.0
        # gauge: d/dt V[c_j, j] = 0  =>  C_jj = -Σ_{k≠j} V[c_j, k] C_kj
        diagC = -np.einsum("pjk,pkj->pj", V[:, c, :], C)
        d = lam - diagC
        g = np.zeros((P, m))
        g[:, n:] = -np.einsum("pij,pj->pi", A_v, dxs) - ddxs  # what the quasi-static state leaves
        h = np.einsum("pjk,pk->pj", W, g)
        Bamp = np.zeros((P, m + 1, m + 1), complex)
        Bamp[:, :m, :m] = -C
        Bamp[:, :m, m] = h
        Va = np.zeros((P, m + 1, m + 1), complex)
        Va[:, :m, :m], Va[:, m, m] = V, 1.0
        Wa = np.zeros_like(Va)
        Wa[:, :m, :m], Wa[:, m, m] = W, 1.0
        G_pow = np.swapaxes(Va, 1, 2) @ forms[0] @ Va
        G_dis = np.swapaxes(Va, 1, 2) @ forms[1] @ Va
        return {
            "d": np.concatenate([d, np.zeros((P, 1))], axis=1),
            "B": Bamp,
            "V": Va,
            "W": Wa,
            "ys": ys,
            "power": G_pow,
            "dissipation": G_dis,
        }


STEP_CHUNK = 128  # steps per batch at 9 states (the batch's interpolated frame)


def step_maps(frame: Frame, t_edges: np.ndarray, forms: bool = True):
    """Per step the real (m+1) matrices P (y_{n+1} = P y_n, y augmented with 1) and the quadratic
    forms S_W, S_D of the work and dissipation over the step (zero with forms=False: half the
    kernel's work), built in batches of STEP_CHUNK steps (each step's maps depend on the
    prescribed motion only, not on the state)."""
    N = t_edges.size - 1
    # the batch's arrays grow as states^2 (a fine FEM has 257): keep them near the 9-state size
    chunk = max(2, min(STEP_CHUNK, int(STEP_CHUNK * (9 / (2 * frame.n + 1)) ** 2)))
    parts = [_step_maps(frame, t_edges[i : i + chunk + 1], forms) for i in range(0, N, chunk)]
    P, SW, SD = (np.concatenate([q[i] for q in parts]) for i in range(3))
    return P, SW, SD, np.concatenate([parts[0][3][:1]] + [q[3][1:] for q in parts])


class _Cols(ctypes.Structure):
    """The kernel's view of some columns of an entries() array: row r's value of entry idx[c]
    is v[r ld + c]."""

    _fields_ = [("v", ctypes.c_void_p), ("ld", ctypes.c_long), ("n", ctypes.c_int), ("idx", ctypes.c_void_p)]


def _cols(values, layout, key, keep):
    at, idx = layout[key]
    if not idx.size:
        return None  # identically zero (no damping: D stays 0)
    idx = np.ascontiguousarray(idx, np.intc)
    cols = _Cols(values.ctypes.data + 16 * at, values.shape[1], idx.size, idx.ctypes.data)
    keep += [idx, cols]
    return ctypes.byref(cols)


def _step_maps(frame: Frame, t_edges: np.ndarray, forms: bool):
    N = t_edges.size - 1
    h = np.diff(t_edges)
    nodes = (t_edges[:-1, None] + h[:, None] * (0.5 + S_NODES)).ravel()
    # the kernel reads one mode of each conjugate pair: the rows of those (and the constant's) of
    # d, B and the forms, their columns of V
    m1 = 2 * frame.n + 1
    if frame.kernel_rows is None:
        rows = np.zeros(m1, bool)
        rows[: frame.n] = rows[-1] = True
        square = np.broadcast_to(rows[:, None], (m1, m1))
        frame.kernel_rows = ({"V": square.T}, {"d": rows, "B": square, "power": square, "dissipation": square})
    ve, le = frame.entries(t_edges, ("V", "W", "ys"), frame.kernel_rows[0])
    keys = ("d", "B", "power", "dissipation") if forms else ("d", "B")
    vn, ln = frame.entries(nodes, keys, frame.kernel_rows[1])
    keep = []  # the index arrays and views, alive through the call
    Gp, Gd = (_cols(vn, ln, k, keep) if k in keys else None for k in ("power", "dissipation"))
    P, SW, SD = (np.empty((N, m1, m1)) for _ in range(3))
    if _kernels().adiabatic_step_maps(
        ctypes.c_int(N),
        ctypes.c_int(m1),
        _ptr(_c(h, float)),
        _cols(vn, ln, "d", keep),
        _cols(vn, ln, "B", keep),
        Gp,
        Gd,
        _cols(ve, le, "V", keep),
        _cols(ve, le, "W", keep),
        _ptr(_CONSTS),
        _ptr(P),
        _ptr(SW),
        _ptr(SD),
    ):
        raise MemoryError("adiabatic: the step kernel could not allocate its work space")
    at, idx = le["ys"]
    ys = np.zeros((N + 1, m1 - 1))
    ys[:, idx] = ve[:, at : at + idx.size].real
    return P, SW, SD, ys


def run(
    problem, x0: np.ndarray, frame: Frame, steps_per_output: int, stride: int = 1, forms: bool = True
) -> np.ndarray:
    """States (xi, xi', W, D) at problem.t_out with `steps_per_output` steps per output interval;
    with stride 2 one step per two output intervals, the rows in between left NaN; with
    forms=False W and D stay at their initial values."""
    t = problem.t_out
    edges = np.linspace(t[0], t[-1], (t.size - 1) * steps_per_output // stride + 1)
    P, SW, SD, ys = step_maps(frame, edges, forms)
    m = 2 * problem.n
    y = np.r_[x0[:m] - ys[0], 1.0]
    N = P.shape[0]
    Y = np.empty((N, m + 3))  # (y, 1, W, D) after each step
    _kernels().adiabatic_run(
        ctypes.c_int(N),
        ctypes.c_int(m + 1),
        _ptr(P),
        _ptr(SW),
        _ptr(SD),
        _ptr(y),
        ctypes.c_double(x0[m]),
        ctypes.c_double(x0[m + 1]),
        _ptr(Y),
    )
    X = np.full((t.size, m + 2), np.nan)
    X[0] = x0
    rows = Y[steps_per_output - 1 :: steps_per_output]
    at = np.arange(1, rows.shape[0] + 1) * stride
    X[at, :m] = rows[:, :m] + ys[steps_per_output::steps_per_output]
    X[at, m:] = rows[:, m + 1 :]
    return X


def _difference(fine: np.ndarray, coarse: np.ndarray, n: int) -> float:
    """max|xi_f - xi_c| at the output times of the coarse run (a strided run leaves the others NaN),
    relative to max|xi_f|; NaN if the fine run is not finite there."""
    both = np.all(np.isfinite(coarse), axis=1)
    if both.sum() < 2:  # only the start to compare: no estimate (a step past a kink of l(t) diverged)
        raise SolverError(
            "the adiabatic method's coarse run is not finite after t = 0 (a kink in `motion.l`, where "
            "dU/dt jumps?): use solver.method = \"cvodes-adams\" or \"cvodes-bdf\""
        )
    if not np.all(np.isfinite(fine[both])):
        return math.nan
    scale = max(float(np.max(np.abs(fine[both, :n]))), 1e-300)
    return float(np.max(np.abs(fine[both, :n] - coarse[both, :n]))) / scale


def _energy_difference(fine: np.ndarray, coarse: np.ndarray, n: int, scale: float) -> float:
    """max(|W_f - W_c|, |D_f - D_c|) at the output times of the coarse run, relative to scale (max E
    of the fine run); NaN if either is not finite there."""
    both = np.all(np.isfinite(coarse), axis=1)
    d = np.abs(fine[both, 2 * n :] - coarse[both, 2 * n :])
    return float(np.max(d)) / max(scale, 1e-300) if np.all(np.isfinite(d)) else math.nan


def _energy_scale(E0: float, X: np.ndarray, n: int) -> float:
    """max |E| over a run (the denominator of the energy balance error, Result.energy_error) as
    max |E(0) + W - D|: the balance makes them equal to its error, which is what the scale is used
    to estimate (the outputs of every row took 12 ms of a 65 ms run; E(0) is one row's)."""
    if not np.all(np.isfinite(X)):
        return math.nan
    return float(np.max(np.abs(E0 + X[:, 2 * n] - X[:, 2 * n + 1])))


def _steps_for(err: float, spo: float, rtol: float, order: float = 4.0) -> int:
    """Steps per output interval (a power of 2, at least 1) that bring an error err at spo steps
    per interval to rtol at the given order, with a 1.2 margin on the step."""
    if not np.isfinite(err):
        return max(1, int(2 * spo))
    return max(1, int(spo * 2 ** math.ceil(math.log2(1.2 * (err / rtol) ** (1 / order)))))


def _observed_order(levels, diffs) -> float:
    """The order p that relates the last two differences between runs at the last three levels
    (steps per output interval a0 < a1 < a2): (a0^-p - a1^-p) / (a1^-p - a2^-p) = d01 / d12, within
    [1, 4]. Before the asymptotic range the errors fall more slowly than at the method's order 4
    (paper retraction, 100 / 200 / 400 steps: p = 3.1) and r^4 - 1 would underestimate."""
    (a0, a1, a2), (d01, d12) = levels[-3:], diffs[-2:]
    if not (np.isfinite(d01) and np.isfinite(d12) and d12 > 0):
        return 4.0
    gap = lambda p: (a0**-p - a1**-p) / (a1**-p - a2**-p) - d01 / d12  # rises with p
    if gap(1.0) >= 0 or gap(4.0) <= 0:
        return 1.0 if gap(1.0) >= 0 else 4.0
    return float(brentq(gap, 1.0, 4.0, xtol=1e-3))


def adiabatic_flow(problem, x0: np.ndarray, rtol: float, max_steps: int) -> tuple[np.ndarray, dict]:
    """States at problem.t_out with the estimated global error at most rtol max|xi| of the run.

    Runs are compared in a chain of step counts (steps per output interval), each a power of 2:
    two probes without the work and dissipation forms (one step per four and per two output
    intervals, when the intervals divide so) predict the step count s at the method's order 4; the
    run with the forms at s is compared with a run at s/2 (the probe, the previous run, or one
    without the forms), err ~ max|xi_s - xi_s/2| / (2^p - 1), where p is the order the chain's
    last two differences show (_observed_order, at most 4: the errors fall more slowly before the
    asymptotic range and 2^4 - 1 would underestimate them). Accepted at rtol, or refined further.
    `max_steps` bounds the steps per output interval, as CVODES' max_num_steps does. When refining
    stops reducing the difference (order < 2 between runs with the forms, or between any runs when
    the difference is below ROUNDING_DIFF), the runs differ by the frame's rounding, not by the
    steps (hermite-fe at 16 / 64 elements: ~2e-10 / a few 1e-7): the fine run is returned, with
    stats "rounding_limited" saying so, instead of refining without end.

    W and D are under the same control: the run at s and one at s/2, both with the forms, give
    err_E ~ max(|ΔW|, |ΔD|) / (2^p - 1) relative to max E of the run (the energy balance's own
    scale), which must also be at most rtol (stats "energy_error_estimate")."""
    frame = frame_of(problem)
    n, intervals = problem.n, problem.t_out.size - 1
    # (steps per output interval, states) from coarse to fine, compared on xi only
    chain = [(1 / k, run(problem, x0, frame, 1, stride=k, forms=False)) for k in (4, 2) if intervals % k == 0]
    if not chain:  # an odd number of intervals: one step per interval, then two
        chain = [(1, run(problem, x0, frame, 1, forms=False))]
    diffs = [_difference(chain[i + 1][1], chain[i][1], n) for i in range(len(chain) - 1)]
    s = 2 if chain[-1][0] >= 1 else 1
    if diffs:  # the probes' difference: r = 2
        s = max(s, _steps_for(diffs[0] / 15, chain[-1][0], rtol))
    err = scale = math.nan
    E0 = float(problem.outputs(problem.t_out[:1], x0[None, :])[0, 4])
    with_forms: dict = {}  # steps per output interval -> a run with the forms (W, D)
    energy_steps = 0  # steps of the runs made only for W and D
    while True:
        if s > max_steps:
            raise SolverError(
                f"adiabatic: error estimate {err:.3g} > rtol = {rtol:g} with {chain[-1][0]:g} steps per "
                f"output interval; {s} would exceed `solver.max_steps` = {max_steps}: raise it, "
                f"loosen `solver.rtol` or use \"auto\""
            )
        for spo in (s // 2, s):
            if spo > chain[-1][0]:  # the partner at s/2 when the chain has none (with the forms)
                chain.append((spo, run(problem, x0, frame, spo)))
                with_forms[float(spo)] = chain[-1][1]
                diffs.append(_difference(chain[-1][1], chain[-2][1], n))
        fine = chain[-1][1]
        half_level = s / 2
        if half_level not in with_forms:  # W and D at s/2: the chain's partner was a probe without them
            half = run(problem, x0, frame, s // 2) if s >= 2 else run(problem, x0, frame, 1, stride=2)
            with_forms[half_level] = half
            energy_steps += half_level * intervals
        levels = [spo for spo, _ in chain]
        order = _observed_order(levels, diffs) if len(diffs) >= 2 else 4.0
        err = diffs[-1] / (2**order - 1)
        if not np.isfinite(scale):  # max E of the first finite fine run: refinements change it by their error
            scale = _energy_scale(E0, fine, n)
        # W and D converge at their own, often lower, order in this range (the 1 % retraction: the
        # differences fall 2.1x, 3.3x, 10x per doubling while xi's fall 30x): from the last three
        # levels with the forms, else 4 (as for xi; xi's own order is no guide: near its rounding
        # floor it reads 1)
        lv = sorted(k for k in with_forms if k <= s)[-3:]
        dE = [_energy_difference(with_forms[b], with_forms[a], n, scale) for a, b in zip(lv[:-1], lv[1:])]
        order_E = _observed_order(lv, dE) if len(dE) == 2 else 4.0
        err_E = dE[-1] / (2**order_E - 1)
        total = sum(levels) * intervals + energy_steps
        stats = {
            "nsteps": s * intervals,
            "steps_per_output": s,
            "error_estimate": err,
            "energy_error_estimate": err_E,
            "energy_observed_order": order_E,
            "nsteps_total": int(total),
            "observed_order": order,
        }
        # xi against max|xi|, W and D against max E
        if err <= rtol and err_E <= rtol and np.all(np.isfinite(fine)):
            return fine, stats
        # differences that do not fall (order < 2) among runs with the forms, or at any level once
        # they are small (a run far from converged differs by O(1), not by 1e-4 of max|xi|)
        if np.isfinite(diffs[-1]) and order < 2 and (min(levels[-3:]) >= 1 or diffs[-1] < ROUNDING_DIFF):
            stats["rounding_limited"] = (
                f"the difference between refinements stopped falling at {diffs[-1]:.2g} of "
                f"max|xi| (rtol = {rtol:g}): the frame's rounding"
            )
            return fine, stats
        if np.isfinite(err_E) and err_E / rtol > err / rtol:
            s = 2 * s  # W's order is erratic before its asymptotic range: one doubling at a time
        else:
            s = max(2 * s, _steps_for(err, s, rtol, order))
