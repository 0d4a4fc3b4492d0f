"""`axbeam sweep SCENE --grid ... --out DIR [--jobs J] [--dask local|ADDRESS]` (runtime/studies/sweep.py)."""

from __future__ import annotations

from axbeam.errors import SceneError
from axbeam.scene import load_scene
from axbeam.runtime.studies import sweep as study
from axbeam.runtime.studies.linearize import check_study_out

__all__ = ["sweep"]


def sweep(args) -> int:
    """`axbeam sweep SCENE --grid ... --out DIR [--jobs J] [--dask local|ADDRESS]`."""
    if args.jobs is not None and args.jobs < 1:
        raise SceneError(f"`--jobs` must be an integer >= 1 (got {args.jobs})")
    scene = load_scene(args.scene, args.set)
    grid = study.parse_grid(args.grid)
    study.batches(scene, study.grid_points(grid), 1)  # every point validated (one line naming the key)
    check_study_out(args.out, "sweep", "sweep.json", [*study.SWEEP_FILES, "sweep.json"])
    report = study.sweep(scene, grid, args.jobs, args.dask)
    info = study.write_sweep(args.out, scene, grid, args.grid, report)
    print(
        f"{scene.name}: {info['runs']} runs ({info['failed']} failed) in {report['wall_s']:.1f} s, "
        f"{report['tasks']} tasks on {report['backend']}; files in {args.out}"
    )
    return 0
