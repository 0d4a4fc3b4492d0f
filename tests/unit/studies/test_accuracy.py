"""initial.xi_basis (the mass-matrix projection) and `axbeam accuracy` on a short retraction."""

import json

import numpy as np
import pytest

from axbeam.modes import make_basis
from axbeam.runtime.system.projection import projection_matrix
from axbeam.scene import load_scene

SCENE = "scenes/paper-retraction-material.toml"  # clamped-mass tip mass M_L = 0.125 kg
L = 2.5


def test_clamped_mass_to_clamped_mass_is_the_identity():
    scene = load_scene(SCENE, ["initial.xi_basis=clamped-mass"])
    run = make_basis("clamped-mass", 8, rho_A=0.5, M_L=0.125)
    assert np.abs(projection_matrix(scene, run, L, 8) - np.eye(8)).max() < 1e-12
    assert np.abs(projection_matrix(scene, run, L, 3) - np.eye(8)[:, :3]).max() < 1e-12


def test_projection_onto_hermite_fe_converges_like_h4():
    scene = load_scene(SCENE, ["initial.xi_basis=clamped-mass", "modes.basis=hermite-fe"])
    src = make_basis("clamped-mass", 2, rho_A=0.5, M_L=0.125)
    eta = np.linspace(0, 1, 200)
    w = src.shapes(eta, L)[1]  # mode 2
    errors = []
    for N in (4, 8, 16, 32):
        fe = make_basis("hermite-fe", 2 * N, rho_A=0.5, M_L=0.125)
        a = projection_matrix(scene, fe, L, 2)[:, 1]
        errors.append(np.sqrt(np.mean((a @ fe.shapes(eta, L) - w) ** 2) / np.mean(w**2)))
    k = np.polyfit(np.log([1 / 4, 1 / 8, 1 / 16, 1 / 32]), np.log(errors), 1)[0]
    assert 3.7 < k < 4.3, (k, errors)  # cubic elements: L2 error ~ h^4
    assert errors[-1] < 1e-6


def test_xi_basis_is_validated():
    from axbeam.errors import SceneError

    with pytest.raises(SceneError, match="initial.xi_basis"):
        load_scene(SCENE, ["initial.xi_basis=frozen"])
    assert load_scene(SCENE, ["initial.xi_basis=clamped-mass"]).initial.xi_basis is None  # its own basis


def test_accuracy_run(tmp_path, capsys):
    from axbeam.cli import main

    out = tmp_path / "acc"
    args = [
        SCENE,
        "--out",
        str(out),
        "--set",
        "time.t_end=0.3",
        "--set",
        "time.dt_out=0.003",
        "--grid",
        "clamped-mass=1-5",
        "--grid",
        "hermite-fe=2,4,8",
        "--budget",
        "600",
    ]
    assert main(["accuracy", *args]) == 0
    assert {p.name for p in out.iterdir()} == {"accuracy.csv", "accuracy.json", "accuracy.md", "accuracy.png"}
    report = json.loads((out / "accuracy.json").read_text())
    cm = [r["tip_error"] for r in report["runs"][1:] if r["family"] == "clamped-mass"]
    assert all(b < a for a, b in zip(cm, cm[1:])), cm  # errors fall with n
    assert cm[-1] < 1e-5
    ref = report["reference"]
    assert ref["route"] == "hermite-fe" and ref["route_tip_difference"] < 1e-3
    assert 0 < ref["tip_error_estimate"] < 1e-5
    assert "reference's tip error estimate" in capsys.readouterr().out
    # hermite-fe converges in the tip of a moving beam at its h^4 rate (measured 3.95 and 4.29: the
    # last against a reference, clamped-mass n = 5, whose own error starts to show)
    fe = [r["tip_error"] for r in report["runs"] if r["family"] == "hermite-fe"]
    rates = np.log2(np.array(fe[:-1]) / fe[1:])
    assert len(fe) == 3 and all(3.5 < k < 4.7 for k in rates), (fe, rates)
    # a row's settings reproduce its error with `axbeam run SCENE --set ...` (here: the API)
    import axbeam

    tip_of = lambda settings: axbeam.simulate(load_scene(SCENE, settings.split())).tip
    ref_tip = tip_of(report["runs"][0]["settings"])
    for row in (report["runs"][2], report["runs"][-1]):
        tip = tip_of(row["settings"])
        assert abs(np.abs(tip - ref_tip).max() / np.abs(ref_tip).max() - row["tip_error"]) < 1e-12


def test_accuracy_bad_input_writes_nothing(tmp_path, capsys):
    from axbeam.cli import main

    out = tmp_path / "acc"
    assert main(["accuracy", SCENE, "--out", str(out), "--grid", "bogus"]) == 2
    assert main(["accuracy", SCENE, "--out", str(out), "--set", "beam.EI=-1"]) == 2
    assert not out.exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(e.startswith("axbeam: error:") for e in err)


def test_hermite_fe_64_elements_from_clamped_mass_modes():
    """initial.xi_basis = "clamped-mass" carried to 64 cubic elements (n = 128) gives the
    clamped-mass n = 8 tip on the tip-mass scene (measured 6.7e-8 of max|tip| over 1 s; 4.6e-7 at
    32 elements, 7.4e-6 at 16). At a fixed length, where the exact flow runs 64 elements in seconds
    (a moving run is bounded by the fastest element mode, ~1e7 rad/s: 0.02 s took 321 000 Adams
    steps, 12 min, tip within 3.1e-9). The balance is limited by rounding in E = ξᵀKξ/2 + ... whose
    entries reach ω_max² (measured 1.9e-8)."""
    import axbeam

    base = [
        "initial.xi_basis=clamped-mass",
        "motion.l=2.5",
        "time.t_end=1",
        "time.dt_out=0.002",
        "initial.xidot=[0.0, 0.05, 0.01]",
    ]
    cm = axbeam.simulate(load_scene(SCENE, base + ["modes.n=8"]))
    fe = axbeam.simulate(load_scene(SCENE, base + ["modes.basis=hermite-fe", "modes.n=128"]))
    assert fe.method == "exact" and cm.method == "exact"
    assert np.abs(fe.tip - cm.tip).max() / np.abs(cm.tip).max() < 5e-7
    assert fe.energy_error < 2e-7


def test_hermite_fe_from_clamped_mass_modes_on_a_moving_beam():
    """The same on the moving tip-mass beam (material kinematics, 0.2 s of the retraction): auto
    runs the adiabatic method for the fine meshes (its steps do not grow with the mesh: 100 here),
    and hermite-fe meets clamped-mass n = 8 (itself 1.1e-8 from n = 10) at h^4: measured 1.5e-5 at
    8 elements and 1.0e-6 at 16 (ratio 15.4; 5.9e-8 at 32, whose run takes a minute). 64 elements
    run in benchmarks/fem_fig3.py (minutes)."""
    import axbeam

    base = ["initial.xi_basis=clamped-mass", "time.t_end=0.2", "time.dt_out=0.002", "initial.xidot=[0.0, 0.05, 0.01]"]
    cm = axbeam.simulate(load_scene(SCENE, base + ["modes.n=8"]))
    errors = []
    for elements in (8, 16):
        fe = axbeam.simulate(load_scene(SCENE, base + ["modes.basis=hermite-fe", f"modes.n={2 * elements}"]))
        assert fe.success and fe.method == "adiabatic" and fe.stats["nsteps"] <= 200, fe.stats
        assert fe.energy_error < 1e-8
        errors.append(np.abs(fe.tip - cm.tip).max() / np.abs(cm.tip).max())
    assert errors[1] < 2e-6 and 12 < errors[0] / errors[1] < 22, errors


@pytest.mark.parametrize("basis,n", [("hermite-fe", 8), ("clamped-free", 4)])
def test_a_static_start_is_kept_when_xi_basis_is_set(basis, n):
    """`axbeam accuracy` adds initial.xi_basis = clamped-mass to every run; with initial.static the
    start is the static deflection in the run's own basis, not a projection of zero coordinates
    (which once started hermite-fe undeflected: every row had the same error 2.6e-3). The tip at
    t = 0 against the closed form rho_A g l^4/(8 EI) + M_L g l^3/(3 EI): hermite-fe's cubic
    elements give the nodal deflections of a uniform load exactly (measured 2.5e-14; bound 1e-12,
    the solve's rounding cond(K) eps at 4 elements); clamped-free's 4 modes (measured 2.7e-4;
    bound 2e-3)."""
    from axbeam.runtime.integrate.simulate import Problem

    scene = "scenes/gravity-damping-inertia.toml"  # gravity, M_L, J_L, kv; l(0) = 1 m
    sets = {"modes.basis": basis, "modes.n": n, "initial.static": True, "initial.xi": []}
    plain = Problem(load_scene(scene, sets))
    projected = Problem(load_scene(scene, {**sets, "initial.xi_basis": "clamped-mass"}))
    x0 = projected.initial_state()
    assert np.array_equal(x0, plain.initial_state())
    b, l = plain.scene.beam, 1.0
    sag = -(b.rho_A * b.g * l**4 / (8 * b.EI) + b.M_L * b.g * l**3 / (3 * b.EI))
    tip = float(plain.model["tip"](np.r_[l, x0[:n]], plain.table(l)))
    assert abs(tip - sag) < (1e-12 if basis == "hermite-fe" else 2e-3) * abs(sag)


# ------------------------------------------------------------------ with a rotating hub
HUB_CASES = {
    # scene, overrides, tolerances of the hermite-fe route against the clamped-mass n = 4 reference
    # (measured: rp-arm-slew tip 5.8e-6, tau 2.3e-6, tip_X 1.2e-9, tip_Y 2.1e-8; inclined-boom tip
    # 2.6e-6, tau 4.8e-9, tip_X 4.4e-9, tip_Y 1.5e-9)
    "rp-arm-slew": (["time.t_end=0.6", "time.dt_out=0.003"], {"tip": 4e-5, "tau": 2e-5, "tip_X": 1e-8, "tip_Y": 2e-7}),
    "inclined-boom": (["time.t_end=1", "time.dt_out=0.005"], {"tip": 1e-5, "tau": 5e-8, "tip_X": 3e-8, "tip_Y": 1e-8}),
}


@pytest.mark.parametrize("name", sorted(HUB_CASES))
def test_accuracy_with_a_hub_has_the_hub_errors_and_a_second_basis_agrees(name, tmp_path):
    """`axbeam accuracy` on the shipped hub scenes (a prescribed slew, a fixed inclined boom), cut
    short: the rows carry tau_error, tip_X_error, tip_Y_error; clamped-mass converges in n and the
    independent route, hermite-fe from the same static start, meets the clamped-mass n = 4
    reference in every hub quantity (bounds ~10x the measured differences, which are
    discretisation: hermite-fe's τ falls 8.8x (slew) and 10.8x (boom) from 2 to 4 elements), and a
    row's τ error is what `simulate` gives with the row's settings."""
    import axbeam
    from axbeam.runtime.studies import accuracy as study

    sets, tol = HUB_CASES[name]
    path = f"scenes/{name}.toml"
    report = study.accuracy(path, sets, study.default_grid(["clamped-mass=2-4", "hermite-fe=2,4"]), 600, progress=False)
    hub_columns = ["tau_error", "tip_X_error", "tip_Y_error"]
    assert report["columns"][2:8] == ["tip_error", "tip_rms_error", "F_error", *hub_columns]
    runs = report["runs"]
    assert all(r["success"] and r["energy_error"] < 1e-11 for r in runs)
    cm = [r for r in runs[1:] if r["family"] == "clamped-mass"]
    fe = [r for r in runs if r["family"] == "hermite-fe"]
    for q in ("tip", "tau", "tip_X", "tip_Y"):
        assert cm[0][f"{q}_error"] > cm[1][f"{q}_error"] > 0, (q, cm)  # n = 2 -> 3
        assert 0 < report["reference"][f"route_{q}_difference"] < tol[q], (q, report["reference"])
    assert fe[0]["tau_error"] > 5 * fe[1]["tau_error"], fe
    study.write(report, tmp_path / "acc")
    header = (tmp_path / "acc" / "accuracy.csv").read_text().splitlines()[0]
    assert header.startswith("family,settings,tip_error,tip_rms_error,F_error,tau_error,tip_X_error,tip_Y_error,")
    row = fe[-1]
    ref_tau = axbeam.simulate(load_scene(path, runs[0]["settings"].split())).tau
    tau = axbeam.simulate(load_scene(path, row["settings"].split())).tau
    assert abs(np.abs(tau - ref_tau).max() / np.abs(ref_tau).max() - row["tau_error"]) < 1e-12


def test_hub_error_columns_follow_what_the_hub_leaves_free(tmp_path):
    from pathlib import Path

    from axbeam.runtime.studies.accuracy import hub_quantities

    assert hub_quantities(load_scene(SCENE)) == ()
    assert hub_quantities(load_scene("scenes/inclined-boom.toml")) == ("tau", "tip_X", "tip_Y")
    text = Path("scenes/inclined-boom.toml").read_text().replace('"fixed"', '"torque"')
    (tmp_path / "swing.toml").write_text(text.replace('theta  = "pi/3"', 'torque = "0"'))
    assert hub_quantities(load_scene(tmp_path / "swing.toml")) == ("theta", "tip_X", "tip_Y")


def test_xi_basis_with_a_hub_projects_the_start():
    """initial.xi_basis on a hub scene (the slew, mode 2 excited): the start in hermite-fe is the
    clamped-mass shape projected, its tip converging faster than h^4 (measured 3.4e-3 at 2
    elements, 7.4e-5 at 4, 7.0e-7 at 8: nodal values of cubic elements superconverge) and its energy
    with it (2.3e-2, 1.5e-3). The meshes are the hub accuracy test's, so no model of its own."""
    import axbeam

    base = ["initial.static=false", "initial.xi=[0.0, 0.002]", "initial.xi_basis=clamped-mass"]
    base += ["time.t_end=0.002", "time.dt_out=0.002"]
    path = "scenes/rp-arm-slew.toml"
    ref = axbeam.simulate(load_scene(path, [*base, "modes.n=4"]))
    errors = []
    for elements in (2, 4):
        fe = axbeam.simulate(load_scene(path, [*base, "modes.basis=hermite-fe", f"modes.n={2 * elements}"]))
        errors.append((abs(fe.tip[0] / ref.tip[0] - 1), abs(fe.E[0] / ref.E[0] - 1)))
    assert errors[1][0] < 1.5e-4 and errors[0][0] > 16 * errors[1][0], errors
    assert errors[1][1] < 3e-3 and errors[0][1] > 4 * errors[1][1], errors
