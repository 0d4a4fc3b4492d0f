"""`axbeam fit` (runtime/studies/fit.py): CVODES forward sensitivities against finite differences of
simulate, and recovery of known beam numbers from a noisy simulated tip signal."""

import json
from pathlib import Path

import numpy as np

import axbeam
from axbeam.cli import main
from axbeam.runtime.studies.fit import TipModel

SCENE = str(Path(__file__).resolve().parents[3] / "scenes" / "gravity-damping-inertia.toml")
SET = {"time.t_end": 0.3, "time.dt_out": 0.005}
NAMES = ["EI", "kv", "M_L"]
TRUE = np.array([100.0, 1e-3, 0.125])


def test_sensitivities_against_finite_differences_of_simulate():
    """d tip/d theta against central differences of axbeam.simulate (rtol 1e-11, h = 1e-4
    relative: their own error ~1e-7): measured 3.2e-7 (EI), 7.1e-7 (kv), 1.5e-7 (M_L) of max|.|
    on 1 s; the tip itself agrees with simulate to 7e-9."""
    sc = axbeam.load_scene(SCENE, SET)
    r = axbeam.simulate(sc, rtol=1e-11, atol=1e-14)
    y, J = TipModel(sc, NAMES, r.t).evaluate(TRUE)
    assert np.max(np.abs(y - r.tip)) < 5e-8 * np.max(np.abs(r.tip))
    for j, k in enumerate(NAMES):
        h = 1e-4 * TRUE[j]
        tips = [
            axbeam.simulate(sc, rtol=1e-11, atol=1e-14, overrides={f"beam.{k}": TRUE[j] + s * h}).tip for s in (1, -1)
        ]
        fd = (tips[0] - tips[1]) / (2 * h)
        assert np.max(np.abs(J[:, j] - fd)) < 5e-6 * np.max(np.abs(fd)), k


def test_recovers_known_parameters_within_their_intervals(tmp_path, capsys):
    """Tip of the scene at (EI, kv, M_L) = (100, 1e-3, 0.125) plus white noise sigma = 1e-4 m
    (fixed seed), 61 samples over 0.3 s, fitted from 10 % off (7 residual and 7 Jacobian
    evaluations): every true value lies in its 95 % interval. Measured: estimates -0.79, +0.30,
    -0.78 standard errors off; half-widths 0.97 % (EI), 1.3 % (kv), 2.0 % (M_L) of the value;
    residual rms 8.7e-5 m. EI and M_L are 0.998 correlated (the frequencies fix mostly EI/M_L).
    A statistical check: another seed (7) put EI 2.2 standard errors off, outside its interval,
    as 5 % of seeds must."""
    sc = axbeam.load_scene(SCENE, SET)
    r = axbeam.simulate(sc)
    rng = np.random.default_rng(1)
    sigma = 1e-4
    data = tmp_path / "tip.csv"
    np.savetxt(
        data,
        np.column_stack([r.t, r.tip + sigma * rng.standard_normal(r.t.size)]),
        delimiter=",",
        header="t,tip",
        comments="",
    )
    out = tmp_path / "fit"
    start = ["--set", "beam.EI=110", "--set", "beam.kv=0.0011", "--set", "beam.M_L=0.1125"]
    args = ["fit", SCENE, "--data", str(data), "--params", "EI,kv,M_L", "--out", str(out)]
    args += [a for k, v in SET.items() for a in ("--set", f"{k}={v}")] + start
    assert main(args) == 0
    info = json.loads((out / "fit.json").read_text())
    for k, v in zip(NAMES, TRUE):
        lo, hi = info[k]["ci95"]
        assert lo < v < hi, k
        assert (hi - lo) / 2 < 0.05 * v, k
    assert abs(info["_fit"]["residual_rms"] / sigma - 1) < 0.2
    assert (out / "fit.png").stat().st_size > 1000
    capsys.readouterr()
    for bad, msg in ((["--params", "EI,nope"], "`--params`"), (["--data", str(tmp_path / "none.csv")], "`--data")):
        a = ["fit", SCENE, "--data", str(data), "--params", "EI", "--out", str(tmp_path / "bad")]
        i = a.index(bad[0])
        a[i + 1] = bad[1]
        assert main(a) == 2
        err = capsys.readouterr().err
        assert msg in err and len(err.strip().splitlines()) == 1 and not (tmp_path / "bad").exists()


def test_a_boom_given_by_material_and_section_is_fitted_in_EI(tmp_path, capsys):
    """The steel tube boom (beam.E, rho, section): fit varies beam.EI, which such a scene may not
    also give (it stopped with "both given" on every shipped boom). Its own noiseless tip over the
    first 0.5 s of the deployment, from E 10 % high: EI back to the section's E I = 8643.15 N m²
    (measured 2.0e-7 relative: the data's and the fit's integrations differ at their tolerances)."""
    boom = Path(SCENE).parent / "booms" / "steel-tube.toml"
    short = {"time.t_end": 0.5, "time.dt_out": 0.005}
    sc = axbeam.load_scene(boom, short)
    r = axbeam.simulate(sc)
    data = tmp_path / "tip.csv"
    np.savetxt(data, np.column_stack([r.t, r.tip]), delimiter=",", header="t,tip", comments="")
    args = ["fit", str(boom), "--data", str(data), "--params", "EI", "--out", str(tmp_path / "fit")]
    args += [a for k, v in short.items() for a in ("--set", f"{k}={v}")] + [
        "--set",
        f"beam.E={1.1 * sc.beam.section.E}",
    ]
    assert main(args) == 0, capsys.readouterr().err
    info = json.loads((tmp_path / "fit" / "fit.json").read_text())
    assert abs(info["_fit"]["start"]["EI"] / sc.beam.EI - 1.1) < 1e-12
    assert abs(info["EI"]["value"] / sc.beam.EI - 1) < 1e-6, info["EI"]


def test_fit_with_a_hub_recovers_EI_and_its_sensitivity_matches_simulate():
    """A prescribed hub (the slew, cut to 0.6 s) and a fixed one (the inclined boom, 0.3 s): the
    fit's own integrator of the hub's rows (runtime/system/hub.py's accelerations) against
    axbeam.simulate: the tip (measured on 1 s and 2 s: 5e-10, 9e-12), d tip/d EI against central
    differences of simulate (h = 1e-4 EI: 6e-7, 2e-8), and EI from 10 % off recovered from the
    noise-free tip (2e-5: least_squares stops on its xtol 1e-8 of the scaled step) on the slew (the
    boom's fit, the same least-squares loop on the checked model, took 25 s more: 1.4e-5). On the
    boom EI and g are not separable (the quasi-static sag goes with g/EI): EI alone is fitted."""
    from axbeam.runtime.studies.fit import fit

    root = Path(SCENE).parent
    for name, sets in (("rp-arm-slew", {"time.t_end": 0.6, "time.dt_out": 0.02}), ("inclined-boom", SET)):
        sc = axbeam.load_scene(root / f"{name}.toml", {**sets, "time.dt_out": 0.02})
        r = axbeam.simulate(sc, rtol=1e-11, atol=1e-14)
        y, J = TipModel(sc, ["EI"], r.t).evaluate(np.array([100.0]))
        assert np.max(np.abs(y - r.tip)) < 5e-9 * np.max(np.abs(r.tip)), name
        tips = [
            axbeam.simulate(sc, rtol=1e-11, atol=1e-14, overrides={"beam.EI": 100.0 + s * 1e-2}).tip for s in (1, -1)
        ]
        fd = (tips[0] - tips[1]) / 2e-2
        assert np.max(np.abs(J[:, 0] - fd)) < 5e-6 * np.max(np.abs(fd)), name
        if name == "rp-arm-slew":
            rep = fit(sc, ["EI"], r.t, r.tip, theta0=np.array([110.0]), progress=False)
            assert abs(rep["params"]["EI"]["value"] / 100.0 - 1) < 2e-4, (name, rep["params"])


def test_fit_with_a_torque_driven_hub_carries_its_angle(tmp_path):
    """A torque-driven hub (issue 25): θ and θ̇ join the fit's state, τ(t) drives them, the tip is
    read in the turning frame at the integrated angle. The inclined boom on a free hub under
    τ = 1.5 sin 8t for 0.15 s against axbeam.simulate, as the hub test above: the tip, and d tip/d EI
    against central differences of simulate (the least-squares loop on top is the same as there;
    one evaluation of the hub's rows with sensitivities costs ~10 s, so it is not repeated here)."""
    text = (Path(SCENE).parent / "inclined-boom.toml").read_text().replace('"fixed"', '"torque"')
    hub = 'torque = "1.5*sin(8*t)"\ntheta_init = 1.0471975511965976\nJ_h = 0.5'
    (tmp_path / "swing.toml").write_text(text.replace('theta  = "pi/3"', hub))
    sc = axbeam.load_scene(tmp_path / "swing.toml", {"time.t_end": 0.15, "time.dt_out": 0.01})
    r = axbeam.simulate(sc, rtol=1e-11, atol=1e-14)
    assert np.ptp(r.theta) > 0.005  # the angle is a state that moves (measured 0.027 rad)
    y, J = TipModel(sc, ["EI"], r.t).evaluate(np.array([100.0]))
    # measured: tip 3.4e-10, d tip/d EI 5.5e-8 (the bounds of the prescribed and fixed hubs above)
    assert np.max(np.abs(y - r.tip)) < 5e-9 * np.max(np.abs(r.tip))
    tips = [axbeam.simulate(sc, rtol=1e-11, atol=1e-14, overrides={"beam.EI": 100.0 + s * 1e-2}).tip for s in (1, -1)]
    fd = (tips[0] - tips[1]) / 2e-2
    assert np.max(np.abs(J[:, 0] - fd)) < 5e-6 * np.max(np.abs(fd))
