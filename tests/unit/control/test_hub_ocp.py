"""`axbeam optimize` with a torque-driven hub (runtime/control/optimize.py `_optimize_hub`, issue 25 item 3).

A rest-to-rest slew of 0.6 rad (34°) while the link extends 1.0 → 1.2 m in 2 s, decision F(t) and
τ(t) by CVODES shooting; the optimum re-simulated by `axbeam.simulate` must end at rest at (l_end,
θ_end), keep |F| ≤ F_max, |τ| ≤ tau_max, and balance its energy by an independent route: with F and
τ piecewise constant, ∫F U dt + ∫τ ω dt = Σ F_k (l(t_k+1) − l(t_k)) + τ_k (θ(t_k+1) − θ(t_k))
exactly, against E(T) − E(0) from the model's energy (no damping: no D).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import axbeam
from axbeam.errors import SceneError
from axbeam.runtime.control import optimize as O

# the paper's soft link (rho_A = 0.5 kg/m, EI = 100 N m², l0 = 3 m, 0.125 kg payload) on a light hub
SCENE = """name = "hub-slew-deploy"
[beam]
rho_A = 0.5
EI = 100.0
l0 = 3.0
M_L = 0.125
[modes]
basis = "clamped-mass"
n = 1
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
[solver]
rtol = 1e-6
atol = 1e-9
[time]
t_end = 2.0
dt_out = 0.01
[ocp]
l_end = 1.2
theta_end = 0.6
T = 2.0
intervals = 8
F_max = 5.0
tau_max = 1.6
"""


def _scene(tmp_path, *sets):
    (tmp_path / "s.toml").write_text(SCENE)
    return axbeam.load_scene(tmp_path / "s.toml", list(sets))


def test_hub_slew_and_deploy_ends_at_rest_within_limits_and_balances_energy(tmp_path):
    """Rest at T: the transcription (CVODES per interval at rtol 1e-6) and the re-simulation (CVODES
    over the move at rtol 1e-6) each hold their local error to rtol; over the move's ~10 cycles of
    mode 1 (4.5 Hz at 1 m) the global error of an oscillating state grows to ~100 rtol of its
    range, so the bound is 5e-4 of each quantity's range (Δl, Δθ, peak U, peak ω); measured ≤ 1.1e-4.
    The energy balance's sides differ by the re-simulation's integration error (it crosses the 16
    jumps of F and τ without stopping): measured 1.6e-5, 1.8e-7, 4.5e-9 J at rtol 1e-6, 1e-8, 1e-10,
    i.e. 46-130 rtol of the work's size Σ|F_k Δl_k| + |τ_k Δθ_k| (0.35 J); bound 300 rtol."""
    scene = _scene(tmp_path)
    info = O.optimize(scene, out=tmp_path / "out", plots=False)
    o = scene.ocp
    assert info["status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    trajectory = np.genfromtxt(tmp_path / "out" / "trajectory.csv", delimiter=",", names=True)
    control = np.genfromtxt(tmp_path / "out" / "control.csv", delimiter=",", names=True)
    t, l, U, th, om, E = (trajectory[k] for k in ("t", "l", "U", "theta", "omega", "E"))
    rel = 5e-4
    assert abs(l[-1] - o.l_end) <= rel * abs(o.l_end - 1.0)
    assert abs(th[-1] - o.theta_end) <= rel * abs(o.theta_end)
    assert abs(U[-1]) <= rel * np.abs(U).max()
    assert abs(om[-1]) <= rel * np.abs(om).max()
    # the limits, on the controls and on what the re-simulation applied
    assert np.abs(control["F"]).max() <= o.F_max * (1 + 1e-12)
    assert np.abs(control["tau"]).max() <= o.tau_max * (1 + 1e-12)
    assert np.abs(trajectory["F"]).max() <= o.F_max * (1 + 1e-12)
    assert np.abs(trajectory["tau"]).max() <= o.tau_max * (1 + 1e-12)
    # the energy balance by the piecewise-constant controls' exact work
    at = lambda y, tk: np.interp(tk, t, y)  # noqa: E731  (the control times are output times)
    tk = control["t"]
    assert np.allclose(at(t, tk), tk, atol=1e-12)  # t_k on the output grid, so interp is exact there
    dl, dth = np.diff(at(l, tk)), np.diff(at(th, tk))
    Fk, tauk = control["F"][:-1], control["tau"][:-1]
    work = float(np.sum(Fk * dl + tauk * dth))
    size = float(np.sum(np.abs(Fk * dl) + np.abs(tauk * dth)))
    gap = abs(E[-1] - E[0] - work)
    print(f"energy: E(T) - E(0) = {E[-1] - E[0]:.6e} J, work {work:.6e} J, gap {gap:.2e} (size {size:.3e})")
    assert gap <= 300 * scene.solver.rtol * size
    assert abs(info["energy_balance_error"]) <= 1e-5
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["theta_end"] == o.theta_end and "F_s = 5.0 N" in summary["effort_definition"]


@pytest.mark.parametrize(
    "sets,message",
    [
        (["ocp.objective=time"], "`ocp.objective` with a torque-driven hub"),
        (["ocp.transcription=collocation"], "`ocp.transcription` with a torque-driven hub"),
        (["hub.omega_init=0.1"], "`hub.omega_init` with a torque-driven hub"),
        (["ocp.theta_end=0", "ocp.l_end=1.0"], "nothing to move"),
    ],
)
def test_hub_refusals_are_one_line(tmp_path, sets, message):
    with pytest.raises(SceneError, match=message.replace("(", "\\(")) as e:
        O.optimize(_scene(tmp_path, *sets), out=tmp_path / "never")
    assert "\n" not in str(e.value)
    assert not (tmp_path / "never").exists()


def test_hub_keys_need_a_torque_hub(tmp_path):
    no_hub = SCENE.split("[hub]")[0] + "[motion]" + SCENE.split("[motion]")[1]
    (tmp_path / "s.toml").write_text(no_hub)
    with pytest.raises(SceneError, match="`ocp.theta_end` needs a torque-driven hub"):
        axbeam.load_scene(tmp_path / "s.toml")
    prescribed = SCENE.replace('motion = "torque"\ntorque = "0"', 'motion = "prescribed"\ntheta = "0"')
    prescribed = prescribed.replace("theta_end = 0.6\n", "").replace("tau_max = 1.6\n", "")
    (tmp_path / "p.toml").write_text(prescribed)
    with pytest.raises(SceneError, match="supports a rotating hub only torque-driven"):
        O.optimize(axbeam.load_scene(tmp_path / "p.toml"))
