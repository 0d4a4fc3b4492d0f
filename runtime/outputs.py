"""Write a run's outputs (docs/scenes.md "Outputs"): trajectory.csv, summary.json, PNGs.

Everything is written into a temporary sibling of DIR and moved into place at the
end, so a run that fails part-way leaves nothing in DIR.
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import stat
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["write_outputs", "write_csv", "summary", "plot_result", "staging", "COLUMNS", "units",
           "column_reference", "sampling_warning", "earlier_run_files", "RUN_FILES", "check_out"]

# The columns of trajectory.csv: (name, unit, meaning); `_i` stands for i = 1 … n. summary.json's
# "units" and the column table of docs/scenes.md (tests/test_docs.py) come from here.
COLUMNS = (
    ("t", "s", "output time"),
    ("l", "m", "length outside the hub"),
    ("U", "m/s", "axial speed dl/dt"),
    ("F", "N", "axial force on the beam (prescribed: what the joint must apply; force: the input)"),
    ("tip", "m", "tip deflection w(1, t)"),
    ("E", "J", "total energy T + V"),
    ("W", "J", "work of F, ∫₀ᵗ F U dt"),
    ("D", "J", "energy dissipated, ∫₀ᵗ 2𝒟 dt"),
    ("xi_i", "m", "modal coordinate ξ_i (w = Σ ψ_i ξ_i with ∫ψ_i² dη = 1, so ξ is a length)"),
    ("xidot_i", "m/s", "modal velocity dξ_i/dt"),
    ("beta_i", "-", "root β_i(l) of the frequency equation (eigenfunction bases only)"),
)


def units(names) -> dict[str, str]:
    """The unit of each output column name ("xi_3" -> "m")."""
    table = {name: unit for name, unit, _ in COLUMNS}
    return {c: table[c if c in table else c.rsplit("_", 1)[0] + "_i"] for c in names}


def column_reference() -> str:
    """The trajectory.csv columns as a Markdown table (a generated block of docs/scenes.md)."""
    rows = ["| column | unit | meaning |", "|---|---|---|"]
    rows += [f"| `{name}` | {unit} | {meaning} |" for name, unit, meaning in COLUMNS]
    return "\n".join(rows) + "\n"


# Every file `axbeam run` writes; an earlier run's files are recognised by these names (or by the
# "outputs" list of its summary.json) and replaced as a whole, never anything else in the folder.
RUN_FILES = ("trajectory.csv", "summary.json", "tip.png", "modes.png", "force.png", "energy.png", "beta.png")


def check_out(out_dir, plots: bool = True) -> Path:
    """Refuse (SceneError, one line) an output folder the run could not write, or could only write
    by touching what the user put there; called before any work, and again before writing.

    Refused: an empty name or one too long, a symbolic link, something that is not a folder (or a
    path under a file), a folder or its parent that cannot be written, and a folder holding an
    entry named like an output (RUN_FILES) that an earlier run did not write: axbeam never
    deletes or overwrites a user's file, it asks for another folder instead."""
    from ..errors import SceneError
    if not isinstance(out_dir, (str, os.PathLike)):
        raise SceneError(f"out must be a folder's path (got {out_dir!r:.60} of type {type(out_dir).__name__})")
    text = os.fspath(out_dir)
    if not text.strip():
        raise SceneError("`--out` must name a folder (got an empty path)")
    out = Path(os.path.abspath(os.path.expanduser(text)))

    def fail(why: str):
        shown = text if len(text) <= 100 else text[:80] + f"... ({len(text)} characters)"
        raise SceneError(f"`--out {shown}` {why}")

    try:
        name_max = os.pathconf(out.parent if out.parent.exists() else "/", "PC_NAME_MAX")
    except (OSError, ValueError):
        name_max = 255
    long = [part for part in out.parts if len(os.fsencode(part)) > name_max - 24]   # room for staging
    if long or len(os.fsencode(str(out))) > 4000:
        fail(f"is too long: a name in it has {max(len(os.fsencode(p)) for p in out.parts)} bytes, "
             f"at most {name_max - 24} are allowed (the file system's {name_max}, less room for staging)")
    if out.is_symlink():
        fail("is a symbolic link; give the folder it points to, or a new name")
    # the nearest existing ancestor: a file there means the path is under a file
    existing = out
    while not os.path.lexists(existing):
        existing = existing.parent
    if existing != out and not existing.is_dir():
        fail(f"is under {existing}, which is a file, not a folder")
    if existing == out and not out.is_dir():
        fail("exists and is not a folder")
    parent = out.parent if out.exists() else existing
    for folder in ([parent, out] if out.is_dir() else [parent]):
        if not os.access(folder, os.W_OK | os.X_OK) or not _can_write(folder):
            fail(f"cannot be written: no write permission in {folder}")
    if out.is_dir():
        ours = {p.name for p in earlier_run_files(out)}
        names = RUN_FILES if plots else ("trajectory.csv", "summary.json")
        clash = [name for name in names if os.path.lexists(out / name) and name not in ours]
        if clash:
            fail(f"holds {', '.join(clash)}, which axbeam did not write (no summary.json of an earlier "
                 f"run lists it); axbeam never replaces a user's file: move it or choose another folder")
    return out


def _can_write(folder: Path) -> bool:
    """A folder can be created in folder (and is removed again): root on a read-only file system,
    /proc and the like fail here, where os.access says yes."""
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".axbeam-probe-", dir=folder))
        return True
    except OSError:
        return False


def write_outputs(result, scene, out_dir, plots: bool = True, extra: dict | None = None) -> Path:
    """Write trajectory.csv, summary.json and (unless plots=False) the PNGs into out_dir.

    An earlier run's outputs in out_dir (see earlier_run_files) are removed as a whole, so a
    --no-plots run leaves no old PNGs; files the user put there are kept, and a folder holding a
    file named like an output that no earlier run wrote is refused (check_out)."""
    check_out(out_dir, plots)
    with staging(out_dir, previous=earlier_run_files) as tmp:
        write_csv(result, tmp / "trajectory.csv")
        if plots:
            plot_result(plot_sampling(result, scene), tmp, title=scene.name)
        info = summary(result, scene, extra)
        info["outputs"] = sorted([p.name for p in tmp.iterdir()] + ["summary.json"])
        text = json.dumps(_clean(info), indent=1) + "\n"
        (tmp / "summary.json").write_text(text, encoding="utf-8")
    return Path(out_dir)


def earlier_run_files(out: Path) -> list[Path]:
    """The files an earlier `axbeam run` wrote into out: only if out holds a summary.json of ours
    (a JSON object with "scene", "model" and "energy_balance_error"); then the names its "outputs"
    lists, or (older summaries) the names in RUN_FILES. Plain file names only, never a folder."""
    try:
        info = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    if not (isinstance(info, dict) and {"scene", "model", "energy_balance_error"} <= set(info)):
        return []
    names = info.get("outputs")
    names = names if isinstance(names, list) else list(RUN_FILES)
    names = {n for n in names if isinstance(n, str) and n in RUN_FILES} | {"summary.json"}
    return [out / n for n in sorted(names) if (out / n).is_file() and not (out / n).is_symlink()]


@contextlib.contextmanager
def staging(out_dir, previous=None):
    """A temporary sibling folder of out_dir; its files go into out_dir only when the block succeeds.

    A missing or empty out_dir is replaced by the folder; a non-empty one receives
    the files one by one (other files in it are kept). previous(out_dir), if given, lists
    an earlier run's files, removed (on success only) before the new ones move in."""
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
        if previous is not None and out.is_dir():
            for path in previous(out):
                path.unlink(missing_ok=True)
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
        "units": units(result.columns()),          # of the trajectory.csv columns
    }
    warning = sampling_warning(result, scene) if result.success else None
    out["warnings"] = [warning] if warning else []
    out.update(extra or {})
    return out


# A mode counts as excited when its largest amplitude over the run is at least this share of the
# largest modal amplitude: smaller ones stay below 0.1 % of every output (the retraction scene's
# modes 2, 3, 4 are 3.7e-3, 4.4e-4, 1.2e-4 of mode 1).
EXCITED = 1e-3


def sampling_warning(result, scene) -> str | None:
    """One line when dt_out under-samples the fastest excited mode (Nyquist: dt_out < 1/(2 f_max)),
    else None."""
    fastest = fastest_excited_mode(result, scene)
    if fastest is None:
        return None
    f_max, mode, length, share = fastest
    dt = float(result.t[1] - result.t[0])
    if dt <= 1 / (2 * f_max):
        return None
    return (f"dt_out = {dt:g} s under-samples mode {mode} (f_{mode} = {f_max:.4g} Hz at l = {length:.4g} m, "
            f"amplitude {share:.2g} of the largest): the output rows alias it (the plots are drawn "
            f"from a finer grid); time.dt_out < {1 / (2 * f_max):.3g} s resolves it")


PLOT_POINTS_PER_PERIOD, PLOT_MAX_POINTS = 8, 200_000


def plot_sampling(result, scene):
    """The run to plot: itself, or, when dt_out under-samples the fastest excited mode, the run
    integrated again on a refinement of its output grid with at least PLOT_POINTS_PER_PERIOD
    points per period of that mode (the output times among them)."""
    fastest = fastest_excited_mode(result, scene) if result.success and result.problem is not None else None
    dt = result.t[1] - result.t[0]
    if fastest is None or dt * fastest[0] <= 0.5:
        return result
    per_output = int(np.ceil(dt * fastest[0] * PLOT_POINTS_PER_PERIOD))
    per_output = max(1, min(per_output, PLOT_MAX_POINTS // (result.t.size - 1)))
    t = result.t
    fine = t[:-1, None] + np.diff(t)[:, None] * (np.arange(per_output) / per_output)    # holds t exactly
    return result.resampled(np.r_[fine.ravel(), t[-1]])


def fastest_excited_mode(result, scene):
    """(f_max [Hz], mode, l [m], amplitude share) of the fastest mode with an amplitude of at least
    EXCITED of the largest, or None. f_i = ω_i/2π, the fixed-length frequencies, at the shortest
    and longest l of the run; the amplitudes are max |ξ_i| (hermite-fe: the coordinates of the
    l_min eigenvectors)."""
    from ..models import scene_basis
    from ..modes import modes_report
    t, l = np.asarray(result.t, float), np.asarray(result.l, float)
    ok = np.isfinite(l)
    if t.size < 2 or not ok.any():
        return None
    basis, b = scene_basis(scene), scene.beam
    lengths = sorted({float(l[ok].min()), float(l[ok].max())})
    reports = [modes_report(basis, x, b.EI, b.rho_A) for x in lengths]
    f = np.array([r["f"] for r in reports])                 # (lengths, modes)
    xi = np.asarray(result.xi, float)[ok]
    if not basis.is_eigen:
        from scipy.linalg import eigh
        Mm, K = basis.matrices(lengths[0])
        _, V = eigh(b.EI * K, Mm)                          # Vᵀ Mm V = I: ξ = V a, a = Vᵀ Mm ξ
        xi = xi @ (Mm @ V)
    amplitude = np.max(np.abs(xi), axis=0)
    if not amplitude.max() > 0:
        return None
    excited = np.flatnonzero(amplitude >= EXCITED * amplitude.max())
    f_exc = f[:, excited]
    j, k = np.unravel_index(np.argmax(f_exc), f_exc.shape)
    return float(f_exc[j, k]), int(excited[k]) + 1, lengths[j], float(amplitude[excited[k]] / amplitude.max())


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
        os.chmod(tmp, stat.S_IMODE(out.stat().st_mode))     # the replaced folder's permissions kept
        out.rmdir()
        os.replace(tmp, out)
        return
    for item in tmp.iterdir():              # a non-empty DIR: replace our files only
        target = out / item.name
        if target.is_dir() and not target.is_symlink():
            from ..errors import SceneError     # never a user's folder (check_out refuses it first)
            raise SceneError(f"`--out {out}` holds a folder {item.name}, which axbeam did not write")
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


def _envelope(y: np.ndarray) -> np.ndarray:
    """The upper envelope of |y| >= 0: its local maxima joined linearly (held before the first
    and after the last)."""
    ok = np.isfinite(y)
    if ok.sum() < 3:
        return y
    k = np.flatnonzero(ok)
    v = y[k]
    peak = np.r_[False, (v[1:-1] >= v[:-2]) & (v[1:-1] >= v[2:]), False]
    if not peak.any():
        return y
    return np.interp(np.arange(y.size), k[peak], v[peak])


def plot_result(result, folder, title: str = "") -> list[Path]:
    """tip.png, modes.png, force.png, energy.png and (eigen bases) beta.png in folder."""
    folder, saved = Path(folder), []
    for name, fig in figures(result, title).items():
        fig.savefig(folder / name, dpi=110)
        saved.append(folder / name)
    return saved


def figures(result, title: str = "") -> dict:
    """The plots of a run as matplotlib Figures, by file name (tip.png, modes.png, ...)."""
    t, n = result.t, result.xi.shape[1]
    saved = {}

    def save(fig, name):
        fig.suptitle(title)
        saved[name] = fig

    fig, (ax, axl) = _figure(2, 2.6)
    ax.plot(t, result.tip * 1e3)
    ax.set_ylabel("tip deflection w(1,t) [mm]")
    axl.plot(t, result.l, label="l [m]")
    axl.plot(t, result.U, label="U = dl/dt [m/s]")
    axl.set_ylabel("axial motion")
    axl.legend()
    save(fig, "tip.png")

    # |ξ_i| on a log scale: the higher modes are orders of magnitude below mode 1 (w = Σ ψ_i ξ_i
    # with ∫ψ_i² dη = 1, so ξ is in metres and ξ̇ in m/s)
    fig, (ax, axd) = _figure(2, 2.8)
    for i in range(n):
        for a, data, name in ((ax, result.xi, "\\xi"), (axd, result.xidot, "\\dot\\xi")):
            y = np.abs(data[:, i])
            line, = a.plot(t, _envelope(y), lw=1.2, label=f"$|{name}_{{{i + 1}}}|$")
            a.plot(t, y, lw=0.4, alpha=0.35, color=line.get_color())
    for a, data in ((ax, result.xi), (axd, result.xidot)):
        peak = np.nanmax(np.abs(data))
        if peak > 0:
            a.set_yscale("log")
            a.set_ylim(peak * 1e-7, peak * 3)
    ax.set_ylabel("|modal position ξ_i| [m]")
    axd.set_ylabel("|modal velocity ξ̇_i| [m/s]")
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
