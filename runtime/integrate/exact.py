"""Fixed length: the flexible rows are linear with constant coefficients, so the flow is exact.

With U = 0 the prescribed-motion equations are M xi'' + C xi' + K xi + f = 0 with constant
symmetric M, K (from the model's `mass` and `linearized` A_p = M^-1 K, A_v = M^-1 C, b = M^-1 f
at the run's one length). About the static equilibrium xi* = -A_p^-1 b, in the modal
coordinates q = V^T M (xi - xi*) of the generalized eigenproblem K V = M V Omega^2 (V^T M V = I),
the scaled state z = (Omega q, q') obeys z' = B z with B = [[0, Omega], [-Omega, -V^T C V]]: its
norm is the largest omega (not omega^2, as in the state (xi, xi')), so expm(B dt) stays accurate
at n = 128 (hermite-fe), where ||A dt|| would be ~1e11. Over each output interval z moves by
Phi = expm(B dt); the dissipated work ∫2𝒟 = ∫ xi'^T D xi' is z^T S z, S = ∫ Phi(s)^T Q Phi(s) ds
by Gauss quadrature of the exact Phi(s) (Van Loan's block exponential would overflow for strongly
damped modes). No step-size control and no secular drift: a 200 s free vibration keeps its
energy to rounding.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import eigh, expm

from axbeam.modes.quadrature import gauss_panels


def fixed_length_flow(problem, x0: np.ndarray) -> tuple[np.ndarray, dict]:
    """States (xi, xi', W, D) at problem.t_out from x0, exactly (up to rounding)."""
    n, m = problem.n, 2 * problem.n
    t = problem.t_out
    l = float(problem.motion(0.0)[0][0])
    coef = problem.table(l)
    A_p, A_v, b = (np.asarray(v, float) for v in problem.model["linearized"](0.0, 0.0, coef))
    at_rest = np.r_[l, np.zeros(n)]  # generalized coordinates (l, xi = 0)
    M = np.asarray(problem.model["mass"](at_rest, coef), float)[1:, 1:]
    K = M @ A_p
    omega2, V = eigh(0.5 * (K + K.T), M)  # V^T M V = I, V^T K V = Omega^2
    if omega2.min() <= 0:
        raise ValueError(f"exact flow: the stiffness at l = {l:g} m is not positive definite")
    omega = np.sqrt(omega2)
    to_modal = V.T @ M  # q = V^T M xi;  xi = V q
    xi_static = -np.linalg.solve(A_p, b.ravel())
    # 2𝒟 = xi'^T D xi': D from the model's d𝒟/dxi' = D xi' (zero without damping)
    damping = problem.model["damping"]
    D = np.column_stack([np.asarray(damping(at_rest, np.r_[0.0, e], coef)[0]).ravel()[1:] for e in np.eye(n)])
    B = np.block([[np.zeros((n, n)), np.diag(omega)], [-np.diag(omega), -V.T @ M @ A_v @ V]])
    dt = float(t[1] - t[0])
    Phi = expm(B * dt)
    S = np.zeros((m, m))
    if np.any(D):
        Q = np.zeros((m, m))
        Q[n:, n:] = V.T @ D @ V
        # composite Gauss-Legendre, one panel per radian of the fastest mode
        panels = int(min(256, max(1, np.ceil(np.max(np.abs(np.linalg.eigvals(B))) * dt))))
        for s, w in zip(*gauss_panels(panels, 8, 0.0, dt)):
            P = expm(B * s)
            S += w * (P.T @ Q @ P)
    X = np.empty((t.size, m + 2))
    z = np.r_[omega * (to_modal @ (x0[:n] - xi_static)), to_modal @ x0[n:m]]
    W, Dis = float(x0[-2]), float(x0[-1])
    X[0] = x0
    for k in range(1, t.size):
        Dis += float(z @ S @ z)
        z = Phi @ z
        X[k] = np.r_[xi_static + V @ (z[:n] / omega), V @ z[n:], W, Dis]
    return X, {"nsteps": t.size - 1, "nfevals": 0}
