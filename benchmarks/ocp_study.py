"""`axbeam optimize` on the small test problem (tests/test_optimize.py's SCENE: n = 2, g = 9.81,
l 1.0 -> 1.5 m, T = 2 s, 20 intervals) for each objective and a force limit on either side of
feasibility; the exact against the quasi-Newton Hessian. Prints one row per case: IPOPT status,
iterations, solve time, objective, T, residual vibration energy at T of the re-simulated optimum and
baseline. Slow (minutes): not part of the test suite.

    python benchmarks/ocp_study.py [--exact]
"""

import sys
import time

import axbeam
from axbeam.errors import SceneError
from axbeam.runtime.control import optimize as O

sys.path.insert(0, "tests")
from test_optimize import SCENE  # noqa: E402

CASES = [[], ["ocp.objective=time", "ocp.F_max=1.6"], ["ocp.objective=vibration"], ["ocp.F_max=1.1"], ["ocp.F_max=1.0"]]

if __name__ == "__main__":
    import tempfile
    from pathlib import Path

    if "--exact" in sys.argv:
        O.IPOPT_EXTRA["hessian_approximation"] = "exact"
        CASES = CASES[:1]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "ocp-small.toml"
        path.write_text(SCENE)
        print("| case | status | iterations | solve s | objective | T s | residual optimum J | residual baseline J |")
        print("|---|---|---|---|---|---|---|---|")
        for case in CASES:
            t0 = time.perf_counter()
            try:
                info = O.optimize(axbeam.load_scene(path, case))
            except SceneError as exc:
                print(f"| {' '.join(case) or 'effort'} | exit 2: {exc} | | {time.perf_counter() - t0:.1f} | | | | |")
                continue
            r = info["residual_vibration_energy_J"]
            print(
                f"| {' '.join(case) or 'effort'} | {info['status']} | {info['iterations']} | {info['solve_time_s']:.1f} | "
                f"{info['objective_value']:.6g} | {info['T']:.4f} | {r['optimum']:.2e} | {r['baseline']:.2e} |",
                flush=True,
            )
