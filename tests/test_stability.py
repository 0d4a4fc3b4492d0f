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


# ---------------------------------------------------------------- Floquet multipliers
from axbeam.runtime.simulate import Problem  # noqa: E402
from axbeam.runtime.stability import floquet  # noqa: E402

MATERIAL = ROOT / "scenes" / "paper-retraction-material.toml"
L_MEAN = 1.5


@pytest.fixture(scope="module")
def omega():
    basis = Problem(axbeam.load_scene(MATERIAL, [f"motion.l={L_MEAN}"])).basis
    return basis.roots(L_MEAN) ** 2 * np.sqrt(100.0 / 0.5) / L_MEAN**2


def test_floquet_at_fixed_length_is_the_free_vibration(omega):
    """U = 0: multipliers exp(±i omega_i P), all on the unit circle."""
    P = 0.37
    r = floquet(axbeam.load_scene(MATERIAL, [f"motion.l={L_MEAN}"]), P)
    assert np.max(np.abs(r["modulus"] - 1)) < 1e-6, r["modulus"]          # measured 8e-8
    angles = np.sort(np.abs(np.angle(r["multipliers"])))[::2]
    expected = np.sort(np.abs(np.angle(np.exp(1j * omega * P))))
    assert np.max(np.abs(angles - expected)) < 1e-8, (angles, expected)


@pytest.mark.parametrize("ratio,unstable", [(2.0, True), (3.0, False)])
def test_parametric_resonance(omega, ratio, unstable):
    """l = 1.5 + 0.05 sin(Omega t): Omega = 2 omega_1 pumps mode 1 (|mu| = 1.0987, measured),
    Omega = 3 omega_1 is not a resonance (all |mu| = 1). The monodromy stays symplectic: det = 1,
    and the multipliers pair as mu, 1/mu."""
    P = float(2 * np.pi / (ratio * omega[0]))
    r = floquet(axbeam.load_scene(MATERIAL, [f"motion.l={L_MEAN} + 0.05*sin(2*pi*t/{P!r})"]), P)
    assert abs(r["determinant"] - 1) < 1e-6, r["determinant"]
    assert abs(r["modulus"][0] * r["modulus"][-1] - 1) < 1e-6
    if unstable:
        assert r["modulus"][0] > 1.05, r["modulus"]
    else:
        assert np.max(np.abs(r["modulus"] - 1)) < 1e-6, r["modulus"]


def test_floquet_rejects_a_motion_that_is_not_periodic():
    with pytest.raises(axbeam.SceneError, match="not periodic"):
        floquet(axbeam.load_scene(MATERIAL), 1.0)


def test_floquet_command(capsys):
    import json

    from axbeam.cli import main
    P = 0.37
    assert main(["floquet", str(MATERIAL), "--period", str(P), "--set", f"motion.l={L_MEAN}", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["period"] == P and len(out["modulus"]) == 8
    assert max(abs(m - 1) for m in out["modulus"]) < 1e-6
    assert main(["floquet", str(MATERIAL), "--period", "1"]) == 2      # not periodic: one-line error
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not periodic" in err[0]
