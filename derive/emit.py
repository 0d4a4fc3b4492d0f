"""Turn a matrix-form Derivation into CasADi MX Functions whose size does not grow with n.

Every mechanics function takes `coef`: the nonzeros of the model's coefficients
(matrices, vectors and scalars of l, in `Layout` order) at the current length.
The beam parameters are folded into the coefficients, so numbers never enter
the compiled code. n is only an array size: the functions are matrix
products and one sparse LDL solve, dense for the eigenfunction bases and
banded for hermite-fe. Jacobians follow from the term structure
(U^a Udot^b x^T X y): d/dl turns X into dX/dl (`dcoef`, from the table).

`coefficients(l, p, atoms...)` assembles coef from the basis' shape atoms
(evaluated only when a table is built: not exported to C).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import sympy as sp

from axbeam.spec import PARAMETERS

from .fields import ATOMS, l as l_sym
from .lagrangian import Derivation, Term

BAND = 3  # hermite-fe: dofs of neighbouring nodes couple (2 per node): |i - j| <= 3


def sparsity(basis: str, n: int, shape) -> ca.Sparsity:
    rows, cols = (n if s == "n" else int(s) for s in shape)
    if basis == "hermite-fe" and rows == cols == n:
        return ca.Sparsity.banded(n, min(BAND, n - 1))
    return ca.Sparsity.dense(rows, cols)


@dataclass
class Layout:
    """Where each coefficient's nonzeros sit in coef; the dynamics' ones come first."""

    names: list
    sparsities: dict
    offsets: dict
    n_dynamics: int  # coef[:n_dynamics] is all a right-hand side needs

    @classmethod
    def of(cls, d: Derivation, n: int):
        rows = ("row_U", "row_xi", "D") + (("row_theta",) if "row_theta" in d.terms else ())
        used = {t.coef.removesuffix(".T") for row in rows for t in d.terms[row]}
        names = sorted(used, key=_index) + sorted(set(d.coefficients) - used, key=_index)
        sps = {c: sparsity(d.basis, n, d.shapes[c]) for c in names}
        offsets, k = {}, 0
        for c in names:
            offsets[c] = k
            k += sps[c].nnz()
        n_dyn = sum(sps[c].nnz() for c in names if c in used)
        return cls(names, sps, offsets, n_dyn)

    @property
    def size(self) -> int:
        return sum(s.nnz() for s in self.sparsities.values())

    def unpack(self, coef: ca.MX) -> dict:
        """name -> MX matrix with the coefficient's sparsity."""
        return {
            c: ca.MX(self.sparsities[c], coef[self.offsets[c] : self.offsets[c] + self.sparsities[c].nnz()])
            for c in self.names
        }

    def json(self) -> list:
        return [
            {
                "name": c,
                "shape": list(self.sparsities[c].shape),
                "offset": self.offsets[c],
                "nnz": self.sparsities[c].nnz(),
            }
            for c in self.names
        ]


def _index(name: str) -> int:
    return int(name[1:])


# ------------------------------------------------------------------------- sympy -> MX
def scalar_to_mx(e, symbols: dict, absolute: bool = False):
    e = sp.sympify(e)
    if e.is_Symbol:
        return symbols[e]
    if e.is_Number:
        return abs(float(e)) if absolute else float(e)
    if e.is_Add:
        parts = [scalar_to_mx(a, symbols, absolute) for a in e.args]
        return sum(parts[1:], parts[0])
    if e.is_Mul:
        out = 1.0
        for a in e.args:
            out = out * scalar_to_mx(a, symbols, absolute)
        return out
    if e.is_Pow and e.args[1].is_Integer:
        base, expo = scalar_to_mx(e.args[0], symbols, absolute), int(e.args[1])
        return base**expo if expo > 0 else 1 / base ** (-expo)
    raise TypeError(f"cannot emit {e}")


def matrix_to_mx(e, atoms: dict, symbols: dict, absolute: bool = False):
    """A coefficient (sum of scalar x atom products) as MX; absolute=True bounds its size."""
    if isinstance(e, sp.MatAdd):
        parts = [matrix_to_mx(a, atoms, symbols, absolute) for a in e.args]
        return sum(parts[1:], parts[0])
    if isinstance(e, sp.MatMul):
        c, mats = e.as_coeff_matrices()
        out = matrix_to_mx(mats[0], atoms, symbols, absolute)
        for m in mats[1:]:
            out = ca.mtimes(out, matrix_to_mx(m, atoms, symbols, absolute))
        s = scalar_to_mx(c, symbols)
        return (ca.fabs(s) if absolute else s) * out
    if isinstance(e, sp.Transpose):
        return matrix_to_mx(e.arg, atoms, symbols, absolute).T
    if isinstance(e, sp.MatrixSymbol):
        return atoms[e.name]
    if isinstance(e, sp.ImmutableMatrix):
        s = scalar_to_mx(e[0, 0], symbols)
        return ca.fabs(s) if absolute else s
    raise TypeError(f"cannot emit {type(e).__name__}: {e}")


# ------------------------------------------------------------------------- terms
class Terms:
    """Values and Jacobians of rows given as lists of Terms, at one state."""

    def __init__(self, C: dict, vectors: dict, U, Udot, dC: dict | None = None, hub=None):
        self.C, self.v, self.U, self.Udot, self.dC = C, vectors, U, Udot, dC
        self.hub = hub  # the values of fields.HUB (Om, Omd, S, C, r_h, J_h), for Term.hub

    def X(self, name, d=False):
        C = self.dC if d else self.C
        return C[name[:-2]].T if name.endswith(".T") else C[name]

    def _s(self, t: Term, du: bool = False):
        if t.hub:
            return self._s(Term(t.u, t.ud, t.left, t.right, t.coef), du) * _monomial(self.hub, t.hub)
        if du:
            return t.u * self.U ** (t.u - 1) * self.Udot**t.ud if t.u else 0
        return self.U**t.u * self.Udot**t.ud

    def _form(self, t: Term, X, scalar_row: bool):
        """The term's state part around X: x^T X y or a^T y (scalar rows), X y (vector rows)."""
        if scalar_row and t.left is None and t.right is not None:
            return ca.mtimes(X.T, self.v[t.right])
        if scalar_row:
            return ca.mtimes(ca.mtimes(self.v[t.left].T, X), self.v[t.right]) if t.left else X
        return ca.mtimes(X, self.v[t.right]) if t.right else X

    def value(self, terms, scalar_row: bool):
        out = 0
        for t in terms:
            out = out + self._s(t) * self._form(t, self.X(t.coef), scalar_row)
        return out

    def jacobian(self, terms, scalar_row: bool, wrt: str, rows: int):
        """d row / d wrt, wrt in {"l", "U"} (a column) or a state vector name (a block)."""
        n_cols = 1 if wrt in ("l", "U") else self.v[wrt].shape[0]
        out = ca.MX(rows, n_cols)
        for t in terms:
            X = self.X(t.coef)
            if wrt in ("l", "U"):  # through the scalar U^a (U) or the coefficient dX/dl (l)
                s = self._s(t, du=True) if wrt == "U" else self._s(t)
                if not (isinstance(s, (int, float)) and s == 0):
                    out = out + s * self._form(t, self.X(t.coef, d=True) if wrt == "l" else X, scalar_row)
                continue
            s = self._s(t)
            if scalar_row:
                if t.left is None and t.right == wrt:
                    out = out + s * X.T
                else:
                    if t.left == wrt:
                        out = out + s * ca.mtimes(X, self.v[t.right]).T
                    if t.right == wrt and t.left is not None:
                        out = out + s * ca.mtimes(self.v[t.left].T, X)
            elif t.right == wrt:
                out = out + s * X
        return out


def _monomial(values, exponents):
    out = 1
    for v, e in zip(values, exponents):
        if e:
            out = out * v**e
    return out


def spd_solve(A, B):
    """A^-1 B for a symmetric (mass) matrix: sparse LDL^T, which keeps a band banded."""
    return ca.solve(A, B, "ldl")


def build_functions(d: Derivation, n: int) -> tuple[dict, Layout]:
    """The model's CasADi Functions for n modes, keyed by name, and the coef layout."""
    if "hub_rotation" in d.effects:
        return build_hub_functions(d, n)
    lay = Layout.of(d, n)
    coef = ca.MX.sym("coef", lay.size)
    dcoef = ca.MX.sym("dcoef", lay.size)
    C, dC = lay.unpack(coef), lay.unpack(dcoef)
    xi, xid, xidd_in = ca.MX.sym("xi", n), ca.MX.sym("xidot", n), ca.MX.sym("xiddot", n)
    U, Udot, F = ca.MX.sym("U"), ca.MX.sym("Udot"), ca.MX.sym("F")
    l = ca.MX.sym("l")
    q, qd = ca.vertcat(l, xi), ca.vertcat(U, xid)
    tr = d.terms

    def terms_at(xidd, Ud, with_d=False):
        return Terms(C, {"xi": xi, "xid": xid, "xidd": xidd}, U, Ud, dC if with_d else None)

    # mass matrix blocks from the terms in Udot and xidd (Lagrange's rows are linear in them)
    at = terms_at(xidd_in, 1.0)
    only = lambda rows, pred: [t for t in rows if pred(t)]
    acc_U = lambda t: t.ud == 1 or t.right == "xidd"
    G = at.jacobian(only(tr["row_xi"], lambda t: t.right == "xidd"), False, "xidd", n)
    M_xU = at.value(only(tr["row_xi"], lambda t: t.ud == 1), False)
    M_Ux = at.jacobian(only(tr["row_U"], lambda t: t.right == "xidd"), True, "xidd", 1)
    M_UU = at.value(only(tr["row_U"], lambda t: t.ud == 1), True)
    M = ca.blockcat([[M_UU, M_Ux], [M_xU, G]])
    rest = terms_at(xidd_in, 0.0)
    r_U = rest.value(only(tr["row_U"], lambda t: not acc_U(t)), True)
    r_x = rest.value(only(tr["row_xi"], lambda t: not acc_U(t)), False)
    k_U = rest.value(tr["k_U"], True)
    k_x = rest.value(tr["k_xi"], False)
    dD_x = rest.value(tr["dD_xi"], False)
    Dis = rest.value(tr["D"], True)
    k = ca.vertcat(k_U if not _zero(k_U) else ca.MX(1, 1), k_x if not _zero(k_x) else ca.MX(n, 1))
    dD_U = rest.value(tr.get("dD_U", []), True)
    dD = ca.vertcat(dD_U if not _zero(dD_U) else ca.MX(1, 1), dD_x if not _zero(dD_x) else ca.MX(n, 1))
    h_U, h_x = rest.value(tr["h_U"], True), rest.value(tr["h_xi"], False)
    h = ca.vertcat(h_U if not _zero(h_U) else ca.MX(1, 1), h_x if not _zero(h_x) else ca.MX(n, 1))
    T, V = rest.value(tr["T"], True), rest.value(tr["V"], True)
    tip = rest.value(tr["tip"], True)
    Dis = Dis if not _zero(Dis) else ca.MX(1, 1)

    # prescribed axial motion: xi'' = -G^-1 (M_xU Udot + r_x); F from the axial row
    r_flex = M_xU * Udot + r_x
    xidd = -spd_solve(G, r_flex)
    F_pre = M_UU * Udot + ca.mtimes(M_Ux, xidd) + r_U
    ode_p = ca.vertcat(xid, xidd)
    # its Jacobian: the flexible rows are linear in (xi, xid); dF/dx through xi'' as well
    pre = terms_at(xidd, Udot)
    flex = [t for t in tr["row_xi"] if t.right != "xidd"]  # at the given Udot
    A_p = spd_solve(G, pre.jacobian(flex, False, "xi", n))
    A_v = spd_solve(G, pre.jacobian(flex, False, "xid", n))
    b = (
        spd_solve(G, pre.value(only(tr["row_xi"], lambda t: t.right is None), False))
        if any(t.right is None for t in tr["row_xi"])
        else ca.MX(n, 1)
    )
    dxidd = -ca.horzcat(A_p, A_v)
    dF = ca.horzcat(pre.jacobian(tr["row_U"], True, "xi", 1), pre.jacobian(tr["row_U"], True, "xid", 1)) + ca.mtimes(
        pre.jacobian(tr["row_U"], True, "xidd", 1), dxidd
    )
    dDis = ca.horzcat(pre.jacobian(tr["D"], True, "xi", 1), pre.jacobian(tr["D"], True, "xid", 1))
    jac_p = ca.vertcat(ca.horzcat(ca.MX(n, n), ca.MX.eye(n)), dxidd, U * dF, 2 * dDis)

    # force-driven: the full state x = (l, xi, U, xid); M q'' = (F, 0) - h - k - dD
    x = ca.vertcat(l, xi, U, xid)
    rhs_gen = ca.vertcat(F - r_U, -r_x)
    qdd = spd_solve(_axial_last(M), _axial_last(rhs_gen))
    qdd = ca.vertcat(qdd[n], qdd[:n])
    ode_f = ca.vertcat(qd, qdd)
    # d qdd/dx = -M^-1 dR/dx at fixed qdd, R = M q'' + h + k + dD - (F, 0), dl through dcoef
    fixed = terms_at(qdd[1:], qdd[0], with_d=True)
    cols = []
    for wrt, _width in (("l", 1), ("xi", n), ("U", 1), ("xid", n)):
        cols.append(ca.vertcat(fixed.jacobian(tr["row_U"], True, wrt, 1), fixed.jacobian(tr["row_xi"], False, wrt, n)))
    dR = ca.horzcat(*cols)
    d_qdd = -spd_solve(_axial_last(M), _axial_last(dR))
    d_qdd = ca.vertcat(d_qdd[n, :], d_qdd[:n, :])
    eye = ca.horzcat(ca.MX(n + 1, n + 1), ca.MX.eye(n + 1))
    power_f = F * U
    d_power = ca.horzcat(ca.MX(1, n + 1), F, ca.MX(1, n))
    if any(t.u or "xi" in (t.left, t.right) for t in tr["D"]):  # mass_damping: 𝒟 also in xi and U
        d_dis = ca.horzcat(*(fixed.jacobian(tr["D"], True, wrt, 1) for wrt in ("l", "xi", "U", "xid")))
    else:
        d_dis = ca.horzcat(
            fixed.jacobian(tr["D"], True, "l", 1), ca.MX(1, n + 1), fixed.jacobian(tr["D"], True, "xid", 1)
        )
    jac_f = ca.vertcat(eye, d_qdd, d_power, 2 * d_dis)

    fns = {
        "mass": ([q, coef], ["q", "coef"], [M], ["M"]),
        "bias": ([q, qd, coef], ["q", "qd", "coef"], [h], ["h"]),
        "stiffness": ([q, coef], ["q", "coef"], [k], ["k"]),
        "damping": ([q, qd, coef], ["q", "qd", "coef"], [dD, Dis], ["dD", "D"]),
        "energy": ([q, qd, coef], ["q", "qd", "coef"], [T + V, T, V], ["E", "T", "V"]),
        "tip": ([q, coef], ["q", "coef"], [tip], ["tip"]),
        "rhs_prescribed": (
            [U, Udot, xi, xid, coef],
            ["U", "Udot", "xi", "xidot", "coef"],
            [ode_p, F_pre, F_pre * U, 2 * Dis],
            ["ode", "F", "power", "dissipation"],
        ),
        "jac_rhs_prescribed": ([U, Udot, xi, xid, coef], ["U", "Udot", "xi", "xidot", "coef"], [jac_p], ["jac"]),
        "force_prescribed": (
            [U, Udot, xi, xid, coef],
            ["U", "Udot", "xi", "xidot", "coef"],
            [F_pre, ca.vertcat(Udot, xidd)],
            ["F", "qdd"],
        ),
        "linearized": ([U, Udot, coef], ["U", "Udot", "coef"], [A_p, A_v, b], ["A_p", "A_v", "b"]),
        "rhs_force": ([x, F, coef], ["x", "F", "coef"], [ode_f, power_f, 2 * Dis], ["ode", "power", "dissipation"]),
        "jac_rhs_force": ([x, F, coef, dcoef], ["x", "F", "coef", "dcoef"], [jac_f], ["jac"]),
    }
    out = {}
    for name, (ins, in_names, outs, out_names) in fns.items():
        outs = [ca.densify(ca.MX(o)) if ca.MX(o).shape[1] == 1 else o for o in outs]
        out[name] = ca.Function(name, ins, outs, in_names, out_names)
    out["coefficients"], out["coefficient_scales"] = coefficient_functions(d, n, lay)
    return out, lay


def _axial_last(A):
    """Rows (and columns, for a square A) reordered (xi, l): LDL of a band with a border keeps it sparse."""
    n1 = A.shape[0]
    order = list(range(1, n1)) + [0]
    return A[order, order] if A.shape[1] == n1 else A[order, :]


def _zero(e) -> bool:
    return isinstance(e, (int, float)) and e == 0 or isinstance(e, ca.MX) and e.nnz() == 0


def coefficient_functions(d: Derivation, n: int, lay: Layout):
    """coefficients(l, p, atoms) -> coef, and coefficient_scales(l, p, bounds) -> the size of each
    entry's terms before they cancel (|scalar| x atom bounds): the scale a table is accurate to."""
    names = d.atoms
    l = ca.MX.sym("l")
    p = ca.MX.sym("p", len(PARAMETERS))
    symbols = {l_sym: l}
    symbols.update({d.params[name]: p[i] for i, name in enumerate(PARAMETERS) if name in d.params})
    ins = [ca.MX.sym(a, sparsity(d.basis, n, ("n", "n") if ATOMS[a].kind == "I" else ("n", 1))) for a in names]
    atoms = dict(zip(names, ins))
    fns = []
    for fname, absolute in (("coefficients", False), ("coefficient_scales", True)):
        parts = []
        for c in lay.names:
            X = matrix_to_mx(d.coefficients[c], atoms, symbols, absolute)
            X = ca.MX(X) if not isinstance(X, ca.MX) else X
            if X.shape != lay.sparsities[c].shape:
                raise ValueError(f"coefficient {c} of shape {X.shape} does not fit {lay.sparsities[c].shape}")
            parts.append(ca.project(X, lay.sparsities[c]).nz[:])
        fns.append(ca.Function(fname, [l, p, *ins], [ca.vertcat(*parts)], ["l", "p", *names], ["coef"]))
    return fns


def build_hub_functions(d: Derivation, n: int) -> tuple[dict, Layout]:
    """The Functions of a model with the rotating hub (q = (theta, l, xi), qd = (Om, U, xid)).

    hub = (Om, sin theta, cos theta, r_h, J_h) is an input: the hub's numbers are data. Lagrange's
    rows are linear in the accelerations (Omd, Udot, xidd): the mass matrix is their Jacobian
    (exact: a linear function's), `hub_rest` the rows at zero acceleration (h + k + d𝒟/dqd); the
    runtime (runtime/system/hub.py) solves for whichever accelerations the scene leaves free."""
    lay = Layout.of(d, n)
    coef = ca.MX.sym("coef", lay.size)
    C = lay.unpack(coef)
    xi, xid, xidd = ca.MX.sym("xi", n), ca.MX.sym("xidot", n), ca.MX.sym("xiddot", n)
    U, Udot, Omd = ca.MX.sym("U"), ca.MX.sym("Udot"), ca.MX.sym("Omd")
    hub = ca.MX.sym("hub", 5)
    Om, S, Cth, r_h, J_h = (hub[i] for i in range(5))
    at = Terms(C, {"xi": xi, "xid": xid, "xidd": xidd}, U, Udot, hub=[Om, Omd, S, Cth, r_h, J_h])
    tr = d.terms
    rows = ca.vertcat(at.value(tr["row_theta"], True), at.value(tr["row_U"], True), at.value(tr["row_xi"], False))
    acc = ca.vertcat(Omd, Udot, xidd)
    M = ca.jacobian(rows, acc)
    zero = ca.DM.zeros(n + 2)
    M = ca.substitute(M, acc, zero)
    rest = ca.substitute(rows, acc, zero)
    value = lambda name, scalar_row=True: at.value(tr[name], scalar_row) if tr.get(name) else ca.MX(1, 1)
    T, V, Dis = value("T"), value("V"), value("D")
    tip, along = value("tip"), value("tip_x")
    tip_X, tip_Y = Cth * along - S * tip, S * along + Cth * tip
    fns = {
        "hub_mass": ([xi, hub, coef], ["xi", "hub", "coef"], [M], ["M"]),
        "hub_rest": ([xi, U, xid, hub, coef], ["xi", "U", "xidot", "hub", "coef"], [rest], ["r"]),
        "hub_energy": ([xi, U, xid, hub, coef], ["xi", "U", "xidot", "hub", "coef"], [T + V, T, V], ["E", "T", "V"]),
        # 𝒟 in (xi, U) too with mass_damping (α times the kinetic energy relative to the joint)
        "hub_dissipation": ([xi, U, xid, coef], ["xi", "U", "xidot", "coef"], [Dis], ["D"]),
        "hub_tip": ([xi, hub, coef], ["xi", "hub", "coef"], [tip, tip_X, tip_Y], ["tip", "tip_X", "tip_Y"]),
    }
    out = {}
    for name, (ins, in_names, outs, out_names) in fns.items():
        outs = [ca.densify(ca.MX(o)) for o in outs]
        out[name] = ca.Function(name, ins, outs, in_names, out_names)
    out["coefficients"], out["coefficient_scales"] = coefficient_functions(d, n, lay)
    return out, lay
