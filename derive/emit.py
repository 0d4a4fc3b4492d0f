"""Turn a Derivation into named CasADi Functions (the same expressions feed the C code).

Every function takes the grouped coefficients `coef` (values at the current l,
from the runtime's table or from `coefficients`) and the beam parameters `p`
= (rho_A, EI, l0, M_L, J_L, g, kv). Linear systems are solved numerically in
the generated code (casadi.solve), never inverted symbolically.
"""
from __future__ import annotations

import functools
import operator

import casadi as ca
import sympy as sp

from .expansion import SHAPE_CLASSES, shape_key
from .lagrangian import PARAMETERS, Coefficient, Derivation


class _ToCasadi:
    """sympy -> casadi SX, memoised so shared subtrees stay shared."""

    def __init__(self, symbols: dict, coefficients: dict, shapes: dict | None = None):
        self.symbols = symbols
        self.coefficients = coefficients
        self.shapes = shapes or {}
        self.memo: dict = {}

    def __call__(self, e):
        e = sp.sympify(e)
        if e in self.memo:
            return self.memo[e]
        out = self._convert(e)
        self.memo[e] = out
        return out

    def _convert(self, e):
        if e.is_Symbol:
            return self.symbols[e]
        if e.is_Number:
            return ca.SX(float(e))
        if isinstance(e, Coefficient):
            return self.coefficients[(int(e.args[0]), int(e.args[1]))]
        if isinstance(e, SHAPE_CLASSES):
            return self.shapes[shape_key(e)]
        if e.is_Add:
            return functools.reduce(operator.add, [self(a) for a in e.args])
        if e.is_Mul:
            return functools.reduce(operator.mul, [self(a) for a in e.args])
        if e.is_Pow:
            base, expo = e.args
            if expo.is_Integer and int(expo) < 0:
                return 1 / self(base ** (-expo))
            if expo == 2:
                b = self(base)
                return b * b
            return self(base) ** float(expo)
        raise TypeError(f"cannot emit {type(e).__name__}: {e}")


def spd_solve(A, B):
    """A^-1 B for a symmetric positive definite A (a mass matrix): Cholesky, then two
    triangular substitutions; about half the operations of casadi.solve's QR."""
    R = ca.chol(A)
    return ca.solve(R, ca.solve(R.T, B))


def build_functions(d: Derivation) -> dict[str, ca.Function]:
    """The model's CasADi Functions, keyed by name."""
    n, nq = d.n, d.n + 1
    q = ca.SX.sym("q", nq)
    qd = ca.SX.sym("qd", nq)
    coef = ca.SX.sym("coef", len(d.coefficients))
    p = ca.SX.sym("p", len(PARAMETERS))
    S = ca.SX.sym("S", len(d.shapes))
    symbols = {s: q[i] for i, s in enumerate(d.q)}
    symbols.update({s: qd[i] for i, s in enumerate(d.qd)})
    symbols.update({sp.Symbol(name, positive=True): p[i] for i, name in enumerate(PARAMETERS)})
    symbols[sp.Symbol("g")] = p[PARAMETERS.index("g")]
    coef_of = {(int(c.args[0]), int(c.args[1])): coef[i] for i, c in enumerate(d.coefficients)}
    shape_of = {shape_key(s): S[i] for i, s in enumerate(d.shapes)}
    conv = _ToCasadi(symbols, coef_of, shape_of)

    def mat(m):
        return ca.reshape(ca.vertcat(*[conv(m[j, i]) for i in range(m.cols) for j in range(m.rows)]),
                          m.rows, m.cols)

    M, h, k, dD, N = mat(d.M), mat(d.h), mat(d.k), mat(d.dD), mat(d.N)
    T, V, Dis, tip = conv(d.T), conv(d.V), conv(d.dissipation), conv(d.tip)
    definitions = ca.vertcat(*[conv(e) for e in d.definitions]) if d.definitions else ca.SX(0, 1)
    # the size of each coefficient's terms before they cancel: the scale a table is accurate to
    scales = ca.vertcat(*[sum((ca.fabs(conv(t)) for t in sp.Add.make_args(e)), ca.SX(0))
                          for e in d.definitions]) if d.definitions else ca.SX(0, 1)

    # prescribed axial motion: l, U, U' given; the flexible rows are linear in (xi, xi')
    Udot = ca.SX.sym("Udot")
    xi, xid = q[1:], qd[1:]
    f_flex = M[1:, 0] * Udot + h[1:] + k[1:] + dD[1:]
    xidd = -spd_solve(M[1:, 1:], f_flex)
    F = M[0, 0] * Udot + ca.mtimes(M[0, 1:], xidd) + h[0] + k[0] + dD[0]
    qdd_prescribed = ca.vertcat(Udot, xidd)
    ode_p = ca.vertcat(xid, xidd)
    # the flexible rows are linear in (xi, xi'): xi'' = -A_p xi - A_v xi' - b  (eq. 35 with b = 0)
    zero_state = ca.DM.zeros(2 * n)
    A_p, A_v, b = ca.horzsplit(spd_solve(M[1:, 1:], ca.horzcat(
        ca.jacobian(f_flex, xi), ca.jacobian(f_flex, xid),
        ca.substitute(f_flex, ca.vertcat(xi, xid), zero_state))), [0, n, 2 * n, 2 * n + 1])
    jac_p = ca.vertcat(ca.horzcat(ca.SX(n, n), ca.SX.eye(n)), ca.horzcat(-A_p, -A_v))
    l_in, U_in = q[0], qd[0]

    # force-driven: the full state x = (l, xi, U, xi')
    Fin = ca.SX.sym("F")
    x = ca.vertcat(q, qd)
    rhs_gen = ca.vertcat(Fin, ca.DM.zeros(n)) - h - k - dD
    qdd = spd_solve(M, rhs_gen)
    ode_f = ca.vertcat(qd, qdd)
    dcoef = ca.SX.sym("dcoef", coef.numel())
    # d qdd/dx = M^-1 (d rhs/dx - dM/dx qdd): one factorisation of M for all columns instead of
    # differentiating through the solve (which grows like n^4); d/dl through the coefficients'
    # l-dependence is supplied by the caller (dcoef = d coef/dl).
    held = ca.SX.sym("held", nq)
    residual = rhs_gen - ca.mtimes(M, held)
    d_residual = ca.jacobian(residual, x)
    d_residual[:, 0] += ca.jtimes(residual, coef, dcoef)
    d_qdd = ca.substitute(spd_solve(M, d_residual), held, qdd)
    jac_f = ca.vertcat(ca.horzcat(ca.SX(nq, nq), ca.SX.eye(nq)), d_qdd)
    power, twice_dis = Fin * U_in, 2 * Dis

    inputs_p = [l_in, U_in, Udot, xi, xid, coef, p]
    names_p = ["l", "U", "Udot", "xi", "xidot", "coef", "p"]
    fns = {
        "mass": ([q, coef, p], ["q", "coef", "p"], [M], ["M"]),
        "bias": ([q, qd, coef, p], ["q", "qd", "coef", "p"], [h], ["h"]),
        "coriolis": ([q, qd, coef, p], ["q", "qd", "coef", "p"], [N], ["N"]),
        "stiffness": ([q, coef, p], ["q", "coef", "p"], [k], ["k"]),
        "damping": ([q, qd, coef, p], ["q", "qd", "coef", "p"], [dD, Dis], ["dD", "D"]),
        "energy": ([q, qd, coef, p], ["q", "qd", "coef", "p"], [T + V, T, V], ["E", "T", "V"]),
        "tip": ([q, coef, p], ["q", "coef", "p"], [tip], ["tip"]),
        "coefficients": ([l_in, p, S], ["l", "p", "S"], [definitions, scales], ["coef", "scale"]),
        "rhs_prescribed": (inputs_p, names_p, [ode_p, F, F * U_in, 2 * Dis], ["ode", "F", "power", "dissipation"]),
        "jac_rhs_prescribed": (inputs_p, names_p, [jac_p], ["jac"]),
        "force_prescribed": (inputs_p, names_p, [F, qdd_prescribed], ["F", "qdd"]),
        "linearized": ([l_in, U_in, Udot, coef, p], ["l", "U", "Udot", "coef", "p"],
                       [A_p, A_v, b], ["A_p", "A_v", "b"]),
        "rhs_force": ([x, Fin, coef, p], ["x", "F", "coef", "p"], [ode_f, power, twice_dis],
                      ["ode", "power", "dissipation"]),
        "jac_rhs_force": ([x, Fin, coef, dcoef, p], ["x", "F", "coef", "dcoef", "p"], [jac_f], ["jac"]),
    }
    out = {}
    for name, (ins, in_names, outs, out_names) in fns.items():
        outs = [ca.cse(o) if hasattr(ca, "cse") else o for o in outs]
        out[name] = ca.Function(name, ins, outs, in_names, out_names)
    return out
