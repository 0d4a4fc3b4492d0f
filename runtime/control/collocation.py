"""Direct collocation for `axbeam optimize` (`[ocp] transcription = "collocation"`, the default).

The NLP of a rest-to-rest move, built once per model and transcription *shape* and solved for any
numbers: the beam's coefficient table (so EI, ρA, M_L, g, kv), T, the end states (l(0), l_end) and
every limit enter as NLP parameters or as bounds, never as constants of the graph, so a new limit,
l_end or T compiles nothing (the compiled solver is cached, keyed by the shape: `solver()`).

Transcription: N intervals of equal length h = T/N, on each a Radau IIA collocation polynomial of
`degree` (CasADi's collocation_points / collocation_coeff; stiffly accurate and L-stable, so the
overdamped top modes of a Kelvin-Voigt beam cost nothing: the mesh follows the motion, not ω_max;
order 2·degree − 1 at the nodes). Decision vector, stage by stage: z_k (the node state), u_k
(the control), Z_k (nz × degree, the collocation states), …, z_N, then T when it is free.
Controls ("control" of the shape):
- "zoh": z = x = (l, ξ, U, ξ̇), u = F held on each interval (control.csv zero-order hold);
- "linear": z = (x, F), u = dF/dt held on each interval (F continuous and piecewise linear:
  `F_rate_max` bounds u, `F_ends` fixes F at the ends).
Path limits (|U|, |F| as variable bounds; |tip| as constraints) hold at every node and every
collocation point. The objective's integrals are exact for the piecewise polynomial F (effort) or
the collocation quadrature (vibration energy).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import casadi as ca
import numpy as np

from axbeam import interrupt
from axbeam.runtime.system.coefficients import CoefficientTable

__all__ = ["Shape", "Transcription", "parametric_table"]

VIBRATION_REGULARISATION = 1e-6  # J/N²: the ∫F² weight beside ∫E_vib in objective "vibration"


def parametric_table(fm):
    """(data, rows, degree): the force model's table as the parameter vector CoefficientTable.casadi
    reads, padded to the next multiple of 8 in degree (a slightly different beam gives the same
    size, so the same compiled NLP)."""
    rows = fm.table.table.coefficients.shape[0]
    degree = fm.table.padded_degree
    return fm.table.data(rows, degree), rows, degree


@dataclass(frozen=True)
class Shape:
    """What the structure of the NLP depends on: the element (what is compiled) and the mesh."""

    model: str  # model key (basis, n, effects, generator)
    rows: int  # table rows
    table_degree: int  # padded Chebyshev degree
    intervals: int  # control intervals (u held on each)
    elements: tuple  # collocation elements in each control interval (the mesh; an int: that many in each)
    degree: int  # collocation degree
    objective: str  # effort | time | vibration
    control: str  # zoh | linear

    def __post_init__(self):
        if isinstance(self.elements, int):
            object.__setattr__(self, "elements", (self.elements,) * self.intervals)
        if len(self.elements) != self.intervals or min(self.elements) < 1:
            raise ValueError(f"elements {self.elements!r} must give ≥ 1 element to each of {self.intervals} intervals")

    def element_key(self) -> tuple:
        """What the compiled element depends on: not the intervals or the mesh."""
        return (self.model, self.rows, self.table_degree, self.degree, self.objective, self.control)


class Element:
    """One collocation element as functions of its own variables v (scaled): the node z0, the
    collocation states Z (nz × degree), the next node (continuity), the control u and T, with
    the parameters frac (the element's share of T), K (the coefficient table at the collocation
    points: `table_points`) and the scales. Nothing in it depends on the mesh, so it is compiled
    once per model and element shape and serves any number of elements (the NLP is assembled
    from its values: `Transcription.functions`).

    stage(v, frac, K, sz, su) -> (defects, next − z_end, tips, cost); jac -> the nonzeros of
    d stage / dv (pattern `jac_sp`); hess(…, lam) -> the nonzeros of triu(∇²_v lamᵀ stage)
    (`hess_sp`). The element is a scalar (SX) graph through the model's expanded mass, bias,
    stiffness and damping rows (M q'' = (F, 0) − h − k − dD, as derive/emit.py's rhs_force; SX
    cannot pass rhs_force's sparse LDLᵀ solve): its derivatives are 7-26x cheaper than the MX
    graph's. The table enters as its value and first two l-derivatives at each collocation
    point, a quadratic in l about that point's length, so the derivatives at the point are the
    table's own and the 7 250-number Chebyshev table stays out of the scalar graph (which made
    12 MB of C, 10 min of gcc)."""

    def __init__(self, fm, shape: Shape):
        n, d, model, rows = fm.n, shape.degree, fm.model, shape.rows
        nx = 2 * n + 2
        linear = shape.control == "linear"
        nz = nx + 1 if linear else nx
        self.nz, self.ns, self.nv, self.rows = nz, nz + nz * d, 2 * nz + nz * d + 2, rows
        self.nout = nz * d + nz + d + 1  # the stage's constraints, then its cost
        self.nk = 3 * rows + 1  # per collocation point: l, coef, d coef/dl, d² coef/dl²
        mass, bias, stiffness, damping, tip, energy = (
            model[k].expand() for k in ("mass", "bias", "stiffness", "damping", "tip", "energy")
        )
        K = ca.SX.sym("K", self.nk, d)

        def coef(l, j):  # the table's quadratic about the point's length K[0, j]
            s = l - K[0, j]
            return K[1 : rows + 1, j] + s * K[rows + 1 : 2 * rows + 1, j] + 0.5 * s**2 * K[2 * rows + 1 :, j]

        def f(x, F, c):  # M q'' = (F, 0) − h − k − dD
            q, qd = x[: n + 1], x[n + 1 :]
            rhs = ca.vertcat(F, ca.SX.zeros(n)) - bias(q, qd, c) - stiffness(q, c) - damping(q, qd, c)[0]
            return ca.vertcat(qd, ca.solve(mass(q, c), rhs))

        def e_vib(x, c):
            calm = ca.vertcat(x[0], model.static_xi(x[0], c))
            still = ca.vertcat(0, x[n + 2 :])
            return energy(x[: n + 1], still, c)[0] - energy(calm, ca.SX.zeros(n + 1), c)[0]

        tau = ca.collocation_points(d, "radau")
        C, D, B = ca.collocation_coeff(tau)
        self.tau = np.asarray(tau, float)
        v, frac = ca.SX.sym("v", self.nv), ca.SX.sym("frac")
        sz, su = ca.SX.sym("sz", nz), ca.SX.sym("su")
        ns = self.ns
        z0s, Zsc, nxt = v[:nz], ca.reshape(v[nz:ns], nz, d), v[ns : ns + nz]
        us, h = v[ns + nz], v[ns + nz + 1] * frac
        z0, u, Z = z0s * sz, us * su, Zsc * ca.repmat(sz, 1, d)
        slopes = ca.mtimes(ca.horzcat(z0s, Zsc), C)  # h · dz̃/dt at the collocation points
        rates, tips, evib = [], [], []
        for j in range(d):
            zj = Z[:, j]
            c = coef(zj[0], j)
            xdot = f(zj[:nx], zj[nx] if linear else u, c)
            rates.append(ca.vertcat(xdot, u) if linear else xdot)
            tips.append(tip(zj[: n + 1], c))
            if shape.objective == "vibration":
                evib.append(e_vib(zj[:nx], c))
        defects = slopes - h * ca.horzcat(*rates) / ca.repmat(sz, 1, d)  # in units of each state's scale
        if linear:  # ∫F² of the line from F0 to F0 + u h, exactly
            F0 = z0[nx]
            F1 = F0 + u * h
            effort = h * (F0**2 + F0 * F1 + F1**2) / 3
        else:
            effort = h * u**2
        cost = {
            "effort": effort,
            "time": ca.SX(0),
            "vibration": (h * ca.mtimes(ca.horzcat(*evib), ca.DM(B)) if evib else 0)
            + VIBRATION_REGULARISATION * effort,
        }[shape.objective]
        z_end = ca.mtimes(ca.horzcat(z0s, Zsc), D)
        out = ca.vertcat(ca.vec(defects), nxt - z_end, *tips, cost)
        args = [v, frac, ca.vec(K), sz, su]
        self.stage = ca.Function("el", args, [out])
        J = ca.jacobian(out, v)
        lam = ca.SX.sym("lam", self.nout)
        H = ca.triu(ca.hessian(ca.dot(lam, out), v)[0])
        self.jac_sp, self.hess_sp = J.sparsity(), H.sparsity()
        self.jac = ca.Function("el_jac", args, [J.nz[:]])
        self.hess = ca.Function("el_hess", [*args, lam], [H.nz[:]])
        # the table at one length: (l, coef, d coef/dl, d² coef/dl²), Chebyshev recurrences (MX)
        L, P = ca.MX.sym("l"), ca.MX.sym("table", 2 + rows * (shape.table_degree + 1))
        value, slope = CoefficientTable.casadi(L, P, rows, shape.table_degree, d_l=True)
        self.table_points = ca.Function("el_table", [L, P], [ca.vertcat(L, value, slope, ca.jacobian(slope, L))])

    def functions(self) -> list:
        return [self.stage, self.jac, self.hess, self.table_points]


def _assembly(rows, cols, weights_len, positions, nrow, ncol):
    """(sparsity, A): the global sparse matrix's pattern from the entries (rows, cols) and the
    0/1 matrix A (pattern nonzeros × weights_len) that sums the local values at `positions`
    into it (duplicates, e.g. a control shared by the elements of its interval, add up)."""
    rows, cols, positions = (np.asarray(a, np.int64) for a in (rows, cols, positions))
    key = cols * nrow + rows
    unique, slot = np.unique(key, return_inverse=True)  # column-major order: CCS's
    sp = ca.Sparsity.triplet(nrow, ncol, (unique % nrow).tolist(), (unique // nrow).tolist())
    A = ca.DM.triplet(slot.tolist(), positions.tolist(), ca.DM.ones(len(slot)), len(unique), weights_len)
    return sp, A


class Transcription:
    """The collocation NLP of one shape, assembled from one element's functions: the index of
    every part of the decision vector x and of g, the bounds and the guess from a problem's
    numbers (`bounds`, `guess`), and the NLP's functions from compiled or plain element
    functions (`functions`)."""

    def __init__(self, fm, shape: Shape, element: Element | None = None):
        self.shape, self.n = shape, fm.n
        self.element = element or Element(fm, shape)
        el = self.element
        N, d = shape.intervals, shape.degree
        self.nx, self.nz, self.ns = 2 * fm.n + 2, el.nz, el.ns
        nz, ns = self.nz, self.ns
        counts = np.asarray(shape.elements)
        E = int(counts.sum())
        self.elements, self.counts = E, counts
        self.interval_of = np.repeat(np.arange(N), counts)  # the control interval of each element
        self.frac = np.concatenate([np.full(m, 1.0 / (N * m)) for m in counts])  # h_e / T
        self.starts = np.r_[0.0, np.cumsum(self.frac)]
        self.starts[-1] = 1.0
        self.free = shape.objective == "time"
        # the decision vector: element columns (z_e, vec Z_e), then z_N, the controls u_k, then T if free
        self.nw = ns * E + nz + N + (1 if self.free else 0)
        self.np = 2 + shape.rows * (shape.table_degree + 1) + nz + 1 + (0 if self.free else 1)
        self.ng_stage = nz * d + nz + d
        self.ng = self.ng_stage * E
        # index of each element's variables v in vertcat(x, T): W column, next node, u, T
        e = np.arange(E)
        nxt = np.where(e[None, :] < E - 1, (e[None, :] + 1) * ns, ns * E) + np.arange(nz)[:, None]
        own = e[None, :] * ns + np.arange(ns)[:, None]
        self.cols = np.vstack([own, nxt, ns * E + nz + self.interval_of[None, :], np.full((1, E), self.nw)])

    def _global(self, local_cols, e):
        """Global column of the local variable indices at element e (−1: T when it is fixed)."""
        g = self.cols[local_cols, e]
        return np.where(g == self.nw, self.nw - 1 if self.free else -1, g)

    def functions(self, stage, jac, hess, table_points):
        """The NLP's functions from the element's (compiled or not): nlp (x, p) -> (f, g),
        grad_f, jac_g, hess_lag (IPOPT's signatures), each a map over the elements plus a
        constant sparse assembly, so their size does not grow with the mesh."""
        E, el, nw, ng_st, d = self.elements, self.element, self.nw, self.ng_stage, self.shape.degree
        x, p = ca.MX.sym("x", nw), ca.MX.sym("p", self.np)
        nP = self.np - self.nz - 1 - (0 if self.free else 1)
        P, SZ, SU = p[:nP], p[nP : nP + self.nz], p[nP + self.nz]
        T = x[-1] if self.free else p[-1]
        V = ca.reshape(ca.vertcat(x, T)[self.cols.ravel(order="F").tolist()], el.nv, E)
        lengths = V[[self.nz * (1 + j) for j in range(d)], :] * SZ[0]  # l at the collocation points
        K = table_points.map("map_table", "serial", d * E, [1], [])(ca.vec(lengths).T, P)
        frac = ca.DM(self.frac).T
        args = [V, frac, ca.reshape(K, el.nk * d, E), SZ, SU]
        mapped = lambda fn: fn.map(f"map_{fn.name()}", "serial", E, [3, 4], [])  # noqa: E731  (scales: one for all)
        out = mapped(stage)(*args)
        g = ca.vec(out[:-1, :])
        f = T if self.free else ca.sum2(out[-1, :])
        fs = {"nlp": ca.Function("nlp", [x, p], [f, g], ["x", "p"], ["f", "g"])}
        e_idx = np.repeat(np.arange(E), el.jac_sp.nnz())
        r, c = (np.tile(np.asarray(a), E) for a in el.jac_sp.get_triplet())
        pos = np.arange(el.jac_sp.nnz() * E)
        gc = self._global(c, e_idx)
        Jv = ca.vec(mapped(jac)(*args))
        con, obj = (r < el.nout - 1) & (gc >= 0), (r == el.nout - 1) & (gc >= 0)
        sp, A = _assembly(e_idx[con] * ng_st + r[con], gc[con], len(pos), pos[con], self.ng, nw)
        fs["jac_g"] = ca.Function("jac_g", [x, p], [g, ca.MX(sp, ca.mtimes(A, Jv))], ["x", "p"], ["g", "jac_g_x"])
        if self.free:
            grad = ca.DM.zeros(nw)
            grad[-1] = 1
        else:
            sp, A = _assembly(gc[obj], np.zeros(obj.sum()), len(pos), pos[obj], nw, 1)
            grad = ca.densify(ca.MX(sp, ca.mtimes(A, Jv)))
        fs["grad_f"] = ca.Function("grad_f", [x, p], [f, grad], ["x", "p"], ["f", "grad_f_x"])
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.ng)
        lam = ca.vertcat(ca.reshape(lam_g, ng_st, E), ca.repmat(lam_f, 1, E))
        Hv = ca.vec(mapped(hess)(*args, lam))
        e_idx = np.repeat(np.arange(E), el.hess_sp.nnz())
        i, j = (np.tile(np.asarray(a), E) for a in el.hess_sp.get_triplet())
        gi, gj = self._global(i, e_idx), self._global(j, e_idx)
        keep = (gi >= 0) & (gj >= 0)
        lo, hi = np.minimum(gi, gj)[keep], np.maximum(gi, gj)[keep]
        sp, A = _assembly(lo, hi, el.hess_sp.nnz() * E, np.arange(el.hess_sp.nnz() * E)[keep], nw, nw)
        H = ca.MX(sp, ca.mtimes(A, Hv))
        fs["hess_lag"] = ca.Function(
            "hess_lag", [x, p, lam_f, lam_g], [H], ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]
        )
        return fs

    # ----------------------------------------------------------------------------------------------
    def set_scale(self, sz, su: float) -> None:
        """The scales of the states and the control (the decision variables are z / sz, u / su);
        they are NLP parameters, so they are numbers of a problem, not of the compiled shape."""
        self.sz, self.su = np.asarray(sz, float), float(su)

    def parameters(self, data, T: float | None) -> np.ndarray:
        return np.r_[data, self.sz, self.su] if self.free else np.r_[data, self.sz, self.su, T]

    def layout(self, values: np.ndarray):
        """Split a decision vector (scaled, as the solver sees it) into physical nodes z
        (nz × E+1), controls u (N), collocation states Z (nz × d × E), T (None if fixed)."""
        N, d, nz, ns, E = self.shape.intervals, self.shape.degree, self.nz, self.ns, self.elements
        v = np.asarray(values, float).ravel()
        W = v[: ns * E].reshape(E, ns).T
        zN = v[ns * E : ns * E + nz]
        z = np.c_[W[:nz, :], zN] * self.sz[:, None]
        u = v[ns * E + nz : ns * E + nz + N] * self.su
        Z = W[nz:, :].reshape(d, nz, E).transpose(1, 0, 2) * self.sz[:, None, None]  # vec(Z) is column-major
        T = float(v[-1]) if self.free else None
        return z, u, Z, T

    def pack(self, z, u, Z, T=None) -> np.ndarray:
        """The (scaled) decision vector of physical z, u, Z, T: layout's inverse."""
        d, nz, E = self.shape.degree, self.nz, self.elements
        z = np.asarray(z, float) / self.sz[:, None]
        Z = np.asarray(Z, float) / self.sz[:, None, None]
        u = np.asarray(u, float) / self.su
        W = np.vstack([z[:, :E], Z.transpose(1, 0, 2).reshape(d * nz, E)])
        parts = [W.T.ravel(), z[:, E], u]
        if self.free:
            parts.append([T])
        return np.concatenate(parts)

    def times(self, T: float) -> np.ndarray:
        """The collocation times (d × E) of a move of duration T."""
        return (self.starts[None, :-1] + self.element.tau[:, None] * self.frac[None, :]) * T

    def node_times(self, T: float) -> np.ndarray:
        return self.starts * T

    # ----------------------------------------------------------------------------------------------
    def bounds(self, fm, x0, x1, limits: dict, ends=None, T_range=None):
        """lbx, ubx, lbg, ubg for one problem: x0, x1 the end states, limits F_max, U_max, tip_max,
        F_rate_max (None: absent), ends = (F(0), F(T)) (None: free; "linear" control only),
        T_range = (lo, hi) for a free T."""
        n, nz, nx, N, d, E = self.n, self.nz, self.nx, self.shape.intervals, self.shape.degree, self.elements
        inf = np.inf
        lo_z, hi_z = np.full(nz, -inf), np.full(nz, inf)
        lo_z[0], hi_z[0] = fm.l_range  # inside the coefficient table
        U_max = limits.get("U_max")
        if U_max is not None:
            lo_z[n + 1], hi_z[n + 1] = -U_max, U_max
        F_max, rate = limits.get("F_max"), limits.get("F_rate_max")
        linear = self.shape.control == "linear"
        if linear and F_max is not None:
            lo_z[nx], hi_z[nx] = -F_max, F_max
        lo_u, hi_u = -inf, inf
        if linear and rate is not None:
            lo_u, hi_u = -rate, rate
        if not linear and F_max is not None:
            lo_u, hi_u = -F_max, F_max
        lz, hz = np.tile(lo_z[:, None], E + 1), np.tile(hi_z[:, None], E + 1)
        lz[:nx, 0] = hz[:nx, 0] = x0
        if x1 is not None:  # None: a free end (a forward solve of a given control)
            lz[:nx, E] = hz[:nx, E] = x1
        if linear and ends is not None:
            for k, value in ((0, ends[0]), (E, ends[1])):
                if value is not None:
                    lz[nx, k] = hz[nx, k] = value
        lZ, hZ = np.tile(lo_z[:, None, None], (1, d, E)), np.tile(hi_z[:, None, None], (1, d, E))
        lbx = self.pack(lz, np.full(N, lo_u), lZ, T_range[0] if self.free else None)
        ubx = self.pack(hz, np.full(N, hi_u), hZ, T_range[1] if self.free else None)
        tip_max = limits.get("tip_max")
        tmax = inf if tip_max is None else tip_max
        stage_lo = np.r_[np.zeros(nz * d + nz), np.full(d, -tmax)]
        stage_hi = np.r_[np.zeros(nz * d + nz), np.full(d, tmax)]
        return lbx, ubx, np.tile(stage_lo, E), np.tile(stage_hi, E)

    def guess(self, state_at, force_at, T: float) -> np.ndarray:
        """The decision vector of a guess: state_at(t) -> x (nx), force_at(t) -> F, at every node
        and collocation point; the control u from F (zoh: F at the control interval's middle;
        linear: the slope between the control interval's ends)."""
        N = self.shape.intervals
        tn, tc = self.node_times(T), self.times(T)
        nodes = np.array([state_at(t) for t in tn]).T
        colloc = np.array([[state_at(t) for t in row] for row in tc]).transpose(2, 0, 1)  # nx × d × E
        if self.shape.control == "linear":
            z = np.vstack([nodes, np.array([force_at(t) for t in tn])[None, :]])
            Z = np.concatenate([colloc, np.array([[force_at(t) for t in row] for row in tc])[None]], axis=0)
            ends = np.array([force_at(t) for t in np.linspace(0, T, N + 1)])
            u = np.diff(ends) / (T / N)
        else:
            z, Z = nodes, colloc
            u = np.array([force_at(t) for t in (np.arange(N) + 0.5) * T / N])
        return self.pack(z, u, Z, T)

    def control_table(self, u, z, T: float):
        """(t, F) of the solution as control.csv holds it: zoh, F_k at the control interval's start
        (the last row repeats the last F); linear: F at the control nodes."""
        N = self.shape.intervals
        t = np.linspace(0, T, N + 1)
        if self.shape.control == "linear":
            return t, z[self.nx, np.r_[0, np.cumsum(self.counts)]]
        return t, np.r_[u, u[-1]]


# -------------------------------------------------------------------------------------------- solvers
IPOPT = {"print_level": 0, "sb": "yes", "tol": 1e-8, "max_iter": 1000}
HESSIANS = ("exact", "limited-memory")
LIBRARY_FORMAT = "element 1"  # what the compiled library holds (in its name's digest)


class Progress(ca.Callback):
    """nlpsol's iteration_callback: calls on_iteration(i) once per iteration, i = 1, 2, ... (a
    progress bar, and a point where Python's signal handler runs during a compiled solve)."""

    def __init__(self, nw: int, ng: int, np_: int, on_iteration):
        ca.Callback.__init__(self)
        self._sizes = {"x": nw, "lam_x": nw, "g": ng, "lam_g": ng, "lam_p": np_, "f": 1}
        self._on, self._i = on_iteration, 0
        self.construct("progress", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        size = self._sizes.get(ca.nlpsol_out(i), 0)
        return ca.Sparsity.dense(size, 1) if size else ca.Sparsity(0, 0)

    def eval(self, arg):
        self._i += 1
        self._on(self._i)  # the command's bar takes the count (it called on_iteration() before: TypeError)
        return [0]


def solver_options(hessian: str) -> dict:
    return {"print_time": False, "ipopt": {**IPOPT, "hessian_approximation": hessian}}


def library_name(tr: Transcription) -> str:
    """The cache name of the compiled element: a digest of its functions' graphs (the mesh, the
    intervals and every number of a problem are not in it)."""
    text = "".join(f.serialize() for f in tr.element.functions()) + ca.__version__ + LIBRARY_FORMAT
    return f"ocp_{tr.shape.model.split('-')[-1]}_{hashlib.sha256(text.encode()).hexdigest()[:16]}"


def solver(tr: Transcription, hessian: str = "exact", compiled: bool = True, progress=None, say=None, ipopt=None):
    """IPOPT on a transcription, its derivatives assembled from the element's (`functions`).
    compiled: the element's functions (constraints, their Jacobian, the Hessian of their
    Lagrangian) generated as C once per model and element shape and compiled into the cache
    (axbeam/build.py); later calls, for any mesh, in this or another process, load the library
    and compile nothing. progress(i): called once per iteration; say(text): told before a compile;
    ipopt: IPOPT options over the defaults (`axbeam mpc`'s warm start)."""
    from axbeam.runtime.system.glue import build_library, cached_library

    opts = solver_options(hessian)
    opts["ipopt"].update(ipopt or {})
    if progress is not None:
        cb = Progress(tr.nw, tr.ng, tr.np, progress)
        opts = {**opts, "iteration_callback": cb}
        tr._callback = cb  # kept alive with the solver
    parts = tr.element.functions()
    if compiled:
        name = library_name(tr)
        lib = cached_library(name)
        if lib is None:
            if say is not None:
                say(f"compiling the NLP's collocation element ({tr.element.nv} variables) into the cache, once")
            interrupt.check()
            lib = build_library(name, parts)  # C in a scratch folder, gcc into the cache (a signal unwinds it)
        parts = [ca.external(f.name(), str(lib)) for f in parts]
    fs = tr.functions(*parts)
    # every derivative IPOPT takes is given; nlp_grad (for lam_p, which nothing reads) would
    # differentiate the compiled element, which has no derivatives of its own
    derivatives = {"jac_g": fs["jac_g"], "grad_f": fs["grad_f"], "no_nlp_grad": True, "calc_lam_p": False}
    if hessian == "exact":
        derivatives["hess_lag"] = fs["hess_lag"]
    with interrupt.watched():
        return ca.nlpsol("ocp", "ipopt", fs["nlp"], {**opts, **derivatives})


def scales(n: int, nodes: np.ndarray, forces: np.ndarray, T: float, linear: bool, common_xi: bool = False, omega=None):
    """Scales (sz, su) from a guess (nodes: nx × N+1 states, forces: F at the nodes): l, U and F
    by their largest values, ξ_i by its largest static value along the guess, ξ̇_i by ξ_i · 2π/T
    (a quasi-static change over the move) or, given omega (mode i's frequency [rad/s]), by
    ξ_i · max(2π/T, ω_i): a mode's velocity at rest-to-rest's end is set by its own frequency (the
    steel boom at n = 4: with 2π/T for every mode IPOPT stalls at 1.5e-6 on the last element's
    ξ̇ defects for 300 iterations; with ω_i it stops in 35). Floors keep every scale positive.
    common_xi: every ξ_i by the largest of them (collocation: the higher modes' static values
    are 1e-4 of the first's on the steel boom, where scaling each by its own gave the rigid
    guess scaled defects of 1.6e3 through the modes' coupling, 0.14 with one scale)."""
    a = np.abs(nodes)
    l_s = a[0].max()
    xi = np.maximum(a[1 : n + 1].max(axis=1), 1e-9 * l_s)
    if common_xi:
        xi = np.full(n, xi.max())
    U_s = max(a[n + 1].max(), 1e-6 * l_s / T)
    F_s = max(np.abs(forces).max(), 1e-9)
    rate = np.full(n, 2 * np.pi / T) if omega is None else np.maximum(2 * np.pi / T, np.asarray(omega, float)[:n])
    sz = np.r_[l_s, xi, U_s, xi * rate]
    if linear:
        return np.r_[sz, F_s], F_s / T
    return sz, F_s


THETA = {2: 0.5, 3: 1.0, 4: 1.5, 5: 2.0}  # element length × ω_osc per collocation degree (accuracy)


def mode_omegas(scene, l: float) -> np.ndarray:
    """ω_i [rad/s] of the scene's n modes at length l (axbeam modes's numbers)."""
    from axbeam.models import scene_basis
    from axbeam.modes import modes_report

    b = scene.beam
    return np.asarray(modes_report(scene_basis(scene), l, b.EI, b.rho_A)["omega"], float)


def oscillatory_omega(scene, l: float) -> float:
    """The highest frequency [rad/s] at length l among the modes that still oscillate (ζ_i =
    α/(2ω_i) + kv ω_i/2 < 1, models.damping_ratios: Kelvin-Voigt and Rayleigh): what the collocation
    mesh must resolve. Overdamped modes need no resolution (Radau IIA is L-stable: they follow
    their quasi-static response), so a damped real boom's mesh follows its few oscillating modes,
    not ω_max. 0 if none oscillates."""
    from axbeam.models import damping_ratios

    omega = mode_omegas(scene, l)
    live = omega[damping_ratios(scene, omega) < 1]
    return float(live.max()) if live.size else 0.0


def elements_per_interval(scene, l_a: float, l_b: float, T: float, intervals: int, degree: int) -> int:
    """Collocation elements per control interval: h_e · ω_osc ≤ THETA[degree] over the move's
    lengths (ω_osc is not monotone in l under damping: a mode that is overdamped at the short
    length oscillates at a longer one; sampled at 9 lengths from l_a to l_b)."""
    w = max(oscillatory_omega(scene, float(l)) for l in np.geomspace(min(l_a, l_b), max(l_a, l_b), 9))
    return max(1, int(np.ceil(T / intervals * w / THETA[degree])))
