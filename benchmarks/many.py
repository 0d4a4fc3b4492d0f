"""simulate_many against a loop of simulate: 8 paper-retraction scenes with new EI, same model.

    python benchmarks/many.py [--scenes 8] [--repeat 3]

Prints the wall time of both (after a warm-up that builds the model and glue), their ratio,
whether the tips are identical, and the load average (the ratio needs a free second core)."""

import argparse
import os
import time
from pathlib import Path

import numpy as np

import axbeam

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "paper-retraction.toml"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=8)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    scenes = [axbeam.load_scene(SCENE, [f"beam.EI={80 + 5 * i}"]) for i in range(args.scenes)]
    axbeam.simulate_many(scenes[:2])  # warm-up: model, glue, integrators
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        loop = [axbeam.simulate(s) for s in scenes]
        t1 = time.perf_counter()
        many = axbeam.simulate_many(scenes)
        t2 = time.perf_counter()
        same = all(np.array_equal(a.tip, b.tip) for a, b in zip(loop, many))
        print(
            f"loop {t1 - t0:.2f} s, simulate_many {t2 - t1:.2f} s, {(t1 - t0) / (t2 - t1):.2f}x, "
            f"identical {same}, load {os.getloadavg()[0]:.1f}"
        )


if __name__ == "__main__":
    main()
