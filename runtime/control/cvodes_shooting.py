"""Multiple shooting through CVODES for `axbeam optimize` (`[ocp] transcription = "cvodes-shooting"`).

Each of the N control intervals is integrated by CVODES (BDF, adaptive, the scene's `solver.rtol`,
`solver.atol`, `solver.max_steps`), and IPOPT gets the continuity constraints' Jacobian from the
integrator's forward sensitivities (CasADi differentiates the integrator call: an augmented
integration of the sensitivity equations, 2n + 3 directions per interval). The step count follows
the motion, the tolerances and the modes the sensitivities excite, not ω_max: the overdamped top
modes of a damped beam cost BDF nothing, where explicit RK4 must step at h·ω_max ≤ 0.5.

One integrator per process and problem shape (`integrator()`: model, table size, control,
objective, tolerances), built once and reused by every interval, IPOPT iteration and re-solve: the
coefficient table, the interval length h = T/N and the force are its parameters, so a new beam
number, T, l_end or limit builds nothing (PyBaMM's practice). The decision vector is (X: the node
states, nx × (N+1), scaled; F: one value per interval (zoh) or per node (linear); T when free).
Path limits (|U|, |tip|, |F|) hold at the interval nodes only (the integrator's inner steps are
not decision variables); the re-simulation in summary.json reports the true maxima.

The Hessian is L-BFGS by default: an exact one needs second-order sensitivities of every interval.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import casadi as ca
import numpy as np

from axbeam import interrupt
from axbeam.runtime.system.coefficients import CoefficientTable

__all__ = ["Shape", "Transcription", "integrator", "INTEGRATOR_OPTIONS"]

VIBRATION_REGULARISATION = 1e-6  # J/N²: the ∫F² weight beside ∫E_vib in objective "vibration"
# The augmented (sensitivity) system's Newton matrix without the second-order terms: measured on the
# steel boom (n = 4, one 0.25 s interval at l = 0.5 m, 11 directions) 1.1 s against 4.7 s with them;
# the sensitivities themselves are exact either way (only the corrector's matrix changes)
INTEGRATOR_OPTIONS = {"second_order_correction": False, "disable_internal_warnings": True, "show_eval_warnings": False}
_BUILT: dict = {}  # shape -> integrator, once per process


@dataclass(frozen=True)
class Shape:
    """What the integrator and the NLP's structure depend on: nothing else."""

    model: str  # model key
    rows: int  # table rows
    table_degree: int  # padded Chebyshev degree
    intervals: int
    objective: str  # effort | time | vibration
    control: str  # zoh | linear
    rtol: float
    atol: float
    max_steps: int
    controls: int = 1  # F; 2: F and the hub's torque τ

    def digest(self) -> str:
        return hashlib.sha256(repr(self).encode()).hexdigest()[:10]


def integrator(fm, shape: Shape) -> ca.Function:
    """CVODES over one interval in the interval's own time τ ∈ [0, 1]: x' = h f(x, u(τ)), u(τ) = u_a
    (zoh) or u_a + (u_b − u_a) τ (linear); p = (u_a, u_b, h, table, par); quadrature h E_vib(x) for
    the objective "vibration". The model fm gives the state size nx, the controls (F, or F and τ of
    a torque-driven hub), rhs(x, u, coef, par) and par (a hub's r_h, J_h). Built once per shape
    and process."""
    if shape in _BUILT:
        return _BUILT[shape]
    n, model, nu = fm.n, fm.model, shape.controls
    x, tau = ca.MX.sym("x", fm.nx), ca.MX.sym("t")
    Fa, Fb, h = ca.MX.sym("Fa", nu), ca.MX.sym("Fb", nu), ca.MX.sym("h")
    P = ca.MX.sym("table", 2 + shape.rows * (shape.table_degree + 1))
    par = ca.MX.sym("par", len(fm.par))
    c = CoefficientTable.casadi(x[0], P, shape.rows, shape.table_degree)
    force = Fa + (Fb - Fa) * tau if shape.control == "linear" else Fa
    dae = {"t": tau, "x": x, "p": ca.vertcat(Fa, Fb, h, P, par), "ode": h * fm.rhs(x, force, c, par)}
    if shape.objective == "vibration":
        E = lambda q_, qd_: model["energy"](q_, qd_, c)[0]  # noqa: E731
        calm = ca.vertcat(x[0], model.static_xi(x[0], c))
        e_vib = E(x[: n + 1], ca.vertcat(0, x[n + 2 :])) - E(calm, ca.DM.zeros(n + 1))
        dae["quad"] = h * e_vib
    opts = {
        **INTEGRATOR_OPTIONS,
        "reltol": shape.rtol,
        "abstol": shape.atol,
        "max_num_steps": shape.max_steps,
        "linear_multistep_method": "bdf",
    }
    with interrupt.watched():
        _BUILT[shape] = ca.integrator("interval", "cvodes", dae, 0.0, 1.0, opts)
    return _BUILT[shape]


class Transcription:
    """The shooting NLP of one shape: nlp (x, p, f, g) with the table, the state scales, the force
    scale and (fixed T) T as parameters; `bounds`, `guess`, `layout` from a problem's numbers."""

    def __init__(self, fm, shape: Shape, weights=None):
        """weights: the effort's weight of each control's square (default 1: ∫F² dt; a hub:
        1/F_s², 1/τ_s², optimize.py's effort scales)."""
        self.shape, self.n = shape, fm.n
        N, nu = shape.intervals, shape.controls
        nx = self.nx = fm.nx
        linear = shape.control == "linear"
        self.nF = N + 1 if linear else N
        self.free = shape.objective == "time"
        I = integrator(fm, shape)
        P = ca.MX.sym("table", 2 + shape.rows * (shape.table_degree + 1))
        SZ, SU, Tp = ca.MX.sym("sz", nx), ca.MX.sym("su", nu), ca.MX.sym("T")
        Xs, Fs = ca.MX.sym("X", nx, N + 1), ca.MX.sym("F", nu, self.nF)
        X, F = Xs * ca.repmat(SZ, 1, N + 1), Fs * ca.repmat(SU, 1, self.nF)
        h = Tp / N
        Fa, Fb = (F[:, :N], F[:, 1:]) if linear else (F, F)
        par = ca.repmat(ca.DM(fm.par), 1, N) if len(fm.par) else ca.DM(0, N)
        p_int = ca.vertcat(Fa, Fb, ca.repmat(h, 1, N), ca.repmat(P, 1, N), par)
        out = I.map(N)(x0=X[:, :N], p=p_int)
        defects = (X[:, 1:] - out["xf"]) / ca.repmat(SZ, 1, N)  # in units of each state's scale
        x = ca.MX.sym("x", nx)
        c = CoefficientTable.casadi(x[0], P, shape.rows, shape.table_degree)
        tips = ca.Function("tip", [x, P], [fm.tip_at(x, c)]).map(N + 1)(X, ca.repmat(P, 1, N + 1))
        rates = (F[0, 1:] - F[0, :-1]) / h if linear else ca.MX(1, 0)  # F's (ocp.F_rate_max); τ's are free
        self.ng_defects, self.ng_tips, self.ng_rates = nx * N, tips.numel(), rates.numel()
        g = ca.vertcat(ca.vec(defects), ca.vec(tips), ca.vec(rates))
        w2 = ca.DM.ones(nu) if weights is None else ca.DM(weights)
        if linear:
            effort = h * ca.sum1(w2 * ca.sum2(Fa**2 + Fa * Fb + Fb**2)) / 3  # ∫F² of each line exactly
        else:
            effort = h * ca.sum1(w2 * ca.sum2(F**2))
        f = {
            "effort": effort,
            "time": Tp,
            "vibration": ca.sum2(out["qf"]) + VIBRATION_REGULARISATION * effort
            if shape.objective == "vibration"
            else None,
        }[shape.objective]
        w = ca.vertcat(ca.vec(Xs), ca.vec(Fs), Tp) if self.free else ca.vertcat(ca.vec(Xs), ca.vec(Fs))
        p = ca.vertcat(P, SZ, SU) if self.free else ca.vertcat(P, SZ, SU, Tp)
        self.nlp = {"x": w, "p": p, "f": f, "g": g}
        self.nw = int(w.numel())

    def set_scale(self, sz, su) -> None:
        """The states' and the controls' scales (su: one number per control)."""
        self.sz, self.su = np.asarray(sz, float), np.atleast_1d(np.asarray(su, float))

    def parameters(self, data, T: float | None) -> np.ndarray:
        return np.r_[data, self.sz, self.su] if self.free else np.r_[data, self.sz, self.su, T]

    def pack(self, X, F, T=None) -> np.ndarray:
        """X (nx × N+1), F (nF, or nu × nF) physical → the scaled decision vector."""
        F = np.asarray(F, float).reshape(self.shape.controls, self.nF) / self.su[:, None]
        parts = [(np.asarray(X, float) / self.sz[:, None]).ravel(order="F"), F.ravel(order="F")]
        if self.free:
            parts.append([T])
        return np.concatenate(parts)

    def layout(self, values):
        """Physical node states X (nx × N+1), forces F (N or N+1; nu × that with nu > 1 controls),
        T (None if fixed)."""
        v = np.asarray(values, float).ravel()
        N, nx, nu = self.shape.intervals, self.nx, self.shape.controls
        X = v[: nx * (N + 1)].reshape(N + 1, nx).T * self.sz[:, None]
        F = v[nx * (N + 1) : nx * (N + 1) + nu * self.nF].reshape(self.nF, nu).T * self.su[:, None]
        return X, (F[0] if nu == 1 else F), (float(v[-1]) if self.free else None)

    def bounds(self, fm, x0, x1, limits: dict, ends=None, T_range=None):
        """lbx, ubx, lbg, ubg: x0, x1 the end states; limits F_max, U_max, tip_max, F_rate_max
        (None: absent) at the nodes; ends = (F(0), F(T)) for linear control; T_range for a free T."""
        n, nx, N = self.n, self.nx, self.shape.intervals
        inf = np.inf
        lo, hi = np.full((nx, N + 1), -inf), np.full((nx, N + 1), inf)
        lo[0], hi[0] = fm.l_range  # inside the coefficient table
        if limits.get("U_max") is not None:
            lo[n + 1], hi[n + 1] = -limits["U_max"], limits["U_max"]
        lo[:, 0] = hi[:, 0] = x0
        lo[:, N] = hi[:, N] = x1
        F_max = limits.get("F_max")
        lF, hF = np.full(self.nF, -inf if F_max is None else -F_max), np.full(self.nF, inf if F_max is None else F_max)
        if self.shape.controls == 2:  # a hub's torque: row 2, |τ| <= tau_max
            tau_max = inf if limits.get("tau_max") is None else limits["tau_max"]
            lF, hF = np.vstack([lF, np.full(self.nF, -tau_max)]), np.vstack([hF, np.full(self.nF, tau_max)])
        if ends is not None:  # F's (row 0 of a hub's two controls)
            row = (0,) if lF.ndim == 2 else ()
            lF[(*row, 0)] = hF[(*row, 0)] = ends[0]
            lF[(*row, -1)] = hF[(*row, -1)] = ends[1]
        lbx = self.pack(lo, lF, T_range[0] if self.free else None)
        ubx = self.pack(hi, hF, T_range[1] if self.free else None)
        tmax = inf if limits.get("tip_max") is None else limits["tip_max"]
        rate = inf if limits.get("F_rate_max") is None else limits["F_rate_max"]
        lbg = np.r_[np.zeros(self.ng_defects), np.full(self.ng_tips, -tmax), np.full(self.ng_rates, -rate)]
        ubg = np.r_[np.zeros(self.ng_defects), np.full(self.ng_tips, tmax), np.full(self.ng_rates, rate)]
        return lbx, ubx, lbg, ubg

    def guess(self, state_at, force_at, T: float) -> np.ndarray:
        N = self.shape.intervals
        X = np.array([state_at(t) for t in np.linspace(0, T, N + 1)]).T
        tF = np.linspace(0, T, N + 1) if self.shape.control == "linear" else (np.arange(N) + 0.5) * T / N
        return self.pack(X, np.array([force_at(t) for t in tF]).T, T)

    def control_table(self, F, T: float):
        """(t, F) as control.csv holds it: zoh, F_k at the interval's start (the last row repeats
        the last F); linear: F at the nodes."""
        t, F = np.linspace(0, T, self.shape.intervals + 1), np.asarray(F)
        return (t, F) if self.shape.control == "linear" else (t, np.concatenate([F, F[..., -1:]], axis=-1))


IPOPT = {"print_level": 0, "sb": "yes", "tol": 1e-8, "max_iter": 1000}


def solver(tr: Transcription, hessian: str = "limited-memory", callback=None):
    """IPOPT on the NLP (CasADi's virtual machine: the integrator is the cost, not the graph)."""
    opts = {"print_time": False, "ipopt": {**IPOPT, "hessian_approximation": hessian}}
    if callback is not None:
        opts["iteration_callback"] = callback
    with interrupt.watched():
        return ca.nlpsol("ocp_shooting", "ipopt", tr.nlp, opts)
