"""Many scenes of one model in one call (issue 12, item 3): `axbeam.simulate_many(scenes)`.

The scenes share one generated model and its compiled library (and one glue library per motion
and table degree); each gets its own coefficient table, which is its integrator's parameter
vector. The integrations run in a pool of threads, one CVODES integrator per scene: CasADi's
integrator call is C with the GIL released, so the threads run on both cores with no Python per
step (scipy's methods step in Python and gain nothing from the threads, but give the same
results). Everything else (tables, outputs) runs in the calling thread, in order, while the
integrations already submitted run.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

from axbeam.errors import SceneError
from axbeam.models import ensure_model, scene_spec
from axbeam.runtime.integrate.simulate import Problem, Result, finish_run, integrate_run, start_run


def simulate_many(
    scenes,
    method: str | None = None,
    *,
    rtol: float | None = None,
    atol: float | None = None,
    max_steps: int | None = None,
    overrides=None,
    workers: int | None = None,
    log=None,
) -> list[Result]:
    """Run scenes of one model (same basis, n and effects); returns their Results in order, equal
    to `[simulate(s, method, rtol=..., ...) for s in scenes]`.

    method, rtol, atol, max_steps and overrides apply to every scene, as in simulate. workers: the
    threads integrating at once (default: the cores this process may use, at most len(scenes)).
    Raises SceneError if the scenes need different models."""
    scenes = list(scenes)
    if not scenes:
        return []
    from axbeam.scene import apply_overrides, load_scene

    options = {f"solver.{k}": v for k, v in (("rtol", rtol), ("atol", atol), ("max_steps", max_steps)) if v is not None}
    workers = workers or min(
        len(scenes), len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    )
    # each integration starts as soon as its scene is set up, and results are finished in order
    # while later ones integrate: the calling thread's Python overlaps the workers' C
    started, model, first = [], None, None
    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        try:
            for i, scene in enumerate(scenes):
                scene = apply_overrides(scene if hasattr(scene, "modes") else load_scene(scene), overrides, options)
                spec = scene_spec(scene)
                if model is None:
                    model, first = ensure_model(spec, log=log), spec
                elif spec != first:
                    raise SceneError(
                        f"simulate_many: scene {i} ({scene.name}) needs another model than scene 0 "
                        f"({spec['basis']}, n = {spec['n']}, effects {list(spec['effects'])} against "
                        f"{first['basis']}, n = {first['n']}, effects {list(first['effects'])}); "
                        f"run it with simulate"
                    )
                scene, problem, m = start_run(scene, method, Problem(scene, model=model), log, None, None, None, None)
                x0 = problem.initial_state()
                started.append((scene, problem, x0, pool.submit(integrate_run, problem, scene, m, x0)))
            return [finish_run(problem, scene, x0, *run.result()) for scene, problem, x0, run in started]
        except BaseException:
            for *_, run in started:  # a bad scene (or Ctrl-C): the queued runs are not started
                run.cancel()
            raise
