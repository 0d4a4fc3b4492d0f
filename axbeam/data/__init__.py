"""Data shipped with axbeam: `reference/` holds the independent reference trajectories of the
paper's section-5 runs (see reference/README.md); `REFERENCE_DIR` is their folder."""
from pathlib import Path

REFERENCE_DIR = Path(__file__).resolve().parent / "reference"

__all__ = ["REFERENCE_DIR"]
