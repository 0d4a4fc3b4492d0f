"""The same physical initial state in every basis (scene key `initial.xi_basis`).

Coordinates ξ_s given in a source basis ψ_s (clamped-mass or clamped-free modes at l(0), with the
scene's tip) are carried to the run's basis ψ_r by the mass-matrix (Galerkin) projection

    M_rr a = M_rs ξ_s,   M_xy = ρA l ∫₀¹ ψ_x ψ_yᵀ dη + M_L ψ_x(1) ψ_y(1)ᵀ + J_L ψ_x'(1) ψ_y'(1)ᵀ / l²

i.e. the best approximation of w = ψ_sᵀξ_s in the norm of the kinetic energy T (the run's own
mass matrix). Between eigen bases of the same tip it is the identity (mass-orthogonal modes); for
hermite-fe its error falls like h⁴ (tests/unit/studies/test_accuracy.py). ξ̇ is projected in the same way;
with shape_rate the whole velocity field at fixed η, ψᵀξ̇ + U (∂ψ/∂l)ᵀξ, is matched.
"""

from __future__ import annotations

import numpy as np

from axbeam.models import effective_tip
from axbeam.modes import make_basis
from axbeam.modes.quadrature import gauss_panels

__all__ = ["carry_state", "mass_product", "projection_matrix", "project_initial", "source_basis"]


def _panels(*bases) -> int:
    return max([64] + [2 * b.n for b in bases])


def mass_product(a, b, l: float, rho_A: float, M_L: float, J_L: float, d_l=(0, 0)) -> np.ndarray:
    """(n_a, n_b): the mass inner products of the two bases' shapes (∂_l^d_l of them) at length l."""
    x, w = gauss_panels(_panels(a, b), 8)
    A, B = a.shapes(x, l, 0, d_l[0]), b.shapes(x, l, 0, d_l[1])
    out = rho_A * l * (A * w) @ B.T
    if M_L:
        out += M_L * np.outer(a.tip(l, 0, d_l[0]), b.tip(l, 0, d_l[1]))
    if J_L:
        out += J_L * np.outer(a.tip(l, 1, d_l[0]), b.tip(l, 1, d_l[1])) / l**2
    return out


def source_basis(scene, n: int, name: str | None = None):
    M_L, J_L = effective_tip(scene)
    return make_basis(name or scene.initial.xi_basis or scene.modes.basis, n, rho_A=scene.beam.rho_A, M_L=M_L, J_L=J_L)


def projection_matrix(scene, run_basis, l: float, n_source: int, source: str | None = None) -> np.ndarray:
    """P (n_run, n_source) with a = P ξ_s, the mass-matrix projection at length l, from the basis
    `source` (default: the scene's initial.xi_basis)."""
    return _projection(scene, run_basis, source_basis(scene, n_source, source), l)


def _projection(scene, run_basis, src, l: float) -> np.ndarray:
    M_L, J_L = effective_tip(scene)
    rho_A = scene.beam.rho_A
    M_rr = mass_product(run_basis, run_basis, l, rho_A, M_L, J_L)
    M_rs = mass_product(run_basis, src, l, rho_A, M_L, J_L)
    return np.linalg.solve((M_rr + M_rr.T) / 2, M_rs)


def project_initial(scene, run_basis, l: float, U: float = 0.0, size=None):
    """(xi, xidot) in the run's basis from the scene's initial.xi_basis coordinates.

    size: with initial.V0, a function giving the run-basis ξ along a direction (the projected
    mode 1) sized to V0 in the run's model. With effects.shape_rate the velocity field at fixed η
    is ψᵀξ̇ + U (∂ψ/∂l)ᵀξ: that field is matched, so that l-dependent modes and hermite-fe start
    from the same physical velocity."""
    xi, xid = np.array(scene.initial.xi, float), np.array(scene.initial.xidot, float)
    used = np.flatnonzero((xi != 0) | (xid != 0))
    n_source = int(used[-1]) + 1 if used.size else 1
    xi, xid = xi[:n_source], xid[:n_source]
    src = source_basis(scene, n_source)
    P = _projection(scene, run_basis, src, l)
    a, ad = P @ xi, P @ xid
    if size is not None:
        a = size(P[:, 0])
        xi = np.eye(n_source)[0] * float(a @ P[:, 0] / (P[:, 0] @ P[:, 0]))
    return a, _velocity(scene, run_basis, src, l, U, xi, a, ad)


def carry_state(scene, run_basis, src, l: float, U: float, xi_s, xid_s):
    """(ξ, ξ̇) in run_basis of a state (ξ_s, ξ̇_s) given in the basis object src at length l and
    axial speed U: the start's projection, for a state measured in another model (`axbeam mpc`'s
    plant, whose basis has more modes and may have another tip)."""
    xi_s, xid_s = np.asarray(xi_s, float), np.asarray(xid_s, float)
    P = _projection(scene, run_basis, src, l)
    a = P @ xi_s
    return a, _velocity(scene, run_basis, src, l, U, xi_s, a, P @ xid_s)


def _velocity(scene, run_basis, src, l, U, xi_s, a, ad):
    """ξ̇ in the run's basis: the projected ξ̇_s, plus with shape_rate at U ≠ 0 the difference of the
    two bases' shape-rate velocities (the whole field ψᵀξ̇ + U (∂ψ/∂l)ᵀξ matched)."""
    if scene.effects.shape_rate and U != 0:
        ad = ad + U * shape_rate_correction(scene, run_basis, l, src, xi_s, a)
    return ad


def shape_rate_correction(scene, run_basis, l, src, xi_s, xi_r):
    """M_rr⁻¹ (⟨ψ_r, ∂_lψ_s⟩ ξ_s − ⟨ψ_r, ∂_lψ_r⟩ ξ_r): the ξ̇_r that carries the difference of the
    two bases' shape-rate velocities (per unit U); src: the source basis object."""
    M_L, J_L = effective_tip(scene)
    rho = scene.beam.rho_A
    M_rr = mass_product(run_basis, run_basis, l, rho, M_L, J_L)
    rhs = mass_product(run_basis, src, l, rho, M_L, J_L, (0, 1)) @ xi_s
    if getattr(run_basis, "depends_on_l", True):
        rhs = rhs - mass_product(run_basis, run_basis, l, rho, M_L, J_L, (0, 1)) @ xi_r
    return np.linalg.solve((M_rr + M_rr.T) / 2, rhs)
