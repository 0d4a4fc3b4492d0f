"""The adiabatic integrator against cvodes-adams: tip error against steps and time (issue 12 item 2).

    python benchmarks/adiabatic.py [SCENE ...] [--repeat 3]

Per scene (default: the paper runs and the two -material runs): a cvodes-adams reference at
rtol 1e-12, then cvodes-adams and the adiabatic method (with its error control) at rtol 1e-8 and
1e-10, and the adiabatic step at a fixed number of steps per output interval (1, 2, 4, 8: the
error against steps and the fitted order). Times are the best of --repeat runs in this process
(integration only: the Problem, its table and compiled code are shared), so the ratios compare
like with like on a loaded machine. Prints markdown tables.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
from tqdm import tqdm

import axbeam
from axbeam.runtime import adiabatic as ad
from axbeam.runtime.simulate import Problem, simulate

DEFAULT = ("paper-retraction", "paper-extension", "paper-retraction-material", "paper-extension-material")


def best(f, repeat):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="*", default=DEFAULT)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    rows, order_rows = [], []
    for name in tqdm(a.scenes, desc="scenes"):
        scene = axbeam.load_scene(f"scenes/{name}.toml")
        pb = Problem(scene)
        ref = simulate(scene, problem=pb, method="cvodes-adams", rtol=1e-12, atol=1e-14)
        scale = np.max(np.abs(ref.tip))
        err = lambda tip: float(np.max(np.abs(tip - ref.tip)) / scale)
        for rtol in (1e-8, 1e-10):
            for method in ("cvodes-adams", "adiabatic"):
                s, r = best(lambda: simulate(scene, problem=pb, method=method, rtol=rtol, atol=rtol * 1e-2),
                            a.repeat)
                rows.append((name, method, rtol, r.stats["nsteps"], err(r.tip), r.energy_error,
                             r.stats["integration_s"], s))
        frame = ad.Frame(pb)
        x0 = pb.initial_state()
        errs, steps = [], []
        for spo in (1, 2, 4, 8):
            s, X = best(lambda: ad.run(pb, x0, frame, spo), a.repeat)
            out = pb.outputs(pb.t_out, X)
            steps.append(spo * (pb.t_out.size - 1))
            errs.append(err(out[:, 3]))
            order_rows.append((name, steps[-1], errs[-1], s))
        slope = -np.polyfit(np.log(steps), np.log(errs), 1)[0]
        order_rows.append((name, "order", slope, None))
    print("| scene | method | rtol | steps | tip error | energy error | integration [ms] | best of runs [ms] |")
    print("|---|---|---|---|---|---|---|---|")
    for name, m, rtol, n, e, b, s1, s in rows:
        print(f"| {name} | {m} | {rtol:g} | {n} | {e:.1e} | {b:.1e} | {1e3 * s1:.0f} | {1e3 * s:.0f} |")
    print()
    print("| scene | adiabatic steps (fixed) | tip error | time [ms] |")
    print("|---|---|---|---|")
    for name, n, e, s in order_rows:
        if n == "order":
            print(f"| {name} | fitted order | {e:.2f} | |")
        else:
            print(f"| {name} | {n} | {e:.1e} | {1e3 * s:.0f} |")


if __name__ == "__main__":
    main()
