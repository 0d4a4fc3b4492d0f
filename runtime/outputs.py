"""Write a run's outputs (SCENES.md "Outputs of `axbeam run`"): trajectory.csv, summary.json, PNGs.

Everything is written into a temporary sibling of DIR and moved into place at the
end, so a run that fails part-way leaves nothing in DIR.
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["write_outputs", "write_csv", "summary", "plot_result", "staging"]


def write_outputs(result, scene, out_dir, plots: bool = True, extra: dict | None = None) -> Path:
    """Write trajectory.csv, summary.json and (unless plots=False) the PNGs into out_dir."""
    with staging(out_dir) as tmp:
        write_csv(result, tmp / "trajectory.csv")
        text = json.dumps(_clean(summary(result, scene, extra)), indent=1) + "\n"
        (tmp / "summary.json").write_text(text, encoding="utf-8")
        if plots:
            plot_result(result, tmp, title=scene.name)
    return Path(out_dir)


@contextlib.contextmanager
def staging(out_dir):
    """A temporary sibling folder of out_dir; its files go into out_dir only when the block succeeds.

    A missing or empty out_dir is replaced by the folder; a non-empty one receives
    the files one by one (other files in it are kept)."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        from ..errors import SceneError
        raise SceneError(f"`--out {out}` exists and is not a folder")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)           # mkdtemp makes it 0700
        yield tmp
        _move_into_place(tmp, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def write_csv(result, path) -> None:
    cols = result.columns()
    data = np.column_stack([np.asarray(v, float) for v in cols.values()])
    np.savetxt(path, data, fmt="%.17g", delimiter=",", header=",".join(cols), comments="")


def summary(result, scene, extra: dict | None = None) -> dict:
    """The summary.json content: resolved scene, effects, model, solver statistics, energy balance."""
    out = {
        "scene": scene.to_dict(),
        "effects": list(scene.effects.enabled()),
        "model": _model_info(scene),
        "method": result.method,
        "status": result.status,
        "message": result.message,
        "wall_time_s": result.stats.get("integration_s"),
        "energy_balance_error": result.energy_error if result.success else None,
        "max_abs_tip": float(np.nanmax(np.abs(result.tip))),
        "stats": result.stats,
    }
    out.update(extra or {})
    return out


def _model_info(scene) -> dict:
    from ..models import scene_spec
    from ..spec import model_key
    spec = scene_spec(scene)
    return {"key": model_key(spec), "spec": spec}


def _clean(x):
    """JSON-safe: numpy scalars/arrays to Python, NaN/inf to None, paths to str."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [_clean(v) for v in x]
    if isinstance(x, (np.integer, np.bool_)):
        return x.item()
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, Path):
        return str(x)
    return x


def _move_into_place(tmp: Path, out: Path) -> None:
    if not out.exists():
        os.replace(tmp, out)
        return
    if not any(out.iterdir()):
        out.rmdir()
        os.replace(tmp, out)
        return
    for item in tmp.iterdir():              # a non-empty DIR: replace our files only
        target = out / item.name
        if target.is_dir():
            shutil.rmtree(target)
        os.replace(item, target)


# ----------------------------------------------------------------------------- plots

def _figure(rows=1, height=3.2):
    from matplotlib.figure import Figure       # no pyplot: no global state, no display
    fig = Figure(figsize=(7.5, height * rows), layout="constrained")
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    return fig, axes


def plot_result(result, folder, title: str = "") -> list[Path]:
    """tip.png, modes.png, force.png, energy.png and (eigen bases) beta.png in folder."""
    folder = Path(folder)
    t, n = result.t, result.xi.shape[1]
    saved = []

    def save(fig, name):
        fig.suptitle(title)
        fig.savefig(folder / name, dpi=110)
        saved.append(folder / name)

    fig, (ax, axl) = _figure(2, 2.6)
    ax.plot(t, result.tip * 1e3)
    ax.set_ylabel("tip deflection w(1,t) [mm]")
    axl.plot(t, result.l, label="l [m]")
    axl.plot(t, result.U, label="U = dl/dt [m/s]")
    axl.set_ylabel("axial motion")
    axl.legend()
    save(fig, "tip.png")

    fig, (ax, axd) = _figure(2, 2.8)
    for i in range(n):
        ax.plot(t, result.xi[:, i], label=f"$\\xi_{{{i + 1}}}$")
        axd.plot(t, result.xidot[:, i], label=f"$\\dot\\xi_{{{i + 1}}}$")
    ax.set_ylabel("modal position [-]")
    axd.set_ylabel("modal velocity [1/s]")
    ax.legend(ncol=min(n, 6), fontsize="small")
    axd.legend(ncol=min(n, 6), fontsize="small")
    save(fig, "modes.png")

    fig, (ax,) = _figure(1)
    ax.plot(t, result.F)
    ax.set_ylabel("axial force F [N]")
    save(fig, "force.png")

    fig, (ax, axe) = _figure(2, 2.8)
    E0 = result.E[0]
    ax.plot(t, result.E - E0, label="E − E(0)")
    ax.plot(t, result.W - result.D, "--", label="W − D")
    ax.set_ylabel("energy [J]")
    ax.legend()
    scale = np.nanmax(np.abs(result.E))
    axe.plot(t, (result.E - E0 - result.W + result.D) / scale)
    axe.set_ylabel("(E − E(0) − W + D) / max E")
    save(fig, "energy.png")

    if result.beta is not None:
        fig, (ax,) = _figure(1)
        for i in range(n):
            ax.plot(t, result.beta[:, i], label=f"$\\beta_{{{i + 1}}}$")
        ax.set_ylabel("mode root β_i [-]")
        ax.legend(ncol=min(n, 6), fontsize="small")
        save(fig, "beta.png")
    return saved
