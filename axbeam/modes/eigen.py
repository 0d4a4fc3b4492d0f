"""Eigenfunction bases of the clamped-mass cantilever (clamped-mass, clamped-free, frozen).

Everything is evaluated in forms that stay exact for any mode number:

* the frequency equation (8) is multiplied by e^{-beta}, so cosh and sinh become
  (1 +- e^{-2 beta})/2;
* the mode shape is written through nu and a = (1 + nu) e^{beta}, which is O(1):

      phi = cos(b eta) + nu sin(b eta) - a/2 e^{b(eta-1)} - (1-nu)/2 e^{-b eta}

  (this is cos - cosh + nu (sin - sinh) with the cancelling exponentials combined);
  1 + nu is computed as (D + N)/D with the hyperbolic parts of D + N combined
  exactly (cosh - sinh = e^{-beta}).

l-derivatives at fixed eta are exact: a tiny forward-mode "jet" (value, d/dl,
d2/dl2) is pushed through beta(l) (implicit differentiation of the frequency
equation), M(l) = M_L/(rho_A l), J(l) = J_L/(rho_A l^3), nu, a and the
normalisation constant C(l) (from the quadrature of phi^2 and its jets).

Root numbering: beta_i(l) is the i-th positive root, counted by bracketing sign
changes of the scaled frequency equation on a grid (with a check for two roots
hiding in one grid cell). Roots of this self-adjoint problem are simple and
never cross as l (i.e. M, J) changes -- at most they approach (avoided
crossings) -- so the ordinal of the bracket is continuous in l and the index i
stays attached to one branch along a run.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

from .quadrature import QuadratureBasis, gauss_panels

_EPS = np.finfo(float).eps


# ---------------------------------------------------------------- jets
class Jet:
    """Truncated Taylor jet (f, f', f'') in one variable; numpy-broadcasting."""

    __slots__ = ("v", "d1", "d2")

    def __init__(self, v, d1=0.0, d2=0.0):
        self.v, self.d1, self.d2 = v, d1, d2

    @staticmethod
    def lift(x):
        return x if isinstance(x, Jet) else Jet(x)

    def __add__(self, o):
        if not isinstance(o, Jet):
            return Jet(self.v + o, self.d1, self.d2)
        return Jet(self.v + o.v, self.d1 + o.d1, self.d2 + o.d2)

    __radd__ = __add__

    def __neg__(self):
        return Jet(-self.v, -self.d1, -self.d2)

    def __sub__(self, o):
        return self + (-o)

    def __rsub__(self, o):
        return (-self) + o

    def __mul__(self, o):
        if not isinstance(o, Jet):
            return Jet(self.v * o, self.d1 * o, self.d2 * o)
        return Jet(self.v * o.v, self.d1 * o.v + self.v * o.d1, self.d2 * o.v + 2.0 * self.d1 * o.d1 + self.v * o.d2)

    __rmul__ = __mul__

    def inv(self):
        r = 1.0 / self.v
        return Jet(r, -self.d1 * r * r, (2.0 * self.d1 * self.d1 * r - self.d2) * r * r)

    def __truediv__(self, o):
        if not isinstance(o, Jet):
            return self * (1.0 / o)
        return self * o.inv()

    def __rtruediv__(self, o):
        return self.inv() * o

    def comp(self, f0, f1, f2):
        """g(self) given g, g', g'' evaluated at self.v."""
        return Jet(f0, f1 * self.d1, f2 * self.d1 * self.d1 + f1 * self.d2)

    def __getitem__(self, k):
        return (self.v, self.d1, self.d2)[k]


def jsin(x):
    s, c = np.sin(x.v), np.cos(x.v)
    return x.comp(s, c, -s)


def jcos(x):
    s, c = np.sin(x.v), np.cos(x.v)
    return x.comp(c, -s, -c)


def jexp(x):
    e = np.exp(x.v)
    return x.comp(e, e, e)


# ------------------------------------------------ the frequency equation
def freq_parts(b):
    """e^{-beta} x the four parts of eq. (8): f = A + M B + J C + M J D (b is a Jet)."""
    e = jexp(-b)
    E = e * e
    chs, shs = (1.0 + E) * 0.5, (1.0 - E) * 0.5  # e^{-b} cosh b, e^{-b} sinh b
    c, s = jcos(b), jsin(b)
    b3 = b * b * b
    A = e + chs * c
    B = -b * (chs * s - shs * c)
    C = -b3 * (chs * s + shs * c)
    D = b3 * b * (e - chs * c)
    return A, B, C, D


def freq_eq(beta, M=0.0, J=0.0, deriv=False):
    """Scaled frequency equation F = e^{-beta} f(beta; M, J) (and dF/dbeta if deriv).

    Plain numpy (hot path of the root solvers); freq_parts gives the same with jets."""
    b = np.asarray(beta, float)
    e = np.exp(-b)
    E = e * e
    chs, shs = 0.5 * (1.0 + E), 0.5 * (1.0 - E)
    c, s = np.cos(b), np.sin(b)
    P, Q, R = chs * s - shs * c, chs * s + shs * c, e - chs * c
    b2 = b * b
    F = e + chs * c - M * b * P - J * b2 * b * Q + M * J * b2 * b2 * R
    if not deriv:
        return F
    P1 = chs * c + shs * s - E * (s + c)
    Q1 = chs * c - shs * s + E * (c - s)
    R1 = -e + E * c + chs * s
    F1 = -e - E * c - chs * s - M * (P + b * P1) - J * b2 * (3.0 * Q + b * Q1) + M * J * b2 * b * (4.0 * R + b * R1)
    return F, F1


def refine_roots(lo, hi, M, J):
    """Vectorised Newton safeguarded by bisection inside brackets [lo, hi]."""
    lo, hi = lo.astype(float).copy(), hi.astype(float).copy()
    slo = np.signbit(freq_eq(lo, M, J))
    x = 0.5 * (lo + hi)
    for _ in range(200):
        f, fp = freq_eq(x, M, J, deriv=True)
        same = np.signbit(f) == slo
        lo, hi = np.where(same, x, lo), np.where(same, hi, x)
        with np.errstate(divide="ignore", invalid="ignore"):
            xn = x - f / fp
        bad = ~((xn >= lo) & (xn <= hi)) | ~np.isfinite(xn)
        xn = np.where(bad, 0.5 * (lo + hi), xn)
        done = (np.abs(xn - x) <= 2 * _EPS * np.abs(x)) | (f == 0)
        x = np.where(f == 0, x, xn)
        if done.all():
            break
    return x


def clamped_mass_roots(n, M=0.0, J=0.0, h=0.05):
    """First n positive roots of eq. (8), in increasing order.

    Counted by sign changes of the scaled equation on a grid of step h from 0
    (f(0) = 2 > 0), plus cells where f' changes sign but f does not (two roots
    in one cell: the extremum is located and checked).
    """
    _check_tip(M, J)
    top = (n + 1.0) * np.pi  # beta_i(M, J) <= clamped-free beta_i < (i - 1/2) pi + 0.32
    for _ in range(_MAX_GROWTH + 1):
        g = np.arange(0.0, top + h, h)
        with np.errstate(over="ignore", invalid="ignore"):
            f, fp = freq_eq(g, M, J, deriv=True)
        if not (np.all(np.isfinite(f)) and np.all(np.isfinite(fp))):
            raise ValueError(
                f"the frequency equation is not finite on [0, {top:.4g}] at M = {M!r}, J = {J!r} "
                f"(tip mass and inertia ratios too large for double precision)"
            )
        sf, sp = np.signbit(f), np.signbit(fp)
        lo, hi = list(g[:-1][sf[:-1] != sf[1:]]), list(g[1:][sf[:-1] != sf[1:]])
        # cells with no sign change of f but a local minimum of |f| inside (f f' < 0 at
        # the left end, > 0 at the right): two roots may hide there; locate the
        # extremum by bisection on f' and check its sign
        ff = np.signbit(f * fp)
        k = np.nonzero((sf[:-1] == sf[1:]) & ff[:-1] & ~ff[1:])[0]
        if k.size:
            a, b = g[k].copy(), g[k + 1].copy()
            spa = sp[k]
            for _ in range(55):
                m = 0.5 * (a + b)
                sm = np.signbit(freq_eq(m, M, J, deriv=True)[1])
                a, b = np.where(sm == spa, m, a), np.where(sm == spa, b, m)
            m = 0.5 * (a + b)
            split = np.signbit(freq_eq(m, M, J)) != sf[k]
            for i in np.nonzero(split)[0]:
                lo += [g[k[i]], m[i]]
                hi += [m[i], g[k[i] + 1]]
        if len(lo) >= n:
            order = np.argsort(lo)
            lo, hi = np.asarray(lo)[order][:n], np.asarray(hi)[order][:n]
            return refine_roots(lo, hi, M, J)
        top *= 1.5
    # beta_n < (n - 1/2) pi + 0.32 < top for any M, J >= 0: more grid than that is a broken equation
    raise ValueError(
        f"fewer than {n} roots of the frequency equation found below beta = {top / 1.5:.4g} at M = {M!r}, J = {J!r}"
    )


_MAX_GROWTH = 4  # grid extensions (x 1.5 each) before giving up: the first grid already holds n roots


def _check_tip(M, J) -> None:
    """M = M_L/(rho_A l) and J = J_L/(rho_A l^3) must be finite and >= 0 (a NaN from 0/0 at an
    underflowed length, or an overflowed ratio, would leave the root search without a bracket)."""
    M, J = np.asarray(M, float), np.asarray(J, float)
    if not (np.all(np.isfinite(M)) and np.all(np.isfinite(J))):
        raise ValueError(
            f"the tip ratios M = M_L/(rho_A l) and J = J_L/(rho_A l^3) must be finite "
            f"(got M = {M.ravel()[:3]}, J = {J.ravel()[:3]}: a length that under- or overflows?)"
        )
    if np.any(M < 0) or np.any(J < 0):
        raise ValueError("M and J must be >= 0")


def clamped_mass_roots_many(n, M, J, h=0.05):
    """clamped_mass_roots for arrays M, J (one row of n roots per pair, (len(M), n)), in one
    vectorised pass: the same grid brackets and the same safeguarded Newton; a row whose grid
    has fewer than n brackets or a cell that may hide two roots before its n-th bracket goes
    through clamped_mass_roots itself (with its own grid step)."""
    M, J = np.broadcast_arrays(np.atleast_1d(np.asarray(M, float)), np.atleast_1d(np.asarray(J, float)))
    M, J = M.ravel(), J.ravel()
    _check_tip(M, J)
    g = np.arange(0.0, (n + 1.0) * np.pi + h, h)
    f, fp = freq_eq(g[None, :], M[:, None], J[:, None], deriv=True)
    sf, ff = np.signbit(f), np.signbit(f * fp)
    change = sf[:, :-1] != sf[:, 1:]
    hidden = ~change & ff[:, :-1] & ~ff[:, 1:]
    count = np.cumsum(change, axis=1)
    nth = np.argmax(count >= n, axis=1)  # cell of the n-th bracket
    first_hidden = np.where(hidden.any(axis=1), np.argmax(hidden, axis=1), g.size)
    simple = (count[:, -1] >= n) & (first_hidden > nth)
    out = np.empty((M.size, n))
    if simple.any():
        pick = change[simple] & (count[simple] <= n)  # exactly n cells per row
        idx = np.nonzero(pick)[1].reshape(-1, n)
        out[simple] = refine_roots(g[idx], g[idx + 1], M[simple, None], J[simple, None])
    for i in np.nonzero(~simple)[0]:
        out[i] = clamped_mass_roots(n, M[i], J[i])
    return out


# ------------------------------------------------------ the basis class
def _gauss01(nq, m=24):
    """Composite Gauss-Legendre on [0, 1]: ceil(nq/m) equal panels of m points.

    numpy's single high-order rules (leggauss(n), n >~ 90) carry ~1e-14 errors in
    nodes/weights; 24-point panels are exact to rounding."""
    return gauss_panels(max(2, -(-int(nq) // m)), m)


class EigenBasis(QuadratureBasis):
    """clamped-mass / clamped-free / frozen: psi_i = C_i phi_i, int psi_i^2 = 1,
    (-1)^(i+1) psi_i''(0) > 0."""

    is_eigen = True

    def __init__(self, name, n, rho_A, M_L=0.0, J_L=0.0, l_ref=None, nq=None):
        self.name, self.n = name, int(n)
        self.rho_A, self.M_L, self.J_L, self.l_ref = float(rho_A), float(M_L), float(J_L), l_ref
        self.depends_on_l = name == "clamped-mass"
        if name == "clamped-free":
            self._MJ0 = (0.0, 0.0)
        elif name == "frozen":
            self._MJ0 = (self.M_L / (self.rho_A * l_ref), self.J_L / (self.rho_A * l_ref**3))
        # beta_i <= clamped-free beta_i < (i - 1/2) pi + 0.32: enough nodes for the
        # products of two shapes (frequency <= 2 beta_n) and the e^{-beta(1-eta)} layers
        bmax = (self.n - 0.5) * np.pi + 0.32
        self.nq = int(nq) if nq else max(40, int(1.2 * bmax) + 40)
        self._x, self._w = _gauss01(self.nq)
        self.nq = self._x.size
        self._cache = OrderedDict()
        self._sign = np.where(np.arange(1, self.n + 1) % 2 == 1, -1.0, 1.0)  # sign of C_i

    # -- M(l), J(l) and beta(l) as jets; l is an array (L, 1) of lengths, jets are (L, n)
    def _MJ(self, l):
        if not self.depends_on_l:
            M, J = self._MJ0
            return Jet(M), Jet(J)
        M = self.M_L / (self.rho_A * l)
        J = self.J_L / (self.rho_A * l**3)
        return Jet(M, -M / l, 2.0 * M / l**2), Jet(J, -3.0 * J / l, 12.0 * J / l**2)

    def _beta_jet(self, l):
        Mj, Jj = self._MJ(l)
        if not self.depends_on_l:
            beta = np.tile(clamped_mass_roots(self.n, Mj.v, Jj.v), (l.shape[0], 1))
            z = np.zeros_like(beta)
            return Jet(beta, z, z.copy()), Mj, Jj
        beta = clamped_mass_roots_many(self.n, Mj.v, Jj.v)
        A, B, C, D = freq_parts(Jet(beta, 1.0, 0.0))
        M, J, M1, J1, M2, J2 = Mj.v, Jj.v, Mj.d1, Jj.d1, Mj.d2, Jj.d2
        Fb = A.d1 + M * B.d1 + J * C.d1 + M * J * D.d1
        Fbb = A.d2 + M * B.d2 + J * C.d2 + M * J * D.d2
        FM, FJ = B.v + J * D.v, C.v + M * D.v
        FbM, FbJ = B.d1 + J * D.d1, C.d1 + M * D.d1
        b1 = -(FM * M1 + FJ * J1) / Fb
        b2 = -(Fbb * b1**2 + 2 * b1 * (FbM * M1 + FbJ * J1) + 2 * D.v * M1 * J1 + FM * M2 + FJ * J2) / Fb
        return Jet(beta, b1, b2), Mj, Jj

    @staticmethod
    def _nu_a(b, M, J):
        """nu and a = (1+nu) e^{beta} from the shear and the moment tip conditions;
        per mode, the one with the larger (scaled) denominator."""
        e = jexp(-b)
        E = e * e
        chs, shs = (1.0 + E) * 0.5, (1.0 - E) * 0.5
        c, s = jcos(b), jsin(b)
        Mb, Jb3 = M * b, J * b * b * b
        # shear condition psi'''(1) = -M beta^4 psi(1)   (paper eq. 7)
        D1 = c * e + chs - Mb * (s * e - shs)
        N1 = s * e - shs + Mb * (c * e - chs)
        S1 = (s + c) + e + Mb * (c - s - e)  # D + N, unscaled, O(1)
        # moment condition psi''(1) = J beta^4 psi'(1)
        D2 = s * e + shs + Jb3 * (c * e - chs)
        N2 = -(c * e + chs - Jb3 * (s * e + shs))
        S2 = (s - c) - e + Jb3 * (c + s - e)
        use1 = np.abs(D1.v) >= np.abs(D2.v)
        nu1, nu2, a1, a2 = N1 / D1, N2 / D2, S1 / D1, S2 / D2
        pick = lambda p, q: Jet(*(np.where(use1, x, y) for x, y in zip((p.v, p.d1, p.d2), (q.v, q.d1, q.d2))))
        return pick(nu1, nu2), pick(a1, a2)

    @staticmethod
    def _phi(b, nu, a, eta, k):
        """k-th eta-derivative of phi as a Jet in l, arrays (L, n, len(eta))."""
        return EigenBasis._phis(b, nu, a, eta, [k])[0]

    @staticmethod
    def _phis(b, nu, a, eta, ks):
        """_phi for each k in ks, sharing the sines, cosines and exponentials."""
        b, nu, a = _last(b), _last(nu), _last(a)
        x = b * eta
        cx, sx = jcos(x), jsin(x)
        ep = 0.5 * (a * jexp(b * (eta - 1.0)))
        em = (1.0 - nu) * jexp(-x)
        out = []
        for k in ks:
            cs = [(cx, sx), (-sx, cx), (-cx, -sx), (sx, -cx)][k % 4]  # cos, sin of x + k pi/2
            body = cs[0] + nu * cs[1] - ep - (0.5 * (-1.0) ** k) * em
            bk = Jet(np.ones_like(b.v))
            for _ in range(k):
                bk = bk * b
            out.append(bk * body)
        return out

    def _states(self, ls, ks=range(5)):
        """beta, nu, a, C (jets (L, n)) and psi's eta-derivatives ks (a dict of jets (L, n, nq + 1):
        the quadrature nodes, then eta = 1) at the lengths ls, all lengths in one vectorised pass."""
        l = np.asarray(ls, float).reshape(-1, 1)
        b, M, J = self._beta_jet(l)
        nu, a = self._nu_a(b, M, J)
        eta = np.r_[self._x, 1.0]
        ks = sorted(set(ks) | {0})
        phi = dict(zip(ks, self._phis(b, nu, a, eta, ks)))
        p0 = phi[0]
        I = Jet(*((q[..., :-1] * self._w).sum(axis=-1) for q in (p0 * p0)))
        C = I.comp(I.v**-0.5, -0.5 * I.v**-1.5, 0.75 * I.v**-2.5) * self._sign
        Cb = _last(C)
        return dict(beta=b, nu=nu, a=a, C=C, psi={k: Cb * p for k, p in phi.items()})

    def _state(self, l):
        """_states at one length (cached), every jet's leading axis dropped."""
        key = float(l) if self.depends_on_l else 0.0
        st = self._cache.get(key)
        if st is not None:
            self._cache.move_to_end(key)
            return st
        many = self._states([float(l)])
        first = lambda j: Jet(*(np.broadcast_to(x, np.shape(j.v))[0] for x in (j.v, j.d1, j.d2)))
        st = {k: first(v) for k, v in many.items() if k != "psi"}
        st["nodal"] = [first(many["psi"][k]) for k in range(5)]
        self._cache[key] = st
        if len(self._cache) > 16:
            self._cache.popitem(last=False)
        return st

    # -- the interface
    def roots(self, l):
        return self._state(l)["beta"].v.copy()

    def roots_many(self, ls):
        """beta_i at every length of ls, (len(ls), n), without the shapes."""
        l = np.asarray(ls, float).ravel()
        if not self.depends_on_l:
            return np.tile(clamped_mass_roots(self.n, *self._MJ0), (l.size, 1))
        return clamped_mass_roots_many(self.n, self.M_L / (self.rho_A * l), self.J_L / (self.rho_A * l**3))

    def root_derivatives(self, l):
        b = self._state(l)["beta"]
        return b.v.copy(), np.asarray(b.d1).copy(), np.asarray(b.d2).copy()

    def coefficients(self, l):
        """(nu, a, C) as Jets in l (a = (1 + nu) e^beta)."""
        st = self._state(l)
        return st["nu"], st["a"], st["C"]

    def shapes(self, eta, l, d_eta=0, d_l=0):
        _check(d_eta, d_l)
        eta = np.atleast_1d(np.asarray(eta, float))
        st = self._state(l)
        ps = _last(st["C"]) * self._phi(st["beta"], st["nu"], st["a"], eta, d_eta)
        return np.broadcast_to(ps[d_l], (self.n, eta.size)).copy()

    def nodal(self, l, d_eta=0, d_l=0):
        """Shapes at the quadrature nodes (cached), (n, nq)."""
        _check(d_eta, d_l)
        return np.broadcast_to(self._state(l)["nodal"][d_eta][d_l][:, :-1], (self.n, self.nq))

    def evaluate(self, ls, orders):
        """Shapes at the quadrature nodes, (L, n, nq), and at the tip, (L, n), at the lengths ls for
        each (d_eta, d_l) in orders: two dicts, every length in one vectorised pass."""
        psi = self._states(ls, {P[0] for P in orders})["psi"]
        shape = (len(ls), self.n, self.nq + 1)
        full = {P: np.broadcast_to(psi[P[0]][P[1]], shape) for P in orders}
        # contiguous copies: numpy's matmul takes BLAS only for them (a strided view: 300x slower)
        return (
            {P: np.ascontiguousarray(v[..., :-1]) for P, v in full.items()},
            {P: v[..., -1].copy() for P, v in full.items()},
        )

    def __repr__(self):
        return f"<Basis {self.name} n={self.n}>"


def _last(j):
    """A jet with a trailing axis added (to broadcast against eta)."""
    return Jet(*(np.asarray(x)[..., None] for x in (j.v, j.d1, j.d2)))


def _check(d_eta, d_l):
    if not (0 <= d_eta <= 4 and 0 <= d_l <= 2):
        raise ValueError(f"d_eta must be in 0..4 and d_l in 0..2, got {d_eta}, {d_l}")
