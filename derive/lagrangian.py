"""Derive T, V, 𝒟 and Lagrange's equations in matrix form, once for every number of modes.

Everything follows docs/model.md: the velocity of a material point

    v = D_t w + U (c - eta)/l  dw/deta,   D_t w = psi^T xid + a U (d psi/dl)^T xi

(c = 1 with `convection`, a = 1 with `shape_rate`), the energies T, V, 𝒟 and
Lagrange's equations with the Christoffel terms,

    d/dt dT/dq' - dT/dq + dV/dq + d𝒟/dq' = (F, 0),   q = (l, xi), q' = (U, xid),

all as expanded matrix polynomials (fields.Sum) in the n-vectors xi, xid, xidd
(n symbolic) and the shape atoms of fields.py. The product rule d/dt, d/dl and
the gradient of a quadratic form (fields.gradient) do the work; expanding the
quadratic form M q'' + h + k + d𝒟/dq' is never needed, so h keeps O(1) terms
for any n. An effect the scene does not call for adds no term.

Each row and energy is then grouped into *terms* U^a Udot^b x^T X y (scalar
rows) or U^a Udot^b X y (vector rows), x, y in {xi, xid, xidd} or absent: the
coefficient X (a matrix, vector or scalar function of l alone: atoms, powers
of l and beam parameters, a sympy matrix expression in sympy's canonical form,
whose order the emitted code follows) is what the runtime tabulates in l.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import lru_cache

import sympy as sp

from axbeam.spec import EFFECT_PARAMETER, EFFECTS

from .fields import HUB, ATOMS, Field, Om, Sum, U, Udot, d_dt, d_l, d_scalar, d_theta, gradient, l, n, scalar
from .fields import symmetric_form, xi, xid, xidd, zero

VECTORS = {"xi": xi, "xid": xid, "xidd": xidd}
_ORDER = ("xi", "xid", "xidd")


@dataclass(frozen=True)
class Term:
    """U^u Udot^ud x^T X y (scalar rows) or U^u Udot^ud X y (vector rows), X = coefficient[coef].

    left/right name a state vector or are None; a vector row has left None; with
    left None in a scalar row X is a column vector a and the term is a^T y. hub: the exponents of
    fields.HUB (Om, Omd, S, C, r_h, J_h) multiplying the term, () without the hub."""

    u: int
    ud: int
    left: str | None
    right: str | None
    coef: str
    hub: tuple = ()


@dataclass
class Derivation:
    """The equations of motion in matrix form: rows and energies as lists of Terms."""

    basis: str
    l_dependent: bool
    effects: tuple[str, ...]
    params: dict  # name -> sympy Symbol
    T: sp.MatrixExpr  # 1x1 matrix expressions (rigid part included), unevaluated: to read (emit uses terms)
    V: sp.MatrixExpr
    dissipation: sp.MatrixExpr
    row_U: sp.MatrixExpr  # d/dt dT/dU - dT/dl + dV/dl           (= F)
    row_xi: sp.MatrixExpr  # d/dt dT/dxid - dT/dxi + dV/dxi + d𝒟/dxid   (= 0)
    tip: sp.MatrixExpr
    terms: dict = field(default_factory=dict)  # "row_U", "row_xi", "T", "V", "D", "tip", "k_U", ... -> [Term]
    coefficients: dict = field(default_factory=dict)  # name -> sympy matrix expression in atoms and l
    shapes: dict = field(default_factory=dict)  # name -> (rows, cols): "n" or 1

    @property
    def atoms(self) -> list[str]:
        """The shape atoms the coefficients use, sorted by name."""
        found = set()
        for e in self.coefficients.values():
            found |= {s.name for s in e.atoms(sp.MatrixSymbol) if s.name in ATOMS}
        return sorted(found)


def derive(basis: str, l_dependent: bool, effects) -> Derivation:
    """Derive the model of a basis for any n; `effects` is any subset of EFFECTS.

    The derivation reads neither n nor the basis (only whether it depends on l), so one process
    derives each (l_dependent, effects) once: the models of other n and bases share it (read-only)."""
    unknown = set(effects) - set(EFFECTS)
    if unknown:
        raise ValueError(f"unknown effects {sorted(unknown)}; allowed: {', '.join(EFFECTS)}")
    return replace(_derive(bool(l_dependent), tuple(e for e in EFFECTS if e in set(effects))), basis=basis)


@lru_cache(maxsize=None)
def _derive(l_dependent: bool, effects: tuple) -> Derivation:
    on = set(effects)
    needed = ["rho_A", "EI", "l0"] + [p for e, p in EFFECT_PARAMETER.items() if e in on]
    P = {name: sp.Symbol(name, positive=True) if name != "g" else sp.Symbol(name) for name in needed}
    c = 1 if "convection" in on else 0
    a = 1 if "shape_rate" in on else 0
    dt = lambda e: d_dt(e, l_dependent)

    def D_t(f: Field) -> Field:
        """Time derivative following eta: coefficients change, and with shape_rate the shapes."""
        moving = f.map_coefficients(dt)
        return moving + f.d_l_shapes().scale(a * U) if a else moving

    w = Field.expansion(xi, l_dependent)
    v = D_t(w) + w.d_eta().scale(U * c / l) + w.d_eta().times_eta().scale(-U / l)
    # rigid axial motion: the part inside the hub, the vibrating part's U^2, the tip mass
    m_axial = P["rho_A"] * (P["l0"] - l) + P["rho_A"] * l + (P["M_L"] if "tip_mass" in on else 0)
    # the transverse part: the motion relative to the joint (what mass-proportional damping acts on)
    T_rel = P["rho_A"] * l / 2 * v.inner(v)
    if "tip_mass" in on:
        vt = v.at_tip()
        T_rel += P["M_L"] / 2 * vt.T * vt
    slope_rate = None
    if "rotary_inertia" in on:
        rate = slope_rate = D_t(w.d_eta().scale(1 / l)).at_tip()
        T_rel += P["J_L"] / 2 * rate.T * rate
    T = scalar(m_axial * U**2 / 2) + T_rel
    hub = "hub_rotation" in on
    if hub:  # derive/hub.py: the rotation's terms, and gravity on the rotated beam
        from .hub import hub_gravity, hub_kinetic

        T += hub_kinetic(P, on, w, v, slope_rate)
    curvature = w.d_eta().d_eta()
    V = P["EI"] / (2 * l**3) * curvature.inner(curvature)
    if "gravity" in on and hub:
        V += hub_gravity(P, on, w)
    elif "gravity" in on:
        V += P["g"] * P["rho_A"] * l * w.integral()
        if "tip_mass" in on:
            V += P["g"] * P["M_L"] * w.at_tip()
    dissipation = zero(1, 1)
    if "damping" in on:
        rate = Field.expansion(xid, l_dependent).d_eta().d_eta()
        dissipation = P["kv"] * P["EI"] / (2 * l**3) * rate.inner(rate)
    if "mass_damping" in on:
        dissipation = dissipation + mass_damping(P["alpha"], T_rel)
    damped = "damping" in on or "mass_damping" in on
    T, V, dissipation = (tidy(e) for e in (T, V, dissipation))

    # Lagrange's equations; the gradient of x^T A y is A y + A^T x, with n symbolic
    p_xi = gradient(T, xid)
    row_xi = dt(p_xi) - gradient(T, xi) + gradient(V, xi)
    if damped:
        row_xi += gradient(dissipation, xid)
    row_U = dt(d_scalar(T, U)) - d_l(T, l_dependent) + d_l(V, l_dependent)
    dD_U = tidy(d_scalar(dissipation, U)) if "mass_damping" in on else zero(1, 1)
    if "mass_damping" in on:
        row_U += dD_U
    row_U, row_xi, tip = tidy(row_U), tidy(row_xi), tidy(w.at_tip())

    d = Derivation(
        basis="",
        l_dependent=l_dependent,
        effects=effects,
        params=P,
        T=T.sympy(),
        V=V.sympy(),
        dissipation=dissipation.sympy(),
        row_U=row_U.sympy(),
        row_xi=row_xi.sympy(),
        tip=tip.sympy(),
    )
    groups = Grouping()
    parts = {
        "row_U": row_U,
        "row_xi": row_xi,
        "T": T,
        "V": V,
        "D": dissipation,
        "tip": tip,
        # k = dV/dq and d𝒟/dxid on their own, for the mass/bias/stiffness functions
        "k_U": tidy(d_l(V, l_dependent)),
        "k_xi": tidy(gradient(V, xi)),
        "dD_xi": tidy(gradient(dissipation, xid)) if damped else zero(n, 1),
        "dD_U": dD_U,
    }
    # h on its own, cancelled in sympy: h = row - M q'' - k - d𝒟/dq' (in floating point the large
    # elastic forces would cancel against k and cost digits)
    still = {xidd: sp.ZeroMatrix(n, 1), Udot: 0}
    parts["h_U"] = tidy(row_U.xreplace(still) - parts["k_U"] - dD_U)
    parts["h_xi"] = tidy(row_xi.xreplace(still) - parts["k_xi"] - parts["dD_xi"])
    if hub:  # the hub's row (= tau) and the tip's hub-frame position along the beam, last
        from .hub import tip_along

        parts["row_theta"] = tidy(dt(d_scalar(T, Om)) + d_theta(V))
        parts["tip_x"] = tidy(tip_along(P, on, w))
    for name, expr in parts.items():
        d.terms[name] = groups.terms(expr)
    d.coefficients, d.shapes = groups.coefficients, groups.shapes
    return d


def mass_damping(alpha, T_rel):
    """The mass-proportional part of Rayleigh damping: 𝒟_α = α T_rel, T_rel the kinetic energy of the
    motion relative to the joint (the transverse velocity v of beam and tip body, the tip's slope
    rate). With the tip body's share the damping matrix is α times the whole flexible mass matrix, so
    each mode of the beam at a fixed length gets ζ_i = α/(2ω_i) (+ kv ω_i/2 from Kelvin-Voigt)."""
    return alpha * T_rel


def tidy(expr):
    """Expanded, X^T = X for symmetric atoms, like terms collected (so that terms which cancel
    exactly do so in sympy, not in floating point at run time) and zero terms gone. A Sum is
    collected already (fields.Sum); a sympy expression (a coefficient) comes out in sympy's
    canonical order, which the emitted code follows."""
    if isinstance(expr, Sum):
        return expr.expanded()
    if isinstance(expr, sp.ZeroMatrix):
        return expr
    expr = symmetric_form(sp.expand(expr.doit()).doit())
    collected: dict = {}
    for term in expr.args if isinstance(expr, sp.MatAdd) else (expr,):
        if isinstance(term, sp.ImmutableMatrix):
            key, c = "scalar", term
        else:
            c, mats = term.as_coeff_matrices() if isinstance(term, sp.MatMul) else (sp.Integer(1), [term])
            key = sp.MatMul(*mats)
        collected[key] = c if key not in collected else collected[key] + c
    terms = []
    for key, c in collected.items():
        if key == "scalar":
            c = c.applyfunc(sp.expand)
            if any(x != 0 for x in c):
                terms.append(c)
        elif sp.expand(c) != 0:
            terms.append(sp.expand(c) * key)
    if not terms:
        return sp.ZeroMatrix(*expr.shape)
    return sp.MatAdd(*terms) if len(terms) > 1 else terms[0]


class Grouping:
    """Split expanded matrix expressions into Terms; one named coefficient per distinct X."""

    def __init__(self):
        self.coefficients: dict[str, sp.MatrixExpr] = {}
        self.shapes: dict[str, tuple] = {}
        self.tidied: dict[tuple, sp.MatrixExpr] = {}

    def terms(self, expr: Sum) -> list[Term]:
        vector_row = expr.shape[0] != 1
        groups: dict[tuple, list] = {}
        for key, c in expr.terms.items():
            mats = list(key)
            left = right = None
            if mats and not vector_row and _vector_name(mats[0], transposed=True):
                left, mats = _vector_name(mats[0], transposed=True), mats[1:]
            if mats and _vector_name(mats[-1]):
                right, mats = _vector_name(mats[-1]), mats[:-1]
            for piece in sp.Add.make_args(sp.expand(c)):
                # an expanded monomial: the powers of U, Udot and the hub's symbols divide out exactly
                powers = piece.as_powers_dict()
                u, ud, *hub = (sp.sympify(powers.get(s, 0)) for s in (U, Udot) + HUB)
                hub = tuple(hub) if any(hub) else ()
                monomial = sp.Mul(*[s**e for s, e in zip(HUB, hub)])
                rest = piece / (U**u * Udot**ud * monomial)
                if rest.has(U, Udot, *HUB) or any(not e.is_Integer or e < 0 for e in (u, ud, *hub)):
                    raise ValueError(f"not polynomial in U, Udot and the hub's symbols: {piece}")
                u, ud, hub = int(u), int(ud), tuple(int(e) for e in hub)
                # left unevaluated: tidy canonicalizes the group's sum once
                X = sp.MatMul(rest, *mats) if mats else sp.ImmutableMatrix([[rest]])
                if left is None and right is not None and not vector_row:
                    X = sp.Transpose(X)  # a^T y: keep a as a column
                lo, hi = left, right
                if lo is not None and hi is not None and _ORDER.index(lo) > _ORDER.index(hi):
                    lo, hi, X = hi, lo, X.T if isinstance(X, sp.ImmutableMatrix) else sp.Transpose(X)  # = y^T X^T x
                groups.setdefault((u, ud, lo, hi) + ((hub,) if hub else ()), []).append(X)
        out = []
        for (u, ud, lo, hi, *hub), Xs in sorted(groups.items(), key=lambda kv: str(kv[0])):
            X = self.tidy(tuple(Xs))
            if isinstance(X, sp.ZeroMatrix) or X == sp.ZeroMatrix(*X.shape):
                continue
            out.append(Term(u, ud, lo, hi, self.name(X), *hub))
        return out

    def tidy(self, Xs: tuple):
        """tidy(sum of Xs), once for each Xs: the rows share groups (row_U's and h_U's, ...), and
        sympy's canonical form of a coefficient is most of a derivation's time."""
        if Xs not in self.tidied:
            self.tidied[Xs] = tidy(sp.MatAdd(*Xs)) if len(Xs) > 1 else tidy(Xs[0])
        return self.tidied[Xs]

    def name(self, X) -> str:
        """The coefficient's name, shared with an equal earlier one (or its transpose, if square)."""
        for name, Y in self.coefficients.items():
            if Y == X:
                return name
        if X.shape[0] == X.shape[1]:
            XT = self.tidy((X.T,))
            for name, Y in self.coefficients.items():
                if Y == XT and Y.shape == X.shape:
                    return name + ".T"
        name = f"c{len(self.coefficients)}"
        self.coefficients[name] = X
        self.shapes[name] = tuple("n" if s == n else int(s) for s in X.shape)
        return name


def _vector_name(m, transposed=False):
    """The state vector's name if m is xi, xid, xidd (or its transpose)."""
    if transposed:
        m = m.arg if isinstance(m, sp.Transpose) else None
    for name, vec in VECTORS.items():
        if m == vec:
            return name
    return None
