"""End to end through `axbeam run`: the files of SCENES.md, atomic output, failures."""
import json
from pathlib import Path

import numpy as np
import pytest

import axbeam
from axbeam.cli import main

SCENES = Path(axbeam.__file__).resolve().parent.parent / "scenes"
FREE = str(SCENES / "free-vibration.toml")
SHORT = ["--set", "time.t_end=0.05"]


def _run(tmp_path, *extra, name="out"):
    out = tmp_path / name
    return main(["run", FREE, "--out", str(out), "--quiet", *SHORT, *extra]), out


def test_run_writes_contract_files(tmp_path):
    code, out = _run(tmp_path, "--no-plots")
    assert code == 0
    assert sorted(p.name for p in out.iterdir()) == ["summary.json", "trajectory.csv"]
    header = (out / "trajectory.csv").read_text().splitlines()[0]
    n = 4
    expected = (["t", "l", "U", "F", "tip", "E", "W", "D"] + [f"xi_{i}" for i in range(1, n + 1)]
                + [f"xidot_{i}" for i in range(1, n + 1)] + [f"beta_{i}" for i in range(1, n + 1)])
    assert header == ",".join(expected)
    data = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    assert data.shape == (101, len(expected))
    assert data[0, 0] == 0.0 and data[-1, 0] == pytest.approx(0.05)
    np.testing.assert_allclose(data[:, 1], 2.0)                    # fixed length
    assert data[0, 8] == 0.01                                      # xi_1(0), full precision

    s = json.loads((out / "summary.json").read_text())
    for key in ("scene", "effects", "model", "stats", "wall_time_s", "energy_balance_error",
                "status", "message", "method"):
        assert key in s, key
    assert s["status"] == 0 and s["method"].startswith(("cvodes", "lsoda", "radau", "bdf", "dop853"))
    assert s["scene"]["time"]["t_end"] == 0.05                     # resolved, with the override
    assert s["scene"]["solver"]["max_steps"] > 0                   # defaults filled in
    assert s["effects"] == ["convection", "shape_rate", "tip_mass"]
    assert s["energy_balance_error"] < 1e-7
    E, W, D = data[:, 5], data[:, 6], data[:, 7]
    assert np.max(np.abs(E - E[0] - W + D)) / np.max(E) == pytest.approx(s["energy_balance_error"], rel=1e-6)


def test_plots_are_written(tmp_path):
    code, out = _run(tmp_path)
    assert code == 0
    for name in ("tip.png", "modes.png", "force.png", "energy.png", "beta.png"):
        png = out / name
        assert png.is_file() and png.stat().st_size > 1000, name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_override_exits_2_and_leaves_no_folder(tmp_path, capsys):
    code, out = _run(tmp_path, "--set", "modes.n=0")
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("axbeam: error:") and "modes.n" in err[0]
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_solver_failure_exits_nonzero_without_outputs(tmp_path, capfd):
    code, out = _run(tmp_path, "--set", "solver.max_steps=5")
    assert code == 1
    err = capfd.readouterr().err.strip().splitlines()
    ours = [line for line in err if line.startswith("axbeam:")]
    assert len(ours) == 1 and ours[0].startswith("axbeam: error:") and "fail" in ours[0]
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []                           # no temporary folder left either


def test_existing_folder_keeps_other_files(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    code, _ = _run(tmp_path, "--no-plots")
    assert code == 0
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "summary.json", "trajectory.csv"]
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_python_api(tmp_path):
    from axbeam.runtime.api import run
    r = run(FREE, set={"time.t_end": 0.02, "modes.n": 2}, out=tmp_path / "api", plots=False)
    assert r.success and r.xi.shape == (41, 2)
    assert (tmp_path / "api" / "trajectory.csv").is_file()
