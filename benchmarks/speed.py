"""Speed of a paper run (issue 4, Report: Speed), and what accuracy costs.

1. `paper-retraction`, n = 4, rtol 1e-8, atol 1e-10, model cached: the Problem (model,
   coefficient table, compiled C) is built first and only the integration is timed
   (min of 5 repeats) for cvodes-adams, cvodes-bdf, dop853, lsoda; against a baseline
   in the same run: scipy solve_ivp (LSODA) driving a sympy-lambdify right-hand side of
   the same equations (axbeam.derive.lagrangian.derive, coefficients from the same
   table), timed once. Goal of the issue: >= 50x faster, < 20 ms.
2. Accuracy cost: rtol 1e-4 ... 1e-12 for cvodes-adams and dop853, tip error against
   an rtol = 1e-13 run, wall time.

Writes out/speed.json, out/speed.png, out/accuracy_cost.png (or --out DIR).

    python benchmarks/speed.py [--out DIR] [--repeat 5]
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import axbeam  # noqa: E402
from axbeam.runtime.simulate import Problem, simulate  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SCENE = ROOT / "scenes" / "paper-retraction.toml"
METHODS = ("cvodes-adams", "cvodes-bdf", "dop853", "lsoda")
SETTINGS = ["modes.n=4", "solver.rtol=1e-8", "solver.atol=1e-10"]


def timed_runs(problem, method, repeat):
    best, r = np.inf, None
    for _ in range(repeat):
        r = simulate(problem.scene, method=method, problem=problem)
        if not r.success:
            raise RuntimeError(f"{method}: {r.message}")
        best = min(best, r.stats["integration_s"])
    return best, r


def baseline(problem):
    """solve_ivp(LSODA) over a Python RHS: lambdified sympy M, h, k; l, U, U' prescribed."""
    import sympy as sp
    from scipy.integrate import solve_ivp
    from axbeam.derive.lagrangian import derive

    scene = problem.scene
    spec = problem.model.manifest["spec"]
    t0 = time.perf_counter()
    d = derive(spec["n"], spec["basis"], spec["l_dependent"], spec["effects"])
    derive_s = time.perf_counter() - t0
    order = [[int(c.args[0]), int(c.args[1])] for c in d.coefficients]
    if order != problem.model.manifest["coefficients"]:
        raise RuntimeError("derivation's coefficient order differs from the compiled model's manifest")
    csyms = sp.symbols(f"c0:{len(d.coefficients)}")
    sub = dict(zip(d.coefficients, csyms))
    n = d.n
    q, qd = list(d.q), list(d.qd)
    values = {"rho_A": scene.beam.rho_A, "EI": scene.beam.EI, "l0": scene.beam.l0, "M_L": scene.beam.M_L,
              "J_L": scene.beam.J_L, "g": scene.beam.g, "kv": scene.beam.kv}
    psub = {p: values[p.name] for p in d.params}
    t0 = time.perf_counter()
    args = (q, qd, csyms)
    M_f = sp.lambdify(args, d.M.xreplace(sub).xreplace(psub), "numpy")
    hk_f = sp.lambdify(args, (d.h + d.k).xreplace(sub).xreplace(psub), "numpy")
    tip_f = sp.lambdify(args, sp.Matrix([d.tip]).xreplace(sub).xreplace(psub), "numpy")
    lambdify_s = time.perf_counter() - t0
    table = problem.table
    lfun = lambda t: 2.5 - 0.5 * t        # noqa: E731  the scene's l(t)
    U, Udot = -0.5, 0.0
    calls = [0]

    def rhs(t, y):
        calls[0] += 1
        l = lfun(t)
        c = table(l)
        qv = [l, *y[:n]]
        qdv = [U, *y[n:2 * n]]
        M = np.asarray(M_f(qv, qdv, c), float)
        hk = np.asarray(hk_f(qv, qdv, c), float).ravel()
        # flexible rows: M_ff xi'' = -(h + k)_f - M_fr U'
        xdd = np.linalg.solve(M[1:, 1:], -hk[1:] - M[1:, 0] * Udot)
        return np.concatenate([y[n:2 * n], xdd])

    x0 = problem.initial_state()[: 2 * n]
    t_out = problem.t_out
    t0 = time.perf_counter()
    sol = solve_ivp(rhs, (0.0, t_out[-1]), x0, method="LSODA", t_eval=t_out,
                    rtol=scene.solver.rtol, atol=scene.solver.atol)
    wall = time.perf_counter() - t0
    if sol.status != 0:
        raise RuntimeError(f"baseline failed: {sol.message}")
    tip = np.array([float(np.asarray(tip_f([lfun(t), *y[:n]], [U, *y[n:]], table(lfun(t)))).ravel()[0])
                    for t, y in zip(sol.t, sol.y.T)])
    return {"integration_s": wall, "nfevals": calls[0], "derive_s": derive_s, "lambdify_s": lambdify_s,
            "tip": tip, "xi": sol.y[:n].T}


def accuracy_cost(out: Path, repeat: int):
    scene = axbeam.load_scene(SCENE, ["modes.n=4", "solver.rtol=1e-13", "solver.atol=1e-15"])
    pr = Problem(scene)
    ref = simulate(scene, method="dop853", problem=pr)
    scale = np.max(np.abs(ref.tip))
    rows = []
    for method in ("cvodes-adams", "dop853"):
        for rt in (1e-4, 1e-6, 1e-8, 1e-10, 1e-12):
            sc = scene.replace(**{"solver.rtol": rt, "solver.atol": rt * 1e-2})
            pr_m = Problem(sc, model=pr.model)
            best, r = timed_runs(pr_m, method, repeat if rt > 1e-11 else max(1, repeat // 2))
            err = float(np.max(np.abs(r.tip - ref.tip)) / scale)
            rows.append({"method": method, "rtol": rt, "atol": rt * 1e-2, "time_ms": best * 1e3,
                         "tip_error_rel": err, "nfevals": r.stats.get("nfevals")})
    print("\nAccuracy cost: paper-retraction n = 4, tip error vs a dop853 rtol=1e-13 run (relative to max|tip|)")
    print(f"{'method':14s} {'rtol':>7s} {'time ms':>9s} {'tip err':>10s} {'nfev':>8s}")
    for r in rows:
        print(f"{r['method']:14s} {r['rtol']:7.0e} {r['time_ms']:9.2f} {r['tip_error_rel']:10.2e} {r['nfevals']:8d}")
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for method, mk in (("cvodes-adams", "o-"), ("dop853", "s-")):
        sel = [r for r in rows if r["method"] == method]
        ax.loglog([r["time_ms"] for r in sel], [max(r["tip_error_rel"], 1e-16) for r in sel], mk, label=method)
        for r in sel:
            ax.annotate(f"{r['rtol']:.0e}", (r["time_ms"], max(r["tip_error_rel"], 1e-16)), fontsize=7,
                        xytext=(3, 3), textcoords="offset points")
    ax.set_xlabel("integration time (ms, min of repeats)")
    ax.set_ylabel("max |tip - tip_ref| / max|tip|")
    ax.set_title("paper-retraction, n = 4: accuracy vs time")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "accuracy_cost.png", dpi=120)
    plt.close(fig)
    return rows


def cvodes_breakdown(problem, repeat):
    """Where cvodes-adams spends its time: the compiled RHS and Jacobian, timed inside CasADi
    (a C++ loop over `map`, no Python per call), and the rest (SUNDIALS + CasADi's interface)."""
    import casadi as ca
    x0 = problem.initial_state()
    integ = ca.integrator("I", "cvodes", problem.dae_c, 0.0, problem.t_out[1:],
                          {"reltol": 1e-8, "abstol": 1e-10, "linear_multistep_method": "adams",
                           "max_num_steps": 100000})
    best = min(_time(lambda: integ(x0=x0)) for _ in range(repeat))
    st = integ.stats()
    N = 20000
    rhs = problem.dae_c.map(N, "serial")
    empty = np.zeros((0, N))
    rhs_us = min(_time(lambda: rhs(np.linspace(0, 4, N), np.tile(x0[:, None], (1, N)), empty, empty, empty))
                 for _ in range(3)) / N * 1e6
    jac = problem.dae_c.jacobian()
    jac_args = [np.full((1, 2000), 0.5), np.tile(x0[:, None], (1, 2000)), np.zeros((0, 2000)), np.zeros((0, 2000)),
                np.zeros((0, 2000)), np.zeros((x0.size, 2000))] + [np.zeros((0, 2000))] * 3
    jm = jac.map(2000, "serial")
    jac_us = min(_time(lambda: jm(*jac_args)) for _ in range(3)) / 2000 * 1e6
    rest_ms = best * 1e3 - (st["nfevals"] * rhs_us + st["nlinsetups"] * jac_us) / 1e3
    return {"total_ms": best * 1e3, "nsteps": st["nsteps"], "nfevals": st["nfevals"], "njac": st["nlinsetups"],
            "rhs_us": rhs_us, "jac_us": jac_us, "rhs_ms": st["nfevals"] * rhs_us / 1e3,
            "jac_ms": st["nlinsetups"] * jac_us / 1e3, "rest_ms": rest_ms, "rest_us_per_step": rest_ms * 1e3 / st["nsteps"],
            "rhs_operations": problem.ops}


def _time(fn):
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "out"))
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-accuracy", action="store_true")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)

    scene = axbeam.load_scene(SCENE, SETTINGS)
    t0 = time.perf_counter()
    pr = Problem(scene)
    build_s = time.perf_counter() - t0
    ours = {}
    for m in METHODS:
        best, r = timed_runs(pr, m, a.repeat)
        ours[m] = {"time_ms": best * 1e3, "nfevals": r.stats.get("nfevals"), "tip_end": float(r.tip[-1]),
                   "tip": r.tip, "energy_error": r.energy_error}
    base = baseline(pr)
    ref_tip = ours["cvodes-adams"]["tip"]
    scale = float(np.max(np.abs(ref_tip)))
    base_ms = base["integration_s"] * 1e3
    print(f"paper-retraction, n = 4, rtol 1e-8, atol 1e-10, t = 0..{pr.t_out[-1]:g} s, {pr.t_out.size} outputs; "
          f"Problem build {build_s:.2f} s (not timed below)")
    print(f"{'method':26s} {'time ms':>9s} {'speed-up':>9s} {'RHS calls':>10s} {'tip(4 s)':>14s} {'|dtip(4)|/max':>13s}")
    rows = []
    for m, v in ours.items():
        d = abs(v["tip_end"] - base["tip"][-1]) / scale
        rows.append({"method": m, "time_ms": v["time_ms"], "speedup": base_ms / v["time_ms"], "nfevals": v["nfevals"],
                     "tip_end": v["tip_end"], "tip_end_diff_vs_baseline_rel": d,
                     "tip_max_diff_vs_baseline_rel": float(np.max(np.abs(v["tip"] - base["tip"])) / scale),
                     "energy_error": v["energy_error"]})
        print(f"{m:26s} {v['time_ms']:9.2f} {base_ms / v['time_ms']:9.0f} {v['nfevals']:10d} {v['tip_end']:14.10f} {d:13.2e}")
    print(f"{'baseline lambdify+LSODA':26s} {base_ms:9.1f} {1:9.0f} {base['nfevals']:10d} {base['tip'][-1]:14.10f} {'-':>13s}")
    print(f"baseline setup (untimed): derive {base['derive_s']:.2f} s, lambdify {base['lambdify_s']:.2f} s; "
          f"max|tip_ours - tip_baseline| / max|tip| over the run (cvodes-adams): "
          f"{np.max(np.abs(ref_tip - base['tip'])) / scale:.2e}")
    best = min(rows, key=lambda r: r["time_ms"])
    print(f"fastest: {best['method']} {best['time_ms']:.2f} ms, {best['speedup']:.0f}x the baseline "
          f"(goal >= 50x and < 20 ms: {'met' if best['speedup'] >= 50 and best['time_ms'] < 20 else 'NOT met'})")

    bd = cvodes_breakdown(pr, a.repeat)
    print(f"cvodes-adams breakdown: {bd['total_ms']:.1f} ms = RHS {bd['rhs_ms']:.1f} ms ({bd['nfevals']} x "
          f"{bd['rhs_us']:.2f} us, {bd['rhs_operations']['rhs']} operations of which table "
          f"{bd['rhs_operations']['table']}) + Jacobians {bd['jac_ms']:.1f} ms ({bd['njac']} x {bd['jac_us']:.2f} us) "
          f"+ SUNDIALS/CasADi {bd['rest_ms']:.1f} ms ({bd['rest_us_per_step']:.2f} us per step, {bd['nsteps']} steps)")
    result = {"scene": "paper-retraction", "settings": SETTINGS, "repeat": a.repeat, "build_s": build_s,
              "cvodes_breakdown": bd, "ours": rows,
              "baseline": {"method": "solve_ivp LSODA + sympy.lambdify RHS", "time_ms": base_ms,
                           "nfevals": base["nfevals"], "tip_end": float(base["tip"][-1]),
                           "derive_s": base["derive_s"], "lambdify_s": base["lambdify_s"]}}
    fig, ax = plt.subplots(figsize=(6.5, 4))
    names = [r["method"] for r in rows] + ["baseline\n(lambdify+LSODA)"]
    times = [r["time_ms"] for r in rows] + [base_ms]
    bars = ax.bar(names, times, color=["C0"] * len(rows) + ["C3"])
    ax.set_yscale("log")
    ax.axhline(20, color="k", ls="--", lw=0.8, label="20 ms goal")
    for b_, t_ in zip(bars, times):
        ax.text(b_.get_x() + b_.get_width() / 2, t_, f"{t_:.1f}", ha="center", va="bottom", fontsize=8)
    ax.set_ylabel("integration time (ms)")
    ax.set_title("paper-retraction, n = 4, rtol 1e-8 (model cached)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "speed.png", dpi=120)
    plt.close(fig)
    if not a.no_accuracy:
        result["accuracy_cost"] = accuracy_cost(out, a.repeat)
    (out / "speed.json").write_text(json.dumps(result, indent=2))
    print(f"\nwrote {out / 'speed.json'}, {out / 'speed.png'}" + ("" if a.no_accuracy else f", {out / 'accuracy_cost.png'}"))


if __name__ == "__main__":
    main()
