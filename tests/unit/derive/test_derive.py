"""The derived equations of motion against an independent numeric route and the paper.

Models are generated fresh (ensure_model(..., force=True)) into a temporary
folder, so the tests check the current derivation and leave generated/ alone.
The reference is tests/quadrature.py: T, V, 𝒟 by Gauss quadrature of the mode
expansion straight from docs/model.md, then finite differences. Every check runs on
the CasADi Functions and on the compiled C.
"""

from __future__ import annotations

import inspect
import sys
import time
import zlib
from functools import lru_cache
from pathlib import Path
from unittest import mock

import numpy as np
import pytest

from tests.quadrature import CompiledFunction, QuadratureModel, casadi_dense

from axbeam.derive import codegen
from axbeam.spec import model_spec
from axbeam.modes import make_basis
from axbeam import models as model_mod

ALL = ("convection", "shape_rate", "tip_mass", "rotary_inertia", "gravity", "damping")
PAPER = ("tip_mass",)
RHO_A, EI, L0, M_L, J_L, G, KV, ALPHA = 0.5, 100.0, 3.0, 0.125, 0.002, 9.81, 1e-3, 0.7
P_ALL = np.array([RHO_A, EI, L0, M_L, J_L, G, KV, ALPHA])
P_PAPER = np.array([RHO_A, EI, L0, M_L, 0.0, G, KV, ALPHA])
# Rayleigh damping's mass part (issue 22): its own effect, so that ALL (and the entrywise route,
# which predates it) stays as it was; checked against the quadrature route on its own and with ALL
RAYLEIGH = ALL + ("mass_damping",)

# name: (basis, n, effects, basis tip inertia J_L). Each effect alone uses the
# clamped-mass basis with the tip body (M_L, J_L) so that its modes depend on l
# (shape_rate then has something to act on) even when the effect itself adds no
# tip term; the basis is a choice of functions, the effects choose the physics.
CASES = {
    "cm4-paper": ("clamped-mass", 4, PAPER, 0.0),
    "cm3-paper": ("clamped-mass", 3, PAPER, 0.0),
    "cm4-all": ("clamped-mass", 4, ALL, J_L),
    "fe4-paper": ("hermite-fe", 4, PAPER, 0.0),
    "fe4-all": ("hermite-fe", 4, ALL, J_L),
}
for _e in RAYLEIGH:
    CASES[f"cm2-{_e}"] = ("clamped-mass", 2, (_e,), J_L)
    CASES[f"fe2-{_e}"] = ("hermite-fe", 2, (_e,), J_L)
CASES["cm2-mass_damping-tip"] = ("clamped-mass", 2, ("tip_mass", "rotary_inertia", "mass_damping"), J_L)
CASES["cm4-rayleigh"] = ("clamped-mass", 4, RAYLEIGH, J_L)
CASES["fe4-rayleigh"] = ("hermite-fe", 4, RAYLEIGH, J_L)

# functions evaluated only through CasADi (the coefficient definitions, once per table node)
NOT_IN_C = tuple(getattr(codegen, "NOT_IN_C", ()))
# within ~10x of what is measured (M 7.7e-16, k 5.0e-13, h 6.7e-10, dD 6.0e-15): M and dD are
# exact polarizations, k and h Richardson-extrapolated differences of the quadrature route
TOL = {"M": 1e-14, "k": 5e-12, "h": 5e-9, "dD": 1e-13}
N_STATES = 100
REPORT: dict = {}  # check -> max error, printed at the end (pytest -s)


def record(check, value):
    REPORT[check] = max(REPORT.get(check, 0.0), float(value))


@pytest.fixture(scope="module", autouse=True)
def _print_report():
    t0 = time.perf_counter()
    yield
    print(f"\n--- test_derive max errors ({time.perf_counter() - t0:.1f} s) ---")
    for k in sorted(REPORT):
        print(f"{k:55s} {REPORT[k]:.3e}")


def generate_into(spec, root):
    """ensure_model(spec), freshly derived into `root` (never into the shipped generated/)."""
    if "into" in inspect.signature(model_mod.ensure_model).parameters:
        return model_mod.ensure_model(spec, force=True, log=lambda msg: None, into=root)
    with mock.patch.object(model_mod, "_writable_root", lambda: root):
        return model_mod.ensure_model(spec, force=True, log=lambda msg: None)


class Case:
    """One generated model with its basis, parameters, quadrature route and C bindings."""

    def __init__(self, name, root, case=None):
        basis_name, n, effects, jl = case or CASES[name]
        self.name, self.effects = name, effects
        self.basis = make_basis(basis_name, n, rho_A=RHO_A, M_L=M_L, J_L=jl)
        self.p = P_ALL if jl else P_PAPER
        spec = model_spec(basis_name, self.basis.depends_on_l, n, effects)
        self.model = generate_into(spec, root)
        self.n = n
        self.quad = QuadratureModel(self.basis, effects, self.p)
        self._c = {}

    def coef(self, l):
        f = self.model["coefficients"]
        return np.asarray(f(l, self.p, *self.model.atoms_and_bounds(self.basis, l)[0])).ravel()

    def dcoef(self, l, h=1e-3):
        """d coef/dl by Richardson-extrapolated central differences (error ~ h^4)."""
        return QuadratureModel._richardson(lambda s: self.coef(l + s), h)

    def casadi(self, name, *args):
        return casadi_dense(self.model[name], *args)

    def c(self, name, *args):
        if name not in self._c:
            self._c[name] = CompiledFunction(
                self.model.library(), self.model[name], self.model.manifest.get("c_prefix", "")
            )
        return self._c[name](*args)

    def states(self, count, seed):
        return random_states(self.n, count, seed)


def random_states(n, count, seed):
    """(q, qd) with l in [0.6, 2.8], small xi, |U| <= 1."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = np.r_[rng.uniform(0.6, 2.8), 1e-2 * rng.standard_normal(n)]
        qd = np.r_[rng.uniform(-1.0, 1.0), 0.5 * rng.standard_normal(n)]
        yield q, qd


@pytest.fixture(scope="module")
def cases(tmp_path_factory):
    root = tmp_path_factory.mktemp("generated")

    @lru_cache(maxsize=None)
    def get(name):
        return Case(name, root)

    return get


def rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = np.linalg.norm(b)
    return np.linalg.norm(a - b) / (scale if scale > 0 else 1.0)


# --------------------------------------------------------------- 1. quadrature
def test_basis_l_derivatives_the_routes_share(cases):
    """Both routes take ∂ψ/∂l from the basis: check it against differences of ψ in l."""
    b = cases("cm4-all").basis
    x = np.r_[np.linspace(0.0, 1.0, 41)]
    worst = 0.0
    for l in (0.7, 1.5, 2.7):
        for de in (0, 1, 2):
            fd = QuadratureModel._richardson(lambda s: b.shapes(x, l + s, de, 0), 1e-3)
            worst = max(worst, rel(b.shapes(x, l, de, 1), fd))
    record("0 basis dpsi/dl vs differences (cm4, J_L > 0)", worst)
    assert worst < 1e-9


@pytest.mark.parametrize("name", list(CASES))
def test_M_h_k_against_quadrature(cases, name):
    """M, h, k (and d𝒟/dq') from CasADi and from the C against T, V, 𝒟 by quadrature."""
    cs = cases(name)
    errs = {}
    for _idx, (q, qd) in enumerate(cs.states(N_STATES, seed=zlib.crc32(name.encode()))):
        coef = cs.coef(q[0])
        ref = {"M": cs.quad.M(q), "h": cs.quad.h(q, qd), "k": cs.quad.k(q), "dD": cs.quad.dD(q, qd)}
        for route in ("casadi", "C"):
            ev = cs.casadi if route == "casadi" else cs.c
            got = {
                "M": ev("mass", q, coef)[0],
                "h": ev("bias", q, qd, coef)[0].ravel(),
                "k": ev("stiffness", q, coef)[0].ravel(),
                "dD": ev("damping", q, qd, coef)[0].ravel(),
            }
            for key in got:
                if key == "dD" and not {"damping", "mass_damping"} & set(cs.effects):
                    e = np.abs(got[key]).max()  # no damping: exactly zero
                elif key == "k" and np.linalg.norm(ref[key]) == 0:
                    e = np.abs(got[key]).max()
                else:
                    e = rel(got[key], ref[key])
                errs[(key, route)] = max(errs.get((key, route), 0.0), e)
    for (key, route), e in errs.items():
        group = name[:3] + "-each-alone" if name.split("-", 1)[1] in RAYLEIGH else name
        record(f"1 {key:2s} {route:6s} {group}", e)
    bad = {f"{k}/{r}": f"{e:.2e}" for (k, r), e in errs.items() if e > TOL[k]}
    assert not bad, f"{name}: above tolerance {TOL}: {bad}"


def test_quadrature_route_is_sensitive(cases):
    """The reference does see each effect: switching one off changes M, h or k well above tolerance."""
    cs = cases("cm4-all")
    q, qd = next(cs.states(1, seed=7))
    full = (cs.quad.M(q), cs.quad.h(q, qd), cs.quad.k(q))
    for e in ALL:
        if e == "damping":
            continue
        other = QuadratureModel(cs.basis, [x for x in ALL if x != e], cs.p)
        diff = max(rel(other.M(q), full[0]), rel(other.h(q, qd), full[1]), rel(other.k(q), full[2]))
        assert diff > 1e-5, f"{e}: the quadrature route hardly depends on it ({diff:.1e})"


# ---------------------------------------------------- 2. the paper's closed forms
def paper_matrices(basis, l):
    C = basis.integral(l, 2, (1, 0), (1, 0))  # ∫ η² ψ_i' ψ_j'
    D = basis.integral(l, 1, (0, 0), (1, 0))  # ∫ η ψ_i ψ_j'
    K = basis.integral(l, 0, (2, 0), (2, 0))  # ∫ ψ_i'' ψ_j''
    K_l = basis.integral(l, 0, (2, 1), (2, 0))
    dK = K_l + K_l.T  # dK/dl
    return C, D, K, dK


@pytest.fixture(scope="module")
def clamped_free(tmp_path_factory):
    """clamped-free (= clamped-mass with M_L = 0), no effects: the paper's kinematics, M_L = 0."""
    root = tmp_path_factory.mktemp("cf")
    cs = Case("cf4-none", root, ("clamped-free", 4, (), 0.0))
    cs.p = np.array([RHO_A, EI, L0, 0.0, 0.0, G, KV, ALPHA])
    cs.quad = QuadratureModel(cs.basis, (), cs.p)
    return cs


def test_paper_closed_forms_without_tip_mass(clamped_free):
    """Eqs. (21)-(23), (26)-(27) with M_L = 0: m_rr, m_rf, M_ff = ρA l I, k_r, k_f."""
    cs = clamped_free
    assert not cs.basis.depends_on_l
    errs = {}
    for q, _qd in cs.states(30, seed=21):
        l, xi = q[0], q[1:]
        C, D, K, dK = paper_matrices(cs.basis, l)
        assert np.abs(dK).max() == 0.0  # clamped-free shapes do not change with l
        coef = cs.coef(l)
        for route, ev in (("casadi", cs.casadi), ("C", cs.c)):
            M = ev("mass", q, coef)[0]
            k = ev("stiffness", q, coef)[0].ravel()
            m_rr = RHO_A * L0 + RHO_A / l * xi @ C @ xi
            m_rf = -RHO_A * D @ xi
            k_r = -1.5 * EI / l**4 * xi @ K @ xi + 0.5 * EI / l**3 * xi @ dK @ xi
            k_f = EI / l**3 * K @ xi
            for key, a, b in (
                ("21 m_rr", M[0, 0], m_rr),
                ("22 m_rf", M[1:, 0], m_rf),
                ("22 m_fr", M[0, 1:], m_rf),
                ("23 M_ff", M[1:, 1:], RHO_A * l * np.eye(cs.n)),
                ("26 k_r", k[0], k_r),
                ("27 k_f", k[1:], k_f),
            ):
                errs[(key, route)] = max(errs.get((key, route), 0.0), rel(a, b))
    for (key, route), e in errs.items():
        record(f"2 M_L=0 eq.{key} {route}", e)
    bad = {f"{k}/{r}": f"{e:.2e}" for (k, r), e in errs.items() if e > 1e-12}
    assert not bad, bad


def test_paper_closed_forms_with_tip_mass(cases):
    """With M_L > 0: (21), (22) exactly, M_ff = ρA l diag(1 + M ψ_i(1)²), (26), (27)."""
    cs = cases("cm4-paper")
    errs = {}
    for q, _qd in cs.states(30, seed=22):
        l, xi = q[0], q[1:]
        C, D, K, dK = paper_matrices(cs.basis, l)
        t, t_e = cs.basis.tip(l), cs.basis.tip(l, 1)
        Ct, Dt = np.outer(t_e, t_e), np.outer(t, t_e)
        Mr = M_L / (RHO_A * l)
        coef = cs.coef(l)
        for route, ev in (("casadi", cs.casadi), ("C", cs.c)):
            M = ev("mass", q, coef)[0]
            k = ev("stiffness", q, coef)[0].ravel()
            m_rr = RHO_A * L0 + M_L + RHO_A / l * xi @ C @ xi + M_L / l**2 * xi @ Ct @ xi
            m_rf = -RHO_A * D @ xi - M_L / l * Dt @ xi
            M_ff = RHO_A * l * np.diag(1.0 + Mr * t**2)
            k_r = -1.5 * EI / l**4 * xi @ K @ xi + 0.5 * EI / l**3 * xi @ dK @ xi
            k_f = EI / l**3 * K @ xi
            for key, a, b in (
                ("21 m_rr", M[0, 0], m_rr),
                ("22 m_rf", M[1:, 0], m_rf),
                ("23' M_ff", M[1:, 1:], M_ff),
                ("26 k_r", k[0], k_r),
                ("27 k_f", k[1:], k_f),
            ):
                errs[(key, route)] = max(errs.get((key, route), 0.0), rel(a, b))
    for (key, route), e in errs.items():
        record(f"2 M_L>0 eq.{key} {route}", e)
    # M_ff is diagonal only to the accuracy of the modes' mass-weighted orthogonality
    bad = {f"{k}/{r}": f"{e:.2e}" for (k, r), e in errs.items() if e > (1e-10 if "M_ff" in k else 1e-12)}
    assert not bad, bad


# ------------------------------------------------ 3. structure, C, continuity
def mdot_fd(cs, q, qd, h=1e-3):
    """dM/dt along q' by central differences (coefficients re-evaluated at the moved l)."""

    def M_at(s):
        y = q + s * qd
        return cs.casadi("mass", y, cs.coef(y[0]))[0]

    size = max(abs(qd[0]), 1e-300)
    h = min(h / size, 0.05)
    d = [(M_at(s) - M_at(-s)) / (2 * s) for s in (4 * h, 2 * h, h)]
    d1 = [(4 * d[i + 1] - d[i]) / 3 for i in range(2)]
    return (16 * d1[1] - d1[0]) / 15


def input_values(cs, q, qd, rng):
    """Physical values for every named input of the model's functions."""
    l = q[0]
    return {
        "q": q,
        "qd": qd,
        "coef": cs.coef(l),
        "p": cs.p,
        "l": l,
        "U": qd[0],
        "Udot": rng.uniform(-1, 1),
        "xi": q[1:],
        "xidot": qd[1:],
        "x": np.r_[q, qd],
        "F": rng.uniform(-2, 2),
        "dcoef": cs.dcoef(l),
    }


def with_U(f, args, U, n):
    """The same inputs with the axial speed set to U (wherever it enters)."""
    out = []
    for i, a in enumerate(args):
        name = f.name_in(i)
        a = np.array(a, float, copy=True)
        if name == "qd":
            a[0] = U
        elif name == "U":
            a = np.array(U)
        elif name == "x":
            a[n + 1] = U
        out.append(a)
    return out


@pytest.mark.parametrize("name", list(CASES))
def test_C_matches_casadi_and_is_continuous_in_U(cases, name):
    """Every function: C = CasADi to 1e-12; finite at U = 0 and continuous as U changes sign."""
    cs = cases(name)
    rng = np.random.default_rng(11)
    worst_c = worst_jump = 0.0
    for q, qd in cs.states(5, seed=5):
        vals = input_values(cs, q, qd, rng)
        for fname, f in cs.model.functions.items():
            if fname in NOT_IN_C:
                continue
            args = [vals[f.name_in(i)] for i in range(f.n_in())]
            a_ca, a_c = cs.casadi(fname, *args), cs.c(fname, *args)
            for x, y in zip(a_c, a_ca):
                assert np.all(np.isfinite(x)) and np.all(np.isfinite(y)), fname
                worst_c = max(worst_c, rel(x, y) if np.linalg.norm(y) > 0 else np.abs(x).max())
            moves = any(f.name_in(i) in ("qd", "U", "x") for i in range(f.n_in()))
            if not moves:
                continue
            for ev in (cs.casadi, cs.c) if fname not in NOT_IN_C else (cs.casadi,):
                at = {U: ev(fname, *with_U(f, args, U, cs.n)) for U in (-1e-4, -1e-8, 0.0, 1e-8, 1e-4)}
                for j in range(len(at[0.0])):
                    y0 = at[0.0][j]
                    assert np.all(np.isfinite(y0)), f"{fname} output {j} not finite at U = 0"
                    slope = max(np.linalg.norm(at[1e-4][j] - y0), np.linalg.norm(at[-1e-4][j] - y0)) / 1e-4
                    for U in (-1e-8, 1e-8):
                        assert np.all(np.isfinite(at[U][j])), f"{fname} not finite at U = {U}"
                        jump = np.linalg.norm(at[U][j] - y0)
                        # a jump O(1e-8) measured in units of the function's own size and slope
                        bound = 1e-8 * (slope + np.linalg.norm(y0) + 1e-300)
                        worst_jump = max(worst_jump, jump / bound)
                        assert jump <= 10 * bound, (
                            f"{fname}[{j}] jumps {jump:.2e} between U = 0 and "
                            f"{U} (slope {slope:.2e}, size {np.linalg.norm(y0):.2e})"
                        )
    record(f"3 C vs CasADi (all functions) {name[:3]}", worst_c)
    record(f"3 U-jump / (1e-8 (slope+size)) {name[:3]}", worst_jump)
    assert worst_c < 1e-12


# ---------------------------------------------------------- 4. operation counts
@pytest.mark.parametrize("fname", ["coefficients"])
@pytest.mark.parametrize("basis", ["cm4", "fe4"])
def test_paper_set_emits_fewer_operations(cases, basis, fname):
    """The manifest's operation counts: the paper's effect set is cheaper than the full set.

    `bias` is not among them: in the grouped form h is a sum of l-coefficients times monomials
    in (U, xi, xidot), and convection, shape_rate and the tip body change only what goes into
    the coefficients (the `coefficients` function and the run's table), not those monomials."""
    paper, full = (cases(f"{basis}-{s}").model for s in ("paper", "all"))
    for m in (paper, full):
        for f, entry in m.manifest["functions"].items():
            assert entry["operations"] == m[f].n_instructions(), f
    ops = {s: m.manifest["functions"] for s, m in (("paper", paper), ("all", full))}
    for f in ("coefficients", fname):
        record(
            f"4 ops {basis} {f} paper/all = {ops['paper'][f]['operations']}/{ops['all'][f]['operations']}",
            ops["paper"][f]["operations"] / ops["all"][f]["operations"],
        )
    assert ops["paper"][fname]["operations"] < ops["all"][fname]["operations"], (
        f"{fname}: paper set {ops['paper'][fname]['operations']} operations, "
        f"all effects {ops['all'][fname]['operations']}"
    )


# ----------------------------------------------------------- 5. energy rate
@pytest.mark.parametrize(
    "name", ["cm4-all", "fe4-all", "cm4-paper", "cm2-damping", "cm2-gravity", "cm4-rayleigh", "fe4-rayleigh"]
)
def test_energy_rate_force_driven(cases, name):
    """dE/dt along rhs_force = F U − 2𝒟 (chain rule: CasADi gradient of E, d coef/dl by differences)."""
    import casadi as ca

    cs = cases(name)
    fE = cs.model["energy"]
    nq = cs.n + 1
    q_s, qd_s, c_s = (ca.MX.sym(s, fE.size_in(i)) for i, s in enumerate(("q", "qd", "coef")))
    E = fE(q_s, qd_s, c_s)[0]
    gradE = ca.Function("gradE", [q_s, qd_s, c_s], [ca.gradient(E, ca.vertcat(q_s, qd_s, c_s))])
    rng = np.random.default_rng(17)
    worst = worst_D = 0.0
    for q, qd in cs.states(50, seed=9):
        F = rng.uniform(-2, 2)
        l = q[0]
        coef = cs.coef(l)
        dcoef = cs.dcoef(l)
        for ev in (cs.casadi, cs.c):
            ode, power, diss = (o.ravel() for o in ev("rhs_force", np.r_[q, qd], F, coef))
            g = np.asarray(gradE(q, qd, coef)).ravel()
            parts = np.r_[g[:nq] * ode[:nq], g[nq : 2 * nq] * ode[nq:], g[2 * nq :] * dcoef * qd[0]]
            dEdt = parts.sum()
            scale = max(np.abs(parts).max(), abs(F * qd[0]), abs(diss[0]))
            worst = max(worst, abs(dEdt - (F * qd[0] - diss[0])) / scale)
            assert abs(power[0] - F * qd[0]) <= 1e-15 * abs(F * qd[0])
            # the dissipation output against 2𝒟 by quadrature
            twoD = 2 * cs.quad.dissipation(q, qd)[0]
            worst_D = max(worst_D, abs(diss[0] - twoD) / max(abs(twoD), 1e-300) if twoD else abs(diss[0]))
    record(f"5 energy rate {name}", worst)
    record(f"5 dissipation vs quadrature {name}", worst_D)
    assert worst < 1e-9
    assert worst_D < 1e-12


# ------------------------------------------------- Jacobians of both right-hand sides
@pytest.mark.parametrize("name", ["cm4-all", "fe4-all", "cm4-paper", "cm4-rayleigh"])
def test_rhs_jacobians_against_differences(cases, name):
    """jac_rhs_force (with dcoef = d coef/dl) and jac_rhs_prescribed against central differences."""
    cs = cases(name)
    n, nq = cs.n, cs.n + 1
    rng = np.random.default_rng(4)
    worst_f = worst_p = 0.0
    for q, qd in cs.states(10, seed=13):
        F, Udot = rng.uniform(-2, 2), rng.uniform(-1, 1)
        x = np.r_[q, qd]
        l = x[0]
        dcoef = cs.dcoef(l)

        def ode_f(y):
            return np.concatenate([cs.casadi("rhs_force", y, F, cs.coef(y[0]))[k].ravel() for k in (0, 1, 2)])

        def ode_p(s):
            out = cs.casadi("rhs_prescribed", qd[0], Udot, s[:n], s[n:], cs.coef(l))
            return np.concatenate([out[k].ravel() for k in (0, 2, 3)])  # ode, power, dissipation

        s0 = np.r_[q[1:], qd[1:]]
        for fun, y0, steps, jac_args, fname in (
            (ode_f, x, [1e-3] * (2 * nq), (x, F, cs.coef(l), dcoef), "jac_rhs_force"),
            (ode_p, s0, [1e-3] * (2 * n), (qd[0], Udot, q[1:], qd[1:], cs.coef(l)), "jac_rhs_prescribed"),
        ):
            fd = np.column_stack(
                [QuadratureModel._richardson(lambda s, e=e: fun(y0 + s * e), h) for h, e in zip(steps, np.eye(y0.size))]
            )
            for ev in (cs.casadi, cs.c):
                J = ev(fname, *jac_args)[0]
                e = rel(J, fd)
                if fname == "jac_rhs_force":
                    worst_f = max(worst_f, e)
                else:
                    worst_p = max(worst_p, e)
    record(f"jac_rhs_force vs differences {name}", worst_f)
    record(f"jac_rhs_prescribed vs differences {name}", worst_p)
    assert worst_f < 1e-7 and worst_p < 1e-7


# ------------------------------------------- 6. matrix form against the entry-by-entry form
def entrywise_functions(basis, n, effects):
    """M, h, k, dD, T, V of tests/entrywise (the earlier derivation: every entry expanded by
    sympy, n fixed) as numeric functions of (q, qd, p), with its shape quantities from the basis."""
    import sympy as sp

    from tests.entrywise import lagrangian as old
    from tests.entrywise.expansion import SHAPE_CLASSES, shape_key

    d = old.derive(
        n,
        basis.name if basis.name != "clamped-mass" or basis.M_L or basis.J_L else "clamped-free",
        basis.depends_on_l and (basis.M_L > 0 or basis.J_L > 0),
        effects,
    )
    shapes = sorted({s for e in d.definitions for s in sp.sympify(e).atoms(*SHAPE_CLASSES)}, key=shape_key)
    S = sp.symbols(f"S0:{len(shapes)}")
    coefs = [old.Coefficient(*c.args) for c in d.coefficients]
    C = sp.symbols(f"C0:{len(coefs)}")
    to_S = dict(zip(shapes, S))
    defs = sp.lambdify([old.l, *d.params, *S], [sp.sympify(e).xreplace(to_S) for e in d.definitions])
    exprs = [e.xreplace(dict(zip(coefs, C))) for e in (d.M, d.h, d.k, d.dD)]
    fn = sp.lambdify([*d.q, *d.qd, *d.params, *C], exprs)
    names = [str(s) for s in d.params]
    il = list(d.q).index(old.l)  # q = (l, xi), or (theta, l, xi) with the hub

    def shape_values(l):
        out = []
        for s in shapes:
            kind, *a = shape_key(s)
            if kind == "I":
                k, p_, q_, r, s_, i, j = a
                out.append(basis.integral(l, k, (p_, q_), (r, s_))[i, j])
            elif kind == "m":
                k, p_, q_, i = a
                out.append(basis.moment(l, k, (p_, q_))[i])
            else:
                p_, q_, i = a
                out.append(basis.tip(l, p_, q_)[i])
        return out

    def evaluate(q, qd, p):
        pv = [p[PARAMS_ORDER.index(nm)] for nm in names]
        cv = defs(q[il], *pv, *shape_values(q[il]))
        return [
            np.array(x, float).reshape(-1) if i else np.array(x, float) for i, x in enumerate(fn(*q, *qd, *pv, *cv))
        ]

    return evaluate


def matrix_vs_entrywise(model, basis, p, effects, states):
    """The largest difference of M, h, k, d𝒟/dq' between a model's CasADi Functions and the
    entrywise route over the states, each relative to the entrywise one's largest entry."""
    old = entrywise_functions(basis, basis.n, effects)
    worst = {}
    for q, qd in states:
        coef = np.asarray(model["coefficients"](q[0], p, *model.atoms_and_bounds(basis, q[0])[0])).ravel()
        new = [
            casadi_dense(model["mass"], q, coef)[0],
            casadi_dense(model["bias"], q, qd, coef)[0].ravel(),
            casadi_dense(model["stiffness"], q, coef)[0].ravel(),
            casadi_dense(model["damping"], q, qd, coef)[0].ravel(),
        ]
        for key, a, b in zip(("M", "h", "k", "dD"), new, old(q, qd, p)):
            scale = np.abs(b).max()
            worst[key] = max(worst.get(key, 0.0), np.abs(a - b).max() / scale if scale else np.abs(a).max())
    return worst


PARAMS_ORDER = ("rho_A", "EI", "l0", "M_L", "J_L", "g", "kv", "alpha", "r_h", "J_h")  # P_ALL, then the hub's
MATRIX_VS_ENTRYWISE = (
    [(n, eff) for n in (1, 2, 3, 4, 5, 6) for eff in (PAPER, ALL)]
    + [(2, (e,)) for e in ALL if e != "tip_mass"]
    + [(3, ("convection", "shape_rate"))]
    # Rayleigh's mass part, α T_rel (planting a dropped tip body in the entrywise T_rel gives dD 0.43)
    + [(1, RAYLEIGH), (2, ("mass_damping",))]
    + [(2, ("convection", "shape_rate", "tip_mass", "rotary_inertia", "mass_damping"))]
)


@pytest.mark.parametrize("n,effects", MATRIX_VS_ENTRYWISE)
def test_matrix_form_equals_entrywise(cases, tmp_path_factory, n, effects):
    """The matrix-form model (one derivation for every n) against the entry-by-entry expansion of
    the earlier derivation, evaluated numerically with the same shape integrals: M, h, k, d𝒟/dq'
    to 1e-13 relative to each one's largest entry."""
    jl = J_L if "rotary_inertia" in effects or effects == ALL else 0.0
    cs = Case(
        f"mx-{n}-{'-'.join(effects)}",
        tmp_path_factory.mktemp("mx"),
        ("clamped-mass", n, effects, jl if effects != PAPER else 0.0),
    )
    worst = matrix_vs_entrywise(cs.model, cs.basis, cs.p, effects, cs.states(4, seed=n))
    for key, e in worst.items():
        record(f"6 matrix vs entrywise {key}", e)
    # measured ≤ 1.6e-15 for all four but h at n = 6 with ALL, 1.5e-14 (h was 3.8e-12 at n = 6 while
    # it was formed as row - k in floating point, where the elastic forces cancelled; it is now
    # cancelled in sympy)
    assert max(worst.values()) < 1e-13, worst


# the entrywise route is a second route only if it is its own code: it may take the effect and
# parameter names from axbeam.spec (vocabularies), nothing else of axbeam
ENTRYWISE_IMPORTS = {"__future__", "collections", "dataclasses", "sympy", ".expansion", "axbeam.spec"}


def test_entrywise_route_imports_nothing_of_the_derivation():
    import ast

    for path in sorted((Path(__file__).resolve().parents[2] / "entrywise").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                names = {"." * node.level + (node.module or "")}
                if node.module == "axbeam.spec":
                    vocabularies = {"EFFECTS", "PARAMETERS", "EFFECT_PARAMETER"}
                    assert {a.name for a in node.names} <= vocabularies, (path.name, ast.dump(node))
            else:
                continue
            assert names <= ENTRYWISE_IMPORTS, (path.name, names)


def derive_copy(root: Path, patch=None, n=2, effects=None):
    """The derivation (axbeam.derive) copied into root and imported from there as its own package,
    `patch` = (file, old, new) applied to the copy; its clamped-mass model of n modes and the effects
    (PLANTED_EFFECTS by default) in memory (CasADi Functions, no C). The installed axbeam.derive is
    left as it is."""
    import importlib
    import importlib.util
    import shutil

    name = "derive_copy"
    src = Path(importlib.util.find_spec("axbeam.derive").submodule_search_locations[0])
    shutil.copytree(src, root / name, ignore=shutil.ignore_patterns("__pycache__"))
    if patch:
        file, old, new = patch
        path = root / name / file
        assert path.read_text().count(old) == 1, patch
        path.write_text(path.read_text().replace(old, new))
    spec = importlib.util.spec_from_file_location(
        name, root / name / "__init__.py", submodule_search_locations=[str(root / name)]
    )
    sys.modules[name] = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(sys.modules[name])
        lagrangian = importlib.import_module(f"{name}.lagrangian")
        emit = importlib.import_module(f"{name}.emit")
        assert Path(lagrangian.__file__).parent == root / name
        return memory_model(lagrangian, emit, n, effects or PLANTED_EFFECTS, root)
    finally:
        for key in [k for k in sys.modules if k == name or k.startswith(name + ".")]:
            del sys.modules[key]


def memory_model(lagrangian, emit, n, effects, root):
    """The clamped-mass (l-dependent) model of a derivation's modules, its CasADi Functions in
    memory (no C, nothing written): enough for the coefficients and the comparison."""
    d = lagrangian.derive("clamped-mass", True, effects)
    fns, _ = emit.build_functions(d, n)
    model = model_mod.Model("memory", root, {"atoms": d.atoms})
    model.functions = fns  # what the cached property would read from model.casadi
    return model


PLANTED_EFFECTS = ("convection", "shape_rate", "tip_mass")
# name: (patch of the copy, the difference measured: the largest of M, h, k, d𝒟/dq', each relative)
PLANTED = {
    "unpatched": (None, 1.8e-15),  # h; M, k 1.4e-16
    # the material velocity without its convection term U w_eta / l: h 35, M 1.5e-2
    "no convection": (("lagrangian.py", "v = D_t(w) + w.d_eta().scale(U * c / l) + ", "v = D_t(w) + "), 35.0),
    # the shape-rate term a U dpsi/dl with the wrong sign: h 3.3, M 2.1e-3
    "shape rate sign": (("lagrangian.py", "f.d_l_shapes().scale(a * U)", "f.d_l_shapes().scale(-a * U)"), 3.3),
    # d/dl of a shape integral with only the first factor's derivative (product rule half done):
    # h 0.31, k 2.6e-4 (M is right: it has no d/dl)
    "d/dl product rule": (
        (
            "fields.py",
            'return atom("I", a.k, up(a.P), a.R) + atom("I", a.k, a.P, up(a.R))',
            'return atom("I", a.k, up(a.P), a.R)',
        ),
        0.31,
    ),
}


@pytest.mark.parametrize("planted", list(PLANTED))
def test_entrywise_comparison_catches_a_planted_bug(tmp_path, planted):
    """A bug planted in a copy of the derivation's velocity or field algebra makes the matrix form
    differ from the entrywise route by 3e-1 .. 35 (relative), 1e12 times and more
    test_matrix_form_equals_entrywise's 1e-13; the unpatched copy differs by 1.8e-15 (clamped-mass
    with a tip mass, n = 2; about 2-4 s each). So the entrywise route does not share the derivation's
    velocity or field algebra (test_entrywise_route_imports_nothing_of_the_derivation: nor any code)."""
    patch, measured = PLANTED[planted]
    basis = make_basis("clamped-mass", 2, rho_A=RHO_A, M_L=M_L, J_L=0.0)
    model = derive_copy(tmp_path, patch)
    worst = max(matrix_vs_entrywise(model, basis, P_PAPER, PLANTED_EFFECTS, random_states(2, 4, seed=2)).values())
    record(f"6 planted bug: {planted}", worst)
    if patch is None:
        assert worst < 10 * measured
    else:  # within 10x of what was measured, and nowhere near the comparison's 1e-13
        assert measured / 10 < worst < 10 * measured


# ------------------------------------------- 7. the hub's matrix form against the entrywise form
HUB_ALL = ALL + ("hub_rotation", "axial_stress")
HUB_VS_ENTRYWISE = [
    (2, HUB_ALL),
    (2, ("convection", "shape_rate", "gravity", "hub_rotation")),  # no centripetal tension
    (3, ("convection", "shape_rate", "gravity", "hub_rotation", "axial_stress")),  # no tip body
]


def hub_vs_entrywise(model, basis, effects, states, seed):
    """The largest difference of the hub model's hub_mass and hub_rest (= h + k + d𝒟/dq' at zero
    acceleration; q = (theta, l, xi), q' = (Om, U, xid)) from the entrywise route's, each relative
    to the entrywise one's largest entry, at random angles and rates, r_h = 0.2, J_h = 0.05."""
    old = entrywise_functions(basis, basis.n, effects)
    r_h, J_h = 0.2, 0.05
    rng = np.random.default_rng(seed)
    worst = {}
    for q, qd in states:
        theta, Om = rng.uniform(-2, 2), rng.uniform(-3, 3)
        hub = [Om, np.sin(theta), np.cos(theta), r_h, J_h]
        coef = np.asarray(model["coefficients"](q[0], P_ALL, *model.atoms_and_bounds(basis, q[0])[0])).ravel()
        M = casadi_dense(model["hub_mass"], q[1:], hub, coef)[0]
        rest = casadi_dense(model["hub_rest"], q[1:], qd[0], qd[1:], hub, coef)[0].ravel()
        Me, h, k, dD = old(np.r_[theta, q], np.r_[Om, qd], np.r_[P_ALL, r_h, J_h])
        for key, a, b in (("M", M, Me), ("rest", rest, h + k + dD)):
            worst[key] = max(worst.get(key, 0.0), np.abs(a - b).max() / np.abs(b).max())
    return worst


@pytest.mark.parametrize("n,effects", HUB_VS_ENTRYWISE)
def test_hub_matrix_form_equals_entrywise(tmp_path, n, effects):
    """The hub model (derive/hub.py's terms) against the entrywise route's hub terms, written from
    docs/model.md's inertial velocities and positions (T from them, M its Hessian): measured
    M 5.5e-16, rest 3.8e-16 (where axial_stress alone changes rest by 4e-4 .. 2e-2 and r_h + 0.01
    by 1e-3 .. 4e-3). About 12 s for HUB_ALL, 5-10 s for the others (mostly the entrywise route's sympy)."""
    from axbeam.derive import emit, lagrangian

    basis = make_basis("clamped-mass", n, rho_A=RHO_A, M_L=M_L, J_L=J_L)
    model = memory_model(lagrangian, emit, n, effects, tmp_path)
    worst = hub_vs_entrywise(model, basis, effects, random_states(n, 4, seed=n), seed=25 + n)
    for key, e in worst.items():
        record(f"7 hub matrix vs entrywise {key}", e)
    assert max(worst.values()) < 5e-15, worst


def test_hub_comparison_catches_a_planted_bug(tmp_path):
    """A sign wrong in the weight G(eta) = ∫_eta^1 (r_h + l x) dx of the centripetal tension, in a
    copy of derive/hub.py, makes the hub model differ from the entrywise route by 5.6e-4 (rest; M
    8.8e-5: relative), 1e11 times test_hub_matrix_form_equals_entrywise's 5e-15: the entrywise
    route does not share the derivation's by-parts form of u_f (n = 2, no tip body; about 3 s)."""
    effects = HUB_VS_ENTRYWISE[2][1]
    patch = (
        "hub.py",
        "_u_f_weighted(slope, r_h + l / 2, -r_h, -l / 2)",
        "_u_f_weighted(slope, r_h + l / 2, r_h, -l / 2)",
    )
    basis = make_basis("clamped-mass", 2, rho_A=RHO_A, M_L=M_L, J_L=J_L)
    model = derive_copy(tmp_path, patch, 2, effects)
    worst = hub_vs_entrywise(model, basis, effects, random_states(2, 4, seed=2), seed=27)
    record("7 hub planted bug: tension weight sign", max(worst.values()))
    assert 5.6e-5 < max(worst.values()) < 5.6e-3, worst
