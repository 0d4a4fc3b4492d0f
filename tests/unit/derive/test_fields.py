"""fields.Sum, the derivation's expanded matrix polynomials, against sympy's own matrix expressions
(MatAdd/MatMul, the derivation's earlier route): the same products, transposes, gradients and
substitutions, term by term and exactly (both are exact rational algebra). The derivation as a
whole is checked against quadrature and the entrywise route in test_derive.py."""

import sympy as sp

from axbeam.derive.fields import U, Sum, Udot, atom, gradient, l, n, scalar, symmetric_form, xi, xid, xidd, zero


def content(e) -> dict:
    """A sympy matrix expression as {factors: expanded coefficient} (what a Sum holds)."""
    e = symmetric_form(sp.expand(e.doit()).doit())
    out: dict = {}
    for term in e.args if isinstance(e, sp.MatAdd) else (e,):
        if isinstance(term, sp.ImmutableMatrix):
            key, c = (), term[0, 0]
        elif isinstance(term, sp.MatMul):
            c, mats = term.as_coeff_matrices()
            key = tuple(mats)
        else:
            key, c = (term,), sp.Integer(1)
        out[key] = sp.expand(out.get(key, 0) + c)
    return {k: c for k, c in out.items() if c != 0}


def both(A: Sum):
    """A one-symbol Sum and its sympy MatrixSymbol (or transpose)."""
    ((key, _),) = A.terms.items()
    return A, key[0]


def test_sum_algebra_equals_sympy_matrix_expressions():
    """x^T A y, y^T A^T x, a symmetric atom's transpose, a tip product (t^T x)^T (t^T y), scalars
    and 1x1 parts: each operation's result term by term equal to sympy's (6 products here)."""
    (A, sA), (B, sB), (t, st) = (
        both(atom("I", 0, (0, 0), (1, 0))),
        both(atom("I", 1, (0, 0), (0, 0))),
        both(atom("t", 0, (0, 0))),
    )
    X, sX = Sum.of(xi), xi
    Y, sY = Sum.of(xid), xid
    ours = (
        U * X.T * A * Y
        + l**2 / 3 * Y.T * B.T * X
        - (t.T * X).T * (t.T * (Y + U * X / l))
        + (U**2 - 1) * scalar(l)
        + (X.T * A * Y).T
    )
    theirs = (
        U * sX.T * sA * sY
        + l**2 / 3 * sY.T * sB.T * sX
        - (st.T * sX).T * (st.T * (sY + U * sX / l))
        + (U**2 - 1) * sp.ImmutableMatrix([[l]])
        + (sX.T * sA * sY).T
    )
    assert ours.shape == (1, 1)
    assert ours.expanded().terms == content(theirs)
    assert len(ours.expanded().terms) == 6
    # the gradient: d/dx of x^T A y is A y, of y^T A^T x is A y again; sympy's matrix calculus agrees
    assert gradient(ours.expanded(), xi).expanded().terms == content(_gradient(theirs, sX))
    # dropping the accelerations and setting Udot: the h rows' substitution
    Z = (Udot * Sum.of(xidd) + U * A * Y).xreplace({xidd: sp.ZeroMatrix(n, 1), Udot: 0})
    assert Z.expanded().terms == content(U * sA * sY)
    assert zero(n, 1).terms == {} and (ours - ours).expanded().terms == {}


def _gradient(e, v):
    """sympy's own matrix calculus on a 1x1 expression, term by term (on the whole sum it recurses)."""
    terms = sp.expand(e.doit()).args
    return sp.MatAdd(*[sp.diff(term, v) for term in terms if not isinstance(term, sp.ImmutableMatrix)])


def test_one_derivation_per_effect_set_in_a_process():
    """lagrangian.derive reads neither n nor the basis, so a process derives each (l_dependent,
    effects) once: a second basis gets the same terms and coefficients under its own name, and a
    different effect set its own derivation."""
    from axbeam.derive.lagrangian import derive

    a = derive("clamped-mass", False, ("tip_mass",))
    b = derive("hermite-fe", False, ["tip_mass"])
    c = derive("hermite-fe", False, ("tip_mass", "gravity"))
    assert (a.basis, b.basis) == ("clamped-mass", "hermite-fe")
    assert a.terms is b.terms and a.coefficients is b.coefficients
    assert c.terms is not a.terms and "gravity" in c.effects and len(c.terms["V"]) > len(a.terms["V"])
