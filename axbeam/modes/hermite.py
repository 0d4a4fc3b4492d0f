"""Cubic Hermite finite elements on eta in [0, 1] (the variable-domain FEM of
Stylianou & Tabarrok): N equal elements, node 0 clamped, dofs (w_1, w'_1, ...,
w_N, w'_N) node by node, w' the eta-slope. Shapes do not depend on l."""

from __future__ import annotations

import numpy as np

from .quadrature import QuadratureBasis


def _local(xi, k, h):
    """k-th eta-derivative of the 4 local Hermite cubics (w_L, w'_L, w_R, w'_R), (4, m)."""
    x = xi
    # coefficients in xi of H1..H4 (constant, xi, xi^2, xi^3)
    P = np.array([[1.0, 0.0, -3.0, 2.0], [0.0, h, -2.0 * h, h], [0.0, 0.0, 3.0, -2.0], [0.0, 0.0, -h, h]])
    for _ in range(k):  # differentiate in xi
        P = np.hstack([P[:, 1:] * np.arange(1, P.shape[1]), np.zeros((4, 1))])
    V = np.vander(x, 4, increasing=True).T  # (4, m): 1, xi, xi^2, xi^3
    return (P @ V) / h**k  # d/deta = (1/h) d/dxi


class HermiteBasis(QuadratureBasis):
    is_eigen = False
    depends_on_l = False

    def __init__(self, n, rho_A, M_L=0.0, J_L=0.0, nq_el=5):
        self.name, self.n = "hermite-fe", int(n)
        self.rho_A, self.M_L, self.J_L = float(rho_A), float(M_L), float(J_L)
        self.N = self.n // 2
        # products of two cubics times eta^2: degree 8 -> 5 Gauss points per element
        g, w = np.polynomial.legendre.leggauss(nq_el)
        h = 1.0 / self.N
        e = np.arange(self.N)[:, None]
        self._x = ((e + 0.5 * (g + 1.0)) * h).ravel()
        self._w = np.tile(0.5 * w * h, self.N)
        self._nodal = [self._eval(self._x, k) for k in range(5)]

    def _eval(self, eta, k):
        eta = np.atleast_1d(np.asarray(eta, float))
        N, h = self.N, 1.0 / self.N
        el = np.clip(np.floor(eta * N).astype(int), 0, N - 1)
        loc = _local(eta * N - el, k, h)  # (4, m)
        out = np.zeros((self.n + 2, eta.size))  # rows 0,1: the clamped node 0
        cols = np.arange(eta.size)
        for j in range(4):  # left node el, right node el+1
            out[2 * el + j, cols] += loc[j]
        return out[2:]

    def shapes(self, eta, l=None, d_eta=0, d_l=0):
        if not (0 <= d_eta <= 4 and 0 <= d_l <= 2):
            raise ValueError(f"d_eta must be in 0..4 and d_l in 0..2, got {d_eta}, {d_l}")
        s = self._eval(eta, d_eta)
        return s if d_l == 0 else np.zeros_like(s)

    def nodal(self, l=None, d_eta=0, d_l=0):
        s = self._nodal[d_eta]
        return s if d_l == 0 else np.zeros_like(s)

    def roots(self, l=None):
        return None

    def root_derivatives(self, l=None):
        return None

    def matrices(self, l):
        """Physical (mass, stiffness) matrices at length l with the tip body, per EI = 1."""
        Mm = (
            self.rho_A * l * self.integral(l, 0, (0, 0), (0, 0))
            + self.M_L * np.outer(self.tip(l), self.tip(l))
            + self.J_L / l**2 * np.outer(self.tip(l, 1), self.tip(l, 1))
        )
        K = self.integral(l, 0, (2, 0), (2, 0)) / l**3
        return Mm, K

    def __repr__(self):
        return f"<Basis hermite-fe n={self.n}>"
