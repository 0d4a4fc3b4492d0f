"""`axbeam run SCENE --out DIR [--set K=V ...] [--no-plots] [--animate] [--quiet]`: one simulation."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from axbeam.scene import hub_warning, load_scene
from axbeam.runtime.api import run_record, timed_simulate
from axbeam.runtime.outputs.files import check_out, sampling_warning, write_outputs

__all__ = ["run"]


def run(args) -> int:
    """`axbeam run SCENE --out DIR [--set K=V ...] [--no-plots] [--quiet]`."""
    scene = load_scene(args.scene, args.set)  # bad input raises before DIR exists
    check_out(args.out, not args.no_plots, getattr(args, "animate", False))  # and an unusable DIR, before any work
    quiet = getattr(args, "quiet", False)
    result, wall, problem = timed_simulate(scene, None, False if quiet else None, quiet=quiet)
    if not result.success:
        message = " | ".join(s.strip() for s in str(result.message).splitlines() if s.strip())
        print(f"axbeam: error: {scene.name}: integration failed ({result.method}): {message}", file=sys.stderr)
        return 1
    out = write_outputs(
        result,
        scene,
        args.out,
        plots=not args.no_plots,
        extra=run_record(problem, wall),
        animate=getattr(args, "animate", False),
    )
    warning = sampling_warning(result, scene)
    if warning:  # also in summary.json's "warnings"; shown even with --quiet
        print(f"axbeam: warning: {scene.name}: {warning}", file=sys.stderr)
    if hub_warning(scene):
        print(f"axbeam: warning: {scene.name}: {hub_warning(scene)}", file=sys.stderr)
    if not quiet:
        s = result.stats
        print(
            f"{scene.name}: {result.method}, {s.get('nsteps', s.get('nfevals', '?'))} "
            f"{'steps' if 'nsteps' in s else 'RHS evaluations'}, n = {scene.modes.n}, "
            f"model {problem.model.key}"
        )
        print(f"wall time {wall:.3f} s (integration {s.get('integration_s', float('nan')):.3f} s)")
        print(f"energy-balance error max|E - E(0) - W + D| / max E = {result.energy_error:.3e}")
        print(f"max |tip| = {np.nanmax(np.abs(result.tip)):.6g} m; outputs in {Path(out)}")
    return 0
