"""The deflected beam: w(eta, t) = sum psi_i(eta; l(t)) xi_i(t) at a few eta for every output time
(shape.csv), snapshots in the joint's frame (shape.png) and, on request, an animation (shape.gif,
matplotlib's Pillow writer)."""

from __future__ import annotations

import numpy as np

ETA = np.linspace(0.0, 1.0, 11)  # the columns of shape.csv: w at eta = 0, 0.1, ..., 1


def deflection(result, eta=ETA) -> np.ndarray:
    """w [m] at the given eta for every output time: (len(t), len(eta)); NaN where the run failed.

    Per distinct length exactly for up to 64 lengths, else through a Chebyshev table of the shapes
    over the run's lengths (tolerance 1e-12 of each shape's size, 1e-13 absolute; exact per
    length if the fit fails)."""
    from axbeam.models import scene_basis
    from axbeam.modes.table import per_length

    basis, eta = scene_basis(result.scene), np.atleast_1d(np.asarray(eta, float))
    l, xi = np.asarray(result.l, float), np.asarray(result.xi, float)
    ok = np.isfinite(l) & np.all(np.isfinite(xi), axis=1)
    w = np.full((l.size, eta.size), np.nan)
    if not ok.any():
        return w
    # shapes are O(1): an absolute floor covers the columns that vanish (eta = 0)
    P = per_length(basis, l[ok], lambda x: basis.shapes(eta, x), 1e-12, 1e-13, through_basis=True)  # (k, n, len(eta))
    w[ok] = np.einsum("kij,ki->kj", P, xi[ok])
    return w


def write_shape_csv(result, path, eta=ETA) -> None:
    w = deflection(result, eta)
    header = "t,l," + ",".join(f"w_{e:g}" for e in eta)
    np.savetxt(path, np.column_stack([result.t, result.l, w]), fmt="%.17g", delimiter=",", header=header, comments="")


def _snapshot_axes(result, title):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 3.6), layout="constrained")
    ax = fig.subplots()
    ax.grid(True, alpha=0.3)
    ax.set_xlabel("distance from the hub s = η l [m] (Z, the joint's frame)")
    ax.set_ylabel("deflection w [mm] (X)")
    ax.set_xlim(0, 1.02 * float(np.nanmax(result.l)))
    ax.set_title(title, fontsize="medium")
    return fig, ax


def shape_figure(result, title: str = "", count: int = 9):
    """Snapshots of the deflected beam at `count` evenly spaced output times, coloured by time."""
    from matplotlib import colormaps

    eta = np.linspace(0, 1, 101)
    k = np.unique(np.linspace(0, result.t.size - 1, count).round().astype(int))
    w = deflection(_Rows(result, k), eta)
    fig, ax = _snapshot_axes(result, f"{title}: snapshots of the beam")
    cmap = colormaps["viridis"]
    for j, i in enumerate(k):
        ax.plot(eta * result.l[i], w[j] * 1e3, color=cmap(j / max(1, len(k) - 1)), label=f"t = {result.t[i]:.3g} s")
    ax.legend(fontsize="x-small", ncol=3)
    return fig


def write_animation(result, path, title: str = "", frames: int = 120, fps: int = 20) -> None:
    """shape.gif: the beam at `frames` evenly spaced output times (Pillow writer)."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    eta = np.linspace(0, 1, 101)
    k = np.unique(np.linspace(0, result.t.size - 1, frames).round().astype(int))
    w = deflection(_Rows(result, k), eta) * 1e3
    fig, ax = _snapshot_axes(result, title)
    lim = 1.1 * float(np.nanmax(np.abs(w))) or 1.0
    ax.set_ylim(-lim, lim)
    (line,) = ax.plot([], [], lw=2)
    label = ax.text(0.02, 0.92, "", transform=ax.transAxes)

    def draw(j):
        line.set_data(eta * result.l[k[j]], w[j])
        label.set_text(f"t = {result.t[k[j]]:.3f} s, l = {result.l[k[j]]:.3f} m")
        return line, label

    FuncAnimation(fig, draw, frames=len(k), blit=False).save(path, writer=PillowWriter(fps=fps), dpi=70)


class _Rows:
    """The rows k of a result (t, l, xi, scene), for deflection()."""

    def __init__(self, result, k):
        self.scene, self.t, self.l, self.xi = result.scene, result.t[k], result.l[k], result.xi[k]
