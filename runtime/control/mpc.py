"""Receding-horizon control of a deployment (`axbeam mpc SCENE`): the scene's [ocp] problem
re-solved from the measured state of a plant that is not the controller's model.

Controller: the [ocp] problem by direct collocation (runtime/control/collocation.py) on the
scene's model, built and compiled once; every `mpc.steps`-th of ocp.T it is solved again from the
measured state to rest at ocp.l_end at the fixed end time T (a shrinking horizon: the same N
intervals over the time left, so the NLP's shape, and its compiled library, stay the same; the
time left is an NLP parameter), warm-started from the last solution, and the plan's first step is
applied. With a continuous force (ocp.F_rate_max or ocp.F_ends ≠ free) each plan starts from the
force applied at that moment.
Plant: the scene's model at modes.n + mpc.plant_extra_modes with EI (or E) × (1 + mpc.EI_error)
and M_L × (1 + mpc.M_L_error), integrated by CVODES (the scene's tolerances) under the applied
force; what the controller measures is the plant's state carried into its own basis by the
mass-matrix projection (runtime/system/projection.py), the way initial.xi_basis carries a start.
mpc.measure = "vibration" (default) carries the plant's deflection about its own static sag (a sag
calibrated on the real boom) onto the model's sag; "deflection" carries the whole deflection, and
then the controller's rest at T, its model's sag, is not the plant's: the plant is left vibrating
by the sag's error (measured on the paper beam at EI +5 %: 2e-4 J, against 2.8e-10 J with the sag
calibrated and the errors off).
The closed loop written (trajectory.csv) is the plant re-run by axbeam.simulate under the force it
received (motion.F_table), so every column of `axbeam run` is there.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from axbeam import interrupt
from axbeam.errors import SceneError
from axbeam.models import scene_basis
from axbeam.runtime.control import collocation as C
from axbeam.runtime.control.ocp import ForceModel
from axbeam.runtime.control.optimize import (
    DEGREE,
    end_state,
    force_ends,
    resimulate,
    rigid_guess,
    solve_nlp,
    start_length,
)
from axbeam.runtime.integrate.backends import Tolerances, cvodes_integrator
from axbeam.runtime.outputs.files import OutputFolder
from axbeam.runtime.system.projection import carry_state

__all__ = ["mpc", "plant_scene", "check_problem", "check_mpc_out", "MPC"]

# the output-folder rule (runtime/outputs/files.py): summary.json is the record of what it wrote
MPC = OutputFolder("mpc", "summary.json", ("trajectory.csv", "summary.json", "mpc.png"))


def _writes(plots: bool) -> tuple[str, ...]:
    return tuple(f for f in MPC.files if plots or f != "mpc.png")


def check_mpc_out(out_dir, plots: bool = True):
    """Refuse an output folder before any work (the rule of every command that writes)."""
    return MPC.check(out_dir, _writes(plots))


def plant_scene(scene):
    """The plant: the scene at modes.n + plant_extra_modes, EI (or E) and M_L off by their errors."""
    m, b = scene.mpc, scene.beam
    change = {"modes.n": scene.modes.n + m.plant_extra_modes}
    if m.EI_error:
        key, value = ("beam.E", b.section.E) if b.section is not None else ("beam.EI", b.EI)
        change[key] = value * (1 + m.EI_error)
    if m.M_L_error and b.M_L:
        change["beam.M_L"] = b.M_L * (1 + m.M_L_error)
    return scene.replace(**change)


def _plant_step(fm: ForceModel, tol: Tolerances) -> ca.Function:
    """x(t + h) from x(t) under F linear from F_a to F_b over the step: an integrator in the step's
    own time s ∈ [0, 1] (p = F_a, F_b, h), so one integrator serves every step."""
    x, s, p = ca.MX.sym("x", fm.nx), ca.MX.sym("s"), ca.MX.sym("p", 3)
    F = p[0] + (p[1] - p[0]) * s
    ode = p[2] * fm.dynamics()(x, F)
    return cvodes_integrator("plant", {"x": x, "t": s, "p": p, "ode": ode}, 0.0, [1.0], tol)


# IPOPT from a warm start: the shifted last plan is close to the new optimum, so start the barrier
# small and keep the last multipliers (with the old plan's vector as is and the default barrier the
# paper beam's re-solves took 7.2 s on average, with these 0.46 s; the first solve, from the rigid
# guess, takes the same options: 9-12 iterations there)
WARM_START = {
    "warm_start_init_point": "yes",
    "mu_init": 1e-5,
    "warm_start_bound_push": 1e-9,
    "warm_start_mult_bound_push": 1e-9,
    "max_iter": 300,
}


class _Controller:
    """The collocation NLP of the scene's [ocp] problem, built once: plan(x, t_now, F_start)."""

    def __init__(self, scene, fm, l0, l1, limits):
        o = scene.ocp
        self.scene, self.fm, self.limits, self.l1 = scene, fm, limits, l1
        self.linear = o.F_rate_max is not None or o.F_ends != "free"
        N = o.intervals
        m = o.elements or C.elements_per_interval(scene, l0, l1, o.T, N, DEGREE)
        self.data, rows, deg = C.parametric_table(fm)
        shape = C.Shape(fm.model.key, rows, deg, N, m, DEGREE, o.objective, "linear" if self.linear else "zoh")
        self.tr = C.Transcription(fm, shape)
        self.x1 = fm.static_state(l1)
        self.ends = force_ends(scene, fm, fm.static_state(l0), self.x1)
        T_guess, state_at, force_at, _ = rigid_guess(
            scene, fm, l0, l1, limits, self.ends, self.tr, self.tr.elements, self.linear
        )
        self.warm = self.tr.guess(state_at, force_at, T_guess)
        self.solver = C.solver(self.tr, o.hessian, ipopt=WARM_START)
        self.last = None  # (t, T_left, z, u, Z) of the last good plan
        self.duals = None  # its multipliers (lam_x, lam_g)

    def plan(self, x, t_now: float, F_start: float | None):
        """(t, F, stats, wall): the plan from state x at t_now to rest at T (t from t_now), started
        from the last plan shifted in time (the same move, seen from later)."""
        tr, T_left = self.tr, self.scene.ocp.T - t_now
        ends = None
        if self.linear:
            ends = (F_start, self.ends[1] if self.ends is not None else None)
        lbx, ubx, lbg, ubg = tr.bounds(self.fm, x, self.x1, self.limits, ends)
        warm = self.warm if self.last is None else tr.guess(*self._shifted(t_now), T_left)
        duals = {} if self.duals is None else {"lam_x0": self.duals[0], "lam_g0": self.duals[1]}
        sol, stats, wall = solve_nlp(
            self.solver, x0=warm, p=tr.parameters(self.data, T_left), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, **duals
        )
        z, u, Z, _ = tr.layout(sol["x"])
        if stats.get("success"):
            self.last = (t_now, T_left, z, u, Z)
            self.duals = (sol["lam_x"], sol["lam_g"])
        t, F = tr.control_table(u, z, T_left)
        return np.asarray(t, float), np.asarray(F, float), stats, wall

    def _shifted(self, t_now: float):
        """state_at(t), force_at(t) of the last plan, t counted from t_now (linear in between its
        nodes and collocation points)."""
        tr, (t_then, T_then, z, u, Z) = self.tr, self.last
        t = np.r_[tr.node_times(T_then), tr.times(T_then).T.ravel()] + t_then
        values = np.c_[z, Z.transpose(0, 2, 1).reshape(z.shape[0], -1)]
        order = np.argsort(t)
        t, values = t[order], values[:, order]
        nx = tr.nx
        state_at = lambda s: np.array([np.interp(t_now + s, t, row) for row in values[:nx]])  # noqa: E731
        if self.linear:
            force_at = lambda s: float(np.interp(t_now + s, t, values[nx]))  # noqa: E731
        else:
            t_ctrl = t_then + np.arange(len(u)) * T_then / len(u)
            force_at = lambda s: float(u[np.clip(np.searchsorted(t_ctrl, t_now + s, "right") - 1, 0, len(u) - 1)])  # noqa: E731
        return state_at, force_at


def _force_on(t_plan, F_plan, linear: bool, a: float, b: float):
    """(times, F): the plan's break points in [a, b] and its force there (linear: the values to
    join; zoh: the value held from each)."""
    inner = t_plan[(t_plan > a + 1e-12 * (b - a)) & (t_plan < b - 1e-12 * (b - a))]
    ts = np.r_[a, inner, b]
    if linear:
        return ts, np.interp(ts, t_plan, F_plan)
    k = np.clip(np.searchsorted(t_plan, ts, side="right") - 1, 0, len(F_plan) - 1)
    return ts, F_plan[k]


def check_problem(scene) -> None:
    """What the loop cannot take, refused in one line before any work."""
    o = scene.ocp
    if o is None:
        raise SceneError(f"{Path(scene.source).name} has no [ocp] table: `axbeam mpc` re-solves it (docs/scenes.md)")
    if scene.hub is not None and scene.effects.hub_rotation:
        raise SceneError("`axbeam mpc` with a rotating hub ([hub]) is not supported yet: remove [hub]")
    if o.objective == "time":
        raise SceneError('`axbeam mpc` needs a fixed end time: ocp.objective = "effort" or "vibration" (not "time")')


def mpc(scene, out=None, progress=None, plots: bool = True) -> dict:
    """Run the closed loop; write trajectory.csv, summary.json (and mpc.png) into `out` if given.
    Returns the summary."""
    check_problem(scene)
    o = scene.ocp
    if out is not None:
        check_mpc_out(out, plots)
    l0, l1, T = start_length(scene), o.l_end, o.T
    steps = scene.mpc.steps or o.intervals
    plant = plant_scene(scene)
    lengths = (min(l0, l1) / 2, scene.beam.l0)
    fm, fm_plant = ForceModel(scene, lengths), ForceModel(plant, lengths)
    limits = {"F_max": o.F_max, "U_max": o.U_max, "tip_max": o.tip_max, "F_rate_max": o.F_rate_max}
    t_build = time.perf_counter()
    ctrl = _Controller(scene, fm, l0, l1, limits)
    build_s = time.perf_counter() - t_build
    step = _plant_step(fm_plant, Tolerances.of(scene))
    basis, basis_plant, n, n_p = scene_basis(scene), scene_basis(plant), fm.n, fm_plant.n

    relative = scene.mpc.measure == "vibration"

    def measured(xp):
        l, U = float(xp[0]), float(xp[n_p + 1])
        xi_p = xp[1 : n_p + 1] - (fm_plant.static_state(l)[1 : n_p + 1] if relative else 0.0)
        xi, xid = carry_state(scene, basis, basis_plant, l, U, xi_p, xp[n_p + 2 :])
        if relative:  # the plant's vibration about its own sag, on the model's sag
            xi = xi + fm.static_state(l)[1 : n + 1]
        return np.r_[l, xi, U, xid]

    x = fm_plant.static_state(l0)
    dt = T / steps
    applied_t, applied_F = [0.0], []  # break points of the force the plant received, (F_a, F_b) on each piece
    solves, F_now, last = [], None, None
    for k in range(steps):
        interrupt.check()
        t0 = k * dt
        t_plan, F_plan, stats, wall = ctrl.plan(measured(x), t0, F_now)
        status = stats.get("return_status", "unknown")
        solves.append({"t": t0, "s": wall, "iterations": int(stats.get("iter_count", -1)), "status": status})
        if stats.get("success"):
            last = (t0 + t_plan, F_plan)  # in the loop's time
        elif last is None:
            raise SceneError(f"{scene.name}: the first plan failed ({status}): run `axbeam optimize` on it first")
        ts, F_at = _force_on(last[0] - t0, last[1], ctrl.linear, 0.0, dt)
        for a, b, Fa, Fb in zip(ts[:-1], ts[1:], F_at[:-1], F_at[1:] if ctrl.linear else F_at[:-1]):
            x = np.asarray(step(x0=x, p=[Fa, Fb, b - a])["xf"]).ravel()
            applied_t.append(t0 + b)
            applied_F.append((Fa, Fb))
        F_now = float(F_at[-1]) if ctrl.linear else None
        if progress is not None:
            progress(k + 1, steps)
    with tempfile.TemporaryDirectory(prefix="axbeam-mpc-") as tmp:
        table = Path(tmp) / "closed_loop_F.csv"
        if ctrl.linear:  # F continuous: the break points and their values
            rows = np.c_[applied_t, [applied_F[0][0]] + [f[1] for f in applied_F]]
            interp = "linear"
        else:
            rows = np.c_[applied_t, [f[0] for f in applied_F] + [applied_F[-1][0]]]
            interp = "zoh"
        np.savetxt(table, rows, delimiter=",", header="t,F", comments="", fmt="%.17g")
        _, res = resimulate(plant, "optimum", T, table, l0, l1, interp)
    if not res.success:
        raise SceneError(f"{scene.name}: the closed loop's re-run failed: {res.message}")
    times = np.array([s["s"] for s in solves])
    e_vib = fm_plant.vibration_energy()
    info = {
        "solve_time_s": {"mean": float(times.mean()), "max": float(times.max()), "first": float(times[0])},
        "warm_solve_time_s": {"mean": float(times[1:].mean()), "max": float(times[1:].max())} if steps > 1 else None,
        "build_time_s": build_s,
        "steps": steps,
        "failed_solves": sum(1 for s in solves if s["status"] not in ("Solve_Succeeded", "Solved_To_Acceptable_Level")),
        "solves": solves,
        "plant": {"modes.n": plant.modes.n, "EI_error": scene.mpc.EI_error, "M_L_error": scene.mpc.M_L_error},
        "l_T_minus_l_end": float(res.l[-1] - l1),
        "U_T": float(res.U[-1]),
        "loop_l_T_minus_l_end": float(x[0] - l1),
        "residual_vibration_energy_J": float(e_vib(end_state(res, -1))),
        "max_abs_F": float(np.abs(res.F).max()),
        "energy_balance_error": res.energy_error,
        "control": {"interpolation": interp, "meaning": "the force the plant received, re-run by axbeam.simulate"},
        "scene": scene.to_dict(),
    }
    if out is not None:
        from axbeam.runtime.outputs.files import write_csv

        with MPC.staging(out, _writes(plots)) as tmp:
            write_csv(res, tmp / "trajectory.csv")
            if plots:
                _plot(res, times, [s["t"] for s in solves], tmp / "mpc.png")
            info.update(MPC.write_record(tmp, info))
    return info


def _plot(res, times, at, path):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    ax[0].plot(res.t, res.l)
    ax[0].set_ylabel("l [m]")
    ax[1].plot(res.t, res.F)
    ax[1].set_ylabel("F [N]")
    ax[2].plot(res.t, res.tip * 1e3)
    ax[2].set_ylabel("tip [mm]")
    ax[2].set_xlabel("t [s]")
    twin = ax[1].twinx()
    twin.plot(at, np.asarray(times) * 1e3, "k.", ms=3)
    twin.set_ylabel("solve [ms]")
    fig.suptitle("axbeam mpc: the closed loop on the plant")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
