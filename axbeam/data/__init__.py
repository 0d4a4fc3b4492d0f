"""Data shipped with axbeam: `reference/` holds the independent reference trajectories of the
paper's section-5 runs (see reference/README.md); `REFERENCE_DIR` is their folder, `FEM_DIR`
that of the converged FEM runs `axbeam paper` overlays on Fig. 3."""
from pathlib import Path

REFERENCE_DIR = Path(__file__).resolve().parent / "reference"
FEM_DIR = Path(__file__).resolve().parent / "fem"          # converged hermite-fe runs (benchmarks/fem_fig3.py)

__all__ = ["REFERENCE_DIR", "FEM_DIR"]
