"""Data shipped with axbeam: `reference/` holds the independent reference trajectories of the
paper's section-5 runs (see reference/README.md); `REFERENCE_DIR` is their folder, `FEM_DIR`
that of the converged FEM runs `axbeam paper` overlays on Fig. 3."""

from pathlib import Path

REFERENCE_DIR = Path(__file__).resolve().parent / "reference"
FEM_DIR = Path(__file__).resolve().parent / "fem"  # converged hermite-fe runs (benchmarks/fem_fig3.py)


def fem_settings(elements: int, method: str = "adiabatic") -> list[str]:
    """The overrides of paper-retraction.toml that made the stored FEM runs (FEM_DIR): hermite-fe
    with `elements` cubic elements from the assumed modes' initial state, at rtol 1e-9."""
    return [
        "initial.xi_basis=clamped-mass",
        "modes.basis=hermite-fe",
        f"modes.n={2 * elements}",
        f"solver.method={method}",
        "solver.rtol=1e-9",
        "solver.atol=1e-11",
        "solver.max_steps=1000000",
    ]


__all__ = ["REFERENCE_DIR", "FEM_DIR", "fem_settings"]
