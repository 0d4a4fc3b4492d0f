"""The mode expansion as a small algebra of shape atoms.

A field such as w(eta, t) = sum_i psi_i(eta; l) xi_i is held as a linear
combination of *atoms* eta^k d^p/deta^p d^q/dl^q psi_i with sympy coefficients
(functions of l, U, xi, xidot). Integrating the product of two fields over
eta in [0, 1] maps every pair of atoms to one shape integral

    I[k, (p, q), (r, s)]_ij = ∫ eta^k D(p,q) psi_i D(r,s) psi_j d eta ,

a sympy function of l whose l-derivative is again a shape integral (one more
l-derivative on either factor). Tip values and single integrals (moments) work
the same way. The basis supplies the numbers; the derivation never sees a
formula for psi, so any basis goes through the same equations.
"""

from __future__ import annotations

from collections import defaultdict

import sympy as sp

l = sp.Symbol("l", positive=True)


class ShapeIntegral(sp.Function):
    """I(k, p, q, r, s, i, j, l) = ∫0^1 eta^k D(p,q)psi_i D(r,s)psi_j d eta."""

    nargs = 8

    @classmethod
    def eval(cls, k, p, q, r, s, i, j, x):
        # symmetric in the two factors: keep one canonical order
        if (r, s, j) < (p, q, i):
            return cls(k, r, s, p, q, j, i, x)
        return None

    def fdiff(self, argindex=8):
        k, p, q, r, s, i, j, x = self.args
        if argindex != 8:
            raise sp.ArgumentIndexError(self, argindex)
        return ShapeIntegral(k, p, q + 1, r, s, i, j, x) + ShapeIntegral(k, p, q, r, s + 1, i, j, x)


class ShapeMoment(sp.Function):
    """m(k, p, q, i, l) = ∫0^1 eta^k D(p,q)psi_i d eta."""

    nargs = 5

    def fdiff(self, argindex=5):
        k, p, q, i, x = self.args
        if argindex != 5:
            raise sp.ArgumentIndexError(self, argindex)
        return ShapeMoment(k, p, q + 1, i, x)


class ShapeTip(sp.Function):
    """t(p, q, i, l) = D(p,q)psi_i at eta = 1."""

    nargs = 4

    def fdiff(self, argindex=4):
        p, q, i, x = self.args
        if argindex != 4:
            raise sp.ArgumentIndexError(self, argindex)
        return ShapeTip(p, q + 1, i, x)


SHAPE_CLASSES = (ShapeIntegral, ShapeMoment, ShapeTip)


def shape_key(atom) -> tuple:
    """Sortable identity of a shape quantity: (kind, integer arguments)."""
    kind = {ShapeIntegral: "I", ShapeMoment: "m", ShapeTip: "t"}[type(atom)]
    return (kind,) + tuple(int(a) for a in atom.args[:-1])


class Field:
    """sum over atoms (i, k, p, q) of coeff * eta^k * D(p,q) psi_i, as a dict."""

    def __init__(self, terms=None, l_dependent: bool = True):
        self.terms: dict[tuple[int, int, int, int], sp.Expr] = dict(terms or {})
        self.l_dependent = l_dependent

    @classmethod
    def expansion(cls, coefficients, l_dependent: bool) -> "Field":
        """w = sum_i psi_i coefficients[i] (the paper's eq. 14)."""
        return cls({(i, 0, 0, 0): c for i, c in enumerate(coefficients)}, l_dependent)

    def _new(self, terms) -> "Field":
        return Field({a: c for a, c in terms.items() if c != 0}, self.l_dependent)

    def __add__(self, other: "Field") -> "Field":
        out = defaultdict(lambda: sp.Integer(0), self.terms)
        for a, c in other.terms.items():
            out[a] += c
        return self._new(out)

    def scale(self, factor) -> "Field":
        return self._new({a: c * factor for a, c in self.terms.items()})

    def times_eta(self) -> "Field":
        return self._new({(i, k + 1, p, q): c for (i, k, p, q), c in self.terms.items()})

    def d_eta(self) -> "Field":
        out = defaultdict(lambda: sp.Integer(0))
        for (i, k, p, q), c in self.terms.items():
            out[(i, k, p + 1, q)] += c
            if k:
                out[(i, k - 1, p, q)] += k * c
        return self._new(out)

    def d_l_shapes(self) -> "Field":
        """Derivative of the mode shapes with respect to l at fixed eta (coefficients held)."""
        if not self.l_dependent:
            return Field({}, False)
        return self._new({(i, k, p, q + 1): c for (i, k, p, q), c in self.terms.items()})

    def map_coefficients(self, fn) -> "Field":
        return self._new({a: fn(c) for a, c in self.terms.items()})

    def at_tip(self) -> sp.Expr:
        """The field at eta = 1 (every eta^k is 1 there)."""
        arg = l if self.l_dependent else sp.Integer(0)
        return sp.Add(*[c * ShapeTip(p, q, i, arg) for (i, k, p, q), c in self.terms.items()])

    def integral(self) -> sp.Expr:
        """∫0^1 field d eta."""
        arg = l if self.l_dependent else sp.Integer(0)
        return sp.Add(*[c * ShapeMoment(k, p, q, i, arg) for (i, k, p, q), c in self.terms.items()])

    def inner(self, other: "Field") -> sp.Expr:
        """∫0^1 self * other d eta."""
        arg = l if self.l_dependent else sp.Integer(0)
        out = []
        for (i, k, p, q), c in self.terms.items():
            for (j, k2, r, s), d in other.terms.items():
                out.append(c * d * ShapeIntegral(k + k2, p, q, r, s, i, j, arg))
        return sp.Add(*out)
