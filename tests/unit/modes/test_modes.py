"""Mode bases: roots, shapes, l-derivatives, integrals, hermite-fe, Chebyshev tables."""

import mpmath as mp
import numpy as np
import pytest

from axbeam.modes import ChebTable, clamped_mass_roots, make_basis, modes_report
from axbeam.modes.eigen import EigenBasis

CLAMPED_FREE = [1.8751040687, 4.6940911330, 7.8547574382, 10.9955407349, 14.1371683910]
REF = {  # docs/model.md, rho_A = 0.5, M_L = 0.125, J_L = 0 (40-digit arithmetic)
    0.5: [1.41996442977, 4.11113338642, 7.19033524196, 10.2984454428, 13.4210015533],
    1.0: [1.57375130266, 4.22511285671, 7.28123637341, 10.370450581, 13.4802543986],
    2.5: [1.72274152059, 4.39952281616, 7.4510566733, 10.521784756, 13.6141876601],
    3.0: [1.74414008316, 4.43215014646, 7.48778735541, 10.5578004836, 13.6481479418],
}


def fixed(n, M, J, name="frozen"):
    """An eigen basis with given (M, J): frozen at l_ref = 1 with rho_A = 1."""
    return make_basis(name, n, rho_A=1.0, M_L=M, J_L=J, l_ref=1.0)


def f_mp(b, M, J):
    """Frequency equation (8) at high precision, scaled to O(1)."""
    ch, sh, c, s = mp.cosh(b), mp.sinh(b), mp.cos(b), mp.sin(b)
    f = (1 + ch * c) - M * b * (ch * s - sh * c) - J * b**3 * (ch * s + sh * c) + M * J * b**4 * (1 - ch * c)
    return f * mp.exp(-b) / ((1 + M * b) * (1 + J * b**3))


# ------------------------------------------------------------------ roots
@pytest.mark.parametrize("l", sorted(REF))
def test_reference_roots_table(l):
    b = make_basis("clamped-mass", 5, rho_A=0.5, M_L=0.125)
    assert np.allclose(b.roots(l), REF[l], rtol=0, atol=1e-10)


def test_clamped_free_roots():
    b = make_basis("clamped-free", 5, rho_A=0.5, M_L=0.125, J_L=0.01)  # tip ignored
    assert np.allclose(b.roots(0.7), CLAMPED_FREE, rtol=0, atol=1e-10)
    assert np.allclose(clamped_mass_roots(5), CLAMPED_FREE, rtol=0, atol=1e-10)
    assert np.allclose(b.root_derivatives(0.7)[1:], 0.0)


@pytest.mark.parametrize("M", [0.0, 0.5, 10.0, 100.0])
@pytest.mark.parametrize("J", [0.0, 0.1])
def test_60_roots_against_mpmath(M, J):
    mp.mp.dps = 40
    r = clamped_mass_roots(60, M, J)
    Mm, Jm = mp.mpf(M), mp.mpf(J)
    ex = np.array([float(mp.findroot(lambda x: f_mp(x, Mm, Jm), mp.mpf(x))) for x in r])
    assert np.all(np.diff(r) > 0.5)  # distinct, increasing
    assert np.max(np.abs(r - ex) / ex) < 2e-15  # measured <= 2.1e-16 over the 8 cases


@pytest.mark.parametrize("M,J", [(0.5, 0.1), (100.0, 1.0), (10.0, 0.0)])
def test_root_count_against_fine_mpmath_scan(M, J):
    """None skipped or repeated: our roots below beta_60 + 1 = sign changes of an
    mpmath scan with step 0.02 (roots are >= 0.78 apart in M<=100, J<=1)."""
    mp.mp.dps = 30
    r = clamped_mass_roots(61, M, J)
    top = 0.5 * (r[59] + r[60])
    grid = np.arange(0.01, top, 0.02)
    s = np.array([f_mp(mp.mpf(x), mp.mpf(M), mp.mpf(J)) > 0 for x in grid])
    assert np.count_nonzero(s[1:] != s[:-1]) == 60
    if J > 0:  # the extra root: J > 0 has 61 roots where J = 0 has 60
        r0 = clamped_mass_roots(61, M, 0.0)
        assert r[60] < 0.5 * (r0[59] + r0[60])


def test_tip_mass_to_zero_is_continuous():
    """M_L -> 0: roots -> clamped-free linearly (beta_i shifts by ~ -beta_i M)."""
    b = make_basis("clamped-mass", 8, rho_A=0.5, M_L=1e-10)
    cf = clamped_mass_roots(8)
    for l in (0.3, 1.0, 3.0):
        M = 1e-10 / (0.5 * l)
        assert np.max(np.abs(b.roots(l) - cf) / cf) < 1.01 * M
    assert np.max(np.abs(b.roots(2.0)[:3] - cf[:3])) < 1e-9
    # the slope (beta(M) - beta(0))/M converges as M -> 0 (no jump at M = 0), J likewise
    for which in (0, 1):
        sl = [(clamped_mass_roots(8, *((e, 0.0) if which == 0 else (0.0, e))) - cf) / e for e in (1e-8, 1e-10)]
        assert np.max(np.abs(sl[0] - sl[1]) / np.abs(sl[1])) < 1e-3


def test_roots_continuous_through_avoided_crossings():
    """J_L > 0 (docs/model.md example): beta_i(l) continuous, psi''(0) sign rule continuous."""
    b = make_basis("clamped-mass", 8, rho_A=0.5, M_L=0.125, J_L=0.002)
    ls = np.linspace(0.5, 3.0, 501)
    B = np.array([b.roots(l) for l in ls])
    dB = np.array([b.root_derivatives(l)[1] for l in ls])
    # successive steps agree with the derivative (no branch jump)
    step = np.diff(B, axis=0)
    pred = 0.5 * (dB[1:] + dB[:-1]) * (ls[1] - ls[0])
    assert np.max(np.abs(step - pred)) < 2e-6  # measured 1.8e-7 (the trapezoid rule's error)
    sgn = (-1.0) ** np.arange(8)
    for l in ls[::50]:
        assert np.all(sgn * b.shapes([0.0], l, 2)[:, 0] > 0)


# ---------------------------------------------- shapes, normalisation, Gram
@pytest.mark.parametrize("M,J", [(0.0, 0.0), (0.5, 0.0), (10.0, 0.1), (0.5, 0.1), (100.0, 1.0)])
def test_40_modes_orthogonality(M, J):
    """Measured over the five (M, J) cases (bounds about 10x): diag of the Gram matrix 8.9e-16
    from 1; mass-weighted G off-diagonal 2.8e-12 (M = 100, J = 1); K/(beta^4 G) diagonal 5.8e-15;
    K off-diagonal 6.7e-14 of sqrt(K_ii K_jj); K - beta^4 G 2.8e-12; boundary conditions (4)
    9.2e-16 and 1.3e-14 of beta^4 (1 + M + J)."""
    b = fixed(40, M, J)
    I = b.integral(1.0, 0, (0, 0), (0, 0))
    t, tp = b.tip(1.0), b.tip(1.0, 1)
    G = I + M * np.outer(t, t) + J * np.outer(tp, tp)
    assert np.max(np.abs(np.diag(I) - 1)) < 1e-14
    assert np.max(np.abs(G - np.diag(np.diag(G)))) < 3e-11
    K = b.integral(1.0, 0, (2, 0), (2, 0))
    b4 = b.roots(1.0) ** 4
    # K = diag(beta^4) G: diagonal relative, off-diagonal against the Cauchy-Schwarz
    # scale sqrt(K_ii K_jj), and the whole identity relative to max(beta_i^4, beta_j^4)
    assert np.max(np.abs(np.diag(K) / (b4 * np.diag(G)) - 1)) < 6e-14
    assert np.max(np.abs(K - np.diag(np.diag(K))) / np.sqrt(np.outer(b4, b4))) < 7e-13
    assert np.max(np.abs(K - b4[:, None] * G) / np.maximum.outer(b4, b4)) < 3e-11
    # boundary conditions (4): psi''(1) = J b^4 psi'(1), psi'''(1) = -M b^4 psi(1)
    scale = b4 * (1 + M + J)
    assert np.max(np.abs(b.tip(1.0, 2) - J * b4 * tp) / scale) < 1e-14
    assert np.max(np.abs(b.tip(1.0, 3) + M * b4 * t) / scale) < 1.5e-13


def test_fourth_derivative_is_beta4_psi():
    b = make_basis("clamped-mass", 30, rho_A=0.5, M_L=0.125, J_L=0.002)
    eta = np.linspace(0, 1, 33)
    b4 = b.roots(1.7) ** 4
    assert (
        np.max(np.abs(b.shapes(eta, 1.7, 4) - b4[:, None] * b.shapes(eta, 1.7)) / b4[:, None]) < 6e-15
    )  # measured 5.7e-16


def psi_mpmath(beta, M, eta):
    """Textbook eq. (6)-(7) in enough digits to survive its cancellation, unnormalised."""
    mp.mp.dps = 30 + int(beta / 2.3)  # cosh(beta) cancels ~beta/2.3 digits
    b = mp.mpf(beta)
    nu = (mp.sin(b) - mp.sinh(b) + M * b * (mp.cos(b) - mp.cosh(b))) / (
        mp.cos(b) + mp.cosh(b) - M * b * (mp.sin(b) - mp.sinh(b))
    )
    return np.array(
        [float(mp.cos(b * x) - mp.cosh(b * x) + nu * (mp.sin(b * x) - mp.sinh(b * x))) for x in map(mp.mpf, eta)]
    )


def test_textbook_formula_fails_ours_holds():
    M = 0.25
    b = fixed(45, M, 0.0)
    x, w = b.quadrature()
    beta, psi = b.roots(1.0), b.nodal(1.0)
    B = beta[:, None]
    s, c, sh, ch = np.sin(beta), np.cos(beta), np.sinh(beta), np.cosh(beta)
    nu = (s - sh + M * beta * (c - ch)) / (c + ch - M * beta * (s - sh))
    phi = np.cos(B * x) - np.cosh(B * x) + nu[:, None] * (np.sin(B * x) - np.sinh(B * x))
    sgn = (-1.0) ** np.arange(1, 46)
    textbook = sgn[:, None] * phi / np.sqrt((phi**2 * w).sum(1))[:, None]
    err = np.abs(textbook - psi).max(axis=1)
    fail = int(np.argmax(err > 1e-3)) + 1  # first mode off by > 1e-3
    assert 10 <= fail <= 12, f"textbook form fails at mode {fail} (err {err[fail - 1]:.1e})"
    assert err[12] > 0.5  # garbage by mode 13
    # ours against the textbook form at 60 digits, at and beyond the failure
    for i in (fail, 13, 25, 45):
        ph = psi_mpmath(beta[i - 1], M, x)
        ph = sgn[i - 1] * ph / np.sqrt((ph**2 * w).sum())
        assert np.max(np.abs(ph - psi[i - 1])) < 1e-12, i


def test_sign_and_normalisation_rule():
    b = make_basis("clamped-mass", 12, rho_A=0.5, M_L=0.125)
    assert np.all(b.tip(1.3) > 0)  # J_L = 0: psi(1) > 0 too
    assert np.all((-1.0) ** np.arange(12) * b.shapes([0.0], 1.3, 2)[:, 0] > 0)
    assert np.allclose(b.shapes([0.0], 1.3)[:, 0], 0, atol=1e-15)
    assert np.allclose(b.shapes([0.0], 1.3, 1)[:, 0], 0, atol=1e-13)


def test_quadrature_converged():
    for n in (4, 40):
        a = EigenBasis("clamped-mass", n, 0.5, 0.125, 0.002)
        big = EigenBasis("clamped-mass", n, 0.5, 0.125, 0.002, nq=a.nq + 200)
        for k, A, B in [(0, (0, 0), (0, 0)), (2, (0, 1), (1, 1)), (1, (2, 2), (2, 0)), (2, (4, 0), (0, 2))]:
            I, J = a.integral(1.3, k, A, B), big.integral(1.3, k, A, B)
            assert np.max(np.abs(I - J)) < 5e-14 * np.abs(J).max()  # measured <= 3e-14
        m, mb = a.moment(1.3, 1, (0, 1)), big.moment(1.3, 1, (0, 1))
        assert np.max(np.abs(m - mb)) < 1e-14 * np.abs(mb).max()


# --------------------------------------------------------- l-derivatives
@pytest.fixture(scope="module")
def cm():
    return make_basis("clamped-mass", 10, rho_A=0.5, M_L=0.125, J_L=0.002)


def rel(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


L0, H = 1.37, 1e-4


def test_root_derivatives_fd(cm):
    b0, b1, b2 = cm.root_derivatives(L0)
    bp, bm = cm.root_derivatives(L0 + H), cm.root_derivatives(L0 - H)
    assert rel((bp[0] - bm[0]) / (2 * H), b1) < 1e-7  # d/dl of beta: FD of values
    assert rel((bp[1] - bm[1]) / (2 * H), b2) < 1e-7  # d2: FD of the analytic d/dl
    assert rel((bp[0] - 2 * b0 + bm[0]) / H**2, b2) < 2e-6  # measured 1.7e-7 (FD: 6e-9, 1.4e-8 above)


@pytest.mark.parametrize("d_eta", range(5))
def test_shape_l_derivatives_fd(cm, d_eta):
    eta = np.linspace(0, 1, 9)
    s = lambda l, d: cm.shapes(eta, l, d_eta, d)
    assert rel((s(L0 + H, 0) - s(L0 - H, 0)) / (2 * H), s(L0, 1)) < 1e-7
    assert rel((s(L0 + H, 1) - s(L0 - H, 1)) / (2 * H), s(L0, 2)) < 1e-7
    t = lambda l, d: cm.tip(l, d_eta, d)
    assert rel((t(L0 + H, 0) - t(L0 - H, 0)) / (2 * H), t(L0, 1)) < 1e-7
    assert rel((t(L0 + H, 1) - t(L0 - H, 1)) / (2 * H), t(L0, 2)) < 1e-7


@pytest.mark.parametrize(
    "k,a,b",
    [
        (0, (0, 0), (0, 0)),
        (2, (0, 0), (0, 0)),
        (0, (2, 0), (2, 0)),
        (1, (1, 0), (0, 0)),
        (0, (0, 1), (0, 1)),
        (1, (0, 1), (1, 0)),
    ],
)
def test_integral_l_derivatives_fd(cm, k, a, b):
    """d/dl of integral(k, a, b) = integral(k, a+(0,1), b) + integral(k, a, b+(0,1))."""
    I = lambda l: cm.integral(l, k, a, b)
    up = lambda d: (d[0], d[1] + 1)
    dI = cm.integral(L0, k, up(a), b) + cm.integral(L0, k, a, up(b))
    assert rel((I(L0 + H) - I(L0 - H)) / (2 * H), dI) < 1e-7
    m = lambda l: cm.moment(l, k, a)
    assert rel((m(L0 + H) - m(L0 - H)) / (2 * H), cm.moment(L0, k, up(a))) < 1e-7


def test_l_independent_bases():
    for name in ("clamped-free", "frozen", "hermite-fe"):
        b = make_basis(name, 6, rho_A=0.5, M_L=0.125, J_L=0.002, l_ref=3.0)
        assert not b.depends_on_l and b.is_eigen == (name != "hermite-fe")
        assert np.all(b.shapes(np.linspace(0, 1, 5), 1.2, 2, 1) == 0)
        assert np.all(b.integral(1.2, 0, (0, 1), (0, 0)) == 0)
        assert np.allclose(b.integral(1.2, 0, (0, 0), (0, 0)), b.integral(2.9, 0, (0, 0), (0, 0)))
    fr = make_basis("frozen", 6, rho_A=0.5, M_L=0.125, J_L=0.002, l_ref=3.0)
    cm = make_basis("clamped-mass", 6, rho_A=0.5, M_L=0.125, J_L=0.002)
    assert np.allclose(fr.roots(0.7), cm.roots(3.0), rtol=1e-15)
    assert np.allclose(fr.shapes([0.3, 1.0], 0.7), cm.shapes([0.3, 1.0], 3.0), atol=1e-14)
    assert cm.depends_on_l and cm.is_eigen


def test_make_basis_errors():
    for bad in [dict(name="clamped"), dict(n=0), dict(n=2.5), dict(name="hermite-fe", n=3), dict(name="frozen")]:
        kw = dict(name="clamped-mass", n=4) | bad
        with pytest.raises(ValueError) as e:
            make_basis(kw.pop("name"), kw.pop("n"), rho_A=0.5, **kw)
        if "name" in bad and bad["name"] == "clamped":
            assert "clamped-free" in str(e.value)


# -------------------------------------------------------------- hermite
def test_hermite_dofs_and_clamp():
    h = make_basis("hermite-fe", 6, rho_A=0.5)
    nodes = np.array([0, 1 / 3, 2 / 3, 1.0])
    w, s = h.shapes(nodes, 1.0), h.shapes(nodes, 1.0, 1)
    assert np.allclose(w[:, 0], 0) and np.allclose(s[:, 0], 0)  # node 0 clamped
    assert np.allclose(w[0::2, 1:], np.eye(3)) and np.allclose(w[1::2, 1:], 0)
    assert np.allclose(s[1::2, 1:], np.eye(3)) and np.allclose(s[0::2, 1:], 0)
    x, wq = h.quadrature()
    assert np.isclose(wq.sum(), 1) and np.isclose((wq * x**8).sum(), 1 / 9)


HERMITE_E16 = {0.0: (3.19506e-8, 2.77775e-6, 2.69888e-5), 0.002: (3.07747e-8, 1.76701e-6, 9.43720e-6)}


@pytest.mark.parametrize("J_L", [0.0, 0.002])
def test_hermite_frequencies_converge_h4(J_L):
    """hermite-fe (N = 4, 8, 16 elements) against clamped-mass omega_1..3 at l = 1 (tests/
    physics/test_anchors.py does two more lengths against independent roots). Measured rates
    log2(e_8/e_16): 3.993, 3.983, 3.967 (J = 0), 3.996, 3.983, 3.983 (J = 0.002), asserted in
    (3.9, 4.05); e_16 in HERMITE_E16, asserted to 2 %."""
    kw = dict(rho_A=0.5, M_L=0.125, J_L=J_L)
    ref = np.array(modes_report(make_basis("clamped-mass", 3, **kw), 1.0, 100.0, 0.5)["omega"])
    err = [
        np.array(modes_report(make_basis("hermite-fe", 2 * N, **kw), 1.0, 100.0, 0.5)["omega"][:3]) / ref - 1
        for N in (4, 8, 16)
    ]
    assert np.all(np.array(err) > 0)  # FEM is stiffer (Rayleigh-Ritz)
    rate = np.log2(err[1] / err[2])
    assert np.all((3.9 < rate) & (rate < 4.05)), f"observed rate {rate}"
    assert np.allclose(err[2], HERMITE_E16[J_L], rtol=0.02, atol=0), err[2]


@pytest.mark.parametrize("EI", [100.0, 250.0])
@pytest.mark.parametrize("l", sorted(REF))
def test_modes_report(l, EI):
    """beta, omega = beta^2 sqrt(EI/rho_A)/l^2 and f = omega/2pi against docs/model.md's 40-digit roots
    at four lengths and two stiffnesses (a wrong power of l or of EI/rho_A fails). Measured
    relative errors <= 4e-12 (the table's printed digits); asserted 1e-10."""
    b = make_basis("clamped-mass", 3, rho_A=0.5, M_L=0.125)
    r = modes_report(b, l, EI, 0.5)
    assert set(r) == {"l", "beta", "omega", "f"} and r["l"] == l
    beta = np.array(REF[l][:3])
    omega = beta**2 * np.sqrt(EI / 0.5) / l**2
    assert np.allclose(r["beta"], beta, rtol=1e-10, atol=0)
    assert np.allclose(r["omega"], omega, rtol=1e-10, atol=0)
    assert np.allclose(r["f"], omega / (2 * np.pi), rtol=1e-10, atol=0)


# ------------------------------------------------------------ ChebTable
def test_chebtable_roots_and_integrals():
    b = make_basis("clamped-mass", 4, rho_A=0.5, M_L=0.125, J_L=0.002)
    tb = ChebTable.fit(lambda ls: np.array([b.roots(l) for l in ls]), 0.5, 3.0, tol=1e-13)
    ti = ChebTable.fit(
        lambda ls: np.array([b.integral(l, 0, (0, 1), (0, 0)).ravel() for l in ls]), 0.5, 3.0, tol=1e-12, atol=1e-15
    )  # its diagonal is 0 (rounding noise)
    assert tb.coefficients.shape[0] == 4 and ti.coefficients.shape[0] == 16
    rng = np.random.default_rng(0)
    ls = rng.uniform(0.5, 3.0, 25)
    B = np.array([b.root_derivatives(l) for l in ls])  # (25, 3, 4)
    scale = np.abs(B[:, 0]).max(axis=0)
    assert np.all(np.abs(tb(ls) - B[:, 0]) <= 1e-13 * scale * 3)
    assert rel(tb(ls, 1), B[:, 1]) < 1e-10
    assert rel(tb(ls, 2), B[:, 2]) < 1e-8
    I = np.array([b.integral(l, 0, (0, 1), (0, 0)).ravel() for l in ls])
    dI = np.array([(b.integral(l, 0, (0, 2), (0, 0)) + b.integral(l, 0, (0, 1), (0, 1))).ravel() for l in ls])
    assert np.all(np.abs(ti(ls) - I) <= 3e-12 * np.abs(I).max(axis=0) + 3e-15)
    assert rel(ti(ls, 1), dI) < 1e-9
    # scalar l and scalar function
    t1 = ChebTable.fit(np.cos, 0.0, 2.0)
    assert abs(t1(0.3) - np.cos(0.3)) < 1e-14 and abs(t1(0.3, 1) + np.sin(0.3)) < 1e-12
    # the coefficients rebuild the same polynomial
    x = t1.x(0.3)
    assert abs(np.polynomial.chebyshev.chebval(x, t1.coefficients[0]) - t1(0.3)) < 1e-15


def test_table_build_speed():
    import time

    for n, limit in ((4, 1.0), (16, 5.0)):
        b = make_basis("clamped-mass", n, rho_A=0.5, M_L=0.125, J_L=0.002)
        t0 = time.perf_counter()
        for l in 1.75 + 1.25 * np.cos(np.pi * np.arange(61) / 60):
            for k, a, c in [
                (0, (0, 0), (0, 0)),
                (0, (0, 1), (0, 0)),
                (0, (0, 1), (0, 1)),
                (0, (0, 2), (0, 0)),
                (1, (1, 0), (0, 0)),
                (1, (1, 1), (0, 0)),
                (0, (2, 0), (2, 0)),
                (2, (1, 0), (1, 0)),
                (1, (0, 1), (1, 0)),
                (2, (0, 0), (0, 0)),
            ]:
                b.integral(l, k, a, c)
            b.tip(l, 0, 1), b.moment(l, 1, (0, 1))
        assert time.perf_counter() - t0 < limit


@pytest.mark.parametrize("n", [8, 40])
def test_hermite_element_matrices_against_the_closed_forms(n):
    """hermite-fe's quadrature integrals against the textbook element matrices of cubic Hermite
    elements (length h, dofs w, w' per node), assembled: mass h/420 [[156, 22h, 54, -13h],
    [22h, 4h^2, 13h, -3h^2], [54, 13h, 156, -22h], [-13h, -3h^2, -22h, 4h^2]], stiffness
    1/h^3 [[12, 6h, -12, 6h], [6h, 4h^2, -6h, 2h^2], [-12, -6h, 12, -6h], [6h, 2h^2, -6h, 4h^2]],
    node 0 clamped. Measured 3e-16 (mass), 1.5e-16 (stiffness) of max|entry| at n = 8, 3.0e-15 and
    4.1e-15 at n = 40 (rounding); asserted 3e-14. Fewer Gauss points per
    element than the degree-6 products need (3) are 3.8e-3 off in the mass."""
    from axbeam.modes.hermite import HermiteBasis

    b = HermiteBasis(n, 0.5)
    N, h = n // 2, 1.0 / (n // 2)
    me = (
        h
        / 420
        * np.array(
            [
                [156, 22 * h, 54, -13 * h],
                [22 * h, 4 * h * h, 13 * h, -3 * h * h],
                [54, 13 * h, 156, -22 * h],
                [-13 * h, -3 * h * h, -22 * h, 4 * h * h],
            ]
        )
    )
    ke = (
        np.array(
            [
                [12, 6 * h, -12, 6 * h],
                [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                [-12, -6 * h, 12, -6 * h],
                [6 * h, 2 * h * h, -6 * h, 4 * h * h],
            ]
        )
        / h**3
    )
    Mg, Kg = np.zeros((n + 2, n + 2)), np.zeros((n + 2, n + 2))
    for e in range(N):
        Mg[2 * e : 2 * e + 4, 2 * e : 2 * e + 4] += me
        Kg[2 * e : 2 * e + 4, 2 * e : 2 * e + 4] += ke
    Mq, Kq = b.integral(1.0, 0, (0, 0), (0, 0)), b.integral(1.0, 0, (2, 0), (2, 0))
    eM = np.max(np.abs(Mq - Mg[2:, 2:])) / np.max(np.abs(Mg))
    eK = np.max(np.abs(Kq - Kg[2:, 2:])) / np.max(np.abs(Kg))
    assert eM < 3e-14 and eK < 3e-14


def test_serial_matmul_pieces_stay_on_one_blas_thread_and_give_the_product(monkeypatch):
    """serial_matmul cuts A @ B into row pieces of at most SERIAL_PRODUCT multiply-adds (OpenBLAS's
    one-thread threshold; threaded, the coefficient table at the output rows took 11 ms instead of
    0.2 ms on a busy 2-core machine). The pieces cover every row once: against a product row by
    row (numpy's dot per row, independent of the cuts) to 2 K eps max|A| max|B| (K = inner size,
    the rounding bound of a K-term sum); an uneven last piece and a product below the threshold
    (one call) included."""
    from axbeam.modes import table

    rng = np.random.default_rng(3)
    calls = []
    real = np.matmul

    def spy(x, y, **kw):
        calls.append(x.shape[0] * x.shape[1] * y.shape[1])
        return real(x, y, **kw)

    for rows, inner, cols in ((1001, 18, 214), (7, 40, 30)):
        A, B = rng.standard_normal((rows, inner)), rng.standard_normal((inner, cols))
        calls.clear()
        monkeypatch.setattr(np, "matmul", spy)
        got = table.serial_matmul(A, B)
        monkeypatch.setattr(np, "matmul", real)
        want = np.array([A[i] @ B for i in range(rows)])
        bound = 2 * inner * np.finfo(float).eps * np.abs(A).max() * np.abs(B).max()
        assert np.max(np.abs(got - want)) <= bound
        assert sum(calls) == rows * inner * cols and max(calls) <= table.SERIAL_PRODUCT, calls[:3]
        assert len(calls) == -(-rows // max(1, table.SERIAL_PRODUCT // (inner * cols)))  # as few as may be
