"""`axbeam mpc SCENE --out DIR`: the closed loop of runtime/control/mpc.py."""

from __future__ import annotations

import sys

from tqdm import tqdm

from axbeam.scene import load_scene
from axbeam.runtime.control import mpc as loop

__all__ = ["mpc"]


def mpc(args) -> int:
    """`axbeam mpc SCENE --out DIR [--set K=V ...] [--no-plots] [--quiet]`."""
    scene = load_scene(args.scene, args.set)
    loop.check_problem(scene)
    loop.check_mpc_out(args.out, not args.no_plots)  # before any work
    bar = tqdm(desc="re-solves", unit="solve", file=sys.stderr, disable=args.quiet, leave=False)

    def progress(k, total):
        bar.total = total
        bar.update(1)

    try:
        info = loop.mpc(scene, out=args.out, plots=not args.no_plots, progress=None if args.quiet else progress)
    finally:
        bar.close()
    if not args.quiet:
        s, p = info["solve_time_s"], info["plant"]
        print(
            f"{scene.name}: {info['steps']} re-solves, solve time mean {s['mean'] * 1e3:.1f} ms, max "
            f"{s['max'] * 1e3:.1f} ms (first {s['first'] * 1e3:.1f} ms; build {info['build_time_s']:.1f} s); plant "
            f"n = {p['modes.n']}, EI {p['EI_error']:+.0%}, M_L {p['M_L_error']:+.0%}"
        )
        print(
            f"at T: l - l_end = {info['l_T_minus_l_end']:.3e} m, U = {info['U_T']:.3e} m/s, residual vibration "
            f"{info['residual_vibration_energy_J']:.3e} J; outputs in {args.out}"
        )
    return 0
