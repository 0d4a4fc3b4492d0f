"""Direct collocation for `axbeam optimize` (runtime/control/collocation.py, issue 23).

The transcription against CVODES (a given force run through `axbeam.simulate`), converging at
Radau IIA's order as the mesh is refined; the optimum re-simulated at rest at T; F_ends; and the
compiled NLP: a new limit solves with the cached library (nothing compiled).
"""

from __future__ import annotations

import json
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import axbeam
from axbeam.cli import main
from axbeam.runtime.control import collocation as C
from axbeam.runtime.control import optimize as O
from axbeam.runtime.control.ocp import ForceModel

SCENE = """name = "colloc-small"
[beam]
rho_A = 0.5
EI = 100.0
l0 = 3.0
M_L = 0.125
g = 9.81
[modes]
basis = "clamped-mass"
n = 1
[motion]
axial = "force"
F = "0"
l_init = 1.0
[solver]
rtol = 1e-11
atol = 1e-13
[time]
t_end = 2.0
dt_out = 0.01
[ocp]
l_end = 1.5
T = 2.0
intervals = 10
transcription = "collocation"
"""
T, N = 2.0, 10


def _forward(scene, fm, F, elements):
    """The collocation scheme run forward: the NLP with the control fixed to F (zoh, N values) and
    the end free (a square system), solved by IPOPT in CasADi's virtual machine. Returns x(T)."""
    data, rows, deg = C.parametric_table(fm)
    tr = C.Transcription(fm, C.Shape(fm.model.key, rows, deg, N, elements, 3, "effort", "zoh"))
    x0 = fm.static_state(1.0)
    state_at = lambda t: x0  # noqa: E731
    force_at = lambda t: F[min(int(t / (T / N)), N - 1)]  # noqa: E731
    tr.set_scale(*C.scales(fm.n, np.c_[x0, fm.static_state(1.5)], F, T, False))
    lbx, ubx, lbg, ubg = tr.bounds(fm, x0, None, {})
    w0 = tr.guess(state_at, force_at, T)
    fixed = tr.pack(np.zeros((tr.nz, tr.elements + 1)), F, np.zeros((tr.nz, 3, tr.elements)))
    k = slice(tr.ns * tr.elements + tr.nz, tr.ns * tr.elements + tr.nz + N)
    lbx[k] = ubx[k] = fixed[k]
    sol = C.solver(tr, compiled=False)(x0=w0, p=tr.parameters(data, T), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    return tr.layout(sol["x"])[0][:, -1]


def test_collocation_converges_at_radau_order_against_cvodes(tmp_path):
    """A given zoh force (the rigid profile's m l'' on 10 intervals) run by the collocation scheme
    with 2, 4, 8, 16 elements per interval against CVODES (rtol 1e-11) on the same force: the
    end-state error falls like h^5 (Radau IIA, degree 3: order 2·3 − 1). Measured (n = 1,
    ω_1 ≈ 35 rad/s): 2.6e-3, 1.7e-4, 4.9e-6, 2.4e-7 (2, 4, 8, 16 elements), orders 3.9, 5.1, 4.3."""
    (tmp_path / "s.toml").write_text(SCENE)
    scene = axbeam.load_scene(tmp_path / "s.toml")
    fm = ForceModel(scene, (0.5, 3.0))
    m = 0.5 * 3.0 + 0.125
    mid = (np.arange(N) + 0.5) / N
    F = m * 0.5 / T**2 * 2 * np.pi * np.sin(2 * np.pi * mid)
    control = tmp_path / "F.csv"
    np.savetxt(control, np.c_[np.linspace(0, T, N + 1), np.r_[F, F[-1]]], delimiter=",", header="t,F", comments="")
    _, ref = O.resimulate(scene, "optimum", T, control, 1.0, 1.5)
    exact = np.r_[ref.l[-1], ref.xi[-1], ref.U[-1], ref.xidot[-1]]
    scale = np.abs(np.c_[ref.l, ref.xi, ref.U, ref.xidot]).max(axis=0)
    errors = [float(np.max(np.abs(_forward(scene, fm, F, e) - exact) / scale)) for e in (2, 4, 8, 16)]
    orders = np.log2(np.array(errors[:-1]) / errors[1:])
    print("collocation end-state errors (relative), 2, 4, 8, 16 elements per interval:", errors, orders)
    # once h·ω_1 ≲ 2 (4 → 8 → 16 elements) the observed order is 5.1, 4.3 (Radau: 5; a scheme of
    # order ≤ 3 fails this); 16 elements: 2.4e-7
    assert np.all(orders[-2:] > 3.8) and np.all(orders[-2:] < 6), (errors, orders)
    assert errors[-1] < 1e-6, errors


def _cache_names(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    """`axbeam optimize` by collocation with F(0) = F(T) = 0 (F continuous, piecewise linear),
    compiled into a cache of this module's own on the first solve: the shared one gains the other
    worker's libraries at any time, so "nothing compiled" could not be read from it."""
    folder = tmp_path_factory.mktemp("colloc")
    (folder / "s.toml").write_text(SCENE)
    args = ["optimize", str(folder / "s.toml"), "--quiet", "--no-plots", "--set", "ocp.elements=4"]
    with pytest.MonkeyPatch.context() as env:
        env.setenv("AXBEAM_CACHE", str(folder / "cache"))
        assert main([*args, "--out", str(folder / "out"), "--set", "ocp.F_ends=zero"]) == 0
        yield folder, args, json.loads((folder / "out" / "summary.json").read_text())


def test_collocation_optimum_resimulated_is_at_rest_at_T_with_zero_end_forces(solved):
    """The optimum through axbeam.simulate (F_table, linear, CVODES at rtol 1e-11): l(T) within
    1e-4 m of l_end, |U(T)| ≤ 1e-4 m/s, residual vibration energy ≤ 1/100 of the rigid profile's;
    control.csv starts and ends at F = 0. Measured (4 elements per interval): l(T) − l_end =
    −3.1e-9 m, U(T) = −9.4e-8 m/s, residual 3.9e-12 J against the baseline's 1.5e-7 J (4e4)."""
    folder, _, info = solved
    print(info["resimulation"], info["residual_vibration_energy_J"], info["solve_time_s"], info["mesh"])
    assert info["status"] == "Solve_Succeeded" and info["transcription"] == "collocation"
    rs, r = info["resimulation"], info["residual_vibration_energy_J"]
    assert abs(rs["l_T_minus_l_end"]) < 3e-8 and abs(rs["U_T"]) < 1e-6, rs  # the goal: 1e-4
    assert r["optimum"] < r["baseline"] / 4000, r  # the goal: 1/100
    control = np.loadtxt(folder / "out" / "control.csv", delimiter=",", skiprows=1)
    assert info["control"]["interpolation"] == "linear" and control.shape == (N + 1, 2)
    assert control[0, 1] == 0.0 and control[-1, 1] == 0.0 and np.abs(control[:, 1]).max() > 0.5


def test_a_new_limit_solves_without_compiling(solved, capsys):
    """F_max is a bound, not part of the compiled NLP: a second solve with a limit the first
    optimum breaks (90 % of its peak force) loads the cached library; the cache holds exactly the
    same files afterwards, and the limit holds on the re-run."""
    folder, args, info = solved
    from axbeam.build import cache_dir

    before = _cache_names(cache_dir())
    peak = float(np.abs(np.loadtxt(folder / "out" / "control.csv", delimiter=",", skiprows=1)[:, 1]).max())
    limit = 0.9 * peak
    extra = ["--set", "ocp.F_ends=zero", "--set", f"ocp.F_max={limit!r}"]
    assert main([*args, "--out", str(folder / "out2"), *extra]) == 0
    again = json.loads((folder / "out2" / "summary.json").read_text())
    assert _cache_names(cache_dir()) == before
    assert again["mesh"]["library"] == info["mesh"]["library"]
    print("first build", info["build_time_s"], "second", again["build_time_s"], "solve", again["solve_time_s"])
    control = np.loadtxt(folder / "out2" / "control.csv", delimiter=",", skiprows=1)
    assert np.abs(control[:, 1]).max() <= limit * (1 + 1e-7)
    assert again["objective_value"] > info["objective_value"]


def test_a_force_rate_limit_holds_and_uses_the_same_library(solved):
    """ocp.F_rate_max bounds dF/dt (F piecewise linear): 70 % of the unlimited optimum's steepest
    slope is met on every control interval of control.csv (a bound of the same compiled NLP: the
    library of the F_ends run, nothing compiled) and the optimum is dearer."""
    folder, args, info = solved
    control = np.loadtxt(folder / "out" / "control.csv", delimiter=",", skiprows=1)
    rate = 0.7 * float(np.abs(np.diff(control[:, 1]) / np.diff(control[:, 0])).max())
    extra = ["--set", "ocp.F_ends=zero", "--set", f"ocp.F_rate_max={rate!r}"]
    assert main([*args, "--out", str(folder / "out3"), *extra]) == 0
    again = json.loads((folder / "out3" / "summary.json").read_text())
    assert again["mesh"]["library"] == info["mesh"]["library"]
    c = np.loadtxt(folder / "out3" / "control.csv", delimiter=",", skiprows=1)
    assert np.abs(np.diff(c[:, 1]) / np.diff(c[:, 0])).max() <= rate * (1 + 1e-6)
    assert again["objective_value"] > info["objective_value"]
    assert abs(again["resimulation"]["l_T_minus_l_end"]) < 3e-8 and abs(again["resimulation"]["U_T"]) < 1e-6


def test_force_rate_limits_need_collocation(tmp_path, capsys):
    (tmp_path / "s.toml").write_text(SCENE)
    argv = ["optimize", str(tmp_path / "s.toml"), "--out", str(tmp_path / "out"), "--quiet"]
    assert main([*argv, "--set", "ocp.transcription=rk4-shooting", "--set", "ocp.F_ends=zero"]) == 2
    assert "need `ocp.transcription = \"collocation\"`" in capsys.readouterr().err


def test_robustness_check_reruns_the_optimum_on_other_plants(solved):
    """summary.json `robustness`: the control re-run on n + 4 modes and with EI, M_L ± 10 %. The
    open-loop force is sensitive to the plant (under gravity the axial push of the sagging beam
    changes with EI): EI ± 10 % misses l_end by ∓1.4 / ±1.7 cm, n + 4 by 1.0 mm (measured);
    asserted: the signs (stiffer: shorter), sizes within 3× of those, and every perturbed plant
    rings far more than the nominal optimum (residual ≥ 100×; measured ≥ 1e3×)."""
    _, _, info = solved
    cases = info["robustness"]["cases"]
    assert set(cases) == {"n+4", "EI+10%", "EI-10%", "M_L+10%", "M_L-10%"} and info["robustness"]["error"] == 0.1
    assert all(c["success"] for c in cases.values())
    stiff, soft = cases["EI+10%"]["l_T_minus_l_end"], cases["EI-10%"]["l_T_minus_l_end"]
    assert -4.2e-2 < stiff < -4.7e-3 and 5.8e-3 < soft < 5.2e-2, (stiff, soft)
    assert 3e-4 < abs(cases["n+4"]["l_T_minus_l_end"]) < 3e-3, cases["n+4"]
    nominal = info["residual_vibration_energy_J"]["optimum"]
    assert all(c["residual_vibration_energy_J"] > 100 * nominal for c in cases.values()), cases


def test_static_end_forces_hold_the_beam_at_rest(solved, tmp_path):
    """ocp.F_ends = "static": F(0), F(T) are the forces that hold the sagging beam at rest at l(0)
    and l_end (optimize.holding_force, from U' affine in F). Independently: CVODES from static
    equilibrium at l_end under that constant force keeps l still for 0.5 s, while F = 0 lets
    gravity's outward push move it. Measured: F_hold = −0.0673 N at 1 m, −0.2688 N at 1.5 m; l moves
    2.0e-12 m held, 2.1e-2 m free."""
    folder, args, info = solved
    assert main([*args, "--out", str(folder / "out4"), "--set", "ocp.F_ends=static"]) == 0
    again = json.loads((folder / "out4" / "summary.json").read_text())
    assert again["mesh"]["library"] == info["mesh"]["library"]
    c = np.loadtxt(folder / "out4" / "control.csv", delimiter=",", skiprows=1)
    scene = axbeam.load_scene(folder / "s.toml")
    fm = ForceModel(scene, (0.5, 3.0))
    hold = [O.holding_force(fm, fm.static_state(l)) for l in (1.0, 1.5)]
    assert c[0, 1] == pytest.approx(hold[0], rel=1e-9) and c[-1, 1] == pytest.approx(hold[1], rel=1e-9)
    assert hold[0] != 0 and abs(again["resimulation"]["U_T"]) < 1e-6
    moved = {}
    for F in (hold[1], 0.0):
        s = axbeam.load_scene(
            folder / "s.toml",
            [f"motion.F={F!r}", "motion.l_init=1.5", "initial.static=true", "time.t_end=0.5", "time.dt_out=0.05"],
        )
        moved[F] = float(np.abs(axbeam.simulate(s).l - 1.5).max())
    print("holding forces", hold, "drift", moved)
    assert moved[hold[1]] < 2e-11 and moved[0.0] > 2e-3, moved


def test_assembled_derivatives_match_central_differences(tmp_path):
    """The NLP's jac_g, grad_f and hess_lag are assembled from one element's compiled-once
    functions by constant sparse matrices (no CasADi AD of the whole NLP): against central
    differences of g, f and of the Lagrangian's gradient at a perturbed guess, on a graded mesh
    (1 to 3 elements per interval: shared controls and unequal elements) with free T (objective
    time: T in every element). Step 1e-6 relative: truncation ~ 1e-12·|d³|, rounding ~ 1e-16/1e-6
    of the values, so 1e-6 of each matrix's largest entry is far above both; measured: J 6.7e-11,
    grad 1.4e-11, H 1.3e-10 (relative). Planted: the table's quadratic without d²coef/dl² gives
    H 1.29; an assembly that writes shared entries (a control over its interval's elements, T)
    instead of adding them gives grad 2.0e-3; both fail."""
    (tmp_path / "s.toml").write_text(SCENE)
    scene = axbeam.load_scene(tmp_path / "s.toml", ["ocp.F_max=2.0"])
    fm = ForceModel(scene, (0.5, 3.0))
    data, rows, deg = C.parametric_table(fm)
    mesh = (2, 1, 3, 1, 2, 1, 1, 2, 1, 3)
    checked = {}
    for objective in ("effort", "time"):
        tr = C.Transcription(fm, C.Shape(fm.model.key, rows, deg, N, mesh, 3, objective, "linear"))
        _, state_at, force_at, _ = O.rigid_guess(scene, fm, 1.0, 1.5, {"F_max": 2.0}, (0.0, 0.0), tr, tr.elements, True)
        rng = np.random.default_rng(3)
        w = tr.guess(state_at, force_at, T) * (1 + 0.05 * rng.standard_normal(tr.nw))
        p = tr.parameters(data, None if tr.free else T)
        fs = tr.functions(*tr.element.functions())
        lam, sigma = rng.standard_normal(tr.ng), 0.7
        J = np.asarray(ca.densify(fs["jac_g"](w, p)[1]))
        grad = np.asarray(fs["grad_f"](w, p)[1]).ravel()
        H = np.asarray(ca.densify(fs["hess_lag"](w, p, sigma, lam)))
        assert np.allclose(H, np.triu(H)), "hess_lag is its upper triangle"
        H = H + np.triu(H, 1).T

        def g_f(v):
            f, g = fs["nlp"](v, p)
            return float(f), np.asarray(g).ravel()

        def grad_lagrangian(v):
            jac = np.asarray(ca.densify(fs["jac_g"](v, p)[1]))
            return sigma * np.asarray(fs["grad_f"](v, p)[1]).ravel() + jac.T @ lam

        err = {"J": 0.0, "grad": 0.0, "H": 0.0}
        for c in [*rng.choice(tr.nw - 1, 30, replace=False), tr.nw - 1]:  # the last: T or a control
            e = np.zeros(tr.nw)
            e[c] = 1e-6 * max(1.0, abs(w[c]))
            (fp, gp), (fm_, gm) = g_f(w + e), g_f(w - e)
            err["J"] = max(err["J"], np.abs((gp - gm) / (2 * e[c]) - J[:, c]).max())
            err["grad"] = max(err["grad"], abs((fp - fm_) / (2 * e[c]) - grad[c]))
            dL = (grad_lagrangian(w + e) - grad_lagrangian(w - e)) / (2 * e[c])
            err["H"] = max(err["H"], np.abs(dL - H[:, c]).max())
        rel = {k: err[k] / max(np.abs(m).max(), 1e-300) for k, m in (("J", J), ("grad", grad), ("H", H))}
        checked[objective] = rel
        assert all(v < 1e-6 for v in rel.values()), (objective, rel)
    print("assembled derivatives against central differences (relative):", checked)


def test_oscillatory_omega_sees_rayleigh_damping():
    """The automatic mesh's ω_osc under Rayleigh damping (issue 23: it read beam.kv only, 0 under
    [damping] model = "rayleigh", so every mode counted as oscillating). Independent route: α and kv
    solved here from the scene's own statement, ζ = α/(2ω) + kv ω/2 = 1 % on modes 1 and 2 at 3 m,
    then ζ_i at 0.5 m. On the steel boom mode 4 is overdamped there (ζ₄ = 1.9), mode 3 not (0.93),
    so ω_osc(0.5 m) is ω₃ = 13 695 rad/s, not ω₄ = 28 441 (what the old rule gave)."""
    scene = axbeam.load_scene(Path(__file__).resolve().parents[3] / "scenes" / "booms" / "steel-tube.toml")
    w1, w2 = C.mode_omegas(scene, 3.0)[:2]
    alpha, kv = np.linalg.solve([[1 / (2 * w1), w1 / 2], [1 / (2 * w2), w2 / 2]], [0.01, 0.01])
    omega = C.mode_omegas(scene, 0.5)
    zeta = alpha / (2 * omega) + kv * omega / 2
    assert zeta[3] > 1 > zeta[2]  # the case the rule must tell apart
    assert C.oscillatory_omega(scene, 0.5) == pytest.approx(omega[2], rel=1e-12)
