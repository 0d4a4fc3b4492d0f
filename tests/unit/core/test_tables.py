"""Tabulated motion (issue 11): `motion.F_table` / `motion.l_table` against the same motion as an
expression, the table as data (no recompile for new values), and the validator's one-line errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import axbeam
from axbeam import tables
from axbeam.errors import SceneError
from axbeam.runtime.integrate.simulate import Problem

ROOT = Path(__file__).resolve().parents[3]
FORCE = ROOT / "scenes" / "force-deployment.toml"
RETRACT = ROOT / "scenes" / "paper-retraction.toml"
BASE = ["modes.n=2", "time.t_end=1", "time.dt_out=0.01"]


def write(path: Path, column: str, t, v) -> Path:
    np.savetxt(path, np.c_[t, v], delimiter=",", header=f"t,{column}", comments="", fmt="%.17g")
    return path


def rel_tip(a, b) -> float:
    return float(np.max(np.abs(a.tip - b.tip)) / np.max(np.abs(b.tip)))


@pytest.fixture(scope="module")
def force_reference():
    return axbeam.simulate(axbeam.load_scene(FORCE, BASE))  # F = 0.6 sin(pi t / 2)


@pytest.mark.parametrize("h, most", [(1e-3, 1e-6), (1e-4, 1e-8)])  # measured 2.4e-7, 2.5e-9: O(h²)
def test_linear_F_table_converges_to_the_expression(tmp_path, force_reference, h, most):
    t = np.linspace(0, 1, int(round(1 / h)) + 1)
    csv = write(tmp_path / "F.csv", "F", t, 0.6 * np.sin(np.pi * t / 2))
    res = axbeam.simulate(axbeam.load_scene(FORCE, BASE + [f"motion.F_table={csv}"]))
    assert res.success and res.scene.motion.F.kind == "linear"
    err = rel_tip(res, force_reference)
    print(f"h = {h}: tip error {err:.2e} of max|tip|")
    assert err < most, err
    assert err > most / 100, err  # not the expression by accident: interpolation error is there


def test_zoh_F_table_is_the_piecewise_constant_expression(tmp_path):
    expr = axbeam.simulate(
        axbeam.load_scene(FORCE, BASE + ["motion.F=where(t < 0.5, 0.6, where(t < 0.75, -0.2, 0.1))"])
    )
    csv = write(tmp_path / "F.csv", "F", [0, 0.5, 0.75, 1], [0.6, -0.2, 0.1, 0.1])
    scene = axbeam.load_scene(FORCE, BASE + [f"motion.F_table={csv}", "motion.F_interp=zoh"])
    res = axbeam.simulate(scene)
    assert res.success
    assert rel_tip(res, expr) < 1e-12  # measured 0: the same F at every t
    assert np.array_equal(res.F, expr.F)
    # new values of the same size: the same glue (its name is a digest of the graph), no compile
    write(csv, "F", [0, 0.5, 0.75, 1], [0.5, -0.1, 0.2, 0.0])
    other = Problem(axbeam.load_scene(FORCE, BASE + [f"motion.F_table={csv}", "motion.F_interp=zoh"]))
    first = Problem(scene)
    assert other._glue(first.ops["padded_degree"])[0] == first._glue(first.ops["padded_degree"])[0]
    assert other.library == first.library
    assert not np.array_equal(other.params, first.params)


def test_l_table_spline_against_the_expression(tmp_path):
    """The cubic spline through l(t) samples: U, dU/dt and so F and the tip converge to the expression's."""
    base = ["modes.n=3", "time.t_end=2", "time.dt_out=0.01"]
    l = "2.5 - 0.5*t + 0.1*sin(3*t)"
    expr = axbeam.simulate(axbeam.load_scene(RETRACT, base + [f"motion.l={l}"]))
    t = np.linspace(0, 2, 2001)
    csv = write(tmp_path / "l.csv", "l", t, 2.5 - 0.5 * t + 0.1 * np.sin(3 * t))
    res = axbeam.simulate(axbeam.load_scene(RETRACT, base + [f"motion.l_table={csv}"]))
    assert res.success
    assert rel_tip(res, expr) < 3e-9, rel_tip(res, expr)  # measured 3.3e-10
    assert np.max(np.abs(res.F - expr.F)) < 3e-5 * np.max(np.abs(expr.F))  # measured 2.6e-6 N of ~0.3 N
    assert np.allclose(res.U, -0.5 + 0.3 * np.cos(3 * res.t), rtol=0, atol=1e-7)


def test_relative_path_from_the_scene_folder_and_round_trip(tmp_path):
    (tmp_path / "tables").mkdir()
    write(tmp_path / "tables" / "F.csv", "F", [0, 2], [0.1, 0.1])
    text = FORCE.read_text().replace('F      = "0.6*sin(pi*t/2)"', 'F_table = "tables/F.csv"\nF_interp = "zoh"')
    (tmp_path / "s.toml").write_text(text)
    scene = axbeam.load_scene(tmp_path / "s.toml", ["time.t_end=1"])
    assert scene.motion.F(0.3) == 0.1
    again = axbeam.scene_from_dict(scene.to_dict())
    assert again.motion.F == scene.motion.F and again.to_dict()["motion"]["F_interp"] == "zoh"


@pytest.mark.parametrize(
    "rows, needle",
    [
        ("t,G\n0,1\n1,1\n", "header line 't,F'"),
        ("t,F\n0,1\n", "at least 2 rows"),
        ("t,F\n0,1\n1,nan\n", "row 2 is not finite"),
        ("t,F\n0,1\n0,2\n1,2\n", "increase strictly"),
        ("t,F\n0,1\n0.5,2\n", "must cover [0, t_end]"),
        ("t,F\n0.1,1\n1,2\n", "must cover [0, t_end]"),
        ("t,F\n0,1\n1,x\n", "two numbers per row"),
        ("t,F\n0,1,2\n1,2,3\n", "at least 2 rows of two numbers"),
    ],
)
def test_bad_tables(tmp_path, rows, needle):
    (tmp_path / "F.csv").write_text(rows)
    with pytest.raises(SceneError, match="motion.F_table") as exc:
        axbeam.load_scene(FORCE, BASE + [f"motion.F_table={tmp_path / 'F.csv'}"])
    assert needle in str(exc.value) and "\n" not in str(exc.value), str(exc.value)


def test_table_limits_and_rules(tmp_path, monkeypatch):
    with pytest.raises(SceneError, match="file not found"):
        axbeam.load_scene(FORCE, BASE + [f"motion.F_table={tmp_path / 'missing.csv'}"])
    write(tmp_path / "F.csv", "F", [0, 1], [1, 1])
    monkeypatch.setattr(tables, "MAX_TABLE_BYTES", 10)
    with pytest.raises(SceneError, match="larger than 10 bytes"):
        axbeam.load_scene(FORCE, BASE + [f"motion.F_table={tmp_path / 'F.csv'}"])
    monkeypatch.undo()
    with pytest.raises(SceneError, match="F_interp` must be one of linear | zoh"):
        axbeam.load_scene(FORCE, BASE + [f"motion.F_table={tmp_path / 'F.csv'}", "motion.F_interp=cubic"])
    with pytest.raises(SceneError, match="applies to `motion.F_table` only"):
        axbeam.load_scene(FORCE, BASE + ["motion.F_interp=zoh"])
    with pytest.raises(SceneError, match="both given"):
        axbeam.load_scene(FORCE, BASE + [f"motion.F_table={tmp_path / 'F.csv'}", "motion.F=1"])
    with pytest.raises(SceneError, match="does not apply"):
        axbeam.load_scene(RETRACT, [f"motion.F_table={tmp_path / 'F.csv'}"])
    write(tmp_path / "l.csv", "l", np.linspace(0, 4, 5), [2.5, 2, 1.5, 4, 0.5])
    with pytest.raises(SceneError, match="motion.l_table.*must stay in"):
        axbeam.load_scene(RETRACT, [f"motion.l_table={tmp_path / 'l.csv'}"])


HUB = ["hub.motion=torque", "hub.J_h=0.3"]  # a torque-driven hub on the force-driven beam


def test_hub_torque_table_rules_and_round_trip(tmp_path):
    """hub.torque_table (issue 25) follows motion.F_table's rules: one of the pair, its interpolation
    only with it, only for a torque-driven hub; a wide t,F,tau table serves both; to_dict round-trips."""
    t = np.array([0.0, 0.5, 1.0])
    csv = tmp_path / "control.csv"
    np.savetxt(csv, np.c_[t, [0.1, 0.2, 0.3], [1.0, -1.0, 2.0]], delimiter=",", header="t,F,tau", comments="")
    both = BASE + HUB + [f"motion.F_table={csv}", f"hub.torque_table={csv}"]
    scene = axbeam.load_scene(FORCE, both)
    assert scene.motion.F(0.25) == pytest.approx(0.15) and scene.hub.torque(0.25) == pytest.approx(0.0)
    zoh = axbeam.load_scene(FORCE, both + ["hub.torque_interp=zoh"])
    assert zoh.hub.torque(0.75) == -1.0 and zoh.motion.F(0.75) == pytest.approx(0.25)  # F stays linear
    again = axbeam.scene_from_dict(zoh.to_dict())
    assert again.hub.torque == zoh.hub.torque and again.to_dict()["hub"]["torque_interp"] == "zoh"
    for sets, needle in [
        ([f"hub.torque_table={csv}", "hub.torque=1"], "both given"),
        (["hub.torque=1", "hub.torque_interp=zoh"], "applies to `hub.torque_table` only"),
        ([f"hub.torque_table={csv}", "hub.torque_interp=cubic"], "torque_interp` must be one of linear | zoh"),
        ([f"hub.torque_table={tmp_path / 'missing.csv'}"], "file not found"),
    ]:
        with pytest.raises(SceneError, match="hub.torque") as exc:
            axbeam.load_scene(FORCE, BASE + HUB + sets)
        assert needle in str(exc.value) and "\n" not in str(exc.value), str(exc.value)
    with pytest.raises(SceneError, match="hub.torque_table` does not apply"):
        axbeam.load_scene(FORCE, BASE + ["hub.motion=prescribed", "hub.theta=t", f"hub.torque_table={csv}"])


@pytest.mark.parametrize(
    "rows, needle",
    [
        ("t,F,F\n0,1,1\n1,1,1\n", "header line 't,F'"),  # named twice: which one is meant
        ("F,t\n0,1\n1,1\n", "header line 't,F'"),  # t first
        ("t,F,tau\n0,1\n1,1\n", "at least 2 rows of 3 numbers"),
        ("t,tau,F\n0,1,x\n1,1,1\n", "3 numbers per row"),
    ],
)
def test_wide_tables_are_read_for_their_column_or_refused(tmp_path, rows, needle):
    (tmp_path / "F.csv").write_text(rows)
    with pytest.raises(SceneError, match="motion.F_table") as exc:
        axbeam.load_scene(FORCE, BASE + [f"motion.F_table={tmp_path / 'F.csv'}"])
    assert needle in str(exc.value) and "\n" not in str(exc.value), str(exc.value)
    (tmp_path / "G.csv").write_text("t,tau,F\n0,nan,1\n1,nan,3\n")  # only F's column is read (and checked)
    assert axbeam.load_scene(FORCE, BASE + [f"motion.F_table={tmp_path / 'G.csv'}"]).motion.F(0.5) == 2.0
