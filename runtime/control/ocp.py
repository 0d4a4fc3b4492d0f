"""The force-driven model as CasADi Functions, for optimal control (README "Optimal control").

    fm = axbeam.runtime.control.ocp.ForceModel(scene)     # one coefficient table, l0/20 to l0 by default
    f = fm.dynamics()                             # xdot = f(x, F), x = (l, xi, U, xidot)
    fm.tip(), fm.root_moment(), fm.energy(), fm.vibration_energy(), fm.static_state(l)
    rk4(f, None, steps), collocation(f, degree)   # intervals with a symbolic step h (free T)

Every Function has the scene's coefficient table inlined (a polynomial in ln l), so it is
differentiable to any order and embeds in casadi.Opti, nlpsol or integrator. Units: l [m],
xi [m], U [m/s], xidot [m/s], F [N], tip [m], M_root [N m], E [J].
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from axbeam import interrupt
from axbeam.models import ensure_model, parameter_vector, scene_basis, scene_spec
from axbeam.modes import modes_report
from axbeam.runtime.system.coefficients import CoefficientTable


class ForceModel:
    """The generated model of a scene with one coefficient table over l_range (default l0/20 to l0)."""

    controls = ("F",)  # the inputs of rhs, in order
    par = ()  # rhs's extra numbers (a hub's r_h, J_h)

    @property
    def nx(self) -> int:
        return 2 * self.n + 2

    def rhs(self, x, u, coef, par=None):
        """xdot at the state x, controls u and coefficients coef (CasADi)."""
        return self.model["rhs_force"](x, u, coef)[0]

    def tip_at(self, x, coef):
        """The tip deflection w(1) [m] at the state x and coefficients coef (CasADi)."""
        return self.model["tip"](x[: self.n + 1], coef)

    def __init__(self, scene, l_range: tuple[float, float] | None = None):
        self.scene, self.n = scene, scene.modes.n
        self.model = ensure_model(scene_spec(scene))
        self.p = parameter_vector(scene)
        self.l_range = l_range or (scene.beam.l0 / 20, scene.beam.l0)
        self.table = CoefficientTable.build(self.model, scene_basis(scene), self.p, *self.l_range)

    def _function(self, build):
        """build(x, q, qd, coef) for a symbolic state x with the table evaluated at l = x[0]."""
        x = ca.MX.sym("x", 2 * self.n + 2)
        q, qd, coef = x[: self.n + 1], x[self.n + 1 :], self.table.expression(x[0])
        return build(x, q, qd, coef)

    def dynamics(self) -> ca.Function:
        """xdot = f(x, F) for x = (l, xi, U, xidot)."""
        F = ca.MX.sym("F")
        return self._function(
            lambda x, q, qd, coef: ca.Function(
                "dynamics", [x, F], [self.model["rhs_force"](x, F, coef)[0]], ["x", "F"], ["xdot"]
            )
        )

    def energy(self) -> ca.Function:
        """E(x) = T + V, for costs on the vibration."""
        return self._function(
            lambda x, q, qd, coef: ca.Function("energy", [x], [self.model["energy"](q, qd, coef)[0]], ["x"], ["E"])
        )

    def tip(self) -> ca.Function:
        """tip(x): the tip deflection w(1) [m]."""
        return self._function(
            lambda x, q, qd, coef: ca.Function("tip", [x], [self.model["tip"](q, coef)], ["x"], ["tip"])
        )

    def root_moment(self) -> ca.Function:
        """M_root(x) = EI/l² w_ηη(0) = EI/l² ψ_ηη(0; l)·ξ [N m], the bending moment at the clamp.
        ψ_ηη(0; l) comes from axbeam.modes (the basis's own second η-derivative), tabulated as a
        Chebyshev interpolant in ln l over the model's l range to 1e-13."""
        from axbeam.modes import ChebTable

        a, b = self.l_range
        basis = scene_basis(self.scene)
        curv = lambda s: np.array([basis.shapes(0.0, float(l), d_eta=2)[:, 0] for l in np.exp(np.atleast_1d(s))])
        table = ChebTable.fit(curv, np.log(a), np.log(b), tol=1e-13)
        data = ca.DM(np.r_[table.a, table.b, table.coefficients.ravel(order="F")])
        EI = self.scene.beam.EI

        def build(x, q, qd, coef):
            psi2 = CoefficientTable.casadi(x[0], data, self.n, table.degree)
            return ca.Function("root_moment", [x], [EI / x[0] ** 2 * ca.dot(psi2, q[1:])], ["x"], ["M_root"])

        return self._function(build)

    def static_xi(self, l):
        """ξ_s(l), the static deflection at length l, as a CasADi expression of l (symbolic or a
        number), through the table's CasADi expression (Model.static_xi)."""
        L = ca.MX.sym("l")
        return ca.Function("static_xi", [L], [self.model.static_xi(L, self.table.expression(L))])(l)

    def vibration_energy(self) -> ca.Function:
        """E_vib(x) = E(l, ξ, 0, ξ̇) − E(l, ξ_s(l), 0, 0) = ½ξ̇ᵀMξ̇ + ½(ξ − ξ_s)ᵀK(ξ − ξ_s) [J]: the
        energy of the vibration about the static deflection at the current length (V is quadratic
        in ξ), without the rigid axial motion. Zero exactly at rest in static equilibrium."""

        def build(x, q, qd, coef):
            E = lambda q_, qd_: self.model["energy"](q_, qd_, coef)[0]
            still = ca.vertcat(0, qd[1:])
            calm = ca.vertcat(x[0], self.static_xi(x[0]))
            return ca.Function(
                "vibration_energy", [x], [E(q, still) - E(calm, ca.DM.zeros(self.n + 1))], ["x"], ["E_vib"]
            )

        return self._function(build)

    def static_state(self, l: float) -> np.ndarray:
        """x at rest in static equilibrium at length l (Model.static_xi at the table's numbers)."""
        xi = np.asarray(ca.evalf(self.model.static_xi(l, self.table(l)))).ravel()
        return np.r_[l, xi, np.zeros(self.n + 1)]


class HubModel(ForceModel):
    """A torque-driven hub's force model: x = (l, xi, U, xidot, theta, omega), controls (F, tau);
    the accelerations from the model's hub rows (runtime/system/hub.py `accelerations`)."""

    controls = ("F", "tau")

    def __init__(self, scene, l_range: tuple[float, float] | None = None):
        super().__init__(scene, l_range)
        self.par = (scene.hub.r_h, scene.hub.J_h)

    @property
    def nx(self) -> int:
        return 2 * self.n + 4

    def rhs(self, x, u, coef, par):
        from axbeam.runtime.system.hub import accelerations

        n = self.n
        xi, U, xid, theta, Om = x[1 : n + 1], x[n + 1], x[n + 2 : 2 * n + 2], x[2 * n + 2], x[2 * n + 3]
        qdd, _, _ = accelerations(self.model, coef, xi, U, xid, Om, theta, par, F=u[0], tau=u[1])
        return ca.vertcat(U, xid, qdd[1], qdd[2:], Om, qdd[0])

    def _hub(self, x):
        n = self.n
        return ca.vertcat(x[2 * n + 3], ca.sin(x[2 * n + 2]), ca.cos(x[2 * n + 2]), *self.par)

    def tip_at(self, x, coef):
        """The tip deflection in the turning frame [m] (hub_tip's first output, trajectory.csv's tip)."""
        return self.model["hub_tip"](x[1 : self.n + 1], self._hub(x), coef)[0]

    def holding(self, x) -> tuple[float, float]:
        """(F, τ) that hold the state x (numbers) at rest: the forces with both accelerations zero."""
        from axbeam.runtime.system.hub import accelerations

        n, x = self.n, np.asarray(x, float)
        xi, U, xid, th, Om = x[1 : n + 1], x[n + 1], x[n + 2 : 2 * n + 2], x[2 * n + 2], x[2 * n + 3]
        _, tau, F = accelerations(self.model, self.table(x[0]), xi, U, xid, Om, th, self.par, Udot=0, Omd=0)
        return float(F), float(tau)

    def static_state(self, l: float, theta: float = 0.0) -> np.ndarray:
        """x at rest relative to the still hub at length l and angle theta (hub.static_xi)."""
        from axbeam.runtime.system.hub import static_xi

        return np.r_[l, static_xi(self, l, 0.0, theta, 0.0), np.zeros(self.n + 1), theta, 0.0]

    def vibration_energy_at(self, x) -> float:
        """E_vib = E(l, ξ, 0, ξ̇, θ, 0) − E(l, ξ_s(l, θ), 0, 0, θ, 0) [J] at a state x (numbers): the
        vibration about the static deflection at the current length and angle, without the rigid
        motions U, ω (which the rest residuals report)."""
        n, x = self.n, np.asarray(x, float)
        coef, theta = self.table(x[0]), x[2 * n + 2]
        hub = np.r_[0.0, np.sin(theta), np.cos(theta), self.par]
        E = lambda xi, xid: float(self.model["hub_energy"](xi, 0.0, xid, hub, coef)[0])  # noqa: E731
        rest = self.static_state(x[0], theta)
        return E(x[1 : n + 1], x[n + 2 : 2 * n + 2]) - E(rest[1 : n + 1], np.zeros(n))


def dynamics(scene, l_range: tuple[float, float] | None = None) -> ca.Function:
    """xdot = f(x, F) for x = (l, xi, U, xidot); the table spans l_range (default: l0/20 to l0)."""
    from axbeam.runtime.system.hub import check_supported

    check_supported(scene, "optimal control (ocp.dynamics)")
    return ForceModel(scene, l_range).dynamics()


def energy(scene, l_range: tuple[float, float] | None = None) -> ca.Function:
    """E(x) = T + V with the same kind of table, for costs on the vibration."""
    return ForceModel(scene, l_range).energy()


def rk4(f: ca.Function, h: float | None, steps: int = 1) -> ca.Function:
    """One control interval of `steps` classical Runge-Kutta steps with F held: interval(x, F) ->
    (x_next, X), X the state after each step (nx × steps; X[:, -1] is x_next), for path limits
    between the nodes. h=None: the step is an input, interval(x, F, h) (a free final time)."""
    x, F = ca.MX.sym("x", f.size1_in(0)), ca.MX.sym("F")
    H = ca.MX.sym("h") if h is None else h
    y, dt, X = x, H / steps, []
    for _ in range(steps):
        interrupt.check()  # casadi's SWIG overloads swallow a KeyboardInterrupt
        k1 = f(y, F)
        k2 = f(y + dt / 2 * k1, F)
        k3 = f(y + dt / 2 * k2, F)
        k4 = f(y + dt * k3, F)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        X.append(y)
    ins, names = ([x, F], ["x", "F"]) if h is not None else ([x, F, H], ["x", "F", "h"])
    return ca.Function("interval", ins, [y, ca.horzcat(*X)], names, ["x_next", "X"])


def collocation(f: ca.Function, degree: int = 3, scheme: str = "radau") -> ca.Function:
    """One direct-collocation interval with a symbolic step: interval(x0, Xc, F, h) -> (x_end,
    defects). Xc (nx × degree) are the states at the collocation points (casadi's
    collocation_points, Radau IIA by default: order 2·degree − 1); the NLP imposes defects == 0
    (nx × degree) and continuity x_end == next x0. F is held over the interval."""
    nx = f.size1_in(0)
    tau = ca.collocation_points(degree, scheme)
    C, D, _ = ca.collocation_coeff(tau)
    x0, Xc, F, h = ca.MX.sym("x0", nx), ca.MX.sym("Xc", nx, degree), ca.MX.sym("F"), ca.MX.sym("h")
    Z = ca.horzcat(x0, Xc)
    slopes = ca.mtimes(Z, C)  # h * xdot at each collocation point
    defects = ca.horzcat(*[slopes[:, j] - h * f(Xc[:, j], F) for j in range(degree)])
    return ca.Function(
        "collocation", [x0, Xc, F, h], [ca.mtimes(Z, D), defects], ["x0", "Xc", "F", "h"], ["x_end", "defects"]
    )


def omega_max(scene, l: float) -> float:
    """The highest modal frequency at length l [rad/s] (RK4 step sizes), from modes_report: the
    roots' beta_n^2 sqrt(EI/rho_A)/l^2, or hermite-fe's discrete spectrum (whose top lies above
    the continuum's (n + 1/2) pi estimate used before: 18 % / 23 % at n = 16 / 32)."""
    b = scene.beam
    return float(max(modes_report(scene_basis(scene), l, b.EI, b.rho_A)["omega"]))


def shooting(fm, x0, x1, intervals: int, h, steps: int, F_max: float | None = None, opti=None):
    """The multiple-shooting NLP both optimal-control routes share (rest_to_rest, axbeam
    optimize): states X (2n + 2, intervals + 1) from x0 to x1, RK4 intervals of `steps` steps over
    h (a number, or an expression of `opti`'s variables for a free final time) with the force Fu
    (1, intervals) held, l inside the coefficient table at the nodes, |F| <= F_max. Returns opti
    (a new one unless given), X, Fu and the RK4 states of every interval (nx x steps each: the
    check points for path limits)."""
    interval = rk4(fm.dynamics(), None, steps)
    opti = ca.Opti() if opti is None else opti
    X = opti.variable(x0.size, intervals + 1)
    Fu = opti.variable(1, intervals)
    opti.subject_to(X[:, 0] == x0)
    opti.subject_to(X[:, -1] == x1)
    stages = []
    for k in range(intervals):
        interrupt.check()
        x_next, inside = interval(X[:, k], Fu[k], h)
        opti.subject_to(X[:, k + 1] == x_next)
        stages.append(inside)
    lo, hi = fm.l_range
    opti.subject_to(opti.bounded(lo, X[0, :], hi))  # inside the coefficient table (nodes)
    if F_max is not None:
        opti.subject_to(opti.bounded(-F_max, Fu, F_max))
    return opti, X, Fu, stages


def rest_to_rest(
    scene, l_target: float, T: float, intervals: int = 40, steps: int | None = None, F_max: float | None = None
) -> dict:
    """Move the beam from static equilibrium at l_init to static equilibrium at l_target, at rest
    at both ends, with the least ∫F² dt: multiple shooting (RK4 intervals), solved by IPOPT.
    Under gravity the deflection changes with l, so the motion itself excites vibration and
    the optimum must shape F to leave none behind. Also returned: `dynamics` (the Function) and
    `static(l)` (the equilibrium state at l). `steps` RK4 steps per interval default to
    h * omega_max <= 0.5 (omega_max: the highest mode at the shorter length), well inside
    RK4's stability limit of 2.8. Returns t, x, F, status."""
    l_init = scene.motion.l_init
    fm = ForceModel(scene, (min(l_init, l_target) / 2, scene.beam.l0))
    x0, xT = fm.static_state(l_init), fm.static_state(l_target)
    if steps is None:
        steps = max(1, int(np.ceil(T / intervals * omega_max(scene, min(l_init, l_target)) / 0.5)))
    opti, X, Fu, _ = shooting(fm, x0, xT, intervals, T / intervals, steps, F_max)
    opti.minimize(ca.sumsqr(Fu) * T / intervals)
    ramp = np.linspace(0, 1, intervals + 1)
    opti.set_initial(X, x0[:, None] + (xT - x0)[:, None] * (3 * ramp**2 - 2 * ramp**3))
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "tol": 1e-10})
    try:
        with interrupt.watched():
            sol = opti.solve()
        status, Xv, Fv = "solved", sol.value(X), sol.value(Fu)
    except RuntimeError as e:
        interrupt.check()
        status, Xv, Fv = f"failed: {e}", opti.debug.value(X), opti.debug.value(Fu)
    return {
        "t": np.linspace(0, T, intervals + 1),
        "x": np.asarray(Xv),
        "F": np.atleast_1d(Fv),
        "x0": x0,
        "xT": xT,
        "status": status,
        "dynamics": fm.dynamics(),
        "steps": steps,
        "static": fm.static_state,
        "energy": fm.energy(),
    }
