"""Write a run's outputs (docs/scenes.md "Outputs"): trajectory.csv, summary.json, PNGs.

Everything is written into a temporary sibling of DIR and moved into place at the
end, so a run that fails part-way leaves nothing in DIR.

The output-folder rule of every command that writes a folder (OutputFolder, below): refuse
before any work an entry that the command would write and that is not its own by its own
record; never follow a symbolic link; delete only the regular files that the record lists and
that the command writes; all or nothing through staging.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import signal
import stat
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = [
    "write_outputs",
    "write_csv",
    "summary",
    "plot_result",
    "staging",
    "COLUMNS",
    "units",
    "column_reference",
    "sampling_warning",
    "earlier_run_files",
    "RUN_FILES",
    "check_out",
    "check_folder",
    "check_new_or_empty",
    "OutputFolder",
    "RUN",
]

# The columns of trajectory.csv: (name, unit, meaning); `_i` stands for i = 1 … n. summary.json's
# "units" and the column table of docs/scenes.md (tests/integration/test_docs.py) come from here.
COLUMNS = (
    ("t", "s", "output time"),
    ("l", "m", "length outside the hub"),
    ("U", "m/s", "axial speed dl/dt"),
    ("F", "N", "axial force on the beam (prescribed: what the joint must apply; force: the input)"),
    ("tip", "m", "tip deflection w(1, t)"),
    ("E", "J", "total energy T + V"),
    ("W", "J", "work of F, ∫₀ᵗ F U dt (with a rotating hub also the torque's, + ∫₀ᵗ τ θ̇ dt)"),
    ("D", "J", "energy dissipated, ∫₀ᵗ 2𝒟 dt"),
    ("xi_i", "m", "modal coordinate ξ_i (w = Σ ψ_i ξ_i with ∫ψ_i² dη = 1, so ξ is a length)"),
    ("xidot_i", "m/s", "modal velocity dξ_i/dt"),
    ("beta_i", "-", "root β_i(l) of the frequency equation (eigenfunction bases only)"),
    (
        "M_root",
        "N m",
        "bending moment at the root EI w_ss(0, t), by the momentum balance (docs/model.md \"Root loads\"; "
        "with [hub] in the turning frame)",
    ),
    ("Q_root", "N", "shear force at the root −EI w_sss(0, t) = −dM/ds, by the momentum balance"),
    (
        "tip_static",
        "m",
        "static tip deflection at the instantaneous length l(t) (0 without gravity): tip − tip_static is the "
        "vibration; with [hub] at rest relative to the hub at θ(t), θ̇(t), U(t) (gravity along the beam and the "
        "Coriolis load 2θ̇U included; initial.static's state)",
    ),
    (
        "sigma_root",
        "Pa",
        "root bending stress at the +w outer fibre, −M_root c / I (tension > 0); with beam.section only",
    ),
    ("theta", "rad", "hub angle θ (with [hub] only; 0: the beam along +X)"),
    ("omega", "rad/s", "hub rate θ̇ (with [hub] only)"),
    ("tau", "N m", "torque on the hub (prescribed or fixed hub: what it must apply; torque: the input)"),
    ("tip_X", "m", "inertial X of the tip, cos θ (r_h + l − u_f(l)) − sin θ w(1) (with [hub] only)"),
    ("tip_Y", "m", "inertial Y of the tip (up, against gravity), sin θ (r_h + l − u_f(l)) + cos θ w(1)"),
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
RUN_FILES = (
    "trajectory.csv",
    "summary.json",
    "tip.png",
    "modes.png",
    "force.png",
    "energy.png",
    "beta.png",
    "loads.png",
    "hub.png",
    "shape.csv",
    "shape.png",
    "shape.gif",
)


def check_out(out_dir, plots: bool = True, animate: bool = True) -> Path:
    """`axbeam run`'s check of its output folder (check_folder, then RUN.check for the files this
    run would write): called before any work, and again before writing.

    An entry named like an output (RUN_FILES) that an earlier run did not write is refused:
    axbeam never deletes or overwrites a user's file, it asks for another folder instead."""
    return RUN.check(out_dir, run_files(plots, animate))


def run_files(plots: bool = True, animate: bool = True) -> tuple[str, ...]:
    """The files a run with these options may write (RUN_FILES without the plots or the GIF)."""
    plots_ = {"tip.png", "modes.png", "force.png", "energy.png", "beta.png", "loads.png", "hub.png", "shape.png"}
    return tuple(n for n in RUN_FILES if (plots or n not in plots_) and (animate or n != "shape.gif"))


def _shown(text: str) -> str:
    return text if len(text) <= 100 else text[:80] + f"... ({len(text)} characters)"


def check_folder(out_dir) -> Path:
    """The absolute path of an output folder a command can write, or SceneError (one line).

    Refused: an empty name or one too long, a symbolic link (never followed, not even to a
    folder), something that is not a folder (or a path under a file), a folder or its parent
    that cannot be written. The files in it are OutputFolder.check's business."""
    from axbeam.errors import SceneError

    if not isinstance(out_dir, (str, os.PathLike)):
        raise SceneError(f"out must be a folder's path (got {out_dir!r:.60} of type {type(out_dir).__name__})")
    text = os.fspath(out_dir)
    if isinstance(text, bytes):
        text = os.fsdecode(text)
    if not text.strip():
        raise SceneError("`--out` must name a folder (got an empty path)")
    if "\0" in text:
        raise SceneError("`--out` must not contain a NUL character")
    out = Path(os.path.abspath(os.path.expanduser(text)))

    def fail(why: str):
        raise SceneError(f"`--out {_shown(text)}` {why}")

    try:
        name_max = os.pathconf(out.parent if out.parent.exists() else "/", "PC_NAME_MAX")
    except (OSError, ValueError):
        name_max = 255
    long = [part for part in out.parts if len(os.fsencode(part)) > name_max - 24]  # room for staging
    if long or len(os.fsencode(str(out))) > 4000:
        fail(
            f"is too long: a name in it has {max(len(os.fsencode(p)) for p in out.parts)} bytes, "
            f"at most {name_max - 24} are allowed (the file system's {name_max}, less room for staging)"
        )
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
    for folder in [parent, out] if out.is_dir() else [parent]:
        if not os.access(folder, os.W_OK | os.X_OK) or not _can_write(folder):
            fail(f"cannot be written: no write permission in {folder}")
    return out


def check_new_or_empty(out_dir, command: str) -> Path:
    """check_folder, and the folder new or empty (`axbeam export`: its file names depend on the
    model, so it replaces nothing)."""
    from axbeam.errors import SceneError

    out = check_folder(out_dir)
    if out.is_dir() and any(out.iterdir()):
        raise SceneError(
            f"`--out {_shown(os.fspath(out_dir))}` is not empty; `axbeam {command}` writes "
            f"into a new or empty folder only: give one"
        )
    return out


RECORD_MAX_BYTES = 64 << 20  # a record of ours is far smaller; a bigger file is not ours


def read_record(path: Path):
    """The JSON value of a regular file (never through a symbolic link, never a FIFO or device,
    at most RECORD_MAX_BYTES), else None."""
    try:
        st = os.lstat(path)
        if not stat.S_ISREG(st.st_mode) or st.st_size > RECORD_MAX_BYTES:
            return None
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
        with os.fdopen(fd, "rb") as fh:
            if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
                return None
            data = fh.read(RECORD_MAX_BYTES + 1)
        if len(data) > RECORD_MAX_BYTES:
            return None
        return json.loads(data.decode("utf-8"))
    except (OSError, ValueError, RecursionError):
        return None


def _kind(path: Path) -> str | None:
    """None (absent), "file" (a regular file), or what else is there."""
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return None
    except OSError:
        return "entry that cannot be read"
    if stat.S_ISREG(mode):
        return "file"
    return "symbolic link" if stat.S_ISLNK(mode) else "folder" if stat.S_ISDIR(mode) else "special file"


@dataclass(frozen=True)
class OutputFolder:
    """One command's output-folder rule.

    command: its name (`axbeam <command>`), written as "axbeam" into its record;
    record: the JSON file it writes into DIR that lists its "outputs" (summary.json, sweep.json, ...);
    files: every file name the command may ever write, the record among them;
    legacy: recognises a record written before records carried "axbeam" (None: no such records);
    legacy_files: what an old record without "outputs" stands for.

    A file in DIR is ours when DIR holds a record of this command (a JSON object whose "axbeam"
    is `command`, or an old record `legacy` recognises) that lists the file's name, and the name
    is one of `files` (a record is data, not a licence). check() refuses any entry the command
    would write that is not a regular file of ours; staging() replaces the earlier run's files
    (ours, regular files only) as a whole and keeps everything else byte for byte."""

    command: str
    record: str
    files: tuple[str, ...]
    legacy: object = None
    legacy_files: tuple[str, ...] = ()

    def ours(self, out) -> set[str]:
        """The names in DIR that an earlier run of this command wrote, by its own record."""
        info = read_record(Path(out) / self.record)
        if not isinstance(info, dict):
            return set()
        if "axbeam" in info:
            if info["axbeam"] != self.command:
                return set()
            names = info.get("outputs")
        elif self.legacy is not None and self.legacy(info):
            names = info.get("outputs", list(self.legacy_files))
        else:
            return set()
        names = names if isinstance(names, list) else []
        return {n for n in names if isinstance(n, str) and n in self.files} | {self.record}

    def earlier(self, out) -> list[Path]:
        """The earlier run's files to replace: regular files (not links) that are ours."""
        out = Path(out)
        return [out / n for n in sorted(self.ours(out)) if _kind(out / n) == "file"]

    def check(self, out_dir, writes=None) -> Path:
        """check_folder, and no entry named like one of `writes` (default: all files) that is not
        a regular file of an earlier run of this command; SceneError (one line) naming them."""
        from axbeam.errors import SceneError

        out = check_folder(out_dir)
        writes = self.files if writes is None else tuple(writes)
        stray = sorted(set(writes) - set(self.files))
        if stray:
            raise ValueError(f"{self.command} writes {stray}, which are not among its files {self.files}")
        if not out.is_dir():
            return out
        ours = self.ours(out)
        clash = []
        for name in dict.fromkeys((*writes, self.record)):
            kind = _kind(out / name)
            if kind is None or (kind == "file" and name in ours):
                continue
            clash.append(name if kind == "file" else f"{name} (a {kind})")
        if clash:
            raise SceneError(
                f"`--out {_shown(os.fspath(out_dir))}` holds {', '.join(clash)}: not a file that "
                f"`axbeam {self.command}` wrote there by the {self.record} of an earlier run; axbeam never "
                f"replaces, deletes or follows a user's entry: move it or choose another folder"
            )
        return out

    @contextlib.contextmanager
    def staging(self, out_dir, writes=None):
        """check(), then a temporary sibling folder to write into; on success its files replace
        the earlier run's (checked again first), else nothing in DIR changes."""
        out = self.check(out_dir, writes)
        with staging(out, previous=self.earlier) as tmp:
            yield tmp
            written = sorted(p.name for p in tmp.iterdir())
            stray = sorted(set(written) - set(self.files))
            if stray:
                raise ValueError(f"{self.command} wrote {stray}, which are not among its files {self.files}")
            self.check(out, written)  # the folder may have changed during the run

    def write_record(self, tmp: Path, info: dict) -> dict:
        """The record into the staging folder: info with "axbeam" and "outputs" (the files staged
        so far and the record; write it last). Returns what was written."""
        names = sorted({p.name for p in Path(tmp).iterdir()} | {self.record})
        info = {
            "axbeam": self.command,
            **{k: v for k, v in info.items() if k not in ("axbeam", "outputs")},
            "outputs": names,
        }
        (Path(tmp) / self.record).write_text(json.dumps(_clean(info), indent=1) + "\n", encoding="utf-8")
        return info


def _old_run_summary(info: dict) -> bool:
    return {"scene", "model", "energy_balance_error"} <= set(info) and "residual_vibration_energy_J" not in info


RUN = OutputFolder("run", "summary.json", RUN_FILES, legacy=_old_run_summary, legacy_files=RUN_FILES)


def _can_write(folder: Path) -> bool:
    """A folder can be created in folder (and is removed again): root on a read-only file system,
    /proc and the like fail here, where os.access says yes."""
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".axbeam-probe-", dir=folder))
        return True
    except OSError:
        return False


def write_outputs(result, scene, out_dir, plots: bool = True, extra: dict | None = None, animate: bool = False) -> Path:
    """Write trajectory.csv, shape.csv, summary.json, (unless plots=False) the PNGs and (animate)
    shape.gif into out_dir.

    An earlier run's outputs in out_dir (see earlier_run_files) are removed as a whole, so a
    --no-plots run leaves no old PNGs; files the user put there are kept, and a folder holding a
    file named like an output that no earlier run wrote is refused (check_out)."""
    with RUN.staging(out_dir, run_files(plots, animate)) as tmp:
        write_csv(result, tmp / "trajectory.csv")
        from axbeam.runtime.outputs.shape import write_animation, write_shape_csv

        write_shape_csv(result, tmp / "shape.csv")
        if plots:
            plot_result(plot_sampling(result, scene), tmp, title=scene.name)
        if animate:
            write_animation(result, tmp / "shape.gif", title=scene.name)
        RUN.write_record(tmp, summary(result, scene, extra))
    return Path(out_dir)


def earlier_run_files(out: Path) -> list[Path]:
    """The files an earlier `axbeam run` wrote into out (RUN.earlier): only if out holds a
    summary.json of ours ("axbeam": "run", or an older one with "scene", "model" and
    "energy_balance_error"); then the names its "outputs" lists (older summaries: RUN_FILES) that
    are in RUN_FILES. Regular files only, never a link or a folder."""
    return RUN.earlier(out)


@contextlib.contextmanager
def staging(out_dir, previous=None):
    """A temporary sibling folder of out_dir; its files go into out_dir only when the block succeeds.

    A missing out_dir is replaced by the folder; an existing one receives the files one by one
    (other files in it are kept; never through a symbolic link). previous(out_dir), if given,
    lists an earlier run's files: the new files may replace them, and those not replaced are
    removed (on success only, after the new ones are in place). Use OutputFolder.staging, which
    checks the folder first."""
    out = Path(out_dir)
    if out.is_symlink() or (out.exists() and not out.is_dir()):
        from axbeam.errors import SceneError

        raise SceneError(f"`--out {out}` is a symbolic link or not a folder")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes it 0700
        yield tmp
        earlier = previous(out) if previous is not None and out.is_dir() and not out.is_symlink() else []
        _move_into_place(tmp, out, earlier)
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
        "max_abs_M_root": None if result.M_root is None else float(np.nanmax(np.abs(result.M_root))),
        "max_abs_Q_root": None if result.Q_root is None else float(np.nanmax(np.abs(result.Q_root))),
        "peaks": peaks(result),
        "damping": damping_summary(scene),
        "stats": result.stats,
        "units": units(result.columns()),  # of the trajectory.csv columns
    }
    warning = sampling_warning(result, scene) if result.success else None
    out["warnings"] = [warning] if warning else []
    out.update(extra or {})
    return out


def damping_summary(scene) -> dict | None:
    """The damping the run used: alpha [1/s], kv [s] (from damping.zeta when given) and ζ_1, ζ_2
    at the scene's reference length (damping.l_ref, else l0); None without damping."""
    from axbeam.models import beam_frequencies, damping_parameters, damping_ratios

    e = scene.effects
    if not (e.damping or e.mass_damping):
        return None
    alpha, kv = damping_parameters(scene)
    d = scene.damping
    l_ref = d.l_ref if d is not None and d.l_ref is not None else scene.beam.l0
    return {
        "model": d.model if d is not None else "kelvin-voigt",
        "alpha": float(alpha) if e.mass_damping else 0.0,
        "kv": float(kv) if e.damping else 0.0,
        "l_ref": float(l_ref),
        "zeta_at_l_ref": [float(z) for z in damping_ratios(scene, beam_frequencies(scene, l_ref))],
    }


def peaks(result) -> dict:
    """The largest |value| of tip, M_root, Q_root and sigma_root with its sign and time (summary.json
    "peaks": {"tip": {"value": ..., "t": ...}, ...}); an output a run lacks is left out."""
    out = {}
    for name in ("tip", "M_root", "Q_root", "sigma_root"):
        x = getattr(result, name)
        if x is None or not np.isfinite(x).any():
            continue
        k = int(np.nanargmax(np.abs(x)))
        out[name] = {"value": float(x[k]), "t": float(result.t[k])}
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
    return (
        f"dt_out = {dt:g} s under-samples mode {mode} (f_{mode} = {f_max:.4g} Hz at l = {length:.4g} m, "
        f"amplitude {share:.2g} of the largest): the output rows alias it (the plots are drawn "
        f"from a finer grid); time.dt_out < {1 / (2 * f_max):.3g} s resolves it"
    )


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
    fine = t[:-1, None] + np.diff(t)[:, None] * (np.arange(per_output) / per_output)  # holds t exactly
    return result.resampled(np.r_[fine.ravel(), t[-1]])


def fastest_excited_mode(result, scene):
    """(f_max [Hz], mode, l [m], amplitude share) of the fastest mode with an amplitude of at least
    EXCITED of the largest, or None. f_i = ω_i/2π, the fixed-length frequencies, at the shortest
    and longest l of the run; the amplitudes are max |ξ_i| (hermite-fe: the coordinates of the
    l_min eigenvectors)."""
    from axbeam.models import scene_basis
    from axbeam.modes import modes_report

    t, l = np.asarray(result.t, float), np.asarray(result.l, float)
    ok = np.isfinite(l)
    if t.size < 2 or not ok.any():
        return None
    basis, b = scene_basis(scene), scene.beam
    lengths = sorted({float(l[ok].min()), float(l[ok].max())})
    reports = [modes_report(basis, x, b.EI, b.rho_A) for x in lengths]
    f = np.array([r["f"] for r in reports])  # (lengths, modes)
    xi = np.asarray(result.xi, float)[ok]
    if not basis.is_eigen:
        from scipy.linalg import eigh

        Mm, K = basis.matrices(lengths[0])
        _, V = eigh(b.EI * K, Mm)  # Vᵀ Mm V = I: ξ = V a, a = Vᵀ Mm ξ
        xi = xi @ (Mm @ V)
    amplitude = np.max(np.abs(xi), axis=0)
    if not amplitude.max() > 0:
        return None
    excited = np.flatnonzero(amplitude >= EXCITED * amplitude.max())
    f_exc = f[:, excited]
    j, k = np.unravel_index(np.argmax(f_exc), f_exc.shape)
    return float(f_exc[j, k]), int(excited[k]) + 1, lengths[j], float(amplitude[excited[k]] / amplitude.max())


def _model_info(scene) -> dict:
    from axbeam.models import scene_spec
    from axbeam.spec import model_key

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


def _move_into_place(tmp: Path, out: Path, earlier=()) -> None:
    """tmp's files into out: a missing out becomes tmp; into an existing folder (kept itself: its
    permissions, owner and inode) each file replaces only an absent name or a regular file of
    `earlier`, all checked before anything moves; then the files of `earlier` not replaced are
    removed. SIGINT and SIGTERM wait until the moves are done (all or nothing)."""
    from axbeam.errors import SceneError

    if not os.path.lexists(out):
        os.replace(tmp, out)
        return
    if out.is_symlink() or not out.is_dir():
        raise SceneError(f"`--out {out}` is a symbolic link or not a folder")
    earlier = {Path(p).name for p in earlier}
    items = sorted(tmp.iterdir())
    for item in items:  # nothing moves unless every target may be replaced
        kind = _kind(out / item.name)
        if kind is not None and not (kind == "file" and item.name in earlier):
            raise SceneError(
                f"`--out {out}` holds {item.name}"
                + ("" if kind == "file" else f" (a {kind})")
                + ", which axbeam did not write; move it or choose another folder"
            )
    blocked = {signal.SIGINT, signal.SIGTERM}
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, blocked)
    except (AttributeError, OSError, ValueError):
        old = None
    try:
        for item in items:
            os.replace(item, out / item.name)
        for name in sorted(earlier - {item.name for item in items}):
            if _kind(out / name) == "file":
                (out / name).unlink(missing_ok=True)
    finally:
        if old is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


# ----------------------------------------------------------------------------- plots


def new_figure(rows=1, height=3.2):
    from matplotlib.figure import Figure  # no pyplot: no global state, no display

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

    fig, (ax, axl) = new_figure(2, 2.6)
    ax.plot(t, result.tip * 1e3, label="tip")
    static = result.tip_static
    if static is not None and np.any(static != 0):
        ax.plot(t, static * 1e3, "--", label="static at l(t)")
        ax.legend()
    ax.set_ylabel("tip deflection w(1,t) [mm]")
    axl.plot(t, result.l, label="l [m]")
    axl.plot(t, result.U, label="U = dl/dt [m/s]")
    axl.set_ylabel("axial motion")
    axl.legend()
    save(fig, "tip.png")

    # |ξ_i| on a log scale: the higher modes are orders of magnitude below mode 1 (w = Σ ψ_i ξ_i
    # with ∫ψ_i² dη = 1, so ξ is in metres and ξ̇ in m/s)
    fig, (ax, axd) = new_figure(2, 2.8)
    for i in range(n):
        for a, data, name in ((ax, result.xi, "\\xi"), (axd, result.xidot, "\\dot\\xi")):
            y = np.abs(data[:, i])
            (line,) = a.plot(t, _envelope(y), lw=1.2, label=f"$|{name}_{{{i + 1}}}|$")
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

    fig, (ax,) = new_figure(1)
    ax.plot(t, result.F)
    ax.set_ylabel("axial force F [N]")
    save(fig, "force.png")

    fig, (ax, axe) = new_figure(2, 2.8)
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
        fig, (ax,) = new_figure(1)
        for i in range(n):
            ax.plot(t, result.beta[:, i], label=f"$\\beta_{{{i + 1}}}$")
        ax.set_ylabel("mode root β_i [-]")
        ax.legend(ncol=min(n, 6), fontsize="small")
        save(fig, "beta.png")

    if result.M_root is not None:
        fig, (ax, axq) = new_figure(2, 2.6)
        ax.plot(t, result.M_root)
        ax.set_ylabel("root moment M_root [N m]")
        axq.plot(t, result.Q_root)
        axq.set_ylabel("root shear Q_root [N]")
        save(fig, "loads.png")

    if result.theta is not None:
        fig, (ax, axt, axp) = new_figure(3, 2.4)
        ax.plot(t, result.theta, label="θ [rad]")
        ax.plot(t, result.omega, label="θ̇ [rad/s]")
        ax.set_ylabel("hub")
        ax.legend()
        axt.plot(t, result.tau)
        axt.set_ylabel("hub torque τ [N m]")
        axp.plot(t, result.tip_X, label="tip X")
        axp.plot(t, result.tip_Y, label="tip Y")
        axp.set_ylabel("tip, inertial [m]")
        axp.legend()
        save(fig, "hub.png")

    if result.scene is not None:
        from axbeam.runtime.outputs.shape import shape_figure

        saved["shape.png"] = shape_figure(result, title)
    return saved
