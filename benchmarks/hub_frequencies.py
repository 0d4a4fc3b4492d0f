"""The spinning cantilever's first in-plane frequency against the strong form, for two bases (issue 25).

Unit beam (ρA = EI = l = 1, so λ = ω and γ = Ω), fixed length, clamped at the hub's radius
δ = r_h/l. For each (γ, δ): the reference λ by Chebyshev collocation of the strong form
(tests/test_hub.py collocation_lambda2), the published in-plane value sqrt(λ_flap² − γ²) where
δ = 0 (Hodges & Rutkowski 1981), and the relative error of the clamped-free basis (n = 2, 4, 8: the
leading blocks of one n = 8 model, exact for an eigen basis) and of hermite-fe (n = 8, 16), with
axial_stress on; then the clamped-free n = 8 model without it (λ² = λ₀² − γ²: it softens).
Also the standing boom's Greenhill load by both bases. Prints a Markdown table (docs/results.md).

    python benchmarks/hub_frequencies.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from test_hub import (  # noqa: E402
    FLAP,
    P_UNIT,
    SPIN,
    coef_at,
    collocation_lambda2,
    lowest,
    model,
    stiffness_and_mass,
)

from axbeam.modes import make_basis  # noqa: E402

CASES = [(0.0, 0.0), (1.0, 0.0), (2.0, 0.0), (5.0, 0.0), (10.0, 0.0), (5.0, 0.5), (10.0, 1.0)]


def setup(basis: str, n: int, effects=SPIN, g: float = 0.0):
    m = model(basis, n, tuple(effects))
    p = list(P_UNIT)
    p[5] = g
    return m, coef_at(m, make_basis(basis, n, rho_A=1.0), p, 1.0)


def main() -> int:
    t0 = time.perf_counter()
    cf = setup("clamped-free", 8)
    fe = {n: setup("hermite-fe", n) for n in (8, 16)}
    soft = setup("clamped-free", 8, ("convection", "shape_rate", "hub_rotation"))
    print(
        "| γ | δ | strong form λ | published | clamped-free n = 2 / 4 / 8 | hermite-fe n = 8 / 16 | axial_stress off (cf 8) |"
    )
    print("|---|---|---|---|---|---|---|")
    for gamma, delta in CASES:
        ref = np.sqrt(collocation_lambda2(gamma, delta))
        pub = f"{np.sqrt(FLAP[int(gamma)] ** 2 - gamma**2):.4f}" if delta == 0 and int(gamma) in FLAP else "-"
        K, M = stiffness_and_mass(*cf, 8, Om=gamma, r_h=delta)
        e_cf = " / ".join(f"{np.sqrt(lowest(K, M, k)[0]) / ref - 1:.1e}" for k in (2, 4, 8))
        e_fe = " / ".join(
            f"{np.sqrt(lowest(*stiffness_and_mass(*fe[n], n, Om=gamma, r_h=delta), n)[0]) / ref - 1:.1e}" for n in fe
        )
        lam_soft = lowest(*stiffness_and_mass(*soft, 8, Om=gamma, r_h=delta), 8)[0]
        s = f"{np.sqrt(lam_soft):.4f}" if lam_soft > 0 else f"diverges (λ² = {lam_soft:.3g})"
        print(f"| {gamma:g} | {delta:g} | {ref:.6f} | {pub} | {e_cf} | {e_fe} | {s} |")
    # Greenhill: K(g) is affine in g; the load where the standing boom's K loses definiteness
    from scipy.linalg import eigh

    out = []
    for name, (basis, n) in (("clamped-free n = 8", ("clamped-free", 8)), ("hermite-fe n = 16", ("hermite-fe", 16))):
        m0, c0 = setup(basis, n)
        m1, c1 = setup(basis, n, g=1.0)
        K0 = stiffness_and_mass(m0, c0, n, theta=np.pi / 2)[0]
        K1 = stiffness_and_mass(m1, c1, n, theta=np.pi / 2)[0]
        out.append(f"{name}: {np.min(eigh(K0, K0 - K1, eigvals_only=True)):.6f}")
    print("\nGreenhill ρA g l³/EI (7.8373): " + ", ".join(out) + f"; {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
