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

The expressions are `Sum`s, expanded matrix polynomials {product of symbols: scalar}, not sympy's
MatAdd/MatMul: those re-canonicalize the whole tree at every + and * (most of a derivation's time
was that); here +, * and the derivatives are dict operations, and the products are those sympy
would give. The coefficients of the terms are written as sympy matrix expressions at the end
(lagrangian.Grouping).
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


class Sum:
    """An expanded matrix expression: {(A1, A2, ...): c} = sum of c A1 A2 ..., the A_i MatrixSymbols
    or their transposes (a symmetric atom's transpose is the atom), c a sympy scalar; the empty
    product is the 1x1 one. `*` with a Sum is the matrix product, with a scalar a scaling."""

    __slots__ = ("terms", "shape")

    def __init__(self, terms: dict, shape):
        self.terms, self.shape = terms, tuple(shape)

    @classmethod
    def of(cls, A) -> "Sum":
        return cls({(A,): sp.Integer(1)}, A.shape)

    def __add__(self, other: "Sum") -> "Sum":
        if self.shape != other.shape:
            raise ValueError(f"adding shapes {self.shape} and {other.shape}")
        out = dict(self.terms)
        for key, c in other.terms.items():
            out[key] = out[key] + c if key in out else c
        return Sum(out, self.shape)

    def __neg__(self) -> "Sum":
        return Sum({key: -c for key, c in self.terms.items()}, self.shape)

    def __sub__(self, other: "Sum") -> "Sum":
        return self + -other

    def __mul__(self, other):
        if not isinstance(other, Sum):
            return Sum({key: c * other for key, c in self.terms.items()}, self.shape)
        if self.shape[1] != other.shape[0]:
            raise ValueError(f"multiplying shapes {self.shape} and {other.shape}")
        out: dict = {}
        for a, c in self.terms.items():
            for b, d in other.terms.items():
                out[a + b] = out[a + b] + c * d if a + b in out else c * d
        return Sum(out, (self.shape[0], other.shape[1]))

    def __rmul__(self, factor) -> "Sum":
        return Sum({key: factor * c for key, c in self.terms.items()}, self.shape)

    def __truediv__(self, divisor) -> "Sum":
        return self * (1 / sp.sympify(divisor))

    @property
    def T(self) -> "Sum":
        return Sum({tuple(_transpose(A) for A in reversed(key)): c for key, c in self.terms.items()}, self.shape[::-1])

    def xreplace(self, rule: dict) -> "Sum":
        """rule: scalar symbols -> values, and matrix symbols -> ZeroMatrix (their products dropped)."""
        gone = {A for A, v in rule.items() if isinstance(v, sp.ZeroMatrix)}
        scalars = {s: v for s, v in rule.items() if s not in gone}
        keep = lambda key: not any(A in gone or isinstance(A, sp.Transpose) and A.arg in gone for A in key)
        return Sum({key: c.xreplace(scalars) for key, c in self.terms.items() if keep(key)}, self.shape)

    def expanded(self) -> "Sum":
        """Coefficients expanded, zero terms gone (so terms that cancel do so exactly)."""
        out = {key: sp.expand(c) for key, c in self.terms.items()}
        return Sum({key: c for key, c in out.items() if c != 0}, self.shape)

    def sympy(self) -> sp.MatrixExpr:
        """The same as a sympy matrix expression (unevaluated: for inspection)."""
        parts = [sp.MatMul(c, *key) if key else c * sp.ImmutableMatrix([[1]]) for key, c in self.terms.items()]
        return sp.MatAdd(*parts) if parts else sp.ZeroMatrix(*self.shape)


def _transpose(A):
    if isinstance(A, sp.Transpose):
        return A.arg
    a = ATOMS.get(A.name)
    return A if a is not None and a.symmetric else sp.Transpose(A)


def zero(rows, cols) -> Sum:
    return Sum({}, (rows, cols))


def scalar(s) -> Sum:
    """A scalar as a 1x1 Sum."""
    return Sum({(): sp.sympify(s)}, (1, 1))


def total(parts: list, shape) -> Sum:
    out = zero(*shape)
    for p in parts:
        out = out + p
    return out


def atom(kind: str, k: int, P, R=None) -> Sum:
    """The atom (a MatrixSymbol, as a Sum); I(k, P, R) with R < P is written as I(k, R, P)^T."""
    P, R = tuple(P), (tuple(R) if R is not None else None)
    if kind == "I" and R < P:
        return atom(kind, k, R, P).T
    a = Atom(kind, 0 if kind == "t" else k, P, R)
    ATOMS[a.name] = a
    return Sum.of(sp.MatrixSymbol(a.name, n, n if kind == "I" else 1))


def atom_d_l(A: sp.MatrixSymbol, l_dependent: bool) -> Sum:
    """d/dl of an atom at fixed eta: one more l-derivative on each factor in turn."""
    a = ATOMS[A.name]
    if not l_dependent:
        return zero(*A.shape)
    up = lambda P: (P[0], P[1] + 1)
    if a.kind == "I":
        return atom("I", a.k, up(a.P), a.R) + atom("I", a.k, a.P, up(a.R))
    return atom(a.kind, a.k, up(a.P))


def symmetric_form(expr):
    """Replace X^T by X for the symmetric atoms in a sympy expression (sympy does not know they are)."""
    subs = {sp.MatrixSymbol(name, n, n).T: sp.MatrixSymbol(name, n, n) for name, a in ATOMS.items() if a.symmetric}
    return expr.xreplace(subs) if subs else expr


def derivative(expr: Sum, matrix_rule, scalar_rule) -> Sum:
    """A derivation D of a Sum by the product rule.

    matrix_rule(X) gives D X (a Sum) for a MatrixSymbol, scalar_rule(s) gives D s for a
    sympy scalar (the scalar factors are functions of l, U and the parameters)."""
    rules: dict = {}

    def rule(A):
        if A not in rules:
            rules[A] = matrix_rule(A.arg).T if isinstance(A, sp.Transpose) else matrix_rule(A)
        return rules[A]

    out: dict = {}
    for key, c in expr.terms.items():
        parts = [(key, scalar_rule(c))]
        for i, A in enumerate(key):
            parts += [(key[:i] + k + key[i + 1 :], c * d) for k, d in rule(A).terms.items()]
        for k, d in parts:
            if d != 0:
                out[k] = out[k] + d if k in out else d
    return Sum(out, expr.shape)


def d_dt(expr: Sum, l_dependent: bool) -> Sum:
    """Total time derivative: xi -> xid -> xidd, atoms through l (dl/dt = U), U -> Udot."""

    def matrix_rule(X):
        if X in STATE:
            return Sum.of(STATE[X])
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


def d_theta(expr: Sum) -> Sum:
    """Partial derivative in the hub angle at fixed (l, xi, rates): sin -> cos, cos -> -sin."""
    return derivative(expr, lambda X: zero(*X.shape), lambda s: sp.diff(s, S) * C - sp.diff(s, C) * S)


def d_l(expr: Sum, l_dependent: bool) -> Sum:
    """Partial derivative in l at fixed (xi, U, xid)."""

    def matrix_rule(X):
        return atom_d_l(X, l_dependent) if X.name in ATOMS else zero(*X.shape)

    return derivative(expr, matrix_rule, lambda s: sp.diff(s, l))


def gradient(expr: Sum, v) -> Sum:
    """d/dv of a 1x1 Sum of c x^T A y terms (x, y state vectors at the ends): sum of c A y for
    x = v and c A^T x for y = v, an n-vector."""
    vT = sp.Transpose(v)
    out = zero(v.shape[0], 1)
    for key, c in expr.terms.items():
        if key and key[0] == vT:
            out = out + Sum({key[1:]: c}, out.shape)
        if key and key[-1] == v:
            out = out + c * Sum({key[:-1]: sp.Integer(1)}, (1, v.shape[0])).T
        if any(m in (v, vT) for m in key[1:-1]):
            raise ValueError(f"state vector inside a product: {key}")
    return out


def d_scalar(expr: Sum, symbol) -> Sum:
    """Partial derivative in a scalar state symbol (U or Udot); matrices are held."""
    return derivative(expr, lambda X: zero(*X.shape), lambda s: sp.diff(s, symbol))


class Field:
    """sum over atoms (k, p, q) of atom^T c, c an n-vector Sum: {(k, p, q): c}."""

    def __init__(self, terms=None, l_dependent: bool = True):
        self.terms = {a: c for a, c in (terms or {}).items() if c.terms}
        self.l_dependent = l_dependent

    @classmethod
    def expansion(cls, vector, l_dependent: bool) -> "Field":
        """w = psi^T vector (the paper's eq. 14)."""
        return cls({(0, 0, 0): Sum.of(vector)}, l_dependent)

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
        return self._new({a: total(cs, cs[0].shape) for a, cs in out.items()})

    def d_l_shapes(self) -> "Field":
        """d/dl of the mode shapes at fixed eta, coefficients held."""
        if not self.l_dependent:
            return Field({}, False)
        return self._new({(k, p, q + 1): c for (k, p, q), c in self.terms.items()})

    def map_coefficients(self, fn) -> "Field":
        return self._new({a: fn(c) for a, c in self.terms.items()})

    def _atom_ok(self, q: int) -> bool:
        return self.l_dependent or q == 0

    def at_tip(self) -> Sum:
        """The field at eta = 1, a 1x1 Sum t(P)^T c."""
        parts = [atom("t", 0, (p, q)).T * c for (k, p, q), c in self.terms.items() if self._atom_ok(q)]
        return total(parts, (1, 1))

    def integral(self) -> Sum:
        """∫0^1 field d eta."""
        parts = [atom("m", k, (p, q)).T * c for (k, p, q), c in self.terms.items() if self._atom_ok(q)]
        return total(parts, (1, 1))

    def inner(self, other: "Field") -> Sum:
        """∫0^1 self * other d eta = sum c^T I(k + k', P, R) d."""
        out = [
            c.T * atom("I", k + k2, (p, q), (r, s)) * d
            for (k, p, q), c in self.terms.items()
            for (k2, r, s), d in other.terms.items()
            if self._atom_ok(q) and self._atom_ok(s)
        ]
        return total(out, (1, 1))
