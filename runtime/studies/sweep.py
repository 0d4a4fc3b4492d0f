"""Parameter sweeps (`axbeam sweep SCENE --grid "beam.EI=50:200:16,beam.M_L=0:0.5:11" --out DIR`).

Every grid point is one scene (the base scene with the swept keys replaced, validated before any
work). Points are grouped by model key (the swept numbers may change the model: M_L = 0 uses the
clamped-free basis) and cut into batches; a batch is one task: a worker loads the batch's model
once and runs its scenes one after the other (a new beam compiles nothing, a new motion only the
small glue). Tasks run on worker processes (default: one per CPU), or on a Dask cluster
(`--dask local` starts a dask.distributed LocalCluster, `--dask ADDRESS` connects to a scheduler).
"""

from __future__ import annotations

import contextlib
import itertools
import math
import os
import sys
import time

import numpy as np

from axbeam.errors import SceneError

SWEEP_FILES = ("sweep.csv", "sweep.png")  # and sweep.json, the record (linearize.write_study)
METRICS = (
    "status",
    "max_abs_tip",
    "max_abs_M_root",
    "max_abs_Q_root",
    "energy_balance_error",
    "wall_s",
    "max_abs_tau",  # the hub's torque ([hub] scenes; NaN without one)
)
UNITS = {
    "max_abs_tip": "m",
    "max_abs_M_root": "N m",
    "max_abs_Q_root": "N",
    "energy_balance_error": "-",
    "wall_s": "s",
    "max_abs_tau": "N m",
    "status": "0 ok, -1 the integration failed",
}


_THREADS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def pool_children():
    """Worker processes started in this block run their BLAS on one thread, as Dask's workers do
    (two processes with two BLAS threads each would oversubscribe two cores). The resource tracker
    that multiprocessing starts beside the pool does not report, on the command's stderr, the
    semaphores it cleans up after a stopped command ended (one line, and nothing else, on a stop)."""
    saved = {k: os.environ.get(k) for k in (*_THREADS, "PYTHONWARNINGS")}
    os.environ.update({k: "1" for k in _THREADS})
    quiet = "ignore::UserWarning:multiprocessing.resource_tracker"
    os.environ["PYTHONWARNINGS"] = ",".join(w for w in (saved["PYTHONWARNINGS"], quiet) if w)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def parse_grid(text: str) -> dict:
    """ "beam.EI=50:200:16,beam.M_L=0:0.5:11" -> {"beam.EI": values, "beam.M_L": values}."""
    from axbeam.scene import MAX_SWEEP_POINTS
    from axbeam.runtime.studies.linearize import parse_range

    grid, runs = {}, 1
    for part in str(text).split(","):
        key, sep, rng = part.partition("=")
        key = key.strip()
        if not sep or not key:
            raise SceneError(f"`--grid` must be KEY=START:STOP:COUNT[,KEY=START:STOP:COUNT...] (got {text!r})")
        if key in grid:
            raise SceneError(f"`--grid` names {key} twice")
        lo, hi, c = parse_range(rng, f"--grid {key}")
        runs *= c
        if runs > MAX_SWEEP_POINTS:  # before any grid is made
            raise SceneError(
                f"`--grid` asks for {runs} runs or more (up to {key}, COUNT {c}); at most "
                f"{MAX_SWEEP_POINTS} are allowed, the product of the counts (docs/scenes.md, Limits)"
            )
        grid[key] = np.linspace(lo, hi, c)
    return grid


def grid_points(grid: dict) -> list[dict]:
    keys = list(grid)
    return [dict(zip(keys, map(float, values))) for values in itertools.product(*(grid[k] for k in keys))]


def batches(scene, points: list[dict], workers: int, per_worker: int = 4) -> list[list[tuple[int, dict]]]:
    """(index, overrides) lists, each sharing one model; about per_worker batches per worker."""
    from axbeam.models import scene_spec
    from axbeam.scene import apply_overrides
    from axbeam.spec import model_key

    groups: dict[str, list] = {}
    for i, ov in enumerate(points):
        sc = apply_overrides(scene, ov)  # validates every point before any work
        groups.setdefault(model_key(scene_spec(sc)), []).append((i, ov))
    size = max(1, math.ceil(len(points) / (workers * per_worker)))
    return [g[k : k + size] for g in groups.values() for k in range(0, len(g), size)]


def run_batch(data: dict, source, batch: list) -> dict:
    """One task: the batch's scenes, one model load; returns rows and the task's own wall time."""
    from axbeam.models import ensure_model, scene_spec
    from axbeam.scene import apply_overrides, scene_from_dict
    from axbeam.runtime.integrate.simulate import Problem, simulate

    t0 = time.perf_counter()
    base = scene_from_dict(data, source)
    model, rows = None, []
    for i, ov in batch:
        t1 = time.perf_counter()
        sc = apply_overrides(base, ov)
        model = model or ensure_model(scene_spec(sc), log=lambda m: None)
        r = simulate(sc, problem=Problem(sc, model=model, log=lambda m: None))
        ok = r.success
        nan = float("nan")
        loads, hub = ok and r.M_root is not None, ok and r.tau is not None
        rows.append(
            (
                i,
                {
                    "status": r.status,
                    "max_abs_tip": float(np.nanmax(np.abs(r.tip))) if ok else nan,
                    "max_abs_M_root": float(np.nanmax(np.abs(r.M_root))) if loads else nan,
                    "max_abs_Q_root": float(np.nanmax(np.abs(r.Q_root))) if loads else nan,
                    "energy_balance_error": r.energy_error if ok else nan,
                    "wall_s": time.perf_counter() - t1,
                    "max_abs_tau": float(np.nanmax(np.abs(r.tau))) if hub else nan,
                },
            )
        )
    return {"rows": rows, "task_s": time.perf_counter() - t0, "pid": os.getpid()}


def sweep(
    scene, grid: dict, jobs: int | None = None, dask: str | None = None, progress=None, per_worker: int = 4
) -> dict:
    """Run the grid; returns {"points", "rows" (metrics per point, grid order), "tasks", timings}."""
    from tqdm import tqdm

    points = grid_points(grid)
    workers = max(1, jobs or os.cpu_count() or 1)
    t0 = time.perf_counter()
    if dask is not None:
        client, cluster = _dask_client(dask, jobs)
        workers = max(1, len(client.scheduler_info()["workers"]))
    tasks = batches(scene, points, workers, per_worker)
    args = (scene._data, scene.source)  # as given (defaults resolve per point: M_L = 0 drops tip_mass)
    bar = tqdm(
        total=len(points), file=sys.stderr, unit="run", leave=False, disable=None if progress is None else not progress
    )
    results = []
    try:
        if dask is not None:
            from distributed import as_completed

            futures = [client.submit(run_batch, *args, b, pure=False) for b in tasks]
            for fut in as_completed(futures):
                results.append(fut.result())
                bar.update(len(results[-1]["rows"]))
        elif workers == 1:
            for b in tasks:
                results.append(run_batch(*args, b))
                bar.update(len(b))
        else:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor, as_completed
            from axbeam import interrupt

            # workers: Ctrl-C ignored, SIGTERM unwinds their task; an interrupt here ends them at once
            with (
                pool_children(),
                ProcessPoolExecutor(
                    workers, mp_context=mp.get_context("spawn"), initializer=interrupt.worker_init
                ) as pool,
                interrupt.stopping(pool),
            ):
                futures = [pool.submit(interrupt.run_task, run_batch, *args, b) for b in tasks]
                for fut in as_completed(futures):
                    results.append(fut.result())
                    bar.update(len(results[-1]["rows"]))
    finally:
        bar.close()
        if dask is not None:
            client.close()
            if cluster is not None:
                cluster.close()
    rows = [None] * len(points)
    for res in results:
        for i, metrics in res["rows"]:
            rows[i] = metrics
    wall = time.perf_counter() - t0
    busy = sum(r["task_s"] for r in results)
    return {
        "points": points,
        "rows": rows,
        "tasks": len(tasks),
        "workers": workers,
        "wall_s": wall,
        "task_s_sum": busy,
        "backend": "dask " + dask if dask is not None else ("in-process" if workers == 1 else f"{workers} processes"),
        "overhead_per_task_s": (wall - busy / workers) / len(tasks) if tasks else 0.0,
    }


def _dask_client(address: str, jobs):
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise SceneError("`--dask` needs dask.distributed: pip install 'axbeam[dask]'") from None
    if address == "local":
        cluster = LocalCluster(
            n_workers=max(1, jobs or os.cpu_count() or 1), threads_per_worker=1, processes=True, dashboard_address=None
        )
        return Client(cluster), cluster
    try:
        return Client(address, timeout=10), None
    except (OSError, TimeoutError, ValueError) as e:
        raise SceneError(
            f"`--dask {address}`: cannot reach a Dask scheduler there ({type(e).__name__}); "
            f"give tcp://HOST:PORT or `local`"
        ) from None


def sweep_figure(scene, grid: dict, report: dict):
    from matplotlib.figure import Figure

    keys = list(grid)
    shown = ("max_abs_tip", "max_abs_tau" if scene.hub is not None else "max_abs_M_root")
    fig = Figure(figsize=(11, 4.2), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, name in zip(axes, shown):
        v = np.array([r[name] for r in report["rows"]], float)
        if len(keys) == 2:
            V = v.reshape(grid[keys[0]].size, grid[keys[1]].size)
            m = ax.pcolormesh(grid[keys[1]], grid[keys[0]], V, shading="nearest")
            fig.colorbar(m, ax=ax, label=f"{name} [{UNITS[name]}]")
            ax.set_xlabel(keys[1])
            ax.set_ylabel(keys[0])
        else:
            x = np.array([p[keys[0]] for p in report["points"]])
            ax.plot(x, v, "o", ms=3)
            ax.set_xlabel(keys[0])
            ax.set_ylabel(f"{name} [{UNITS[name]}]")
            ax.grid(True, alpha=0.3)
    fig.suptitle(f"{scene.name}: sweep of {', '.join(keys)} ({len(report['rows'])} runs)")
    return fig


def write_sweep(out, scene, grid: dict, grid_text: str, report: dict) -> dict:
    """sweep.csv, sweep.png and sweep.json (the study's record, returned) of sweep's report into
    the folder out, checked before by check_study_out; grid_text is the --grid text."""
    import csv

    from axbeam.runtime.studies.linearize import save_figure, write_study

    fig = sweep_figure(scene, grid, report)

    def write_csv(path):
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow([*grid, *METRICS])
            for p, r in zip(report["points"], report["rows"]):
                w.writerow([*(repr(p[k]) for k in grid), *(repr(r[m]) for m in METRICS)])

    info = {
        "scene": scene.name,
        "grid": grid_text,
        "runs": len(report["rows"]),
        "failed": sum(r["status"] != 0 for r in report["rows"]),
        **{k: report[k] for k in ("backend", "workers", "tasks", "wall_s", "task_s_sum", "overhead_per_task_s")},
        "units": UNITS,
    }
    write_study(out, "sweep", "sweep.json", info, {"sweep.csv": write_csv, "sweep.png": save_figure(fig)})
    return info
