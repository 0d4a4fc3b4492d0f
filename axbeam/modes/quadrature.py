"""What every basis derives from its shapes at the quadrature nodes: tip values and integrals."""

from __future__ import annotations

import numpy as np


def gauss_panels(panels: int, points: int, a: float = 0.0, b: float = 1.0):
    """Composite Gauss-Legendre on [a, b]: `panels` equal panels of `points` nodes (nodes, weights)."""
    g, w = np.polynomial.legendre.leggauss(points)
    e = np.arange(panels)[:, None]
    h = (b - a) / panels
    return (a + h * (e + 0.5 * (g + 1.0))).ravel(), np.tile(0.5 * h * w, panels)


class QuadratureBasis:
    """Needs `shapes(eta, l, d_eta, d_l)`, `nodal(l, d_eta, d_l)` (shapes at the nodes) and the
    nodes and weights `_x`, `_w` on [0, 1], exact for the products of two shapes."""

    def tip(self, l, d_eta=0, d_l=0):
        return self.shapes(np.ones(1), l, d_eta, d_l)[:, 0]

    def integral(self, l, k, a, b):
        """(n, n): ∫ eta^k D_a psi_i D_b psi_j d eta, a = (d_eta, d_l), b = (d_eta, d_l)."""
        Pa, Pb = self.nodal(l, *a), self.nodal(l, *b)
        return (Pa * (self._w * self._x**k)) @ Pb.T

    def moment(self, l, k, a):
        """(n,): ∫ eta^k D_a psi_i d eta."""
        return self.nodal(l, *a) @ (self._w * self._x**k)

    def evaluate(self, ls, orders):
        """Shapes at the quadrature nodes, (L, n, nq), and at the tip, (L, n), at the lengths ls for
        each (d_eta, d_l) in orders (two dicts); bases with a vectorised route override this."""
        nodal = {P: np.stack([self.nodal(l, *P) for l in ls]) for P in orders}
        return nodal, {P: np.stack([self.tip(l, *P) for l in ls]) for P in orders}

    def quadrature(self):
        return self._x.copy(), self._w.copy()
