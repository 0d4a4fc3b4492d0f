"""`axbeam paper`: the figures of the paper's section 5 from the shipped scenes.

fig2 modal positions (extension), fig3 tip deflection (retraction, with a
hermite-fe FEM run), fig4/fig5 mode-1 position/velocity, fig6 frozen-time mode-1
eigenvalues of [[0, I], [-A_p, -A_v]] (eq. 35), fig7 F, fig8 beta_i; paper.json
holds the numbers. Where the independent reference trajectories are found
(axbeam/data/reference, shipped with the package; AXBEAM_REFERENCE overrides) they are
drawn dashed.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

from axbeam.errors import SolverError
from axbeam.scene import load_scene
from axbeam.runtime.outputs.files import OutputFolder, new_figure
from axbeam.runtime.studies.stability import frozen_eigenvalues
from axbeam.runtime.integrate.simulate import Problem, simulate

__all__ = ["paper_figures", "frozen_eigenvalues"]

REPO = Path(__file__).resolve().parents[2]  # the repository (runtime/studies/paper.py)
CASES = ("extension", "retraction")
# the output-folder rule (outputs.OutputFolder): paper.json ("axbeam": "paper") lists the figures
FOLDER = OutputFolder("paper", "paper.json", tuple(f"fig{k}.png" for k in range(2, 9)) + ("paper.json",))
FEM = {"modes.basis": "hermite-fe", "modes.n": 8}  # 4 cubic elements: a minute to build, seconds to run
DT_OUT = 0.001  # denser than the scenes' 0.01 s: the 114 rad/s end of the retraction needs it


def _reference_dir() -> Path:
    """The independent reference trajectories shipped with the package (AXBEAM_REFERENCE overrides)."""
    from axbeam.data import REFERENCE_DIR

    return Path(os.environ.get("AXBEAM_REFERENCE") or REFERENCE_DIR)


def _reference(case: str):
    path = _reference_dir() / f"paper-{case}.csv"
    if not path.is_file():
        return None
    data = np.genfromtxt(path, delimiter=",", names=True)
    return {name: data[name] for name in data.dtype.names}


def mode1(lams: np.ndarray) -> np.ndarray:
    """Per row, the eigenvalue with Im >= 0 of the pair with the smallest |Im| ("mode 1")."""
    score = np.where(lams.imag >= 0, np.abs(lams.imag), np.inf)
    return lams[np.arange(lams.shape[0]), np.argmin(score, axis=1)]


def _run(scene, log):
    t0 = time.perf_counter()
    problem = Problem(scene, log=log)
    result = simulate(scene, problem=problem)
    if not result.success:
        raise SolverError(f"{scene.name}: integration failed ({result.method}): {result.message}")
    return problem, result, time.perf_counter() - t0


def _fem_scene(scene, problem, result):
    """The retraction scene on hermite-fe, starting from the same deflection xi_1 psi_1(eta; l(0))."""
    fem = scene.replace(**FEM)
    N = FEM["modes.n"] // 2
    eta = np.arange(1, N + 1) / N
    l0 = float(result.l[0])
    w = result.xi[0] @ problem.basis.shapes(eta, l0)  # nodal deflection and eta-slope
    dw = result.xi[0] @ problem.basis.shapes(eta, l0, d_eta=1)
    xi = np.column_stack([w, dw]).ravel()
    return fem.replace(
        **{"initial.V0": None, "initial.xi": [float(x) for x in xi], "initial.xidot": [0.0] * FEM["modes.n"]}
    )


def _last_crossing(t, w) -> float:
    """Time of the last downward zero crossing of the tip w(t) (earlier = higher frequency)."""
    i = np.flatnonzero((w[:-1] > 0) & (w[1:] <= 0))[-1]
    return float(t[i] + (t[i + 1] - t[i]) * w[i] / (w[i] - w[i + 1]))


def _signs(x: np.ndarray) -> str:
    if np.all(x < 0):
        return "negative throughout"
    if np.all(x > 0):
        return "positive throughout"
    return f"mixed ({np.mean(x < 0):.0%} of output times negative)"


def paper_figures(out_dir, scenes_dir=None, n: int | None = None, fem: bool = True, log=None) -> dict:
    """Run both paper scenes, write fig2.png ... fig8.png and paper.json into out_dir; return the numbers."""
    FOLDER.check(out_dir)  # before any work
    log = log or (lambda msg: print(msg, file=sys.stderr))
    scenes_dir = Path(scenes_dir or REPO / "scenes")
    over = [f"time.dt_out={DT_OUT}"] + ([f"modes.n={n}"] if n else [])
    runs, numbers = {}, {"cases": {}, "dt_out": DT_OUT, "reference_dir": None}
    for case in CASES:
        scene = load_scene(scenes_dir / f"paper-{case}.toml", over)
        problem, r, wall = _run(scene, log)
        lam1 = mode1(frozen_eigenvalues(problem, r))
        ref = _reference(case)
        runs[case] = (scene, problem, r, lam1, ref)
        tipmax = float(np.max(np.abs(r.tip)))
        c = {
            "scene": scene.name,
            "n": scene.modes.n,
            "method": r.method,
            "wall_time_s": wall,
            "max_abs_tip_m": tipmax,
            "F_min_N": float(r.F.min()),
            "F_max_N": float(r.F.max()),
            "F_negative_throughout": bool(np.all(r.F < 0)),
            "re_lambda1_min": float(lam1.real.min()),
            "re_lambda1_max": float(lam1.real.max()),
            "re_lambda1_sign": _signs(lam1.real),
            "im_lambda1_range": [float(lam1.imag.min()), float(lam1.imag.max())],
            "energy_balance_error": r.energy_error,
            "max_abs_xi": [float(x) for x in np.max(np.abs(r.xi), axis=0)],
        }
        k = np.rint(ref["t"] / DT_OUT).astype(int) if ref is not None else None
        if k is not None and k.max() < r.t.size and np.allclose(r.t[k], ref["t"], atol=1e-9):
            numbers["reference_dir"] = str(_reference_dir())  # compared at the reference's times
            c["reference_file"] = f"paper-{case}.csv"
            for col in ("tip", "F", "xi_1"):
                mine = r.columns()[col][k]
                c[f"reference_{col}_error_rel"] = float(np.max(np.abs(mine - ref[col])) / np.max(np.abs(ref[col])))
        numbers["cases"][case] = c

    fem_run = None
    if fem:
        scene, problem, r = runs["retraction"][:3]
        try:
            fs = _fem_scene(scene, problem, r)
            log(f"axbeam paper: FEM run {FEM} (the first run generates its model) ...")
            fp, fr, wall = _run(fs, log)
            fem_run = fr
            numbers["fem"] = {
                "basis": FEM["modes.basis"],
                "n": FEM["modes.n"],
                "wall_time_s": wall,
                "E0_J": float(fr.E[0]),
                "E0_assumed_modes_J": float(r.E[0]),
                "max_abs_tip_m": float(np.max(np.abs(fr.tip))),
                "max_tip_difference_rel": float(np.max(np.abs(fr.tip - r.tip)) / np.max(np.abs(r.tip))),
                "last_zero_crossing_s": {
                    "fem": _last_crossing(fr.t, fr.tip),
                    "assumed_modes": _last_crossing(r.t, r.tip),
                },
                "energy_balance_error": fr.energy_error,
            }
        except Exception as exc:  # an optional overlay: report and go on
            numbers["fem"] = {"skipped": f"{type(exc).__name__}: {exc}"}
            log(f"axbeam paper: FEM overlay skipped: {exc}")

    converged = _converged_fem()
    if converged is not None:
        r = runs["retraction"][2]
        k = np.rint(converged["t"] / DT_OUT).astype(int)
        finest = converged["tips"][max(converged["tips"])]
        numbers["fem_converged"] = {
            "source": converged["source"],
            "elements": max(converged["tips"]),
            "mesh_error_estimate_rel": converged["error"]["finest_error_estimate"],
            "h4_asymptotic": converged["error"]["h4_asymptotic"],
            "successive_differences_rel": converged["error"]["differences"],
            "max_tip_difference_rel": float(np.max(np.abs(finest - r.tip[k])) / np.max(np.abs(r.tip))),
            # both sampled at the stored run's times (the interpolated crossing depends on them)
            "last_zero_crossing_s": {
                "fem": _last_crossing(converged["t"], finest),
                "assumed_modes": _last_crossing(converged["t"], r.tip[k]),
            },
        }

    with FOLDER.staging(out_dir) as tmp:
        _figures(runs, fem_run, converged, tmp)
        FOLDER.write_record(tmp, numbers)  # last: it lists the figures
    return numbers


def mesh_convergence(tips: dict) -> dict:
    """Tip differences between successive meshes (relative to max|tip| of the finest) and the
    finest mesh's error: by Richardson extrapolation at h^4 (cubic elements) while the last two
    differences fall by 12-20x (h^4: 16), else the last difference itself (something other than
    the mesh, such as the integration, has reached the size of the mesh error)."""
    els = sorted(tips)
    scale = np.abs(tips[els[-1]]).max()
    step = [float(np.abs(tips[a] - tips[b]).max() / scale) for a, b in zip(els, els[1:])]
    diffs = {f"{a}-{b}": d for a, b, d in zip(els, els[1:], step)}
    limit = tips[els[-1]] + (tips[els[-1]] - tips[els[-2]]) / 15.0
    estimate = float(np.abs(tips[els[-1]] - limit).max() / scale)
    asymptotic = len(step) < 2 or 12 <= step[-2] / step[-1] <= 20
    return {
        "differences": diffs,
        "finest": els[-1],
        "h4_asymptotic": asymptotic,
        "finest_error_estimate": estimate if asymptotic else step[-1],
    }


def _converged_fem():
    """The stored hermite-fe runs of the retraction (benchmarks/fem_fig3.py), or None."""
    from axbeam.data import FEM_DIR

    path = FEM_DIR / "paper-retraction-hermite-fe.csv"
    if not path.exists():
        return None
    data = np.genfromtxt(path, delimiter=",", names=True)
    tips = {int(name[6:]): data[name] for name in data.dtype.names if name.startswith("tip_fe")}
    return {"t": data["t"], "tips": tips, "error": mesh_convergence(tips), "source": f"axbeam/data/fem/{path.name}"}


def _figures(runs, fem_run, converged, folder: Path) -> None:
    ext, ret = runs["extension"], runs["retraction"]
    REF = dict(ls="--", color="k", lw=0.9, label="reference")

    def save(fig, name, title):
        fig.suptitle(title)
        fig.savefig(folder / name, dpi=110)

    def overlay(ax, ref, col, scale=1.0):
        if ref is not None and col in ref:
            ax.plot(ref["t"], ref[col] * scale, **REF)

    # Fig. 2: modal positions, extension (one panel per mode: the higher ones are orders smaller)
    scene, _, r, _, ref = ext
    n = r.xi.shape[1]
    fig, axes = new_figure(n, 1.7)
    for i, ax in enumerate(axes):
        ax.plot(r.t, r.xi[:, i], label="axbeam")
        overlay(ax, ref, f"xi_{i + 1}")
        ax.set_ylabel(f"$\\xi_{{{i + 1}}}$ [m]")
    axes[0].legend(loc="upper right")
    save(fig, "fig2.png", f"Fig. 2: modal positions, extension l = {scene.motion.l.text} m")

    # Fig. 3: tip deflection, retraction (assumed modes, FEM, reference)
    scene, _, r, _, ref = ret
    fig, (ax, axd) = new_figure(2, 2.8)
    ax.plot(r.t, r.tip * 1e3, label=f"assumed modes ({scene.modes.basis}, n = {scene.modes.n})")
    if fem_run is not None:
        ax.plot(fem_run.t, fem_run.tip * 1e3, ":", lw=1.6, label=f"FEM (hermite-fe, n = {FEM['modes.n']})")
        axd.plot(r.t, (fem_run.tip - r.tip) * 1e3, color="C1", label="FEM − assumed modes")
    if converged is not None:
        el = max(converged["tips"])
        k = np.rint(converged["t"] / DT_OUT).astype(int)
        tip = converged["tips"][el]
        label = f"FEM converged ({el} elements, error {converged['error']['finest_error_estimate']:.1e})"
        ax.plot(converged["t"], tip * 1e3, "-.", color="C2", lw=1.2, label=label)
        axd.plot(converged["t"], (tip - r.tip[k]) * 1e3, color="C2", label=f"FEM {el} elements − assumed modes")
    overlay(ax, ref, "tip", 1e3)
    if ref is not None:
        k = np.rint(ref["t"] / DT_OUT).astype(int)
        axd.plot(ref["t"], (ref["tip"] - r.tip[k]) * 1e3, "--k", lw=0.9, label="reference − assumed modes")
    ax.set_ylabel("tip deflection w(1,t) [mm]")
    axd.set_ylabel("difference [mm]")
    ax.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=3, fontsize="small")
    axd.legend(loc="upper left", fontsize="small")
    save(fig, "fig3.png", f"Fig. 3: tip deflection, retraction l = {scene.motion.l.text} m")

    # Figs. 4-5: mode-1 position and velocity, both cases
    for name, col, attr, label in (
        ("fig4.png", "xi_1", "xi", "$\\xi_1$ [m]"),
        ("fig5.png", "xidot_1", "xidot", "$\\dot\\xi_1$ [m/s]"),
    ):
        fig, axes = new_figure(2, 2.6)
        for ax, (scene, _, r, _, ref) in zip(axes, (ext, ret)):
            ax.plot(r.t, getattr(r, attr)[:, 0], label="axbeam")
            overlay(ax, ref, col)
            ax.set_ylabel(label)
            ax.set_title(f"{scene.name}: l = {scene.motion.l.text} m", fontsize="medium")
        axes[0].legend(loc="upper right")
        save(fig, name, "Fig. 4: mode-1 position" if name == "fig4.png" else "Fig. 5: mode-1 velocity")

    # Fig. 6: frozen-time mode-1 eigenvalues
    fig, (axr, axi) = new_figure(2, 2.6)
    for scene, _, r, lam1, _ in (ext, ret):
        axr.plot(r.t, lam1.real, label=scene.name)
        axi.plot(r.t, lam1.imag, label=scene.name)
    axr.axhline(0.0, color="k", lw=0.6)
    axr.set_ylabel("Re $\\lambda_1$ [1/s]")
    axi.set_ylabel("Im $\\lambda_1$ [rad/s]")
    axr.legend()
    save(fig, "fig6.png", "Fig. 6: frozen-time mode-1 eigenvalue of [[0, I], [−A_p, −A_v]] (eq. 35)")

    # Fig. 7: axial force
    fig, axes = new_figure(2, 2.6)
    for ax, (scene, _, r, _, ref) in zip(axes, (ext, ret)):
        ax.plot(r.t, r.F, label="axbeam")
        overlay(ax, ref, "F")
        ax.set_ylabel("F [N]")
        ax.set_title(f"{scene.name}: l = {scene.motion.l.text} m", fontsize="medium")
    axes[0].legend(loc="lower right")
    save(fig, "fig7.png", "Fig. 7: axial force of the prescribed motion")

    # Fig. 8: mode roots beta_i(t)
    fig, axes = new_figure(2, 2.6)
    for ax, (scene, _, r, _, _) in zip(axes, (ext, ret)):
        if r.beta is not None:
            for i in range(r.beta.shape[1]):
                ax.plot(r.t, r.beta[:, i], label=f"$\\beta_{{{i + 1}}}$")
        ax.set_ylabel("$\\beta_i$ [-]")
        ax.set_title(f"{scene.name}: l = {scene.motion.l.text} m", fontsize="medium")
    axes[0].legend(ncol=4, fontsize="small")
    save(fig, "fig8.png", "Fig. 8: roots $\\beta_i(t)$ of the frequency equation")
