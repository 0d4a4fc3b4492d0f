"""Fixed length: the flexible rows are linear with constant coefficients, so the flow is exact.

With U = 0 the prescribed-motion equations are xi'' = -A_p xi - A_v xi' - b with constant
A_p, A_v, b (the model's `linearized` function at the run's one length). About the static
equilibrium xi* = -A_p^-1 b the state y = (xi - xi*, xi') obeys y' = A y, so over each output
interval y moves by Phi = expm(A dt); the dissipated work ∫2𝒟 = ∫ xi'^T D xi' over the interval
is y^T S y, S = ∫ Phi(s)^T Q Phi(s) ds by Gauss quadrature of the exact Phi(s) (Van Loan's block
exponential would overflow for strongly damped modes). No step-size control and no secular
drift: a 200 s free vibration keeps its energy to rounding.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from ..modes.quadrature import gauss_panels


def fixed_length_flow(problem, x0: np.ndarray) -> tuple[np.ndarray, dict]:
    """States (xi, xi', W, D) at problem.t_out from x0, exactly (up to rounding)."""
    n, m = problem.n, 2 * problem.n
    t = problem.t_out
    l = float(problem.motion(0.0)[0][0])
    coef = problem.table(l)
    A_p, A_v, b = (np.asarray(v, float) for v in problem.model["linearized"](0.0, 0.0, coef))
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-A_p, -A_v]])
    xi_static = -np.linalg.solve(A_p, b.ravel())
    # 2𝒟 = xi'^T D xi': D from the model's d𝒟/dxi' = D xi' (zero without damping)
    q = np.r_[l, np.zeros(n)]
    damping = problem.model["damping"]
    D = np.column_stack([np.asarray(damping(q, np.r_[0.0, e], coef)[0]).ravel()[1:] for e in np.eye(n)])
    dt = float(t[1] - t[0])
    Phi = expm(A * dt)
    S = np.zeros((m, m))
    if np.any(D):
        Q = np.zeros((m, m))
        Q[n:, n:] = D
        # composite Gauss-Legendre, one panel per radian of the fastest mode
        panels = int(min(256, max(1, np.ceil(np.max(np.abs(np.linalg.eigvals(A))) * dt))))
        for s, w in zip(*gauss_panels(panels, 8, 0.0, dt)):
            P = expm(A * s)
            S += w * (P.T @ Q @ P)
    X = np.empty((t.size, m + 2))
    static = np.r_[xi_static, np.zeros(n)]
    y, W, Dis = x0[:m] - static, float(x0[-2]), float(x0[-1])
    X[0] = x0
    for k in range(1, t.size):
        Dis += float(y @ S @ y)
        y = Phi @ y
        X[k] = np.r_[static + y, W, Dis]
    return X, {"nsteps": t.size - 1, "nfevals": 0}
