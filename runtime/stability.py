"""Stability of the vibration along a prescribed axial motion (docs/model.md "Stability").

frozen_eigenvalues: the paper's frozen-time eigenvalues of [[0, I], [-A_p, -A_v]] (eq. 35),
which do not decide the stability of a time-varying system. floquet: for a periodic l(t), the
multipliers of the monodromy matrix of the flexible rows, which do: the system is Lagrangian,
so its monodromy is similar to a symplectic map (det = 1, multipliers in pairs mu, 1/mu) and it
is stable exactly when every |mu| = 1.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import SceneError
from .simulate import Problem
from .table import map_chunks



UNSTABLE = 1e-6          # max|mu| > 1 + UNSTABLE: unstable (the monodromy's own accuracy is ~1e-8)

def _kinematics(problem: Problem):
    t = ca.MX.sym("t")
    l = problem.scene.motion.l(t, ca)
    l = l if isinstance(l, ca.MX) else ca.MX(l)
    U = ca.jacobian(l, t)
    return t, l, U, ca.jacobian(U, t)


def frozen_eigenvalues(problem: Problem, result) -> np.ndarray:
    """Eigenvalues of [[0, I], [-A_p, -A_v]] at each output time: array (len(t), 2n)."""
    t, _, _, Udot = _kinematics(problem)
    Udot = map_chunks(ca.Function("Udot", [t], [Udot]), [result.t], result.t.size)[0]
    return frozen_spectrum(problem, result.l, result.U, Udot)


def frozen_spectrum(problem: Problem, l, U, Udot) -> np.ndarray:
    """Eigenvalues of the flexible rows' [[0, I], [-A_p, -A_v]] frozen at each (l, U, U'): (N, 2n)."""
    n, N = problem.n, np.size(l)
    coef = np.atleast_2d(problem.table(np.asarray(l)))
    A_p, A_v, _ = map_chunks(problem.model["linearized"], [np.asarray(U), np.asarray(Udot), coef.T], N)
    S = np.zeros((N, 2 * n, 2 * n))
    S[:, :n, n:] = np.eye(n)
    S[:, n:, :n] = -A_p.reshape(n, N, n).transpose(1, 0, 2)
    S[:, n:, n:] = -A_v.reshape(n, N, n).transpose(1, 0, 2)
    return np.linalg.eigvals(S)


def floquet(scene, period: float, problem: Problem | None = None, rtol: float = 1e-11) -> dict:
    """Monodromy matrix of (xi, xi') over one period of a periodic prescribed l(t), and its multipliers."""
    if scene.motion.axial != "prescribed":
        raise SceneError("`motion.axial` must be 'prescribed' for Floquet multipliers (got 'force')")
    if not period > 0:
        raise SceneError(f"`--period` must be > 0 (got {period})")
    problem = problem or Problem(scene.replace(**{"time.t_end": period, "time.dt_out": period}))
    n = problem.n
    t, l, U, Udot = _kinematics(problem)
    ends = ca.Function("ends", [t], [ca.vertcat(l, U)])
    start, end = np.asarray(ends(0.0)).ravel(), np.asarray(ends(period)).ravel()
    if np.max(np.abs(end - start)) > 1e-9 * max(1.0, scene.beam.l0):
        raise SceneError(f"`motion.l` is not periodic with period {period}: (l, U) goes from "
                         f"({start[0]:.6g}, {start[1]:.6g}) to ({end[0]:.6g}, {end[1]:.6g})")
    Phi = ca.MX.sym("Phi", 2 * n, 2 * n)
    zero = ca.DM.zeros(n)
    J = problem.model["jac_rhs_prescribed"](U, Udot, zero, zero, problem.table.expression(l))[:2 * n, :]
    dae = {"t": t, "x": ca.vec(Phi), "ode": ca.vec(ca.mtimes(J, Phi))}
    integ = ca.integrator("monodromy", "cvodes", dae, 0.0, [period],
                          {"reltol": rtol, "abstol": rtol * 1e-3, "max_num_steps": 10**7})
    M = np.asarray(integ(x0=np.eye(2 * n).ravel(order="F"))["xf"]).reshape(2 * n, 2 * n, order="F")
    mu = np.linalg.eigvals(M)
    mu = mu[np.argsort(-np.abs(mu))]
    return {"period": period, "monodromy": M, "multipliers": mu, "modulus": np.abs(mu),
            "determinant": float(np.linalg.det(M)),
            "growth_rate": float(np.log(np.max(np.abs(mu))) / period)}
