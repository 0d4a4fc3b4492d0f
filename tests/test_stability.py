"""Hard cases stay numerically stable: avoided crossings, axial reversal, short beams, higher n."""
from pathlib import Path

import numpy as np
import pytest

import axbeam

ROOT = Path(__file__).resolve().parent.parent


def run(scene_file, *overrides, method="cvodes-adams"):
    scene = axbeam.load_scene(ROOT / "scenes" / scene_file, list(overrides))
    res = axbeam.simulate(scene, method=method)
    assert res.success, res.message
    return res


def test_avoided_crossing_with_tip_inertia_is_smooth_and_conserves_energy():
    """J_L = 0.002: mode 4's tip value passes through zero at l ~ 1.50 (MODEL.md); the run crosses it."""
    res = run("gravity-damping-inertia.toml", "motion.l=1.3 + 0.1*t", "time.t_end=4", "beam.g=0", "beam.kv=0",
              "effects.gravity=false", "effects.damping=false", "initial.xi=[0.01, 0.0, 0.0, 0.002]",
              "solver.rtol=1e-12", "solver.atol=1e-14")
    assert res.l.min() < 1.50 < res.l.max()
    # measured 1.6e-9 (rtol 1e-12); at rtol 1e-10 it is 2.9e-7: integration error, the table is exact to 2e-13
    assert res.energy_error < 1e-8, res.energy_error
    # the field stays continuous: no jump in the tip deflection between output samples
    jump = np.max(np.abs(np.diff(res.tip)))
    typical = np.max(np.abs(res.tip)) * 2 * np.pi * res.t[1] * 200   # |d tip/dt| dt bound at 200 Hz
    assert jump < typical, (jump, typical)


def test_axial_reversal_through_zero_speed():
    """l = 1.5 + 0.5 sin(pi t): U changes sign four times; the balance holds across every reversal."""
    res = run("paper-retraction-material.toml", "motion.l=1.5 + 0.5*sin(pi*t)", "time.t_end=4",
              "time.dt_out=0.002", "solver.rtol=1e-10")
    assert np.sum(np.diff(np.sign(res.U)) != 0) >= 4
    assert res.energy_error < 1e-8, res.energy_error
    assert np.all(np.isfinite(res.F))


def test_short_beam_large_tip_mass_ratio():
    """l down to 0.15 m: M = M_L/(rho_A l) = 1.67 and the highest mode near 40 kHz."""
    res = run("paper-retraction.toml", "motion.l=0.6 - 0.45*t", "time.t_end=1", "solver.rtol=1e-9")
    assert res.l.min() == pytest.approx(0.15)
    assert res.energy_error < 1e-7, res.energy_error


def test_more_modes_stay_stable():
    """n = 8 clamped-mass (beta_8 ~ 23) on the paper retraction: balance and agreement with n = 4 on mode 1."""
    r8 = run("paper-retraction.toml", "modes.n=8", "time.t_end=1", "solver.rtol=1e-9")
    r4 = run("paper-retraction.toml", "time.t_end=1", "solver.rtol=1e-9")
    assert r8.energy_error < 1e-7, r8.energy_error
    diff = np.max(np.abs(r8.tip - r4.tip)) / np.max(np.abs(r4.tip))
    assert diff < 1e-3, diff
