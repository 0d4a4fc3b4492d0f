"""The pieces `axbeam optimize` adds for a torque-driven hub's "linear" control, ocp.tip_max and
ocp.F_ends (issue 25): HubModel's tip and holding forces against independent routes (the basis's
own tip values; the rigid beam's weight and its moment about the axis), and the shooting NLP's
effort, F-rate rows and end bounds against their definitions. No IPOPT solve: each is an evaluation."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import axbeam
from axbeam.models import scene_basis
from axbeam.runtime.control import collocation as C
from axbeam.runtime.control import cvodes_shooting as S
from axbeam.runtime.control.ocp import HubModel
from axbeam.runtime.control.optimize import holding_force

# test_hub_ocp.py's soft link on a light hub (its model, n = 1), with gravity for the holding forces
SCENE = """name = "hub-pieces"
[beam]
rho_A = 0.5
EI = 100.0
l0 = 3.0
M_L = 0.125
g = 9.81
[modes]
basis = "clamped-mass"
n = 2
[hub]
motion = "torque"
torque = "0"
r_h = 0.1
J_h = 0.05
[motion]
axial = "force"
F = "0"
l_init = 1.0
[initial]
static = true
[time]
t_end = 2.0
[ocp]
l_end = 1.2
T = 2.0
intervals = 6
F_max = 5.0
tau_max = 1.6
F_ends = "zero"
"""


@pytest.fixture(scope="module")
def fm(tmp_path_factory):
    path = tmp_path_factory.mktemp("pieces") / "s.toml"
    path.write_text(SCENE)
    scene = axbeam.load_scene(path)
    return HubModel(scene, (0.5, scene.beam.l0))


def test_hub_tip_is_the_bases_tip_and_the_holding_forces_are_the_weights(fm):
    """tip_at = Σ ψ_i(1; l) ξ_i (the basis's own shapes); holding: standing (θ = π/2) the joint
    carries the whole weight m g (ρA l0 + M_L), the hub none; level (θ = 0) the hub holds the rigid
    beam's moment about its axis, g (ρA ((r+l)² − (r+l−l0)²)/2 + M_L (r+l)) (the inside piece
    reaches past the axis: here it is negative), less the outer part's share that the sag's
    foreshortening moves inwards: each mass by u_f ≤ ½∫w_s'² ds ≈ (sag/l)² l, so the outer part's
    moment g (ρA ((r+l)² − r²)/2 + M_L (r+l)) shrinks by a share between 0 and 3 (sag/l)²."""
    n, l = fm.n, 1.0
    x = np.r_[l, 0.01, -0.002, 0.1, 0.0, 0.0, 0.4, 0.3]  # a state (l, ξ, U, ξ̇, θ, ω)
    x_sym = ca.MX.sym("x", fm.nx)
    tip = ca.Function("tip", [x_sym], [fm.tip_at(x_sym, fm.table.expression(x_sym[0]))])
    psi1 = scene_basis(fm.scene).shapes(1.0, l)[:, 0]
    assert float(tip(x)) == pytest.approx(float(psi1 @ x[1 : n + 1]), rel=1e-12)
    b, r = fm.scene.beam, fm.scene.hub.r_h
    m = b.rho_A * b.l0 + b.M_L
    F, tau = fm.holding(fm.static_state(l, np.pi / 2))
    assert F == pytest.approx(m * b.g, rel=1e-12) and abs(tau) < 1e-12 * m * b.g * l
    assert holding_force(fm, fm.static_state(l, np.pi / 2)) == F  # optimize's F_ends = "static"
    level = fm.static_state(l, 0.0)
    sag = abs(float(tip(level)))
    F, tau = fm.holding(level)
    rigid = b.g * (b.rho_A * ((r + l) ** 2 - (r + l - b.l0) ** 2) / 2 + b.M_L * (r + l))
    outer = b.g * (b.rho_A * ((r + l) ** 2 - r**2) / 2 + b.M_L * (r + l))
    # measured: sag 0.0102 m, τ = -4.537299 N m against the rigid -4.537125: 4.1e-5 of the outer part's
    # moment (4.29 N m), bound 3 (sag/l)² = 3.1e-4
    assert 0 < (rigid - tau) / outer < 3 * (sag / l) ** 2, (tau, rigid, outer, sag)
    # the joint's force on the sagging level beam is the static energy's length derivative dΠ/dl,
    # Π(l) = V(l, ξ_s(l)) (∂V/∂ξ = 0 there), by central differences (error ~1e-10 of F at h = 1e-4 m)
    hub = np.r_[0.0, 0.0, 1.0, fm.par]

    def Pi(L):
        xi = fm.static_state(L)[1 : fm.n + 1]
        return float(fm.model["hub_energy"](xi, 0, np.zeros(fm.n), hub, fm.table(L))[0])

    assert F == pytest.approx((Pi(l + 1e-4) - Pi(l - 1e-4)) / 2e-4, rel=1e-6)


def test_linear_controls_effort_rates_and_ends(fm):
    """With two linear controls (F, τ) the effort is ∫(F/F_s)² + (τ/τ_s)² dt of the piecewise-linear
    lines (against a fine trapezoid rule: its error ≤ h²/12 max|(u²)''| T), the rate rows are F's
    only (ocp.F_rate_max limits the force), and F_ends fixes F's end values, not τ's."""
    N, T = fm.scene.ocp.intervals, fm.scene.ocp.T
    data, rows, deg = C.parametric_table(fm)
    shape = S.Shape(fm.model.key, rows, deg, N, "effort", "linear", 1e-6, 1e-9, 10_000, controls=2)
    F_s, tau_s = 5.0, 1.6
    tr = S.Transcription(fm, shape, weights=(1 / F_s**2, 1 / tau_s**2))
    tr.set_scale(np.ones(fm.nx), [F_s, tau_s])
    t = np.linspace(0, T, N + 1)
    Fn, taun = 3 * np.sin(t) - 1, np.cos(2 * t)
    X = np.zeros((fm.nx, N + 1))
    w = tr.pack(X, np.vstack([Fn, taun]))
    f = ca.Function("f", [tr.nlp["x"], tr.nlp["p"]], [tr.nlp["f"]])
    effort = float(f(w, tr.parameters(data, T)))
    fine = np.linspace(0, T, 200_001)
    u2 = (np.interp(fine, t, Fn) / F_s) ** 2 + (np.interp(fine, t, taun) / tau_s) ** 2
    assert effort == pytest.approx(np.trapezoid(u2, fine), rel=1e-9)  # trapezoid error ~1e-11 here
    assert tr.ng_rates == N  # F's rates only
    g = ca.Function("g", [tr.nlp["x"], tr.nlp["p"]], [tr.nlp["g"][tr.ng_defects + tr.ng_tips :]])
    np.testing.assert_allclose(np.ravel(g(w, tr.parameters(data, T))), np.diff(Fn) / (T / N), rtol=1e-12)
    x0, x1 = fm.static_state(1.0, 0.0), fm.static_state(1.2, 0.0)
    lbx, ubx, _, _ = tr.bounds(fm, x0, x1, {"F_max": F_s, "tau_max": tau_s}, ends=(0.0, 0.5))
    _, (lF, lt), _ = tr.layout(lbx)
    _, (uF, ut), _ = tr.layout(ubx)
    assert lF[0] == uF[0] == 0.0 and lF[-1] == uF[-1] == 0.5  # F's ends fixed
    assert np.all(lF[1:-1] == -F_s) and np.all(lt == -tau_s) and np.all(ut == tau_s)  # τ's free within its limit
    assert tr.ng_tips == N + 1  # |tip| ≤ tip_max at every node (the hub's tip in the turning frame)
