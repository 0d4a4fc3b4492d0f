"""An independent numeric route to the equations of motion, for the derivation's tests.

T(q, q'), V(q) and the dissipation 𝒟(q, q') are evaluated straight from
docs/model.md's formulas by Gauss quadrature of the mode expansion: only the basis'
pointwise shapes psi_i(eta; l) (and their eta- and l-derivatives) are used,
never the derived expressions, the shape integrals or the coefficient table.
The equations then come from finite differences:

    M    polarization of the quadratic form T(q, .)           (exact)
    k    central differences of V in q (Richardson in l; V is quadratic in xi)
    h    d/dt ∂T/∂q' - ∂T/∂q - M q''
           = [d/de (M(q + e q') q')]_{e=0} - ∂T/∂q      (Richardson-extrapolated)
    d𝒟/dq'  polarization of 𝒟 (quadratic in q')

Also a ctypes binding of the CasADi-generated C (dense or sparse outputs).
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import casadi as ca

from axbeam.runtime.system.glue import CFunction
import numpy as np

PARAMS = ("rho_A", "EI", "l0", "M_L", "J_L", "g", "kv", "alpha")


def gauss01(panels: int = 12, points: int = 16):
    """Composite Gauss-Legendre on [0, 1] (12 panels: aligned with 1, 2, 3, 4, 6 elements)."""
    g, w = np.polynomial.legendre.leggauss(points)
    e = np.arange(panels)[:, None]
    return ((e + 0.5 * (g + 1.0)) / panels).ravel(), np.tile(0.5 * w / panels, panels)


class QuadratureModel:
    """T, V, 𝒟 of docs/model.md by quadrature; M, h, k, d𝒟/dq' by finite differences."""

    def __init__(self, basis, effects, params, panels: int = 12, points: int = 16):
        self.basis = basis
        self.n = basis.n
        self.on = set(effects)
        self.p = dict(zip(PARAMS, np.asarray(params, float)))
        self.c = 1.0 if "convection" in self.on else 0.0
        self.a = 1.0 if "shape_rate" in self.on else 0.0
        self.x, self.w = gauss01(panels, points)
        self._memo: dict = {}

    # ---------------------------------------------------------------- fields
    def _fields(self, l: float):
        """Shapes at the nodes and the tip at length l (memoised: l is perturbed often)."""
        key = float(l)
        f = self._memo.get(key)
        if f is None:
            b, x = self.basis, np.r_[self.x, 1.0]  # the nodes and the tip
            S = {(de, dl): b.shapes(x, l, de, dl) for de, dl in ((0, 0), (1, 0), (0, 1), (2, 0), (1, 1))}
            f = dict(
                psi=S[0, 0][:, :-1],
                psi_e=S[1, 0][:, :-1],
                psi_l=S[0, 1][:, :-1],
                psi_ee=S[2, 0][:, :-1],
                t=S[0, 0][:, -1],
                t_e=S[1, 0][:, -1],
                t_l=S[0, 1][:, -1],
                t_el=S[1, 1][:, -1],
            )
            if len(self._memo) > 256:
                self._memo.clear()
            self._memo[key] = f
        return f

    def velocity_operator(self, q):
        """Linear maps of q' = (U, xi') onto v at the nodes (m, n+1), v(1) and theta' (n+1,)."""
        q = np.asarray(q, float)
        l, xi = q[0], q[1:]
        f = self._fields(l)
        x, a, c = self.x, self.a, self.c
        chi = a * f["psi_l"] + ((c - x) / l) * f["psi_e"]  # (n, m)
        B = np.hstack([(xi @ chi)[:, None], f["psi"].T])  # v = B q'
        chi_tip = a * f["t_l"] + ((c - 1.0) / l) * f["t_e"]
        b_tip = np.concatenate([[xi @ chi_tip], f["t"]])
        # theta' = d/dt [w_eta(1) / l] (a = 0 drops the shapes' own l-rate)
        b_rot = np.concatenate([[xi @ (a * f["t_el"] / l - f["t_e"] / l**2)], f["t_e"] / l])
        return B, b_tip, b_rot

    def T(self, q, qd):
        """Kinetic energy; qd may be a stack (k, n+1) of velocities."""
        P = self.p
        l = float(q[0])
        qd = np.atleast_2d(np.asarray(qd, float))
        U = qd[:, 0]
        B, b_tip, b_rot = self.velocity_operator(q)
        v = qd @ B.T  # (k, m)
        T = 0.5 * P["rho_A"] * (P["l0"] - l) * U**2
        T = T + 0.5 * P["rho_A"] * l * (U**2 + (v**2) @ self.w)
        if "tip_mass" in self.on:
            T = T + 0.5 * P["M_L"] * (U**2 + (qd @ b_tip) ** 2)
        if "rotary_inertia" in self.on:
            T = T + 0.5 * P["J_L"] * (qd @ b_rot) ** 2
        return T

    def V(self, q):
        P = self.p
        q = np.asarray(q, float)
        l, xi = q[0], q[1:]
        f = self._fields(l)
        w_ee = xi @ f["psi_ee"]
        V = 0.5 * P["EI"] / l**3 * (w_ee**2 @ self.w)
        if "gravity" in self.on:
            V += P["g"] * P["rho_A"] * l * ((xi @ f["psi"]) @ self.w)
            if "tip_mass" in self.on:
                V += P["g"] * P["M_L"] * (xi @ f["t"])
        return float(V)

    def dissipation(self, q, qd):
        """𝒟 = ½ kv EI/l³ ∫ (Σ psi_i'' xi'_i)² (damping) + ½ α (ρA l ∫ v² + M_L v(1)² + J_L θ̇²)
        (mass_damping: v the transverse velocity relative to the joint); qd may be a stack."""
        P = self.p
        l = float(q[0])
        qd = np.atleast_2d(np.asarray(qd, float))
        out = np.zeros(qd.shape[0])
        if "damping" in self.on:
            r = qd[:, 1:] @ self._fields(l)["psi_ee"]
            out = out + 0.5 * P["kv"] * P["EI"] / l**3 * (r**2 @ self.w)
        if "mass_damping" in self.on:
            B, b_tip, b_rot = self.velocity_operator(q)
            rel = P["rho_A"] * l * (((qd @ B.T) ** 2) @ self.w)
            if "tip_mass" in self.on:
                rel = rel + P["M_L"] * (qd @ b_tip) ** 2
            if "rotary_inertia" in self.on:
                rel = rel + P["J_L"] * (qd @ b_rot) ** 2
            out = out + 0.5 * P["alpha"] * rel
        return out

    # ------------------------------------------------------ finite differences
    @staticmethod
    def _polarize(form, nq):
        """Hessian of a quadratic form Q(y) = ½ yᵀ H y from its values (exact)."""
        E = np.eye(nq)
        pairs = [(i, j) for i in range(nq) for j in range(i + 1, nq)]
        Y = np.vstack([E] + [E[i] + E[j] for i, j in pairs])
        vals = form(Y)
        H = np.diag(2.0 * vals[:nq])
        for (i, j), v in zip(pairs, vals[nq:]):
            H[i, j] = H[j, i] = v - vals[i] - vals[j]
        return H

    def M(self, q):
        return self._polarize(lambda Y: self.T(q, Y), self.n + 1)

    def dD(self, q, qd):
        """d𝒟/dq' (𝒟 quadratic in q': the Hessian times q')."""
        return self._polarize(lambda Y: self.dissipation(q, Y), self.n + 1) @ np.asarray(qd, float)

    @staticmethod
    def _richardson(g, h):
        """Central differences of g at 0 with steps 2h and h, Richardson-extrapolated (error O(h^4))."""
        d2, d1 = ((g(s) - g(-s)) / (2 * s) for s in (2 * h, h))
        return (4 * d1 - d2) / 3

    def _grad(self, fun, q, h_l=5e-4, h_xi=1e-3):
        """∇_q of a scalar function of q (Richardson in l; xi enters polynomially)."""
        q = np.asarray(q, float)
        g = np.empty(q.size)
        for j in range(q.size):
            e = np.zeros(q.size)
            e[j] = 1.0
            step = h_l if j == 0 else h_xi
            g[j] = self._richardson(lambda s: fun(q + s * e), step)
        return g

    def k(self, q):
        return self._grad(self.V, q)

    def h(self, q, qd, h_l=5e-4):
        """Velocity terms of Lagrange's equations: d/dt(∂T/∂q') at q''=0 minus ∂T/∂q."""
        q, qd = np.asarray(q, float), np.asarray(qd, float)
        U = qd[0]
        # along q' with l moved by exactly ±h_l, ±2h_l (the lengths _grad visits: shapes reused)
        h_e = h_l / abs(U) if U != 0.0 else 1.0
        dl = np.sign(U) * h_l

        def p_along(s):
            y = q + s * qd
            y[0] = q[0] + round(s / h_e) * dl if U != 0.0 else q[0]
            return self.M(y) @ qd

        ddt_p = self._richardson(p_along, h_e)
        dT_dq = self._grad(lambda y: float(self.T(y, qd)[0]), q, h_l=h_l)
        return ddt_p - dT_dq

    def E(self, q, qd):
        return float(self.T(q, qd)[0]) + self.V(q)


# --------------------------------------------------------------- the compiled C
class CompiledFunction(CFunction):
    """The runtime's ctypes binding, always returning 2-D arrays (as casadi.DM does)."""

    def __init__(self, library: Path, f: ca.Function, prefix: str = ""):
        lib = ctypes.CDLL(str(library))
        # exported as <prefix><name> (several models link together) or, older, as <name>
        symbol = next((s for s in dict.fromkeys((prefix + f.name(), f.name())) if hasattr(lib, s)), None)
        if symbol is None:
            raise LookupError(f"neither {prefix + f.name()} nor {f.name()} is exported by {Path(library).name}")
        super().__init__(library, f, symbol)

    def __call__(self, *args) -> list[np.ndarray]:
        return [np.atleast_2d(o.T).T if o.ndim == 1 else o for o in super().__call__(*args)]


def casadi_dense(f: ca.Function, *args) -> list[np.ndarray]:
    """Evaluate a CasADi Function numerically; every output as a dense 2-D array."""
    res = f.call([ca.DM(np.asarray(a, float)) for a in args])
    return [np.array(ca.densify(r)) for r in res]
