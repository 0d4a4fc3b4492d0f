"""`axbeam mpc`: the [ocp] problem re-solved in a closed loop on a plant (runtime/control/mpc.py)."""

import json

import numpy as np
import pytest

import axbeam
from axbeam.cli import main
from axbeam.runtime.control.mpc import mpc, plant_scene

SCENE = """name = "mpc-small"
[beam]
rho_A = 0.5
EI = 100.0
l0 = 3.0
M_L = 0.125
g = 9.81
[modes]
basis = "clamped-mass"
n = 2
[motion]
axial = "force"
F = "0"
l_init = 1.0
[solver]
rtol = 1e-10
atol = 1e-12
[time]
t_end = 2.0
dt_out = 0.01
[ocp]
l_end = 1.5
T = 2.0
intervals = 20
elements = 2
transcription = "collocation"
F_ends = "zero"
[mpc]
steps = 10
"""


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    path = tmp_path_factory.mktemp("mpc") / "s.toml"
    path.write_text(SCENE)
    return axbeam.load_scene(path)


def test_an_exact_plant_is_brought_to_rest_like_the_open_loop_optimum(scene):
    """Plant = the controller's model (no extra modes, no errors): every re-solve starts on the last
    plan, so the closed loop is the open-loop optimum re-run by axbeam.simulate (rtol 1e-10): at
    rest at l_end (measured 4e-9 m, 4e-9 m/s, residual 1e-17 J; bounds: the re-run's error
    well above the scene's rtol), and the loop's own CVODES agrees with simulate (4e-9 m)."""
    exact = scene.replace(**{"mpc.EI_error": 0.0, "mpc.M_L_error": 0.0, "mpc.plant_extra_modes": 0})
    info = mpc(exact, plots=False)
    assert abs(info["l_T_minus_l_end"]) < 1e-6 and abs(info["U_T"]) < 1e-6, info
    assert info["residual_vibration_energy_J"] < 1e-12, info
    assert abs(info["loop_l_T_minus_l_end"] - info["l_T_minus_l_end"]) < 1e-7
    assert info["energy_balance_error"] < 1e-8
    assert info["solve_time_s"]["max"] >= info["solve_time_s"]["mean"] > 0


def test_feedback_brings_a_perturbed_plant_closer_to_rest_than_the_open_loop(scene, tmp_path):
    """The default plant (n + 4 modes, EI +5 %, M_L +10 %): one solve applied open loop (mpc.steps
    = 1) against ten re-solves from the measured vibration (mpc.measure = "vibration"). Measured:
    l(T) − l_end 3.0e-3 → 5.8e-5 m, residual vibration 2.2e-6 → 7.3e-9 J (bounds: 5x and 10x
    better); U(T) 1.4e-4 → 5.1e-4 m/s (not better: the last plan, 0.2 s, runs open loop on a
    heavier plant; bound 2e-3). Reading the whole deflection instead ("deflection") makes the
    controller bring the plant to the model's sag, 5 % off the plant's: the plant is left vibrating
    by that error (measured 3.6e-5 J, ½ k δ² of a 2 mm tip offset; bound: 100x the calibrated run)."""
    assert plant_scene(scene).modes.n == 6 and plant_scene(scene).beam.EI == pytest.approx(105.0)
    open_loop = mpc(scene.replace(**{"mpc.steps": 1}), plots=False)
    out = tmp_path / "out"
    closed = mpc(scene, out=out)
    absolute = mpc(scene.replace(**{"mpc.measure": "deflection"}), plots=False)
    keys = ("l_T_minus_l_end", "U_T", "residual_vibration_energy_J")
    print({k: (open_loop[k], closed[k], absolute[k]) for k in keys})
    assert abs(closed["l_T_minus_l_end"]) < abs(open_loop["l_T_minus_l_end"]) / 5
    assert closed["residual_vibration_energy_J"] < open_loop["residual_vibration_energy_J"] / 10
    assert abs(closed["U_T"]) < 2e-3
    assert absolute["residual_vibration_energy_J"] > 100 * closed["residual_vibration_energy_J"]
    assert {p.name for p in out.iterdir()} == {"trajectory.csv", "summary.json", "mpc.png"}
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["solve_time_s"]) >= {"mean", "max"} and len(summary["solves"]) == 10
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    data = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    assert header[:4] == ["t", "l", "U", "F"] and abs(data[-1, 0] - 2.0) < 1e-12


def test_cli_refuses_a_users_file_and_a_scene_without_ocp(tmp_path, capsys, user):
    (tmp_path / "s.toml").write_text(SCENE)
    (user / "out" / "summary.json").write_text("{}")
    assert main(["mpc", str(tmp_path / "s.toml"), "--out", str(user / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "summary.json" in err[0], err
    assert (user / "out" / "summary.json").read_text() == "{}"
    (tmp_path / "n.toml").write_text(SCENE.split("[ocp]")[0])
    assert main(["mpc", str(tmp_path / "n.toml"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no [ocp] table" in err[0], err
    assert not (tmp_path / "o").exists()
