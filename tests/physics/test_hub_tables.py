"""Tables with a rotating hub (issue 25): `motion.F_table`, `motion.l_table` and `hub.torque_table`
against the same drives as expressions, within the interpolation's error, and the energy balance
E − E(0) = ∫F U + ∫τ θ̇ − ∫2𝒟 of a table-driven hub run."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import axbeam

ROOT = Path(__file__).resolve().parents[2]
# the model of test_hub.py's energy-balance runs (n = 3, every effect): built once for both files
SETS = ["modes.n=3", "beam.J_L=0.002", "beam.g=9.81", "beam.kv=0.0005", "effects.axial_stress=true"]
TIGHT = ["solver.rtol=1e-10", "solver.atol=1e-12", "time.dt_out=0.005"]
# a torque-driven hub turning a force-driven beam (test_hub.py's "torque-hub-force-l")
SPIN = [*SETS, *TIGHT, "time.t_end=0.4", "hub.motion=torque", "hub.J_h=0.3", "hub.omega_init=0.5"]
J_H, T_SPIN = 0.3, 0.4
TAU, TAU_2 = "2*sin(4*t)", 32.0  # τ(t) and max |τ''|
F, F_2 = "0.6*sin(pi*t/2)", 0.6 * (np.pi / 2) ** 2  # force-deployment.toml's F and max |F''|
MASS = 0.5 * 3.0 + 0.125  # the axial mass ρA l0 + M_L (the inside piece moves too) [kg]


def write(path: Path, header: str, *columns) -> Path:
    np.savetxt(path, np.column_stack(columns), delimiter=",", header=header, comments="", fmt="%.17g")
    return path


def spin(*sets):
    return axbeam.simulate(axbeam.load_scene(ROOT / "scenes" / "force-deployment.toml", [*SPIN, *sets]))


@pytest.fixture(scope="module")
def spin_reference():
    return spin(f"hub.torque={TAU}")


def test_linear_torque_and_force_tables_give_the_expressions_run(tmp_path, spin_reference):
    """F and τ sampled every h = 1 ms, read linearly: each differs from its expression by at most
    ε = h²/8 max|f''| (the chord's error). The rigid hub's response to a torque error ≤ ε_τ is
    |δθ| ≤ ε_τ t²/(2 J_h), |δθ̇| ≤ ε_τ t/J_h (J_h alone: the beam's inertia only lowers it); the
    rigid slide's to ε_F, |δl| ≤ ε_F t²/(2m) plus the centripetal pull of δθ̇, ≤ 2 m (r + l) Ω δθ̇."""
    a = spin_reference
    h = 1e-3
    t = np.linspace(0, T_SPIN, int(round(T_SPIN / h)) + 1)
    csv = write(tmp_path / "drive.csv", "t,F,tau", t, 0.6 * np.sin(np.pi * t / 2), 2 * np.sin(4 * t))  # one wide table
    b = spin(f"motion.F_table={csv}", f"hub.torque_table={csv}")
    assert a.success and b.success, (a.message, b.message)
    e_tau, e_F = h * h / 8 * TAU_2, h * h / 8 * F_2
    d_theta, d_omega = e_tau * T_SPIN**2 / (2 * J_H), e_tau * T_SPIN / J_H
    Om, l = np.max(np.abs(a.omega)), np.max(a.l)
    d_l = (e_F + 2 * MASS * l * Om * d_omega) * T_SPIN**2 / (2 * MASS)
    # measured: θ 5.2e-8 rad (bound 1.1e-6), θ̇ 3.5e-7 rad/s (5.3e-6), l 1.3e-9 m (bound 4.5e-7)
    assert np.max(np.abs(b.theta - a.theta)) < d_theta
    assert np.max(np.abs(b.omega - a.omega)) < d_omega
    assert np.max(np.abs(b.l - a.l)) < d_l
    np.testing.assert_allclose(b.tau, 2 * np.sin(4 * b.t), rtol=0, atol=e_tau)  # the output is the table's τ
    # the table-driven run's own energy balance (∫τ θ̇ included): measured 3.3e-10 at rtol 1e-10
    assert b.energy_error < 3e-9, b.energy_error
    assert abs(np.trapezoid(b.tau * b.omega, b.t)) > 0.01 * np.max(np.abs(b.E))  # the torque does work


def test_a_length_table_on_a_slewing_hub_gives_the_expressions_run(tmp_path):
    """rp-arm-slew as shipped (test_runtime runs it), its l(t) (cycloidal on [0, 2] s, max
    |l''''| = 0.3 π³) as a cubic spline every h = 20 ms: l, U and dU/dt differ from the expression's
    by at most (5/384, 1/24, 3/8) h^(4, 3, 2) max|l''''| (Hall & Meyer's constants), so the joint force
    by at most the axial mass times the last, and the tip's forced response by that share of its range."""
    scene, sets = ROOT / "scenes" / "rp-arm-slew.toml", ["time.t_end=2"]
    a = axbeam.simulate(axbeam.load_scene(scene, sets))
    h, l4 = 0.02, 0.3 * np.pi**3
    t = np.linspace(0, 2, 101)
    csv = write(tmp_path / "l.csv", "t,l", t, 0.6 + 0.6 * (t / 2 - np.sin(np.pi * t) / (2 * np.pi)))
    b = axbeam.simulate(axbeam.load_scene(scene, [*sets, f"motion.l_table={csv}"]))
    assert a.success and b.success, (a.message, b.message)
    d_Udot = 3 / 8 * h**2 * l4
    # measured: l 3.9e-9 m (bound 1.9e-8), U 8.1e-7 m/s (3.1e-6), F 5.0e-4 N (2.3e-3), tip 5.8e-11 m (7.6e-6)
    assert np.max(np.abs(b.l - a.l)) < 5 / 384 * h**4 * l4
    assert np.max(np.abs(b.U - a.U)) < 1 / 24 * h**3 * l4
    assert np.max(np.abs(b.F - a.F)) < MASS * d_Udot
    assert np.max(np.abs(b.tip - a.tip)) < d_Udot / (0.3 * np.pi) * np.ptp(a.tip)  # max |dU/dt| = 0.3 π
    np.testing.assert_array_equal(b.theta, a.theta)
    # measured 6.5e-9 at the shipped rtol 1e-10 (3.5e-10 at 1e-12: integration error where the spline's
    # dU/dt kinks at each knot, not a modelling one; the expression's run 5.8e-13)
    assert b.energy_error < 1e-7, b.energy_error


def test_tip_static_with_a_hub_is_the_static_start_while_sliding_and_spinning():
    """tip_static and initial.static are one definition (at rest relative to the hub at l, θ, θ̇ and
    U): from the static start of a beam sliding out at 0.3 m/s on a hub spinning at 0.5 rad/s,
    tip_static(0) is tip(0) to rounding (the solve's: 1e-12 of the tip), and it differs from the
    sag with the length held by the Coriolis load 2ρA θ̇ U (U = 0 before: the two disagreed)."""
    from axbeam.runtime.system.hub import static_tip

    r = spin(f"hub.torque={TAU}", f"motion.F={F}", "initial.static=true", "initial.xi=[0]", "motion.U_init=0.3")
    assert r.success, r.message
    assert abs(r.tip_static[0] - r.tip[0]) < 1e-12 * abs(r.tip[0])
    held = static_tip(r.problem, r.l[:1], r.theta[:1], r.omega[:1])[0]  # U = 0: the length held
    # the Coriolis share ~ 2 θ̇ U / g of gravity's sag across (0.03 here): measured 2.3 %
    assert abs(r.tip[0] - held) > 0.005 * abs(r.tip[0]), (r.tip[0], held)
