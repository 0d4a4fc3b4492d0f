"""`axbeam optimize SCENE.toml --out DIR`: a rest-to-rest deployment with the scene's [ocp] table.

From static equilibrium at rest at l(0) to static equilibrium at rest at ocp.l_end, in T (or in
the least T ≤ ocp.T for objective = "time"), with |F| ≤ F_max, |U| ≤ U_max, |tip| ≤ tip_max.

Transcription: multiple shooting over `ocp.dynamics` (the generated rhs_force with the table
inlined), F constant on each of `intervals` control intervals (zero-order hold), each interval
`steps` classical RK4 steps with the symbolic step h = T/(intervals·steps), so T may be free.
Path limits act at every node and at the end of every RK4 step inside the intervals (the check
points), not only at the nodes. IPOPT solves it, started from the baseline rigid-body profile.

The optimum is then checked by the ordinary runtime: F goes into `motion.F_table` (zoh) and the
scene is run by `axbeam.simulate` (CVODES at the scene's tolerances); the residual vibration energy
at T of that run and of the baseline (the same duration, `motion.l` = the rigid profile, also from
static equilibrium) go into summary.json.
"""

from __future__ import annotations

import math
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from axbeam import interrupt
from axbeam.errors import SceneError
from axbeam.scene import scene_from_dict
from axbeam.runtime.control import collocation as C
from axbeam.runtime.control import cvodes_shooting as S
from axbeam.runtime.control.ocp import ForceModel, HubModel, omega_max, shooting
from axbeam.runtime.outputs.files import OutputFolder

__all__ = ["optimize", "check_ocp_out", "baseline_profile", "OCP_FILES"]

OCP_FILES = ("control.csv", "trajectory.csv", "baseline.csv", "summary.json", "optimize.png")
# the output-folder rule (outputs.OutputFolder); summaries written before "axbeam" was recorded
# are recognised by their residual vibration energy and "outputs"
OCP = OutputFolder(
    "optimize",
    "summary.json",
    OCP_FILES,
    legacy=lambda info: "residual_vibration_energy_J" in info and isinstance(info.get("outputs"), list),
)
VIBRATION_REGULARISATION = 1e-6  # J/N²: the ∫F² weight beside ∫E_vib in objective "vibration"
IPOPT_EXTRA: dict = {}  # more IPOPT options (benchmarks try hessian_approximation here)
H_OMEGA = 0.5  # RK4 step × highest modal frequency (stability limit 2.8)
# intervals × RK4 steps per interval (= the RK4 steps over T, ≈ T ω_max / H_OMEGA): the NLP's size.
# Measured (n = 2, 2 loaded cores): 1 020 steps 1.3 s of IPOPT set-up and 0.25 s per iteration,
# 5 060 steps 6.5 s and 2 s, 20 200 steps 47 s, +81 MB, 8 s per iteration; ocp.T = 1e6 asked for
# 3e8 steps and grew without end while the graph was built
MAX_RK4_STEPS = 20_000
DEGREE = 3  # Radau IIA collocation degree (order 5 at the nodes)
COMPILED = True  # collocation: the NLP's functions as C in the cache (False: CasADi's virtual machine)


def baseline_profile(l_start: float, l_end: float, T: float) -> str:
    """The smooth rigid-body profile l_start + Δl (τ − sin 2πτ / 2π), τ = t/T, as a motion.l
    expression (U and dU/dt vanish at both ends)."""
    return f"{l_start!r} + {l_end - l_start!r}*(t/{T!r} - sin(2*pi*t/{T!r})/(2*pi))"


def _mass(scene) -> float:
    """The axial mass of the rigid beam: all of it moves, inside the hub too."""
    return scene.beam.rho_A * scene.beam.l0 + (scene.beam.M_L if scene.effects.tip_mass else 0.0)


def start_length(scene) -> float:
    m = scene.motion
    return float(np.asarray(m.l(0.0))) if m.axial == "prescribed" else float(m.l_init)


def _necessary(scene, fm, l0: float, l1: float) -> None:
    """Limits that no motion can meet, from rigid-body bounds and the static ends (exit 2)."""
    o, m, dl = scene.ocp, _mass(scene), abs(l1 - l0)
    T = o.T
    margin = 0.98  # the flexible beam's axial mass differs from the rigid one a little
    if o.U_max is not None and dl / T > o.U_max / margin:
        raise SceneError(
            f"`ocp.U_max` = {o.U_max!r} m/s is infeasible: moving {dl:.6g} m in T = {T!r} s needs an "
            f"average speed of {dl / T:.6g} m/s"
        )
    if o.F_max is not None and 4 * m * dl / T**2 > o.F_max / margin:
        raise SceneError(
            f"`ocp.F_max` = {o.F_max!r} N is infeasible: moving a mass of {m:.6g} kg by {dl:.6g} m "
            f"from rest to rest in T = {T!r} s needs at least 4 m Δl / T² = {4 * m * dl / T**2:.6g} N"
        )
    if o.F_max is not None and o.U_max is not None and o.U_max**2 * m / o.F_max < dl:
        t_min = dl / o.U_max + m * o.U_max / o.F_max
        if t_min > T / margin:
            raise SceneError(
                f"`ocp.F_max` = {o.F_max!r} N with `ocp.U_max` = {o.U_max!r} m/s is infeasible: "
                f"the fastest rigid move of {dl:.6g} m takes {t_min:.6g} s > T = {T!r} s"
            )
    if o.tip_max is not None:
        tip = fm.tip()
        for where, l in (("l(0)", l0), ("ocp.l_end", l1)):
            sag = abs(float(tip(fm.static_state(l))))
            if sag > o.tip_max:
                raise SceneError(
                    f"`ocp.tip_max` = {o.tip_max!r} m is infeasible: the static sag at {where} = "
                    f"{l:.6g} m is already {sag:.6g} m"
                )


def _transcription(scene, fm, l0, l1, limits, steps):
    """The NLP (casadi.Opti) and its variables, started from the baseline rigid-body profile."""
    o, n, N = scene.ocp, scene.modes.n, scene.ocp.intervals
    f = fm.dynamics()
    tip, e_vib = fm.tip(), fm.vibration_energy()
    x0, x1 = fm.static_state(l0), fm.static_state(l1)
    free = o.objective == "time"
    opti = ca.Opti()
    T = opti.variable() if free else o.T
    h = T / N
    opti, X, Fu, stages = shooting(fm, x0, x1, N, h, steps, limits.get("F_max"), opti)
    cost_vib = 0
    if o.objective == "vibration":  # trapezoid over the RK4 check points
        for k in range(N):
            ev = ca.horzcat(e_vib(X[:, k]), *[e_vib(stages[k][:, j]) for j in range(steps)])
            cost_vib += h / steps * (ca.sum2(ev) - (ev[0] + ev[-1]) / 2)
    P = ca.horzcat(X[:, 0], *stages)  # every node and RK4 check point
    if limits.get("U_max") is not None:
        opti.subject_to(opti.bounded(-limits["U_max"], P[n + 1, :], limits["U_max"]))
    if limits.get("tip_max") is not None:
        tips = tip.map(P.shape[1])(P)
        opti.subject_to(opti.bounded(-limits["tip_max"], tips, limits["tip_max"]))
    effort = ca.sumsqr(Fu) * h
    objective = {"effort": effort, "time": T, "vibration": cost_vib + VIBRATION_REGULARISATION * effort}[o.objective]
    opti.minimize(objective)

    # the initial guess: the baseline rigid-body profile (checked below by the caller)
    T_guess, state_at, force_at = _rigid(scene, fm, l0, l1, limits)
    if free:
        t_min = 2 * math.sqrt(_mass(scene) * abs(l1 - l0) / limits["F_max"])  # rigid bang-bang
        opti.subject_to(opti.bounded(0.5 * t_min, T, o.T))
        opti.set_initial(T, T_guess)
    tn = np.linspace(0, T_guess, N + 1)
    Xg = np.array([state_at(t) for t in tn]).T
    Ug = Xg[n + 1]
    Fg = np.array([force_at(t) for t in (np.arange(N) + 0.5) * T_guess / N])
    guess = {"max_abs_F": float(np.abs(Fg).max()), "max_abs_U": float(np.abs(Ug).max()), "T": T_guess}
    if limits.get("F_max") is not None:
        Fg = np.clip(Fg, -limits["F_max"], limits["F_max"])
    guess["finite"] = bool(np.isfinite(np.asarray(f(Xg[:, :-1], ca.DM(Fg).T))).all())
    if not guess["finite"]:
        raise SceneError(
            "the initial guess (the rigid-body profile) gives a non-finite right-hand side: "
            "check `ocp.l_end` and the scene's beam"
        )
    guess["within_limits"] = all(
        limits.get(k) is None or v <= limits[k]
        for k, v in (("F_max", guess["max_abs_F"]), ("U_max", guess["max_abs_U"]))
    )
    opti.set_initial(X, Xg)
    opti.set_initial(Fu, Fg)
    return opti, X, Fu, T, guess


def _rigid(scene, fm, l0, l1, limits):
    """The baseline rigid-body profile as a guess: (T, state_at(t), force_at(t)); state_at is the
    static deflection at l(t) with the profile's U, force_at = m l''. For objective "time" T is
    the profile's duration at the force limit (within [T/2, T])."""
    o, m, dl = scene.ocp, _mass(scene), l1 - l0
    T = o.T
    if o.objective == "time":
        rigid = 2 * math.pi * m * abs(dl) / limits["F_max"]  # the profile's peak force is 2π m Δl / T²
        T = min(o.T, max(math.sqrt(rigid), 0.5 * o.T))

    def state_at(t):
        tau = t / T
        x = fm.static_state(l0 + dl * (tau - np.sin(2 * np.pi * tau) / (2 * np.pi)))
        x[fm.n + 1] = dl / T * (1 - np.cos(2 * np.pi * tau))
        return x

    def force_at(t):
        return m * dl / T**2 * 2 * np.pi * np.sin(2 * np.pi * t / T)

    return T, state_at, force_at


def _solve(scene, fm, l0, l1, limits, steps, progress):
    opti, X, Fu, T, guess = _transcription(scene, fm, l0, l1, limits, steps)
    # quasi-Newton Hessian: measured on n = 2, 20 intervals, 51 RK4 steps each: 32 iterations in
    # 12.7 s to Solve_Succeeded, where the exact Hessian took 71 iterations and 129 s and stopped at
    # Solved_To_Acceptable_Level (each exact Hessian differentiates ~1000 RK4 steps twice)
    opts = {"print_level": 0, "sb": "yes", "tol": 1e-8, "max_iter": 1000, "hessian_approximation": "limited-memory"}
    # no "NaN detected" lines from trial points outside the model (IPOPT backs off them): the
    # command's stderr stays one line on failure
    opti.solver("ipopt", {"print_time": False, "show_eval_warnings": False}, {**opts, **IPOPT_EXTRA})
    if progress is not None:
        opti.callback(lambda i: progress(i))
    t0 = time.perf_counter()
    try:
        with interrupt.watched():  # IPOPT's set-up is one C call; signals land in its iterations
            sol = opti.solve()
        ok, value = True, sol.value
    except RuntimeError:
        interrupt.check()  # a signal IPOPT turned into NonIpopt_Exception_Thrown
        ok, value = False, opti.debug.value
    interrupt.check()
    stats = opti.debug.stats() if not ok else opti.stats()
    wall = time.perf_counter() - t0
    return {
        "ok": ok,
        "status": stats.get("return_status", "unknown"),
        "iterations": max(-1, int(stats.get("iter_count", -1))),
        "solve_s": wall,
        "X": np.asarray(value(X)),
        "F": np.atleast_1d(np.asarray(value(Fu)).ravel()),
        "T": float(value(T)) if not isinstance(T, float) else T,
        "objective": float(value(opti.f)),
        "guess": guess,
    }


def holding_force(fm, x) -> float:
    """The axial force that keeps the beam at rest at the state x (U' is affine in F)."""
    if isinstance(fm, HubModel):  # with the hub's torque that holds it too
        return fm.holding(x)[0]
    f, n = fm.dynamics(), fm.n
    a0, a1 = (float(np.asarray(f(x, F))[n + 1, 0]) for F in (0.0, 1.0))
    return -a0 / (a1 - a0)


# NLPs past this many variables say their size on stderr before they start
LARGE_NLP = 20_000


def _solve_collocation(scene, fm, l0, l1, limits, progress, warm=None):
    """The [ocp] problem by direct collocation (runtime/control/collocation.py): the compiled,
    cached NLP of the problem's shape, solved with this problem's numbers."""
    o = scene.ocp
    N, d = o.intervals, DEGREE
    linear = o.F_rate_max is not None or o.F_ends != "free"
    m = o.elements or C.elements_per_interval(scene, l0, l1, o.T, N, d)
    data, rows, deg = C.parametric_table(fm)
    shape = C.Shape(fm.model.key, rows, deg, N, m, d, o.objective, "linear" if linear else "zoh")
    tr = C.Transcription(fm, shape)
    ng = tr.ng
    if tr.nw > LARGE_NLP:
        print(
            f"axbeam: a large NLP: {tr.nw} variables, {ng} constraints ({N} intervals × {m} elements of "
            f"degree {d}); the first solve compiles it",
            file=sys.stderr,
        )
    x0, x1 = fm.static_state(l0), fm.static_state(l1)
    ends = force_ends(scene, fm, x0, x1)
    T_guess, state_at, force_at, guess = rigid_guess(scene, fm, l0, l1, limits, ends, tr, tr.elements, linear)
    w0 = tr.guess(state_at, force_at, T_guess) if warm is None else warm
    t_min = 2 * math.sqrt(_mass(scene) * abs(l1 - l0) / limits["F_max"]) if tr.free else 0.0
    lbx, ubx, lbg, ubg = tr.bounds(fm, x0, x1, limits, ends, (0.5 * t_min, o.T) if tr.free else None)
    t_build = time.perf_counter()
    notice = (lambda text: print(f"axbeam: {text}", file=sys.stderr)) if progress is not None else None  # noqa: E731
    S = C.solver(tr, o.hessian, compiled=COMPILED, progress=progress, say=notice)
    build_s = time.perf_counter() - t_build
    sol, stats, wall = solve_nlp(
        S, x0=w0, p=tr.parameters(data, None if tr.free else o.T), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg
    )
    z, u, Z, T = tr.layout(sol["x"])
    T = o.T if T is None else T
    t_ctrl, F_ctrl = tr.control_table(u, z, T)
    return {
        "ok": bool(stats.get("success")),
        "status": stats.get("return_status", "unknown"),
        "iterations": int(stats.get("iter_count", -1)),
        "solve_s": wall,
        "build_s": build_s,
        "X": z[: tr.nx],
        "F": np.asarray(F_ctrl[:-1] if not linear else F_ctrl),
        "control_t": t_ctrl,
        "control_F": F_ctrl,
        "interpolation": "linear" if linear else "zoh",
        "T": float(T),
        "objective": float(sol["f"]),
        "guess": guess,
        "w": np.asarray(sol["x"]).ravel(),
        "mesh": {
            "intervals": N,
            "elements_per_interval": m,
            "degree": d,
            "scheme": "radau",
            "variables": tr.nw,
            "constraints": ng,
            "library": C.library_name(tr) if COMPILED else None,
        },
        "ends": ends,
    }


def solve_nlp(solver, **args):
    """(solution, stats, wall) of one nlpsol call with the signals watched: a SIGINT / SIGTERM is
    raised as such, never reported as an ordinary stop or as infeasibility."""
    t0 = time.perf_counter()
    with interrupt.watched():
        try:
            sol = solver(**args)
        except RuntimeError:
            interrupt.check()
            raise
    interrupt.check()  # a signal IPOPT turned into an ordinary stop
    return sol, solver.stats(), time.perf_counter() - t0


def rigid_guess(scene, fm, l0, l1, limits, ends, tr, points: int, linear: bool):
    """The rigid profile as a start (collocation and cvodes-shooting): (T, state_at, force_at, a
    summary); the force clipped to F_max and, with fixed ends, blended to them over the move; the
    transcription's scales set from it on `points` + 1 times."""
    T_guess, state_at, force_at = _rigid(scene, fm, l0, l1, limits)
    if limits.get("F_max") is not None:
        raw = force_at
        force_at = lambda t: float(np.clip(raw(t), -limits["F_max"], limits["F_max"]))  # noqa: E731
    if ends is not None:  # the guess's force starts and ends there, blended over the move
        raw2 = force_at
        force_at = lambda t: raw2(t) + ends[0] + (ends[1] - ends[0]) * t / T_guess  # noqa: E731
    tn = np.linspace(0, T_guess, points + 1)
    nodes = np.array([state_at(t) for t in tn]).T
    forces = np.array([force_at(t) for t in tn])
    colloc = isinstance(tr, C.Transcription)
    omega = C.mode_omegas(scene, float(nodes[0].max())) if colloc else None  # the lowest ω_i of the move
    tr.set_scale(*C.scales(fm.n, nodes, forces, T_guess, linear, common_xi=colloc, omega=omega))
    guess = {"max_abs_F": float(np.abs(forces).max()), "max_abs_U": float(np.abs(nodes[fm.n + 1]).max()), "T": T_guess}
    guess["within_limits"] = all(
        limits.get(k) is None or v <= limits[k]
        for k, v in (("F_max", guess["max_abs_F"]), ("U_max", guess["max_abs_U"]))
    )
    return T_guess, state_at, force_at, guess


def force_ends(scene, fm, x0, x1):
    """(F(0), F(T)) fixed by ocp.F_ends, or None (free)."""
    if scene.ocp.F_ends == "zero":
        return (0.0, 0.0)
    if scene.ocp.F_ends == "static":
        return (holding_force(fm, x0), holding_force(fm, x1))
    return None


def _solve_shooting(scene, fm, l0, l1, limits, progress, warm=None):
    """The [ocp] problem by multiple shooting through CVODES (runtime/control/cvodes_shooting.py):
    the integrator is built once per shape and process, this problem's numbers are parameters."""
    o, s = scene.ocp, scene.solver
    N = o.intervals
    linear = o.F_rate_max is not None or o.F_ends != "free"
    data, rows, deg = C.parametric_table(fm)
    shape = S.Shape(fm.model.key, rows, deg, N, o.objective, "linear" if linear else "zoh", s.rtol, s.atol, s.max_steps)
    t_build = time.perf_counter()
    tr = S.Transcription(fm, shape)
    x0, x1 = fm.static_state(l0), fm.static_state(l1)
    ends = force_ends(scene, fm, x0, x1)
    T_guess, state_at, force_at, guess = rigid_guess(scene, fm, l0, l1, limits, ends, tr, N, False)
    w0 = tr.guess(state_at, force_at, T_guess) if warm is None else warm
    t_min = 2 * math.sqrt(_mass(scene) * abs(l1 - l0) / limits["F_max"]) if tr.free else 0.0
    lbx, ubx, lbg, ubg = tr.bounds(fm, x0, x1, limits, ends, (0.5 * t_min, o.T) if tr.free else None)
    cb = C.Progress(tr.nw, tr.nlp["g"].numel(), tr.nlp["p"].numel(), progress) if progress is not None else None
    solver = S.solver(tr, o.hessian, cb)
    build_s = time.perf_counter() - t_build
    sol, stats, wall = solve_nlp(
        solver, x0=w0, p=tr.parameters(data, None if tr.free else o.T), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg
    )
    X, F, T = tr.layout(sol["x"])
    T = o.T if T is None else T
    t_ctrl, F_ctrl = tr.control_table(F, T)
    return {
        "ok": bool(stats.get("success")),
        "status": stats.get("return_status", "unknown"),
        "iterations": int(stats.get("iter_count", -1)),
        "solve_s": wall,
        "build_s": build_s,
        "X": X,
        "F": F,
        "control_t": t_ctrl,
        "control_F": F_ctrl,
        "interpolation": "linear" if linear else "zoh",
        "T": float(T),
        "objective": float(sol["f"]),
        "guess": guess,
        "w": np.asarray(sol["x"]).ravel(),
        "shooting": _shooting_summary(tr, scene),
        "ends": ends,
    }


def _shooting_summary(tr, scene) -> dict:
    """summary.json's "shooting": the transcription's size and its integrator's settings."""
    s = scene.solver
    return {
        "intervals": scene.ocp.intervals,
        "integrator": "cvodes (BDF), forward sensitivities",
        "rtol": s.rtol,
        "atol": s.atol,
        "max_steps": s.max_steps,
        "variables": tr.nw,
        "constraints": int(tr.nlp["g"].numel()),
        "hessian": scene.ocp.hessian,
    }


def _hub_refusals(scene) -> None:
    """What the torque-driven hub route does not do yet: one line each (exit 2)."""
    o, m = scene.ocp, scene.motion
    refused = (
        ("ocp.transcription", o.transcription != "cvodes-shooting", '"cvodes-shooting"'),
        ("ocp.objective", o.objective != "effort", '"effort"'),
        ("motion.U_init", m.U_init != 0, "0 (rest to rest)"),
        ("hub.omega_init", scene.hub.omega_init != 0, "0 (rest to rest)"),
    )
    for key, bad, allowed in refused:
        if bad:
            raise SceneError(f"`{key}` with a torque-driven hub: `axbeam optimize` takes only {allowed} there")


def effort_scales(scene) -> tuple[float, float]:
    """(F_s, τ_s) of a hub's effort ∫(F/F_s)² + (τ/τ_s)² dt: the limits ocp.F_max, ocp.tau_max,
    or 1 N, 1 N m where a limit is absent."""
    o = scene.ocp
    return (o.F_max or 1.0, o.tau_max or 1.0)


def _rigid_hub(scene, fm, l0, l1, th0, th1):
    """The guess for a hub: both motions on the baseline's cycloid, ξ at the static deflection of
    (l, θ), F = m l'' and τ = J θ'' with J the rigid beam's inertia about the axis at the mean
    length (both pieces: the inside one lies on r_h − (l0 − l) … r_h, docs/model.md)."""
    T, b, r = scene.ocp.T, scene.beam, scene.hub.r_h
    m = _mass(scene)
    lm = 0.5 * (l0 + l1)
    tip = b.M_L if scene.effects.tip_mass else 0.0
    J = scene.hub.J_h + b.rho_A * ((r + lm) ** 3 - (r - b.l0 + lm) ** 3) / 3 + tip * (r + lm) ** 2
    n = fm.n
    cyc = lambda a, d, t: a + d * (t / T - np.sin(2 * np.pi * t / T) / (2 * np.pi))  # noqa: E731
    rate = lambda d, t: d / T * (1 - np.cos(2 * np.pi * t / T))  # noqa: E731
    acc = lambda d, t: d / T**2 * 2 * np.pi * np.sin(2 * np.pi * t / T)  # noqa: E731

    def state_at(t):
        x = fm.static_state(cyc(l0, l1 - l0, t), cyc(th0, th1 - th0, t))
        x[n + 1], x[2 * n + 3] = rate(l1 - l0, t), rate(th1 - th0, t)
        return x

    return state_at, lambda t: np.array([m * acc(l1 - l0, t), J * acc(th1 - th0, t)])


def _solve_hub(scene, fm, l0, l1, th0, th1, limits, progress):
    """The hub's [ocp] problem by multiple shooting through CVODES (cvodes_shooting.py with the
    controls (F, τ)): rest at (l0, θ0) to rest at (l1, θ1) in T, least ∫(F/F_s)² + (τ/τ_s)² dt.
    F and τ held per interval, or (ocp.F_rate_max, ocp.F_ends) both linear per interval, as the
    other routes' "linear" control; F_rate_max and F_ends act on F."""
    o, s = scene.ocp, scene.solver
    N, T = o.intervals, o.T
    linear = o.F_rate_max is not None or o.F_ends != "free"
    data, rows, deg = C.parametric_table(fm)
    control = "linear" if linear else "zoh"
    shape = S.Shape(fm.model.key, rows, deg, N, "effort", control, s.rtol, s.atol, s.max_steps, controls=2)
    F_s, tau_s = effort_scales(scene)
    t_build = time.perf_counter()
    tr = S.Transcription(fm, shape, weights=(1 / F_s**2, 1 / tau_s**2))
    x0, x1 = fm.static_state(l0, th0), fm.static_state(l1, th1)
    state_at, force_at = _rigid_hub(scene, fm, l0, l1, th0, th1)
    raw, most = force_at, np.array([o.F_max or np.inf, o.tau_max or np.inf])  # the limits given
    force_at = lambda t: np.clip(raw(t), -most, most)  # noqa: E731
    tn = np.linspace(0, T, N + 1)
    nodes, forces = np.array([state_at(t) for t in tn]).T, np.array([raw(t) for t in tn]).T
    n = fm.n
    sz, _ = C.scales(n, nodes[: 2 * n + 2], forces[0], T, False)
    # the slew bends the beam where the static guess may not (no gravity: ξ_s = 0): ξ scaled by
    # at least 1e-3 of the length, not C.scales's 1e-9 floor (measured: 1e6 scaled defects at the start)
    sz[1 : n + 1] = np.maximum(sz[1 : n + 1], 1e-3 * sz[0])
    sz[n + 2 :] = sz[1 : n + 1] * 2 * np.pi / T
    th_s = max(np.abs(nodes[2 * n + 2]).max(), 1e-3)
    om_s = max(np.abs(nodes[2 * n + 3]).max(), th_s / T)
    tr.set_scale(np.r_[sz, th_s, om_s], [F_s, tau_s])
    guess = {
        "max_abs_F": float(np.abs(forces[0]).max()),
        "max_abs_tau": float(np.abs(forces[1]).max()),
        "max_abs_U": float(np.abs(nodes[n + 1]).max()),
        "T": T,
    }
    ends = force_ends(scene, fm, x0, x1)
    lbx, ubx, lbg, ubg = tr.bounds(fm, x0, x1, limits, ends)
    cb = C.Progress(tr.nw, tr.nlp["g"].numel(), tr.nlp["p"].numel(), progress) if progress is not None else None
    solver = S.solver(tr, o.hessian, cb)
    build_s = time.perf_counter() - t_build
    w0 = tr.guess(state_at, force_at, T)
    sol, stats, wall = solve_nlp(solver, x0=w0, p=tr.parameters(data, T), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    X, F, _ = tr.layout(sol["x"])
    t_ctrl, ctrl = tr.control_table(F, T)
    return {
        "ok": bool(stats.get("success")),
        "status": stats.get("return_status", "unknown"),
        "iterations": int(stats.get("iter_count", -1)),
        "solve_s": wall,
        "build_s": build_s,
        "X": X,
        "F": F[0],
        "tau": F[1],
        "control_t": t_ctrl,
        "control_F": ctrl[0],
        "control_tau": ctrl[1],
        "interpolation": control,
        "ends": ends,
        "T": T,
        "objective": float(sol["f"]),
        "guess": guess,
        "shooting": _shooting_summary(tr, scene),
    }


def _which_limit(scene, fm, l0, l1, limits, steps) -> str:
    """The limit whose removal makes the problem solvable (each tried alone), for the message."""
    for name in ("F_max", "U_max", "tip_max", "F_rate_max"):
        if limits.get(name) is None or (name == "F_max" and scene.ocp.objective == "time"):
            continue
        fewer = {**limits, name: None}
        if scene.ocp.transcription == "cvodes-shooting":
            ok = _solve_shooting(scene, fm, l0, l1, fewer, None)["ok"]
        elif steps is None:
            ok = _solve_collocation(scene, fm, l0, l1, fewer, None)["ok"]
        else:
            ok = _solve(scene, fm, l0, l1, fewer, steps, None)["ok"]
        if ok:
            return name
    return ""


def resimulate(scene, kind: str, T: float, control: Path | None = None, l0=None, l1=None, interp="zoh"):
    """The optimum (F_table, zoh) or the baseline (motion.l) through the ordinary runtime."""
    from axbeam.runtime.integrate.simulate import simulate

    data = scene.to_dict()
    data.pop("ocp", None)
    rows = max(100, int(round(T / scene.time.dt_out)))
    data["time"] = {"t_end": T, "dt_out": T / rows}
    data["initial"] = {"static": True}
    if kind == "optimum":
        data["motion"] = {"axial": "force", "F_table": str(control), "F_interp": interp, "l_init": l0, "U_init": 0.0}
    else:
        data["motion"] = {"axial": "prescribed", "l": baseline_profile(l0, l1, T)}
    s = scene_from_dict(data, source=scene.source)
    return s, simulate(s)


ROBUSTNESS_ERROR = 0.1  # the ± relative error in EI and M_L of the robustness check (collocation)
ROBUSTNESS_EXTRA_MODES = 4  # the check's higher-n model: n + 4


def robustness(scene, control: Path, T: float, l0: float, l1: float, interp: str) -> dict:
    """The optimum's control re-run by axbeam.simulate on other plants than the one it was
    optimised for: n + 4 modes, and EI, M_L each ± ROBUSTNESS_ERROR. Per case: the residual
    vibration energy at T [J] (of that plant), l(T) − l_end [m], U(T) [m/s]."""
    b, e = scene.beam, ROBUSTNESS_ERROR
    stiff = "beam.E" if b.section is not None else "beam.EI"
    base = b.section.E if b.section is not None else b.EI
    cases = {f"n+{ROBUSTNESS_EXTRA_MODES}": {"modes.n": scene.modes.n + ROBUSTNESS_EXTRA_MODES}}
    for sign in (+1, -1):
        cases[f"EI{sign * e:+.0%}"] = {stiff: base * (1 + sign * e)}
        if scene.effects.tip_mass:
            cases[f"M_L{sign * e:+.0%}"] = {"beam.M_L": b.M_L * (1 + sign * e)}
    out = {}
    for name, change in cases.items():
        interrupt.check()
        plant = scene.replace(**change)
        _, res = resimulate(plant, "optimum", T, control, l0, l1, interp)
        fm = ForceModel(plant, (min(l0, l1) / 2, plant.beam.l0))
        out[name] = {
            "residual_vibration_energy_J": float(fm.vibration_energy()(end_state(res, -1))),
            "l_T_minus_l_end": float(res.l[-1] - l1),
            "U_T": float(res.U[-1]),
            "success": bool(res.success),
        }
    return {
        "error": e,
        "definition": f"the optimum's control.csv re-run by axbeam.simulate on n + {ROBUSTNESS_EXTRA_MODES} "
        f"modes and with EI (or E) and M_L each ±{e:.0%}; residual vibration at T of that plant",
        "cases": out,
    }


def end_state(res, k: int) -> np.ndarray:
    return np.r_[res.l[k], res.xi[k], res.U[k], res.xidot[k]]


def _rk4_steps(scene, l0, l1) -> int:
    """RK4 steps per interval of the rk4-shooting route (h·ω_max ≤ H_OMEGA), refused past MAX_RK4_STEPS."""
    o = scene.ocp
    w_max = omega_max(scene, min(l0, l1))
    total = o.T * w_max / H_OMEGA
    if not total <= MAX_RK4_STEPS:  # before any of the transcription is built
        raise SceneError(
            f"`ocp.T` = {o.T!r} s is too long for this beam: RK4 steps of {H_OMEGA} / omega_max "
            f"({H_OMEGA / w_max:.3g} s, omega_max = {w_max:.4g} rad/s at l = {min(l0, l1):.6g} m) over "
            f"T give ≈ {total:.3g} steps (`ocp.intervals` × steps per interval); the limit is "
            f"{MAX_RK4_STEPS}: shorten ocp.T, lower modes.n or use ocp.transcription = \"collocation\""
        )
    steps = max(1, int(math.ceil(o.T / o.intervals * w_max / H_OMEGA)))
    if o.intervals * steps > MAX_RK4_STEPS:
        raise SceneError(
            f"`ocp.intervals` = {o.intervals} with {steps} RK4 steps each (ocp.T = {o.T!r} s) gives "
            f"{o.intervals * steps} RK4 steps; the limit is {MAX_RK4_STEPS}: fewer intervals or a "
            f"shorter ocp.T"
        )
    return steps


def optimize(scene, out=None, progress=None, plots: bool = True) -> dict:
    """Solve the scene's [ocp] problem, check it through the runtime; write the outputs into
    `out` (if given). Returns the summary (a dict). Infeasible limits raise SceneError."""
    from axbeam.runtime.system.hub import check_supported

    check_supported(scene, "`axbeam optimize`", torque=True)
    o = scene.ocp
    if o is None:
        raise SceneError(f"{Path(scene.source).name} has no [ocp] table (keys ocp.l_end, ocp.T, ...: docs/scenes.md)")
    if out is not None:
        check_ocp_out(out, plots)  # before any work
    if scene.hub is not None and scene.effects.hub_rotation:
        return _optimize_hub(scene, out, progress, plots)
    l0, l1 = start_length(scene), o.l_end
    if abs(l1 - l0) < 1e-9 * scene.beam.l0:
        raise SceneError(f"`ocp.l_end` = {l1!r} m is the start length l(0): there is nothing to move")
    nx = 2 * scene.modes.n + 2
    if o.intervals < nx:
        raise SceneError(
            f"`ocp.intervals` = {o.intervals} is too few: F on each interval must steer a state of "
            f"2 n + 2 = {nx} numbers to rest, which needs at least 2 n + 2 = {nx} intervals"
        )
    fm = ForceModel(scene, (min(l0, l1) / 2, scene.beam.l0))
    _necessary(scene, fm, l0, l1)
    limits = {"F_max": o.F_max, "U_max": o.U_max, "tip_max": o.tip_max}
    if o.transcription == "collocation":
        limits["F_rate_max"] = o.F_rate_max
        r = _solve_collocation(scene, fm, l0, l1, limits, progress)
        steps = None
    elif o.transcription == "cvodes-shooting":
        limits["F_rate_max"] = o.F_rate_max
        r = _solve_shooting(scene, fm, l0, l1, limits, progress)
        steps = None
    else:
        steps = _rk4_steps(scene, l0, l1)
        r = _solve(scene, fm, l0, l1, limits, steps, progress)
        N = o.intervals
        r["control_t"], r["control_F"] = np.linspace(0, r["T"], N + 1), np.r_[r["F"], r["F"][-1]]
        r["interpolation"] = "zoh"
    if not r["ok"]:
        culprit = (
            _which_limit(scene, fm, l0, l1, limits, steps)
            if r["status"] in ("Infeasible_Problem_Detected", "Restoration_Failed", "Local_Infeasibility")
            else ""
        )
        if culprit:
            what = f"`ocp.{culprit}` = {limits[culprit]!r} cannot be met (without it the problem solves)"
        elif all(v is None for v in limits.values()):  # nothing to blame: say what to change
            what = (
                "no limits are set, so the transcription found no motion to rest at ocp.l_end: "
                "try more ocp.intervals or ocp.elements, a longer ocp.T, or ocp.transcription"
            )
        else:
            what = "no solution within the limits together"
        raise SceneError(
            f"{scene.name}: optimize failed ({r['status']} after {r['iterations']} IPOPT iterations): {what}"
        )
    T = r["T"]
    N = o.intervals
    with tempfile.TemporaryDirectory(prefix="axbeam-ocp-") as tmp:
        control = Path(tmp) / "control.csv"
        np.savetxt(
            control, np.c_[r["control_t"], r["control_F"]], delimiter=",", header="t,F", comments="", fmt="%.17g"
        )
        s_opt, opt = resimulate(scene, "optimum", T, control, l0, l1, r["interpolation"])
        s_base, base = resimulate(scene, "baseline", T, None, l0, l1)
        if not (opt.success and base.success):
            bad = opt if not opt.success else base
            raise SceneError(f"{scene.name}: the re-simulation failed: {bad.message}")
        robust = robustness(scene, control, T, l0, l1, r["interpolation"]) if steps is None else None
        e_vib = fm.vibration_energy()
        res_opt, res_base = float(e_vib(end_state(opt, -1))), float(e_vib(end_state(base, -1)))
        info = {
            "status": r["status"],
            "iterations": r["iterations"],
            "solve_time_s": r["solve_s"],
            "objective": o.objective,
            "objective_value": r["objective"],
            "T": T,
            "l_start": l0,
            "l_end": l1,
            "intervals": N,
            "transcription": o.transcription,
            **({"rk4_steps_per_interval": steps} if steps is not None else {}),
            **({k: r[k] for k in ("mesh", "shooting") if k in r}),
            "control": {
                "file": "control.csv",
                "interpolation": r["interpolation"],
                "meaning": "F_k holds on [t_k, t_k+1); the last row repeats the last F"
                if r["interpolation"] == "zoh"
                else "F linear between the rows (continuous)",
            },
            "path_limits": (
                "at every node and at the end of every RK4 step inside the intervals "
                f"({steps} check points per interval)"
                if steps is not None
                else "at every node and every collocation point"
                if "mesh" in r
                else "at the interval nodes only (not between them: the re-simulation's max_abs_U and "
                "max_abs_tip say what happens there)"
            ),
            **({"build_time_s": r["build_s"]} if "build_s" in r else {}),
            "limits": limits,
            "initial_guess": {
                "profile": "baseline rigid-body profile, xi at the static deflection of l, F = m l''",
                **r["guess"],
            },
            "residual_vibration_energy_J": {
                "optimum": res_opt,
                "baseline": res_base,
                "ratio_baseline_over_optimum": res_base / abs(res_opt) if res_opt else math.inf,
                "definition": "E_vib at T from the re-simulation by axbeam.simulate (optimum: motion.F_table "
                "= control.csv; baseline: motion.l = the rigid-body profile), both from "
                "static equilibrium: ½ξ̇ᵀMξ̇ + ½(ξ − ξ_s(l))ᵀK(ξ − ξ_s(l))",
            },
            "baseline": {"motion.l": baseline_profile(l0, l1, T), "max_abs_F": float(np.abs(base.F).max())},
            "resimulation": {
                "l_T_minus_l_end": float(opt.l[-1] - l1),
                "U_T": float(opt.U[-1]),
                "max_abs_F": float(np.abs(opt.F).max()),
                "max_abs_U": float(np.abs(opt.U).max()),
                "max_abs_tip": float(np.abs(opt.tip).max()),
                "method": opt.method,
                "transcription_l_T_minus_l_end": float(r["X"][0, -1] - l1),
            },
            **({"robustness": robust} if robust is not None else {}),
            "energy_balance_error": opt.energy_error,
            "scene": scene.to_dict(),
            "model": {"key": fm.model.key},
        }
        if out is not None:
            _write(out, info, control, opt, base, plots)
    return info


def _resimulate_hub(scene, kind: str, control=None, l0=None, l1=None, th0=None, th1=None, interp="zoh"):
    """The hub's optimum (control.csv's t,F,tau as motion.F_table and hub.torque_table, read as interp) or
    baseline (l and θ on the rigid cycloid, prescribed) through axbeam.simulate at the scene's
    tolerances, from rest in static equilibrium."""
    from axbeam.runtime.integrate.simulate import simulate

    T = scene.ocp.T
    data = scene.to_dict()
    data.pop("ocp", None)
    rows = max(100, int(round(T / scene.time.dt_out)))
    data["time"] = {"t_end": T, "dt_out": T / rows}
    data["initial"] = {"static": True}
    hub = {"r_h": scene.hub.r_h, "J_h": scene.hub.J_h}
    if kind == "optimum":
        data["motion"] = {"axial": "force", "F_table": str(control), "F_interp": interp, "l_init": l0}
        data["hub"] = {**hub, "motion": "torque", "torque_table": str(control), "torque_interp": interp}
        data["hub"]["theta_init"] = th0
    else:
        data["motion"] = {"axial": "prescribed", "l": baseline_profile(l0, l1, T)}
        data["hub"] = {**hub, "motion": "prescribed", "theta": baseline_profile(th0, th1, T)}
    s = scene_from_dict(data, source=scene.source)
    return s, simulate(s)


def _optimize_hub(scene, out, progress, plots) -> dict:
    """`optimize` for a torque-driven hub with a force-driven length: decision F(t), τ(t) (zoh),
    rest at (l(0), θ(0)) to rest at (ocp.l_end, ocp.theta_end), least ∫(F/F_s)² + (τ/τ_s)² dt."""
    o = scene.ocp
    _hub_refusals(scene)
    l0, l1 = float(scene.motion.l_init), o.l_end
    th0 = float(scene.hub.theta_init)
    th1 = th0 if o.theta_end is None else float(o.theta_end)
    if abs(l1 - l0) < 1e-9 * scene.beam.l0 and abs(th1 - th0) < 1e-12:
        raise SceneError(
            f"`ocp.l_end` = {l1!r} m and `ocp.theta_end` = {th1!r} rad are the start: there is nothing to move"
        )
    nx = 2 * scene.modes.n + 4
    if o.intervals < nx // 2:
        raise SceneError(
            f"`ocp.intervals` = {o.intervals} is too few: F and τ on each interval must steer a state of "
            f"2 n + 4 = {nx} numbers to rest, which needs at least n + 2 = {nx // 2} intervals"
        )
    fm = HubModel(scene, (min(l0, l1) / 2, scene.beam.l0))
    limits = {
        "F_max": o.F_max,
        "U_max": o.U_max,
        "tau_max": o.tau_max,
        "tip_max": o.tip_max,
        "F_rate_max": o.F_rate_max,
    }
    r = _solve_hub(scene, fm, l0, l1, th0, th1, limits, progress)
    if not r["ok"]:
        raise SceneError(
            f"{scene.name}: optimize failed ({r['status']} after {r['iterations']} IPOPT iterations): "
            "no solution within the limits together (try a longer ocp.T, more ocp.intervals or wider "
            "ocp.F_max, ocp.tau_max, ocp.U_max)"
        )
    with tempfile.TemporaryDirectory(prefix="axbeam-ocp-") as tmp:
        control = Path(tmp) / "control.csv"  # the re-simulation's drive and the file written
        table = np.c_[r["control_t"], r["control_F"], r["control_tau"]]
        np.savetxt(control, table, delimiter=",", header="t,F,tau", comments="", fmt="%.17g")
        _, opt = _resimulate_hub(scene, "optimum", control, l0, l1, th0, th1, r["interpolation"])
        _, base = _resimulate_hub(scene, "baseline", None, l0, l1, th0, th1)
        if not (opt.success and base.success):
            bad = opt if not opt.success else base
            raise SceneError(f"{scene.name}: the re-simulation failed: {bad.message}")
        info = _hub_summary(scene, fm, r, limits, opt, base, (l0, l1, th0, th1))
        if out is not None:
            _write(out, info, control, opt, base, plots)
    return info


def _hub_summary(scene, fm, r, limits, opt, base, ends) -> dict:
    """summary.json of the hub's optimum: the solve, the limits and the re-simulations' checks."""
    o, T = scene.ocp, scene.ocp.T
    l0, l1, th0, th1 = ends
    hub_state = lambda res: np.r_[end_state(res, -1), res.theta[-1], res.omega[-1]]  # noqa: E731
    res_opt, res_base = fm.vibration_energy_at(hub_state(opt)), fm.vibration_energy_at(hub_state(base))
    F_s, tau_s = effort_scales(scene)
    info = {
        "status": r["status"],
        "iterations": r["iterations"],
        "solve_time_s": r["solve_s"],
        "build_time_s": r["build_s"],
        "objective": o.objective,
        "objective_value": r["objective"],
        "effort_definition": f"∫ (F/F_s)² + (τ/τ_s)² dt, F_s = {F_s!r} N, τ_s = {tau_s!r} N m "
        "(ocp.F_max, ocp.tau_max; 1 where absent)",
        "T": T,
        "l_start": l0,
        "l_end": l1,
        "theta_start": th0,
        "theta_end": th1,
        "intervals": o.intervals,
        "transcription": o.transcription,
        "shooting": r["shooting"],
        "control": {
            "file": "control.csv",
            "interpolation": r["interpolation"],
            "meaning": "F_k, tau_k hold on [t_k, t_k+1); the last row repeats the last values"
            if r["interpolation"] == "zoh"
            else "F and tau linear between the rows (continuous); F_rate_max and F_ends act on F",
            **({"F_ends": list(r["ends"])} if r["ends"] is not None else {}),
        },
        "path_limits": "at the interval nodes only (|U|, |tip| in the turning frame; |F|, |τ| at the nodes "
        "and, zoh or linear, so between them)",
        "limits": limits,
        "initial_guess": {
            "profile": "l and θ on the baseline cycloid, xi at the static deflection of (l, θ), F = m l'', τ = J θ''",
            **r["guess"],
        },
        "residual_vibration_energy_J": {
            "optimum": res_opt,
            "baseline": res_base,
            "ratio_baseline_over_optimum": res_base / abs(res_opt) if res_opt else math.inf,
            "definition": "E_vib at T from the re-simulation by axbeam.simulate (optimum: motion.F_table and "
            "hub.torque_table = control.csv, zoh; baseline: l and θ prescribed on the rigid cycloid), both from "
            "static equilibrium: E(l, ξ, 0, ξ̇, θ, 0) − E(l, ξ_s(l, θ), 0, 0, θ, 0)",
        },
        "baseline": {
            "motion.l": baseline_profile(l0, l1, T),
            "hub.theta": baseline_profile(th0, th1, T),
            "max_abs_F": float(np.abs(base.F).max()),
            "max_abs_tau": float(np.abs(base.tau).max()),
        },
        "resimulation": {
            "l_T_minus_l_end": float(opt.l[-1] - l1),
            "theta_T_minus_theta_end": float(opt.theta[-1] - th1),
            "U_T": float(opt.U[-1]),
            "omega_T": float(opt.omega[-1]),
            "max_abs_F": float(np.abs(opt.F).max()),
            "max_abs_tau": float(np.abs(opt.tau).max()),
            "max_abs_U": float(np.abs(opt.U).max()),
            "max_abs_tip": float(np.abs(opt.tip).max()),
            "method": opt.method,
            "transcription_l_T_minus_l_end": float(r["X"][0, -1] - l1),
        },
        "energy_balance_error": opt.energy_error,
        "scene": scene.to_dict(),
        "model": {"key": fm.model.key},
    }
    return info


def _earlier(out: Path) -> list[Path]:
    """An earlier `axbeam optimize` run's files in out (its summary.json lists them; regular files
    among OCP_FILES only)."""
    return OCP.earlier(out)


def _writes(plots: bool) -> tuple[str, ...]:
    return tuple(n for n in OCP_FILES if plots or n != "optimize.png")


def check_ocp_out(out_dir, plots: bool = True) -> Path:
    """check_out's rules, for this command's file names (outputs.OutputFolder.check)."""
    return OCP.check(out_dir, _writes(plots))


def _write(out, info, control, opt, base, plots):
    from axbeam.runtime.outputs.files import write_csv

    with OCP.staging(out, _writes(plots)) as tmp:
        (tmp / "control.csv").write_bytes(control.read_bytes())
        write_csv(opt, tmp / "trajectory.csv")
        write_csv(base, tmp / "baseline.csv")
        if plots:
            _plot(info, opt, base, tmp / "optimize.png")
        info.update(OCP.write_record(tmp, info))


def _plot(info, opt, base, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    hub = opt.theta is not None  # a θ/τ panel: the hub's torque, its angle on the right axis
    zoh = info["control"]["interpolation"] == "zoh"
    drawn = lambda a, t, y, label: a.step(t, y, where="post", label=label) if zoh else a.plot(t, y, label=label)  # noqa: E731
    fig, ax = plt.subplots(4 if hub else 3, 1, figsize=(7, 9.5 if hub else 7.5), sharex=True)
    if hub:
        drawn(ax[3], opt.t, opt.tau, f"τ optimum ({info['control']['interpolation']})")
        ax[3].plot(base.t, base.tau, "--", label="τ baseline")
        ax[3].set_ylabel("τ [N m]")
        right = ax[3].twinx()
        right.plot(opt.t, opt.theta, color="C2", label="θ optimum")
        right.plot(base.t, base.theta, ":", color="C3", label="θ baseline")
        right.set_ylabel("θ [rad]")
        right.legend(fontsize="small", loc="lower center")
        ax[3].legend(fontsize="small", loc="upper center")
    drawn(ax[0], opt.t, opt.F, f"optimum ({info['control']['interpolation']})")
    ax[0].plot(base.t, base.F, "--", label="baseline (rigid profile)")
    ax[0].set_ylabel("F [N]")
    ax[1].plot(opt.t, opt.l, label="optimum")
    ax[1].plot(base.t, base.l, "--", label="baseline")
    ax[1].set_ylabel("l [m]")
    ax[2].plot(opt.t, 1e3 * opt.tip, label="optimum")
    ax[2].plot(base.t, 1e3 * base.tip, "--", label="baseline")
    ax[2].set_ylabel("tip [mm]")
    ax[-1].set_xlabel("t [s]")
    r = info["residual_vibration_energy_J"]
    ax[0].set_title(
        f"{info['objective']}: residual vibration {r['optimum']:.2e} J (baseline {r['baseline']:.2e} J)",
        fontsize="medium",
    )
    for a in ax[:3]:
        a.grid(alpha=0.3)
        a.legend(fontsize="small")
    ax[-1].grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
