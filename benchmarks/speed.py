"""Speed of the runtime (issue 12), in one run; every ratio is against a baseline timed in the same run.

1. Methods, `paper-retraction`, n = 4, rtol 1e-8, atol 1e-10, model and Problem built first; the
   integration is timed (median of --repeat) for cvodes-adams, cvodes-bdf, lsoda and dop853 (scipy
   over the compiled C) and `adiabatic` when the runtime offers it. Baseline: the entry-by-entry
   equations of tests/entrywise (the earlier derivation) lambdified by sympy, their coefficients
   from a Chebyshev table of their definitions, integrated by scipy's solve_ivp (LSODA); timed once.
2. `exact` where it applies (a fixed length: `free-vibration`) against cvodes-adams.
3. New numbers: `load_scene` -> result with `beam.EI` changed (same model: nothing compiles) on
   `paper-retraction` and `paper-extension` (rtol 1e-10, atol 1e-12), against one integration of
   the scene on a built Problem (median of --repeat).
4. Error against steps and wall time: rtol 1e-4 ... 1e-12 (atol = rtol / 100) for every method on
   both paper runs; tip error max|tip - tip_ref| / max|tip_ref| against a dop853 rtol 1e-13 run
   (its own error estimated by a cvodes-adams rtol 1e-13 run).
5. simulate_many (when present) against a loop of simulate over 8 scenes of one model.

Writes DIR/speed.json and DIR/speed.png.

    python benchmarks/speed.py [--out out/speed] [--repeat 5] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from tqdm import tqdm  # noqa: E402

import axbeam  # noqa: E402
from axbeam.runtime.integrate.simulate import Problem, simulate  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SCENES = {
    "retraction": ROOT / "scenes" / "paper-retraction.toml",
    "extension": ROOT / "scenes" / "paper-extension.toml",
}
METHODS = ("cvodes-adams", "cvodes-bdf", "lsoda", "dop853", "adiabatic")
RTOLS = (1e-4, 1e-6, 1e-8, 1e-10, 1e-12)
EI_VALUES = (80.0, 90.0, 110.0, 125.0, 150.0)


def median_run(pr, method, repeat, **kw):
    times, r = [], None
    for _ in range(repeat):
        r = simulate(pr.scene, method=method, problem=pr, **kw)
        if not r.success:
            return None, r
        times.append(r.stats["integration_s"])
    return statistics.median(times), r


# ---------------------------------------------------------------- 1. the baseline
def baseline(pr):
    """solve_ivp(LSODA) over a Python right-hand side: the entry-by-entry M, h, k, d𝒟/dq'
    lambdified by sympy, coefficients from a Chebyshev table of their definitions in ln l."""
    import sympy as sp
    from scipy.integrate import solve_ivp

    sys.path.insert(0, str(ROOT / "tests"))
    from entrywise import lagrangian as old
    from entrywise.expansion import SHAPE_CLASSES, shape_key

    from axbeam.modes import ChebTable

    scene, basis, spec = pr.scene, pr.basis, pr.model.manifest["spec"]
    t0 = time.perf_counter()
    d = old.derive(
        spec["n"],
        spec["basis"] if spec["l_dependent"] or spec["basis"] != "clamped-mass" else "clamped-free",
        spec["l_dependent"],
        spec["effects"],
    )
    derive_s = time.perf_counter() - t0
    values = dict(zip(("rho_A", "EI", "l0", "M_L", "J_L", "g", "kv"), pr.p))
    psub = {s: values[s.name] for s in d.params}
    shapes = sorted({s for e in d.definitions for s in sp.sympify(e).atoms(*SHAPE_CLASSES)}, key=shape_key)
    S = sp.symbols(f"S0:{len(shapes)}")
    defs = sp.lambdify(
        [old.l, *S], [sp.sympify(e).xreplace(dict(zip(shapes, S))).xreplace(psub) for e in d.definitions]
    )

    def shape_values(l):
        out = []
        for s in shapes:
            kind, *a = shape_key(s)
            if kind == "I":
                out.append(basis.integral(l, a[0], (a[1], a[2]), (a[3], a[4]))[a[5], a[6]])
            elif kind == "m":
                out.append(basis.moment(l, a[0], (a[1], a[2]))[a[3]])
            else:
                out.append(basis.tip(l, a[0], a[1])[a[2]])
        return out

    a, b = pr.table.a, pr.table.b
    t0 = time.perf_counter()
    at = lambda s: np.array(
        [np.broadcast_to(defs(np.exp(x), *shape_values(np.exp(x))), (len(d.definitions),)) for x in np.atleast_1d(s)],
        float,
    )
    # entries that cancel to zero are rounding noise: an absolute floor of 1e-14 of the largest
    table = ChebTable.fit(at, np.log(a), np.log(b), tol=1e-12, atol=1e-14 * np.abs(at(np.log(a))).max())
    table_s = time.perf_counter() - t0
    C = sp.symbols(f"C0:{len(d.coefficients)}")
    to_C = dict(zip([old.Coefficient(*c.args) for c in d.coefficients], C))
    args = [*d.q, *d.qd, *C]
    t0 = time.perf_counter()
    M_f = sp.lambdify(args, d.M.xreplace(to_C).xreplace(psub), "numpy")
    f_f = sp.lambdify(args, (d.h + d.k + d.dD).xreplace(to_C).xreplace(psub), "numpy")
    tip_f = sp.lambdify(args, d.tip.xreplace(to_C).xreplace(psub), "numpy")
    lambdify_s = time.perf_counter() - t0
    pr.motion(0.0)
    motion, n, calls = pr._motion, d.n, [0]

    def state(t, y):
        l, U, Udot = (float(v) for v in motion(t))
        return l, U, Udot, [l, *y[:n], U, *y[n : 2 * n], *table(np.log(l))]

    def rhs(t, y):
        calls[0] += 1
        l, U, Udot, v = state(t, y)
        M = np.asarray(M_f(*v), float)
        f = np.asarray(f_f(*v), float).ravel()
        xdd = np.linalg.solve(M[1:, 1:], -f[1:] - M[1:, 0] * Udot)  # the flexible rows
        return np.concatenate([y[n : 2 * n], xdd])

    x0, t_out = pr.initial_state()[: 2 * n], pr.t_out
    t0 = time.perf_counter()
    sol = solve_ivp(
        rhs, (0.0, t_out[-1]), x0, method="LSODA", t_eval=t_out, rtol=scene.solver.rtol, atol=scene.solver.atol
    )
    wall = time.perf_counter() - t0
    if sol.status != 0:
        raise RuntimeError(f"baseline failed: {sol.message}")
    tip = np.array([float(tip_f(*state(t, y)[3])) for t, y in zip(sol.t, sol.y.T)])
    return {
        "integration_s": wall,
        "nfevals": calls[0],
        "derive_s": derive_s,
        "table_s": table_s,
        "lambdify_s": lambdify_s,
        "tip": tip,
    }


# ---------------------------------------------------------------- 3. new numbers
def new_numbers(name, repeat, bar):
    settings = ["solver.rtol=1e-10", "solver.atol=1e-12"]
    scene = axbeam.load_scene(SCENES[name], settings)
    simulate(scene)  # warm-up: the model's library and the glue
    pr = Problem(scene)
    one = statistics.median(simulate(scene, problem=pr).stats["integration_s"] for _ in range(repeat))
    bar.update(1)
    runs = []
    for EI in EI_VALUES:
        t0 = time.perf_counter()
        r = simulate(axbeam.load_scene(SCENES[name], [*settings, f"beam.EI={EI:g}"]))
        wall = time.perf_counter() - t0
        s = r.stats
        runs.append(
            {
                "EI": EI,
                "wall_s": wall,
                "ratio": wall / one,
                "table_s": s["table_s"],
                "compile_s": s["compile_s"],
                "integration_s": s["integration_s"],
                "other_s": wall - s["table_s"] - s["compile_s"] - s["integration_s"],
                "success": r.success,
            }
        )
        bar.update(1)
    return {
        "scene": f"paper-{name}",
        "settings": settings,
        "method": r.method,
        "one_integration_s": one,
        "runs": runs,
        "median_ratio": statistics.median(x["ratio"] for x in runs),
    }


# ---------------------------------------------------------------- 4. error vs steps and time
def sweep(name, repeat, bar):
    scene = axbeam.load_scene(SCENES[name], ["solver.rtol=1e-13", "solver.atol=1e-15"])
    pr = Problem(scene)
    ref = simulate(scene, method="dop853", problem=pr)
    check = simulate(scene, method="cvodes-adams", problem=pr)
    scale = float(np.max(np.abs(ref.tip)))
    rows = []
    for method in METHODS:
        for rt in RTOLS:
            wall, r = median_run(pr, method, repeat if rt > 1e-11 else max(1, repeat // 2), rtol=rt, atol=rt * 1e-2)
            row = {"scene": f"paper-{name}", "method": method, "rtol": rt, "success": r.success}
            if r.success:
                row.update(
                    wall_ms=wall * 1e3,
                    steps=r.stats.get("nsteps"),
                    nfevals=r.stats.get("nfevals"),
                    tip_error=float(np.max(np.abs(r.tip - ref.tip)) / scale),
                    energy_error=r.energy_error,
                )
            else:
                row["message"] = r.message
            rows.append(row)
            bar.update(1)
    return {
        "scene": f"paper-{name}",
        "reference": "dop853 rtol 1e-13 atol 1e-15",
        "reference_error": float(np.max(np.abs(check.tip - ref.tip)) / scale),
        "rows": rows,
    }


# ---------------------------------------------------------------- 5. many scenes
def many(repeat, bar):
    sets = ["solver.rtol=1e-10", "solver.atol=1e-12"]
    scenes = [
        axbeam.load_scene(SCENES["retraction"], [*sets, f"beam.EI={80 + 10 * i}", f"beam.M_L={0.1 + 0.01 * i}"])
        for i in range(8)
    ]
    axbeam.simulate(scenes[0])  # warm-up
    loop, batch = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        ref = [axbeam.simulate(s) for s in scenes]
        loop.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        got = axbeam.simulate_many(scenes)
        batch.append(time.perf_counter() - t0)
    err = max(float(np.max(np.abs(a.tip - b.tip)) / np.max(np.abs(a.tip))) for a, b in zip(ref, got))
    # the other route the issue suggests: one CVODES integrator mapped over the parameter vectors
    # (casadi map "thread", 2), integration only, against the same integrator called in a loop
    import casadi as ca

    prs = [Problem(s) for s in scenes]
    if len({p.library for p in prs}) == 1:
        opts = {"reltol": 1e-10, "abstol": 1e-12, "max_num_steps": 100000, "linear_multistep_method": "adams"}
        integ = ca.integrator("I", "cvodes", prs[0].dae_c, 0.0, prs[0].t_out[1:], opts)
        X0 = np.column_stack([p.initial_state() for p in prs])
        P = np.column_stack([p.params for p in prs])
        mapped = integ.map(len(prs), "thread", 2)
        t_loop, t_map = [], []
        for _ in range(repeat):
            t0 = time.perf_counter()
            for i in range(len(prs)):
                integ(x0=X0[:, i], p=P[:, i])
            t_loop.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            mapped(x0=X0, p=P)
            t_map.append(time.perf_counter() - t0)
        map_route = {
            "integrator_loop_s": statistics.median(t_loop),
            "map_thread_s": statistics.median(t_map),
            "speedup": statistics.median(t_loop) / statistics.median(t_map),
        }
    else:
        map_route = None
    bar.update(1)
    return {
        "scenes": len(scenes),
        "loop_s": statistics.median(loop),
        "many_s": statistics.median(batch),
        "speedup": statistics.median(loop) / statistics.median(batch),
        "tip_difference": err,
        "map_route": map_route,
        "load_average": os.getloadavg(),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "out" / "speed"))
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="repeat 1, rtols 1e-6 and 1e-10 only (a smoke run)")
    a = ap.parse_args(argv)
    global RTOLS
    if a.quick:
        a.repeat, RTOLS = 1, (1e-6, 1e-10)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    bar = tqdm(
        total=len(METHODS) + 2 + 2 * (1 + len(EI_VALUES)) + 2 * len(METHODS) * len(RTOLS) + 1,
        desc="speed",
        unit="run",
        file=sys.stderr,
    )

    load0 = os.getloadavg()  # the machine may be shared: its load goes into the JSON and the report
    # 1. methods against the baseline
    scene = axbeam.load_scene(SCENES["retraction"], ["solver.rtol=1e-8", "solver.atol=1e-10"])
    t0 = time.perf_counter()
    pr = Problem(scene)
    build_s = time.perf_counter() - t0
    ours = {}
    for m in METHODS:
        wall, r = median_run(pr, m, a.repeat)
        ours[m] = {
            "wall_ms": None if wall is None else wall * 1e3,
            "steps": r.stats.get("nsteps"),
            "nfevals": r.stats.get("nfevals"),
            "tip": r.tip,
            "energy_error": r.energy_error,
        }
        bar.update(1)
    base = baseline(pr)
    bar.update(1)
    base_ms = base["integration_s"] * 1e3
    scale = float(np.max(np.abs(base["tip"])))
    methods = [
        {
            "method": m,
            "wall_ms": v["wall_ms"],
            "speedup": base_ms / v["wall_ms"] if v["wall_ms"] else None,
            "steps": v["steps"],
            "nfevals": v["nfevals"],
            "energy_error": v["energy_error"],
            "tip_vs_baseline": float(np.max(np.abs(v["tip"] - base["tip"])) / scale),
        }
        for m, v in ours.items()
    ]

    # 2. exact at a fixed length
    fv = axbeam.load_scene(ROOT / "scenes" / "free-vibration.toml", ["solver.rtol=1e-10", "solver.atol=1e-12"])
    pf = Problem(fv)
    ex_s, ex = median_run(pf, "exact", a.repeat)
    ad_s, ad = median_run(pf, "cvodes-adams", a.repeat)
    exact = {
        "scene": "free-vibration",
        "exact_ms": ex_s * 1e3,
        "cvodes_adams_ms": ad_s * 1e3,
        "speedup_vs_adams": ad_s / ex_s,
        "speedup_vs_baseline": base_ms / (ex_s * 1e3),
        "tip_difference": float(np.max(np.abs(ex.tip - ad.tip)) / np.max(np.abs(ex.tip))),
        "t_end": fv.time.t_end,
        "energy_error_exact": ex.energy_error,
        "energy_error_adams": ad.energy_error,
    }
    bar.update(1)

    numbers = [new_numbers(name, a.repeat, bar) for name in SCENES]
    sweeps = [sweep(name, a.repeat, bar) for name in SCENES]
    batch = many(a.repeat, bar)
    bar.close()

    result = {
        "settings": {
            "scene": "paper-retraction",
            "rtol": 1e-8,
            "atol": 1e-10,
            "repeat": a.repeat,
            "problem_build_s": build_s,
            "load_average_start": load0,
            "load_average_end": os.getloadavg(),
        },
        "baseline": {
            "method": "tests/entrywise equations, sympy.lambdify, Chebyshev table, solve_ivp LSODA",
            "wall_ms": base_ms,
            "nfevals": base["nfevals"],
            "derive_s": base["derive_s"],
            "table_s": base["table_s"],
            "lambdify_s": base["lambdify_s"],
        },
        "methods": methods,
        "exact": exact,
        "new_numbers": numbers,
        "sweeps": sweeps,
        "many": batch,
    }
    (out / "speed.json").write_text(json.dumps(result, indent=2))
    plot(result, out / "speed.png")
    report(result)
    print(f"wrote {out / 'speed.json'}, {out / 'speed.png'}")


def report(r):
    b = r["baseline"]
    st = r["settings"]
    print(
        f"load average (1 min) {st['load_average_start'][0]:.1f} at the start, {st['load_average_end'][0]:.1f} at the end"
    )
    print(
        f"\n1. paper-retraction, n = 4, rtol 1e-8: baseline (entrywise + lambdify + LSODA) {b['wall_ms']:.0f} ms, "
        f"{b['nfevals']} calls"
    )
    print("| method | wall ms | × baseline | steps | RHS calls | tip vs baseline | energy error |")
    print("|---|---|---|---|---|---|---|")
    for m in r["methods"]:
        if m["wall_ms"] is None:
            print(f"| {m['method']} | failed | | | | | |")
            continue
        print(
            f"| {m['method']} | {m['wall_ms']:.1f} | {m['speedup']:.0f}× | {m['steps']} | {m['nfevals']} | "
            f"{m['tip_vs_baseline']:.1e} | {m['energy_error']:.1e} |"
        )
    e = r["exact"]
    print(
        f"\n2. exact on free-vibration (t_end {e['t_end']:g} s): {e['exact_ms']:.1f} ms against cvodes-adams "
        f"{e['cvodes_adams_ms']:.1f} ms ({e['speedup_vs_adams']:.0f}×); tip difference {e['tip_difference']:.1e}"
    )
    print("\n3. new numbers (load_scene -> result), against one integration")
    print("| scene | one integration s | EI | wall s | table s | integration s | other s | wall / one |")
    print("|---|---|---|---|---|---|---|---|")
    for nn in r["new_numbers"]:
        for x in nn["runs"]:
            print(
                f"| {nn['scene']} | {nn['one_integration_s']:.3f} | {x['EI']:g} | {x['wall_s']:.3f} | "
                f"{x['table_s']:.3f} | {x['integration_s']:.3f} | {x['other_s']:.3f} | {x['ratio']:.2f}× |"
            )
    print("\n4. tip error against wall time and steps (reference dop853 rtol 1e-13)")
    print("| scene | method | rtol | wall ms | steps | tip error |")
    print("|---|---|---|---|---|---|")
    for s in r["sweeps"]:
        for x in s["rows"]:
            if x["success"]:
                print(
                    f"| {s['scene']} | {x['method']} | {x['rtol']:.0e} | {x['wall_ms']:.1f} | {x['steps']} | "
                    f"{x['tip_error']:.1e} |"
                )
            else:
                print(f"| {s['scene']} | {x['method']} | {x['rtol']:.0e} | failed | | |")
        print(f"(reference error, cvodes-adams rtol 1e-13 against it: {s['reference_error']:.1e})")
    if r["many"]:
        m = r["many"]
        print(
            f"\n5. simulate_many over {m['scenes']} scenes: {m['many_s']:.3f} s against a loop of simulate "
            f"{m['loop_s']:.3f} s ({m['speedup']:.2f}×); tip difference {m['tip_difference']:.1e}; "
            f"load average {m['load_average'][0]:.1f}"
        )
        if m["map_route"]:
            mr = m["map_route"]
            print(
                f"   integrator.map(N, 'thread', 2): {mr['map_thread_s']:.3f} s against the integrator in a loop "
                f"{mr['integrator_loop_s']:.3f} s ({mr['speedup']:.2f}×)"
            )


def plot(r, path):
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    ax = axes[0]
    names = [m["method"] for m in r["methods"] if m["wall_ms"]] + ["baseline"]
    times = [m["wall_ms"] for m in r["methods"] if m["wall_ms"]] + [r["baseline"]["wall_ms"]]
    bars = ax.bar(names, times, color=["C0"] * (len(names) - 1) + ["C3"])
    for b_, t_ in zip(bars, times):
        ax.text(b_.get_x() + b_.get_width() / 2, t_, f"{t_:.0f}", ha="center", va="bottom", fontsize=8)
    ax.set_yscale("log")
    ax.set_ylabel("integration wall time (ms)")
    ax.set_title("paper-retraction, n = 4, rtol 1e-8")
    ax.tick_params(axis="x", rotation=30)
    for ax, key, label in ((axes[1], "wall_ms", "wall time (ms, median)"), (axes[2], "steps", "steps")):
        for s, ls in zip(r["sweeps"], ("-", "--")):
            for i, method in enumerate(METHODS):
                rows = [x for x in s["rows"] if x["method"] == method and x["success"] and x.get(key)]
                if rows:
                    ax.loglog(
                        [x[key] for x in rows],
                        [max(x["tip_error"], 1e-16) for x in rows],
                        ls,
                        marker="o",
                        color=f"C{i}",
                        ms=3,
                        label=f"{method}, {s['scene'][6:]}",
                    )
        ax.set_xlabel(label)
        ax.set_ylabel("max|tip - tip_ref| / max|tip_ref|")
        ax.grid(True, which="both", alpha=0.3)
    axes[1].set_title("tip error against wall time (rtol 1e-4 ... 1e-12)")
    axes[2].set_title("tip error against steps")
    axes[2].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
