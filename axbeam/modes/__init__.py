"""Mode bases psi_i(eta; l) of the axially translating beam (docs/model.md "Mode bases").

make_basis(name, n, rho_A=..., M_L=..., J_L=..., l_ref=...) returns a Basis with
shapes / tip / integral / moment (and their l-derivatives at fixed eta), roots
and root_derivatives (eigen bases), quadrature().
"""

from __future__ import annotations

import numpy as np

from .eigen import EigenBasis, clamped_mass_roots, freq_eq
from .hermite import HermiteBasis
from .table import ChebTable

BASES = ("clamped-mass", "clamped-free", "frozen", "hermite-fe")
Basis = EigenBasis | HermiteBasis  # both implement the same interface

__all__ = [
    "make_basis",
    "Basis",
    "ChebTable",
    "clamped_mass_roots",
    "freq_eq",
    "modes_report",
    "BASES",
    "EigenBasis",
    "HermiteBasis",
]


def make_basis(name: str, n: int, *, rho_A: float, M_L: float = 0.0, J_L: float = 0.0, l_ref: float | None = None):
    if name not in BASES:
        raise ValueError(f"unknown basis {name!r}; allowed: {', '.join(BASES)}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    if name == "hermite-fe" and n % 2:
        raise ValueError(f"hermite-fe needs an even n (2 dofs per node), got {n}")
    if not rho_A > 0 or M_L < 0 or J_L < 0:
        raise ValueError(f"need rho_A > 0, M_L >= 0, J_L >= 0 (got {rho_A}, {M_L}, {J_L})")
    if name == "frozen" and not (l_ref is not None and l_ref > 0):
        raise ValueError("the frozen basis needs l_ref > 0 (the reference length, e.g. l0)")
    if name == "hermite-fe":
        return HermiteBasis(int(n), rho_A, M_L, J_L)
    return EigenBasis(name, int(n), rho_A, M_L, J_L, l_ref)


def modes_report(basis, l: float, EI: float, rho_A: float) -> dict:
    """beta_i, omega_i = beta_i^2 sqrt(EI/rho_A)/l^2 and f_i = omega_i/2pi at length l.

    hermite-fe: omega from the generalized eigenproblem K v = omega^2 M v with the
    tip body (basis.M_L, basis.J_L), beta = sqrt(omega l^2 / sqrt(EI/rho_A))."""
    c = np.sqrt(EI / rho_A)
    if basis.is_eigen:
        beta = basis.roots(l)
        omega = beta**2 * c / l**2
    else:
        from scipy.linalg import eigh

        Mm, K = basis.matrices(l)
        omega = np.sqrt(np.abs(eigh(EI * K, Mm, eigvals_only=True)))
        beta = np.sqrt(omega * l**2 / c)
    return dict(
        l=float(l),
        beta=[float(x) for x in beta],
        omega=[float(x) for x in omega],
        f=[float(x) for x in omega / (2 * np.pi)],
    )
