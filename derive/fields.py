"""The mode expansion lifted to vectors: fields, shape atoms and their l-derivatives.

A field such as w(eta, t) = psi(eta; l)^T xi is held as a sum over *atoms*
eta^k D(p, q) psi (D(p, q) = d^p/deta^p d^q/dl^q) of atom^T c, where each
coefficient c is an n-vector expression (xi, U xi / l, ...). The number of modes
n is a sympy Symbol: nothing here is unrolled per mode. Integrating a product
of two fields over eta in [0, 1] gives matrix atoms

    I(k, P, R)_ij = ∫ eta^k D_P psi_i D_R psi_j d eta      (n x n)

and the tip values and moments give vector atoms t(P) = D_P psi(1),
m(k, P) = ∫ eta^k D_P psi d eta (n x 1). Each atom is a MatrixSymbol whose
l-derivative is again a sum of atoms (one more l-derivative on a factor); the
basis supplies their numbers at run time (Basis.integral, .tip, .moment).
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

import sympy as sp

n = sp.Symbol("n", integer=True, positive=True)
l = sp.Symbol("l", positive=True)
U, Udot = sp.symbols("U Udot")
xi, xid, xidd = (sp.MatrixSymbol(name, n, 1) for name in ("xi", "xid", "xidd"))
STATE = {xi: xid, xid: xidd}  # d/dt of the modal vectors
# the rotating hub (effect hub_rotation): its rate and acceleration, sin and cos of its angle, and the
# hub's radius and inertia. Terms carry them as a monomial (Term.hub), never inside a coefficient:
# a coefficient is a function of l alone, and r_h, J_h are numbers given at run time.
Om, Omd, S, C, r_h, J_h = sp.symbols("Om Omd S C r_h J_h")
HUB = (Om, Omd, S, C, r_h, J_h)


@dataclass(frozen=True)
class Atom:
    """What a shape atom is: kind "I" (k, P, R), "t" (P) or "m" (k, P); P = (p, q)."""

    kind: str
    k: int
    P: tuple[int, int]
    R: tuple[int, int] | None = None

    @property
    def name(self) -> str:
        P = "".join(map(str, self.P))
        if self.kind == "I":
            return f"I{self.k}_{P}_{''.join(map(str, self.R))}"
        return f"t{P}" if self.kind == "t" else f"m{self.k}_{P}"

    @property
    def symmetric(self) -> bool:
        return self.kind == "I" and self.P == self.R

    @property
    def l_order(self) -> int:
        return self.P[1] + (self.R[1] if self.R else 0)


ATOMS: dict[str, Atom] = {}  # MatrixSymbol name -> Atom


def atom(kind: str, k: int, P, R=None) -> sp.MatrixExpr:
    """The atom's MatrixSymbol; I(k, P, R) with R < P is written as I(k, R, P)^T."""
    P, R = tuple(P), (tuple(R) if R is not None else None)
    if kind == "I" and R < P:
        return atom(kind, k, R, P).T
    a = Atom(kind, 0 if kind == "t" else k, P, R)
    ATOMS[a.name] = a
    return sp.MatrixSymbol(a.name, n, n if kind == "I" else 1)


def atom_d_l(A: sp.MatrixSymbol, l_dependent: bool) -> sp.MatrixExpr:
    """d/dl of an atom at fixed eta: one more l-derivative on each factor in turn."""
    a = ATOMS[A.name]
    if not l_dependent:
        return sp.ZeroMatrix(*A.shape)
    up = lambda P: (P[0], P[1] + 1)
    if a.kind == "I":
        return atom("I", a.k, up(a.P), a.R) + atom("I", a.k, a.P, up(a.R))
    return atom(a.kind, a.k, up(a.P))


def symmetric_form(expr):
    """Replace X^T by X for the symmetric atoms (sympy does not know they are)."""
    subs = {sp.MatrixSymbol(name, n, n).T: sp.MatrixSymbol(name, n, n) for name, a in ATOMS.items() if a.symmetric}
    return expr.xreplace(subs) if subs else expr


def derivative(expr, matrix_rule, scalar_rule):
    """A derivation D of a matrix expression by the product rule.

    matrix_rule(X) gives D X for a MatrixSymbol, scalar_rule(s) gives D s for a
    sympy scalar (the scalar factors are functions of l, U and the parameters)."""
    if isinstance(expr, sp.MatrixSymbol):
        return matrix_rule(expr)
    if isinstance(expr, (sp.ZeroMatrix, sp.Identity)) or isinstance(expr, sp.ImmutableMatrix) and not expr.free_symbols:
        return sp.ZeroMatrix(*expr.shape)
    if isinstance(expr, sp.ImmutableMatrix):
        return expr.applyfunc(scalar_rule)
    if isinstance(expr, sp.Transpose):
        return derivative(expr.arg, matrix_rule, scalar_rule).T
    if isinstance(expr, sp.MatAdd):
        return sp.MatAdd(*[derivative(a, matrix_rule, scalar_rule) for a in expr.args]).doit()
    if isinstance(expr, sp.MatMul):
        c, mats = expr.as_coeff_matrices()
        terms = [scalar_rule(c) * sp.MatMul(*mats)] if scalar_rule(c) != 0 else []
        for i, m in enumerate(mats):
            dm = derivative(m, matrix_rule, scalar_rule)
            if not isinstance(dm, sp.ZeroMatrix):
                terms.append(c * sp.MatMul(*mats[:i], dm, *mats[i + 1 :]))
        return sp.MatAdd(*terms).doit() if terms else sp.ZeroMatrix(*expr.shape)
    raise TypeError(f"cannot differentiate {type(expr).__name__}: {expr}")


def d_dt(expr, l_dependent: bool):
    """Total time derivative: xi -> xid -> xidd, atoms through l (dl/dt = U), U -> Udot."""

    def matrix_rule(X):
        if X in STATE:
            return STATE[X]
        if X.name in ATOMS:
            return U * atom_d_l(X, l_dependent)
        raise ValueError(f"no time derivative for {X}")

    return derivative(expr, matrix_rule, _scalar_d_dt)


def _scalar_d_dt(s):
    """d/dt of a scalar factor: through l (U), U (Udot) and, for the hub, Om (Omd) and the angle
    (d sin = cos Om, d cos = -sin Om)."""
    out = sp.diff(s, l) * U + sp.diff(s, U) * Udot
    if s.has(Om, S, C):
        out += sp.diff(s, Om) * Omd + (sp.diff(s, S) * C - sp.diff(s, C) * S) * Om
    return out


def d_theta(expr):
    """Partial derivative in the hub angle at fixed (l, xi, rates): sin -> cos, cos -> -sin."""
    return derivative(expr, lambda X: sp.ZeroMatrix(*X.shape), lambda s: sp.diff(s, S) * C - sp.diff(s, C) * S)


def d_l(expr, l_dependent: bool):
    """Partial derivative in l at fixed (xi, U, xid)."""

    def matrix_rule(X):
        return atom_d_l(X, l_dependent) if X.name in ATOMS else sp.ZeroMatrix(*X.shape)

    return derivative(expr, matrix_rule, lambda s: sp.diff(s, l))


def gradient(expr, v):
    """d/dv of a 1x1 expression that is a sum of c x^T A y terms (x, y state vectors at the ends):
    sum of c A y for x = v and c A^T x for y = v, an n-vector."""
    expr = sp.expand(expr.doit())
    out = []
    for term in expr.args if isinstance(expr, sp.MatAdd) else (expr,):
        if isinstance(term, (sp.ImmutableMatrix, sp.ZeroMatrix)):
            continue
        c, mats = term.as_coeff_matrices()
        if mats and mats[0] == v.T:
            out.append(c * sp.MatMul(*mats[1:]))
        if mats and mats[-1] == v:
            out.append(c * sp.MatMul(*mats[:-1]).T)
        if any(m in (v, v.T) for m in mats[1:-1]):
            raise ValueError(f"state vector inside a product: {term}")
    return sp.MatAdd(*out).doit() if out else sp.ZeroMatrix(v.shape[0], 1)


def d_scalar(expr, symbol):
    """Partial derivative in a scalar state symbol (U or Udot); matrices are held."""
    return derivative(expr, lambda X: sp.ZeroMatrix(*X.shape), lambda s: sp.diff(s, symbol))


class Field:
    """sum over atoms (k, p, q) of atom^T c, c an n-vector expression: {(k, p, q): c}."""

    def __init__(self, terms=None, l_dependent: bool = True):
        self.terms = {a: c for a, c in (terms or {}).items() if not isinstance(c, sp.ZeroMatrix)}
        self.l_dependent = l_dependent

    @classmethod
    def expansion(cls, vector, l_dependent: bool) -> "Field":
        """w = psi^T vector (the paper's eq. 14)."""
        return cls({(0, 0, 0): vector}, l_dependent)

    def _new(self, terms) -> "Field":
        return Field(terms, self.l_dependent)

    def __add__(self, other: "Field") -> "Field":
        out = dict(self.terms)
        for a, c in other.terms.items():
            out[a] = out[a] + c if a in out else c
        return self._new(out)

    def scale(self, factor) -> "Field":
        return self._new({a: factor * c for a, c in self.terms.items()})

    def times_eta(self) -> "Field":
        return self._new({(k + 1, p, q): c for (k, p, q), c in self.terms.items()})

    def d_eta(self) -> "Field":
        out = defaultdict(list)
        for (k, p, q), c in self.terms.items():
            out[(k, p + 1, q)].append(c)
            if k:
                out[(k - 1, p, q)].append(k * c)
        return self._new({a: sp.MatAdd(*cs) for a, cs in out.items()})

    def d_l_shapes(self) -> "Field":
        """d/dl of the mode shapes at fixed eta, coefficients held."""
        if not self.l_dependent:
            return Field({}, False)
        return self._new({(k, p, q + 1): c for (k, p, q), c in self.terms.items()})

    def map_coefficients(self, fn) -> "Field":
        return self._new({a: fn(c) for a, c in self.terms.items()})

    def _atom_ok(self, q: int) -> bool:
        return self.l_dependent or q == 0

    def at_tip(self) -> sp.MatrixExpr:
        """The field at eta = 1, a 1x1 expression sum t(P)^T c."""
        return sp.MatAdd(*[atom("t", 0, (p, q)).T * c for (k, p, q), c in self.terms.items() if self._atom_ok(q)])

    def integral(self) -> sp.MatrixExpr:
        """∫0^1 field d eta."""
        return sp.MatAdd(*[atom("m", k, (p, q)).T * c for (k, p, q), c in self.terms.items() if self._atom_ok(q)])

    def inner(self, other: "Field") -> sp.MatrixExpr:
        """∫0^1 self * other d eta = sum c^T I(k + k', P, R) d."""
        out = [
            c.T * atom("I", k + k2, (p, q), (r, s)) * d
            for (k, p, q), c in self.terms.items()
            for (k2, r, s), d in other.terms.items()
            if self._atom_ok(q) and self._atom_ok(s)
        ]
        return sp.MatAdd(*out) if out else sp.ZeroMatrix(1, 1)
