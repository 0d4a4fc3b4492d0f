"""The force-driven model as one CasADi Function, for optimal control.

    f = axbeam.runtime.ocp.dynamics(scene)        # xdot = f(x, F), x = (l, xi, U, xidot)

It is the generated `rhs_force` with the scene's coefficient table inlined (a polynomial in
ln l), so it is differentiable to any order and embeds in casadi.Opti, nlpsol or integrator.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..models import ensure_model, parameter_vector, scene_basis, scene_spec
from .table import CoefficientTable


class ForceModel:
    """The generated model of a scene with one coefficient table over l_range (default l0/20 to l0)."""

    def __init__(self, scene, l_range: tuple[float, float] | None = None):
        self.scene, self.n = scene, scene.modes.n
        self.model = ensure_model(scene_spec(scene))
        self.p = parameter_vector(scene)
        self.l_range = l_range or (scene.beam.l0 / 20, scene.beam.l0)
        self.table = CoefficientTable.build(self.model, scene_basis(scene), self.p, *self.l_range)

    def _function(self, build):
        """build(x, q, qd, coef) for a symbolic state x with the table evaluated at l = x[0]."""
        x = ca.MX.sym("x", 2 * self.n + 2)
        q, qd, coef = x[: self.n + 1], x[self.n + 1:], self.table.expression(x[0])
        return build(x, q, qd, coef)

    def dynamics(self) -> ca.Function:
        """xdot = f(x, F) for x = (l, xi, U, xidot)."""
        F = ca.MX.sym("F")
        return self._function(lambda x, q, qd, coef: ca.Function(
            "dynamics", [x, F], [self.model["rhs_force"](x, F, coef)[0]], ["x", "F"], ["xdot"]))

    def energy(self) -> ca.Function:
        """E(x) = T + V, for costs on the vibration."""
        return self._function(lambda x, q, qd, coef: ca.Function(
            "energy", [x], [self.model["energy"](q, qd, coef)[0]], ["x"], ["E"]))

    def static_state(self, l: float) -> np.ndarray:
        """x at rest in static equilibrium at length l: xi solves k_f(l, xi) = 0 (k is affine in xi)."""
        xi = ca.MX.sym("xi", self.n)
        k = self.model["stiffness"](ca.vertcat(l, xi), self.table(l))[1:]
        K, k0 = ca.Function("K", [xi], [ca.jacobian(k, xi), k])(np.zeros(self.n))
        return np.r_[l, -np.linalg.solve(np.asarray(K), np.asarray(k0).ravel()), np.zeros(self.n + 1)]


def dynamics(scene, l_range: tuple[float, float] | None = None) -> ca.Function:
    """xdot = f(x, F) for x = (l, xi, U, xidot); the table spans l_range (default: l0/20 to l0)."""
    return ForceModel(scene, l_range).dynamics()


def energy(scene, l_range: tuple[float, float] | None = None) -> ca.Function:
    """E(x) = T + V with the same kind of table, for costs on the vibration."""
    return ForceModel(scene, l_range).energy()


def rk4(f: ca.Function, h: float, steps: int = 1) -> ca.Function:
    """One control interval of `steps` classical Runge-Kutta steps with F held."""
    x, F = ca.MX.sym("x", f.size1_in(0)), ca.MX.sym("F")
    y, dt = x, h / steps
    for _ in range(steps):
        k1 = f(y, F)
        k2 = f(y + dt / 2 * k1, F)
        k3 = f(y + dt / 2 * k2, F)
        k4 = f(y + dt * k3, F)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("interval", [x, F], [y], ["x", "F"], ["x_next"])


def rest_to_rest(scene, l_target: float, T: float, intervals: int = 40, steps: int | None = None,
                 F_max: float | None = None) -> dict:
    """Move the beam from static equilibrium at l_init to static equilibrium at l_target, at rest
    at both ends, with the least ∫F² dt: multiple shooting (RK4 intervals), solved by IPOPT.
    Under gravity the deflection changes with l, so the motion itself excites vibration and
    the optimum must shape F to leave none behind. Also returned: `dynamics` (the Function) and
    `static(l)` (the equilibrium state at l). `steps` RK4 steps per interval default to
    h * omega_max <= 0.5 (omega_max: the highest mode at the shorter length), well inside
    RK4's stability limit of 2.8. Returns t, x, F, status."""
    n = scene.modes.n
    l_init = scene.motion.l_init
    fm = ForceModel(scene, (min(l_init, l_target) / 2, scene.beam.l0))
    f, l_range = fm.dynamics(), fm.l_range
    x0, xT = fm.static_state(l_init), fm.static_state(l_target)
    if steps is None:
        l_short = min(l_init, l_target)
        beta = scene_basis(scene).roots(l_short)
        beta_n = beta[-1] if beta is not None else (n + 0.5) * np.pi   # hermite-fe: its FE spectrum is lower
        omega_max = beta_n**2 * np.sqrt(scene.beam.EI / scene.beam.rho_A) / l_short**2
        steps = max(1, int(np.ceil(T / intervals * omega_max / 0.5)))
    step = rk4(f, T / intervals, steps)
    opti = ca.Opti()
    X = opti.variable(2 * n + 2, intervals + 1)
    Fu = opti.variable(1, intervals)
    opti.subject_to(X[:, 0] == x0)
    for k in range(intervals):
        opti.subject_to(X[:, k + 1] == step(X[:, k], Fu[k]))
    opti.subject_to(X[:, -1] == xT)
    opti.subject_to(opti.bounded(l_range[0], X[0, :], l_range[1]))    # stay inside the table
    if F_max is not None:
        opti.subject_to(opti.bounded(-F_max, Fu, F_max))
    opti.minimize(ca.sumsqr(Fu) * T / intervals)
    ramp = np.linspace(0, 1, intervals + 1)
    opti.set_initial(X, x0[:, None] + (xT - x0)[:, None] * (3 * ramp**2 - 2 * ramp**3))
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "tol": 1e-10})
    try:
        sol = opti.solve()
        status, Xv, Fv = "solved", sol.value(X), sol.value(Fu)
    except RuntimeError as e:
        status, Xv, Fv = f"failed: {e}", opti.debug.value(X), opti.debug.value(Fu)
    return {"t": np.linspace(0, T, intervals + 1), "x": np.asarray(Xv), "F": np.atleast_1d(Fv),
            "x0": x0, "xT": xT, "status": status, "dynamics": f, "steps": steps,
            "static": fm.static_state, "energy": fm.energy()}
