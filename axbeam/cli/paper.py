"""`axbeam paper --out DIR [--quiet]`: the paper's figures (runtime/studies/paper.py)."""

from __future__ import annotations

import sys
import time

from axbeam.errors import SolverError
from axbeam.runtime.studies.paper import paper_figures

__all__ = ["paper"]


def paper(args) -> int:
    """`axbeam paper --out DIR [--quiet]`."""
    quiet = getattr(args, "quiet", False)
    log = (lambda msg: None) if quiet else (lambda msg: print(msg, file=sys.stderr))
    t0 = time.perf_counter()
    try:
        numbers = paper_figures(args.out, log=log)
    except SolverError as exc:
        print(f"axbeam: error: {exc}", file=sys.stderr)
        return 1
    if not quiet:
        for case, c in numbers["cases"].items():
            print(
                f"{case}: max|tip| {c['max_abs_tip_m']:.6g} m, F in [{c['F_min_N']:.4g}, {c['F_max_N']:.4g}] N, "
                f"Re lambda_1 {c['re_lambda1_sign']}, energy error {c['energy_balance_error']:.2e}"
            )
        fem = numbers.get("fem", {})
        if "max_abs_tip_m" in fem:
            print(
                f"FEM (hermite-fe n = {fem['n']}): max|tip| {fem['max_abs_tip_m']:.6g} m, "
                f"differs from assumed modes by {fem['max_tip_difference_rel']:.2e} of max|tip|"
            )
        elif fem:
            print(f"FEM overlay skipped: {fem['skipped']}")
        print(f"figures and paper.json in {args.out} ({time.perf_counter() - t0:.1f} s)")
    return 0
