"""The Python API and the `axbeam run` handler.

>>> from axbeam.runtime.api import run
>>> result = run("scenes/paper-retraction.toml", overrides={"modes.n": 8})
>>> result.t, result.tip, result.xi, result.energy_error
>>> run("scenes/paper-retraction.toml", out="out/retraction")   # also writes the files
"""

from __future__ import annotations

import contextlib
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from axbeam.scene import Scene, apply_overrides, hub_warning, load_scene
from axbeam.runtime.outputs.files import check_out, sampling_warning, write_outputs
from axbeam.runtime.integrate.simulate import Problem, Result, simulate

__all__ = ["run", "load", "run_scene_cli"]


def load(scene_or_path, overrides=None) -> Scene:
    """A Scene from a path or a Scene, with overrides: a dict {"modes.n": 8} or a list ["modes.n=8"]."""
    if isinstance(scene_or_path, Scene):
        return apply_overrides(scene_or_path, overrides)
    return load_scene(scene_or_path, overrides)


def run(
    scene_or_path,
    out=None,
    overrides=None,
    method: str | None = None,
    plots: bool = True,
    progress: bool | None = None,
    set=None,
) -> Result:
    """Load (with overrides: a dict or a "KEY=VALUE" list; `set` is their older name), simulate and,
    given `out`, write the outputs; returns the Result (a sampling warning, see
    outputs.sampling_warning, is issued as a Python warning and kept in summary.json).

    A failed integration is returned (result.success False), nothing is written for it.
    progress: None shows a stage bar on a terminal for runs over 2 s; True/False force it.
    """
    scene = load(scene_or_path, overrides if overrides is not None else set)
    if out is not None:
        check_out(out, plots, animate=False)  # before any work
    result, wall, problem = _simulate(scene, method, progress)
    if out is not None and result.success:
        write_outputs(result, scene, out, plots=plots, extra=_extra(problem, wall))
    warning = sampling_warning(result, scene) if result.success else None
    if warning:
        warnings.warn(f"{scene.name}: {warning}", stacklevel=2)
    if hub_warning(scene):
        warnings.warn(f"{scene.name}: {hub_warning(scene)}", stacklevel=2)
    return result


@contextlib.contextmanager
def _stages(enabled: bool | None):
    """A stage-by-stage tqdm bar, shown only on a terminal and only after 2 s.

    The integration is one C call, so the bar reports stages, not time steps."""
    from tqdm import tqdm

    bar = tqdm(
        total=2,
        delay=2,
        disable=None if enabled is None else not enabled,
        file=sys.stderr,
        bar_format="{desc:<22} {n}/{total} stages [{elapsed}]",
        leave=False,
    )

    started = []

    def stage(name):
        if started:
            bar.update(1)
        started.append(name)
        bar.set_description_str(name)

    try:
        yield stage, bar
    finally:
        bar.close()


def _simulate(scene, method, progress, quiet: bool = False):
    t0 = time.perf_counter()
    with _stages(progress) as (stage, bar):
        stage("model and table")
        # --quiet: no "generating model" line either (errors still reach stderr)
        log = (lambda msg: None) if quiet else (lambda msg: bar.write(msg, file=sys.stderr))
        problem = Problem(scene, log=log)
        stage("integrating")
        result = simulate(scene, method=method, problem=problem)
        bar.update(1)
    return result, time.perf_counter() - t0, problem


def _extra(problem: Problem, wall: float) -> dict:
    m = problem.model
    return {"model": {"key": m.key, "folder": str(m.folder), "spec": m.manifest.get("spec")}, "wall_time_s": wall}


def run_scene_cli(args) -> int:
    """`axbeam run SCENE --out DIR [--set K=V ...] [--no-plots] [--quiet]`."""
    scene = load_scene(args.scene, args.set)  # bad input raises before DIR exists
    check_out(args.out, not args.no_plots, getattr(args, "animate", False))  # and an unusable DIR, before any work
    quiet = getattr(args, "quiet", False)
    result, wall, problem = _simulate(scene, None, False if quiet else None, quiet=quiet)
    if not result.success:
        message = " | ".join(s.strip() for s in str(result.message).splitlines() if s.strip())
        print(f"axbeam: error: {scene.name}: integration failed ({result.method}): {message}", file=sys.stderr)
        return 1
    out = write_outputs(
        result,
        scene,
        args.out,
        plots=not args.no_plots,
        extra=_extra(problem, wall),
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
