"""The rotating hub at run time: the free accelerations of a hub model, its glue and its outputs.

A hub model (effect hub_rotation, derive/hub.py) gives Lagrange's rows for q = (theta, l, xi) as
M(q) qdd + r(q, qd) = (tau, F, 0) (`hub_mass`, `hub_rest`). Each of theta and l is either given
(its acceleration known, its generalised force an output: the torque tau, the joint force F) or
driven (its force known, its acceleration solved for), the same pattern for both:

  l prescribed  x = (xi, xid, [theta, Om], W, D)          l(t) from motion.l
  l force       x = (l, xi, U, xid, [theta, Om], W, D)    F(t) from motion.F
  [theta, Om]   states of a torque-driven hub only; a fixed or prescribed hub has theta(t) given.

W = ∫(F U + tau Om) dt and D = ∫ 2𝒟 dt, so that E - E(0) = W - D.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from axbeam.errors import SceneError
from axbeam.expr import kinematics

from .coefficients import CoefficientTable, map_chunks

__all__ = [
    "accelerations",
    "angle",
    "angle_at",
    "check_supported",
    "glue",
    "hub_states",
    "load_kinematics",
    "outputs",
    "point",
    "rates",
    "static_tip",
    "static_xi",
    "HUB_COLUMNS",
]

HUB_COLUMNS = ("theta", "omega", "tau", "tip_X", "tip_Y")  # Result's and trajectory.csv's, in this order


def hub_states(scene) -> int:
    """Rows of the state the hub adds: 2 (theta, Om) for a torque-driven hub, else 0."""
    return 2 if scene.hub is not None and scene.hub.motion == "torque" else 0


def check_supported(scene, what: str, torque: bool = False) -> None:
    """Refuse a hub scene in a tool that does not model the hub yet (one line, exit 2); torque=True:
    the tool models a torque-driven hub with a force-driven length (`axbeam optimize`) and no other."""
    if scene.hub is None or not scene.effects.hub_rotation:
        return
    if torque:
        if scene.hub.motion != "torque" or scene.motion.axial != "force":
            raise SceneError(
                f"{what} supports a rotating hub only torque-driven with a force-driven length "
                f'([hub] motion = "torque", motion.axial = "force"; got hub.motion = {scene.hub.motion!r}, '
                f"motion.axial = {scene.motion.axial!r})"
            )
        return
    raise SceneError(
        f"{what} does not support a rotating hub yet ([hub] with effects.hub_rotation); "
        f"`axbeam run` does (docs/model.md)"
    )


def accelerations(model, coef, xi, U, xid, Om, theta, par, *, Udot=None, F=None, Omd=None, tau=None):
    """(qdd = (Omd, Udot, xidd), tau, F): the accelerations left free and the forces of the given
    ones. Give one of Udot / F and one of Omd / tau (CasADi or numbers); par = (r_h, J_h)."""
    n = xi.shape[0]
    hub = ca.vertcat(Om, ca.sin(theta), ca.cos(theta), par[0], par[1])
    M = model["hub_mass"](xi, hub, coef)
    r = model["hub_rest"](xi, U, xid, hub, coef)
    known = [i for i, a in ((0, Omd), (1, Udot)) if a is not None]
    free = [i for i in range(n + 2) if i not in known]
    forces = {0: tau, 1: F}
    Q = ca.vertcat(*[forces[i] if i < 2 else 0 for i in free])
    rhs = Q - r[free]
    a_known = ca.vertcat(*[(Omd, Udot)[i] for i in known]) if known else None
    if known:
        rhs = rhs - ca.mtimes(M[free, known], a_known)
    a_free = ca.solve(M[free, free], rhs)
    qdd = [None] * (n + 2)
    for k, i in enumerate(free):
        qdd[i] = a_free[k]
    for k, i in enumerate(known):
        qdd[i] = a_known[k]
    qdd = ca.vertcat(*qdd)
    given = ca.mtimes(M, qdd) + r  # the generalised forces: tau, F in rows 0, 1
    return qdd, (tau if tau is not None else given[0]), (F if F is not None else given[1])


def angle(scene, t):
    """theta, Om, Omd of a fixed or prescribed hub at CasADi time t."""
    th = scene.hub.theta(t, ca)
    th = th if isinstance(th, (ca.MX, ca.SX)) else ca.MX(th) + 0 * t
    Om = ca.jacobian(th, t)
    return th, Om, ca.jacobian(Om, t)


def glue(problem, D: int, probe_rows: int | None = None):
    """(dae inputs, xdot, d xdot/dx) of a hub run's right-hand side for table degree D (or, with
    probe_rows, a small Function of the same structure, whose graph names the compiled glue)."""
    scene, m, n = problem.scene, problem.model, problem.n
    rows = m.n_dynamics if probe_rows is None else probe_rows
    pad = ca.MX(m.n_coef - rows, 1)
    torque = scene.hub.motion == "torque"
    h = hub_states(scene)
    t = ca.MX.sym("t")
    size = 2 + rows * (D + 1)
    tables = problem.drive_tables  # their data sit between the table's and the hub's numbers
    extra = sum(tb.params().size for tb in tables)
    if problem.prescribed:
        p = ca.MX.sym("p", size + extra + 3)
        data, clock = p[:size], t
        drive = _drives(p, tables, extra)
        l = drive(scene.motion.l, t)
        l, U, Udot = kinematics(l, t)
        x = ca.MX.sym("x", 2 * n + h + 2)
        k = 2 * n
        coef = ca.vertcat(CoefficientTable.casadi(l, data, rows, D), pad)
        axial = {"Udot": Udot}
    else:
        p = ca.MX.sym("p", 1 + size + extra + 3)
        data, clock = p[1 : 1 + size], t + p[0]
        drive = _drives(p, tables, extra)
        x = ca.MX.sym("x", 2 * n + h + 4)
        l, U, k = x[0], x[n + 1], 2 * n + 2
        coef = ca.vertcat(CoefficientTable.casadi(l, data, rows, D), pad)
        axial = {"F": drive(scene.motion.F, clock) + 0 * t}
    par = p[p.numel() - 3 : p.numel() - 1]  # (r_h, J_h, theta of a fixed hub): data, as the table
    if torque:
        theta, Om = x[k], x[k + 1]
        spin = {"tau": drive(scene.hub.torque, clock) + 0 * t}
    elif scene.hub.motion == "fixed":
        theta, Om, spin = p[p.numel() - 1], 0, {"Omd": 0}
    else:
        theta, Om, Omd = angle(scene, clock)
        spin = {"Omd": Omd}
    xdot = rates(problem, x, coef, U, axial, theta, Om, spin, par)
    jac = ca.densify(ca.jacobian(xdot, x))
    z, u = ca.MX.sym("z", 0), ca.MX.sym("u", 0)
    if probe_rows is not None:
        return ca.Function("probe", [t, x, p], [xdot, jac])
    return (t, x, z, p, u), xdot, jac


def _drives(p, tables: list, extra: int):
    """drive(f, t): a drive f (motion.l, motion.F, hub.torque) at CasADi time t, an expression
    compiled in or a table read from its data in p (tables in order, extra numbers before the hub's 3)."""
    start, at = p.numel() - 3 - extra, {}
    for tb in tables:
        at[id(tb)], start = p[start : start + tb.params().size], start + tb.params().size

    def drive(f, t):
        return f.symbolic(t, at[id(f)]) if id(f) in at else f(t, ca)

    return drive


def _unpack(problem, x):
    """(xi, xid, U or None, k): the modal coordinates and velocities in a hub run's state x, the
    axial speed when it is a state (force-driven), and the row of theta (torque-driven hub)."""
    n = problem.n
    if problem.prescribed:
        return x[:n], x[n : 2 * n], None, 2 * n
    return x[1 : n + 1], x[n + 2 : 2 * n + 2], x[n + 1], 2 * n + 2


def rates(problem, x, coef, U, axial: dict, theta, Om, spin: dict, par):
    """dx/dt of a hub run's state x (module docstring) at the coefficients coef: the axial drive
    (U and axial = {"Udot": ...} prescribed, or axial = {"F": ...} with U the state's), the hub's
    angle and rate with spin = {"Omd": ...} or {"tau": ...}, par = (r_h, J_h). CasADi in and out:
    the glue and the exported C (runtime/export/c_program.py) build on it."""
    m = problem.model
    xi, xid, _, _ = _unpack(problem, x)
    qdd, tau, F = accelerations(m, coef, xi, U, xid, Om, theta, par, **axial, **spin)
    power = F * U + tau * Om
    dis = 2 * m["hub_dissipation"](xi, U, xid, coef)
    if problem.prescribed:
        parts = [xid, qdd[2:]]
    else:
        parts = [U, xid, qdd[1], qdd[2:]]
    if "tau" in spin:
        parts += [Om, qdd[0]]
    return ca.densify(ca.vertcat(*parts, power, dis))


def point(problem, x, coef, U, axial: dict, theta, Om, spin: dict, par):
    """One output row at a state, the arguments as for rates: (F, tip, E, theta, Om, tau, tip_X,
    tip_Y, qdd), qdd = (Omd, Udot, xidd) the accelerations (the root loads' momentum route)."""
    m = problem.model
    xi, xid, _, _ = _unpack(problem, x)
    qdd, tau, F = accelerations(m, coef, xi, U, xid, Om, theta, par, **axial, **spin)
    hub = ca.vertcat(Om, ca.sin(theta), ca.cos(theta), par[0], par[1])
    E = m["hub_energy"](xi, U, xid, hub, coef)[0]
    tip, tip_X, tip_Y = m["hub_tip"](xi, hub, coef)
    return ca.vertcat(F, tip, E, theta, Om, tau, tip_X, tip_Y, qdd)


def _point_function(problem) -> ca.Function:
    """One output row: (t, x, coef, U, Udot, par) -> (F, tip, E, theta, Om, tau, tip_X, tip_Y, qdd),
    qdd = (Omd, Udot, xidd) the accelerations (the root loads' momentum route)."""
    scene, m, n = problem.scene, problem.model, problem.n
    t = ca.MX.sym("t")
    coef = ca.MX.sym("coef", m.n_coef)
    U_in, Udot_in, par = ca.MX.sym("U"), ca.MX.sym("Udot"), ca.MX.sym("par", 2)
    h = hub_states(scene)
    x = ca.MX.sym("x", 2 * n + h + (0 if problem.prescribed else 2))
    _, _, U, k = _unpack(problem, x)
    if problem.prescribed:
        U, axial = U_in, {"Udot": Udot_in}
    else:
        axial = {"F": scene.motion.F(t, ca) + 0 * t}
    if h:
        theta, Om = x[k], x[k + 1]
        spin = {"tau": scene.hub.torque(t, ca) + 0 * t}
    else:
        theta, Om, Omd = angle(scene, t)
        spin = {"Omd": Omd}
    out = point(problem, x, coef, U, axial, theta, Om, spin, par)
    return ca.Function("hub_point", [t, x, coef, U_in, Udot_in, par], [out])


_POINTS: dict = {}  # output functions by (model, motions): a scene with new numbers reuses them


def _points(problem, t, X) -> tuple:
    """(l, U, rows of _point_function) at the times t and states X (rows)."""
    n, h = problem.n, hub_states(problem.scene)
    t = np.asarray(t, float)
    if problem.prescribed:
        l, U, Udot = problem.motion(t)
        l, U, Udot = (np.broadcast_to(v, t.shape) for v in (l, U, Udot))
        states = X[:, : 2 * n + h]
    else:
        l, U, Udot = X[:, 0], X[:, n + 1], np.zeros(t.size)
        states = X[:, : 2 * n + h + 2]
    coef = np.atleast_2d(problem.table(np.asarray(l, float))).T
    par = np.array([problem.scene.hub.r_h, problem.scene.hub.J_h], float)
    s = problem.scene
    # the drives themselves (a table by its data: it is compiled into the output function)
    key = (problem.model.key, problem.prescribed, s.motion.l or s.motion.F, s.hub.motion, s.hub.theta, s.hub.torque)
    if key not in _POINTS:
        if len(_POINTS) > 64:
            _POINTS.clear()
        _POINTS[key] = _point_function(problem)
    args = [t[None, :], states.T, coef, U[None, :], Udot[None, :], par[:, None]]
    return l, U, map_chunks(_POINTS[key], args, t.size)[0]


def outputs(problem, t, X) -> np.ndarray:
    """(l, U, F, tip, E, theta, omega, tau, tip_X, tip_Y) at the times t and states X (rows)."""
    l, U, out = _points(problem, t, X)
    return np.column_stack([l, U, *out[:8]])


def load_kinematics(problem, t, X) -> tuple:
    """(l, U, Udot, xi, xid, xidd, (theta, Om, Omd)) at the times t and states X (rows): the root
    loads' inputs (runtime/outputs/loads.py), the accelerations from the model's rows."""
    n = problem.n
    l, U, out = _points(problem, t, X)
    if problem.prescribed:
        xi, xid = X[:, :n], X[:, n : 2 * n]
    else:
        xi, xid = X[:, 1 : n + 1], X[:, n + 2 : 2 * n + 2]
    theta, Om, qdd = out[3], out[4], out[8:]
    return np.asarray(l, float), np.asarray(U, float), qdd[1], xi, xid, qdd[2:].T, (theta, Om, qdd[0])


def _static_function(problem) -> ca.Function:
    """(coef, U, theta, Om, par) -> (xi, tip): the state at rest relative to the hub (xid = 0, no
    accelerations); the flexible rows are affine in xi, so one linear solve."""
    if getattr(problem, "_hub_static", None) is None:
        m, n = problem.model, problem.n
        xi, coef = ca.MX.sym("xi", n), ca.MX.sym("coef", m.n_coef)
        U, theta, Om, par = ca.MX.sym("U"), ca.MX.sym("theta"), ca.MX.sym("Om"), ca.MX.sym("par", 2)
        hub = ca.vertcat(Om, ca.sin(theta), ca.cos(theta), par[0], par[1])
        r = m["hub_rest"](xi, U, ca.DM.zeros(n), hub, coef)[2:]
        zero = ca.DM.zeros(n)
        K, r0 = ca.substitute(ca.jacobian(r, xi), xi, zero), ca.substitute(r, xi, zero)
        xs = -ca.solve(K, r0)
        tip = m["hub_tip"](xs, hub, coef)[0]
        problem._hub_static = ca.Function("hub_static", [coef, U, theta, Om, par], [xs, tip])
    return problem._hub_static


def static_xi(problem, l: float, U: float, theta: float, Om: float) -> np.ndarray:
    """xi at rest relative to the hub at length l, speeds U, Om and angle theta (`initial.static`)."""
    par = [problem.scene.hub.r_h, problem.scene.hub.J_h]
    return np.asarray(_static_function(problem)(problem.table(l), U, theta, Om, par)[0]).ravel()


def static_tip(problem, l, theta, Om, U=0.0) -> np.ndarray:
    """tip_static with a hub [m]: the tip at rest relative to the hub at each length l, angle theta,
    rate Om and axial speed U, the state initial.static starts from (static_xi): gravity across
    (g cos θ) and along the beam (g sin θ, whose compression softens and tension stiffens), the
    centripetal tension of a steady Om and the Coriolis load 2 Om U of the sliding beam."""
    l = np.asarray(l, float)
    row = lambda v: np.broadcast_to(np.asarray(v, float), l.shape)[None, :]  # noqa: E731
    if not problem.scene.effects.gravity and not np.any(row(Om) * row(U)):
        return np.zeros_like(l)  # no load across the beam
    coef = np.atleast_2d(problem.table(l)).T
    par = np.array([problem.scene.hub.r_h, problem.scene.hub.J_h], float)[:, None]
    args = [coef, row(U), row(theta), row(Om), par]
    return map_chunks(_static_function(problem), args, l.size)[1].ravel()


def angle_at(scene, t: float) -> tuple[float, float]:
    """theta(t), dtheta/dt of a fixed or prescribed hub at a time t (numbers)."""
    ts = ca.SX.sym("t")
    th = scene.hub.theta(ts, ca)
    th = th if isinstance(th, ca.SX) else ca.SX(th) + 0 * ts
    f = ca.Function("angle", [ts], [th, ca.jacobian(th, ts)])
    return tuple(float(v) for v in f(t))
