"""The converged FEM of the paper's Fig. 3: hermite-fe on paper-retraction, 2 to 16 elements.

    python benchmarks/fem_fig3.py [--elements 2,4,8,16] [--write]

Each run starts from the assumed modes' initial state (initial.xi_basis = "clamped-mass") and
runs Adams at rtol 1e-9. The step count grows like elements^2 (the fastest element mode at
l = 0.5 m): 16 elements took 2.6 M steps, 20 min on a loaded 2-core machine; 64 would take
about 16x the steps at 4x the cost per step. Prints the tip differences between successive
meshes (h^4: ratio 16) and the Richardson estimate of the finest mesh's error; --write stores
the tips in axbeam/data/fem/paper-retraction-hermite-fe.csv, which `axbeam paper` overlays.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import axbeam
from axbeam.data import FEM_DIR
from axbeam.runtime.paper import mesh_convergence

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "scenes" / "paper-retraction.toml"
DATA = FEM_DIR / "paper-retraction-hermite-fe.csv"


def settings(elements: int) -> list[str]:
    return ["initial.xi_basis=clamped-mass", "modes.basis=hermite-fe", f"modes.n={2 * elements}",
            "solver.method=cvodes-adams", "solver.rtol=1e-9", "solver.atol=1e-11", "solver.max_steps=1000000"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--elements", default="2,4,8,16")
    ap.add_argument("--write", action="store_true", help="store the tips in axbeam/data/fem/")
    args = ap.parse_args()
    tips, t = {}, None
    for el in [int(x) for x in args.elements.split(",")]:
        t0 = time.perf_counter()
        r = axbeam.simulate(axbeam.load_scene(SCENE, settings(el)))
        assert r.success, r.message
        tips[el], t = r.tip, r.t
        print(f"{el:3d} elements: {r.stats['nsteps']} steps, {time.perf_counter() - t0:.0f} s", flush=True)
    print(mesh_convergence(tips))
    if args.write:
        header = "t," + ",".join(f"tip_fe{el}" for el in sorted(tips))
        np.savetxt(DATA, np.column_stack([t] + [tips[el] for el in sorted(tips)]), delimiter=",",
                   header=header, comments="", fmt="%.17g")


if __name__ == "__main__":
    main()
