"""Runtime checks of issue 4: integrate the shipped scenes and test the physics in numbers.

Every test states what it measured when it was written (numbers in the docstrings,
on this machine, CVODES Adams at the scenes' rtol 1e-10 unless said otherwise) and
asserts a tolerance that a wrong model or integrator would miss.

Runs are shared through module-level caches: a scene with a given set of overrides
is built (model, coefficient table, compiled C) once and integrated once per method.
"""
from __future__ import annotations

import functools
import os
from pathlib import Path

import numpy as np
import pytest

import axbeam
from axbeam.errors import SolverError
from axbeam.runtime.simulate import Problem, simulate

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / "scenes"
REFERENCE = Path(os.environ.get("AXBEAM_REFERENCE") or ROOT / "axbeam" / "data" / "reference")
SHIPPED = sorted(p.stem for p in SCENES.glob("*.toml"))
PAPER = ("paper-extension", "paper-retraction")
PAPER_ALL = PAPER + ("paper-extension-material", "paper-retraction-material")
FINE = "time.dt_out=0.0005"     # the claims' grid: 8001 points over 0-4 s


@functools.lru_cache(maxsize=None)
def problem(name: str, overrides: tuple[str, ...] = ()) -> Problem:
    return Problem(axbeam.load_scene(SCENES / f"{name}.toml", list(overrides)))


@functools.lru_cache(maxsize=None)
def run(name: str, overrides: tuple[str, ...] = (), method: str | None = None):
    pr = problem(name, overrides)
    r = simulate(pr.scene, method=method, problem=pr)
    assert r.success, f"{name} {overrides} {method}: {r.message}"
    return r


def rel_max(a, b, scale=None) -> float:
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b if scale is None else scale)))


def tip_values(pr: Problem, ls) -> np.ndarray:
    """psi_i(1; l) for each l (rows) and mode i (columns), through the model's tip function."""
    n = pr.n
    tip = pr.model["tip"]
    return np.array([[float(tip(np.r_[l, np.eye(n)[i]], pr.table(l))) for i in range(n)] for l in ls])


# --------------------------------------------------------------------------------------------
# 1. Energy balance on every shipped scene

def test_every_shipped_scene_is_tested():
    assert set(SHIPPED) >= {"paper-extension", "paper-retraction", "paper-extension-material",
                            "paper-retraction-material", "force-deployment", "free-vibration",
                            "gravity-damping-inertia"}


@pytest.mark.parametrize("name", SHIPPED)
def test_energy_balance_every_shipped_scene(name):
    """|E - E(0) - W + D| <= 1e-7 max E, full length as shipped (all runs take < 0.3 s).

    Measured (auto method, shipped rtol 1e-10, atol 1e-12):
      paper-extension 1.8e-11, paper-retraction 1.4e-11, paper-extension-material 2.2e-12,
      paper-retraction-material 7.7e-12, force-deployment 5.0e-11 (force-driven),
      gravity-damping-inertia 2.7e-8 (cvodes-bdf, damped: D > 0),
      free-vibration 8.3e-8 -- the closest to the bound: a secular drift of CVODES Adams over
      ~3.4 periods of mode 1 and 248 of mode 4 at atol 1e-12 (dop853 gives 8.1e-10 at the
      same tolerances, radau 3.0e-11; cvodes-bdf would give 1.4e-7 and fail this check).
    """
    r = run(name)
    assert np.all(np.isfinite(r.E)) and np.all(np.isfinite(r.W)) and np.all(np.isfinite(r.D))
    balance = np.abs(r.E - r.E[0] - r.W + r.D)
    assert np.max(balance) <= 1e-7 * np.max(np.abs(r.E)), (name, r.method, r.energy_error)
    assert r.energy_error == pytest.approx(np.max(balance) / np.max(np.abs(r.E)), rel=1e-12)
    if name == "gravity-damping-inertia":
        assert r.D[-1] > 0 and np.all(np.diff(r.D) >= 0)   # dissipation is integrated and positive
    if name.startswith("paper"):
        assert np.max(np.abs(r.D)) == 0.0                   # no damping in the paper runs


# --------------------------------------------------------------------------------------------
# 2. Fixed-length free vibration: frequencies from the simulated signals

def _fit_sinusoids(t, y, w0):
    """Nonlinear least squares y ~ sum_j A_j cos w_j t + B_j sin w_j t; returns (w, max residual / max|y|)."""
    from scipy.optimize import least_squares
    k = len(w0)
    X = np.column_stack([f(w * t) for w in w0 for f in (np.cos, np.sin)])
    c = np.linalg.lstsq(X, y, rcond=None)[0]

    def residual(x):
        w, A, B = x[:k], x[k:2 * k], x[2 * k:]
        return sum(A[j] * np.cos(w[j] * t) + B[j] * np.sin(w[j] * t) for j in range(k)) - y

    s = least_squares(residual, np.r_[w0, c[0::2], c[1::2]], x_scale="jac", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    return s.x[:k], float(np.max(np.abs(s.fun)) / np.max(np.abs(y)))


def _omega(pr: Problem, l: float) -> np.ndarray:
    b = pr.scene.beam
    return pr.basis.roots(l) ** 2 * np.sqrt(b.EI / b.rho_A) / l ** 2


def test_free_vibration_tip_frequencies():
    """Shipped free-vibration scene (l = 2 m, xi(0) = (0.01, 0.002)): a two-sinusoid fit of the
    tip signal, started 0.1 % off, finds omega_1 = 10.13250952 and omega_2 = 67.13813273 rad/s;
    relative errors against beta_i^2 sqrt(EI/rho_A)/l^2: -1.3e-11 and -1.3e-10 (bound 1e-4),
    fit residual 4.4e-9 of max|tip|."""
    pr, r = problem("free-vibration"), run("free-vibration")
    l = float(r.l[0])
    assert np.all(r.l == l) and np.all(r.U == 0)
    om = _omega(pr, l)
    w, resid = _fit_sinusoids(r.t, r.tip, om[:2] * 1.001)
    assert np.all(np.abs(w / om[:2] - 1) <= 1e-4), (w, om[:2])
    assert resid < 1e-6            # the tip really is two sinusoids: the modes are uncoupled at U = 0


def test_free_vibration_modes_uncoupled():
    """At U = 0 the clamped-mass modes are M- and K-orthogonal: modes 3, 4 start at rest at zero and
    must stay there. Measured max|xi_3|, max|xi_4| below 1e-10 x max|xi_1| (bound 1e-8)."""
    r = run("free-vibration")
    assert np.max(np.abs(r.xi[:, 2:])) <= 1e-8 * np.max(np.abs(r.xi[:, 0]))


def test_free_vibration_all_modal_frequencies():
    """All four modes excited (xi(0) = (0.01, 0.002, 5e-4, 2e-4)); each xi_i(t) fitted to
    A cos wt + B sin wt. Measured relative errors 3e-14, 3e-14, -2e-13, 2.5e-10 for
    omega = 10.13, 67.14, 193.94, 388.29 rad/s (bound 1e-4), each xi_i a single sinusoid
    to <= 1.7e-7 of its amplitude."""
    ov = ("initial.xi=[0.01, 0.002, 0.0005, 0.0002]",)
    pr, r = problem("free-vibration", ov), run("free-vibration", ov)
    om = _omega(pr, float(r.l[0]))
    for i in range(pr.n):
        w, resid = _fit_sinusoids(r.t, r.xi[:, i], [om[i] * 1.001])
        assert abs(w[0] / om[i] - 1) <= 1e-4, (i + 1, w[0], om[i])
        assert resid < 1e-5, (i + 1, resid)


# --------------------------------------------------------------------------------------------
# 3. The paper's claims (section 5), each with the number it finds

@pytest.mark.parametrize("name", PAPER_ALL)
def test_first_mode_dominates_tip(name):
    """max|psi_1(1) xi_1| / max|sum_{i>=2} psi_i(1) xi_i| over the run (n = 4). Measured:
    extension 364, retraction 358 (paper kinematics); 1561 and 1508 with material kinematics.
    The paper's "higher modes are orders smaller" holds: asserted > 100. Also checks that the
    reported tip is sum_i psi_i(1) xi_i (to 1e-12 of max|tip|)."""
    pr, r = problem(name, (FINE,)), run(name, (FINE,))
    psi = tip_values(pr, r.l[::10])
    xi = r.xi[::10]
    first = np.max(np.abs(psi[:, 0] * xi[:, 0]))
    rest = np.max(np.abs(np.sum(psi[:, 1:] * xi[:, 1:], axis=1)))
    assert rel_max(np.sum(psi * xi, axis=1), r.tip[::10]) < 1e-12
    assert first / rest > 100, (name, first, rest, first / rest)


@pytest.mark.parametrize("name", PAPER)
def test_axial_force_negative_paper_kinematics(name):
    """F < 0 throughout both paper runs (paper kinematics), on an 8001-point grid (dt 0.5 ms).
    Measured max F = -5.19e-6 N (extension, at t = 3.73 s; min F = -0.320 N) and
    -7.18e-5 N (retraction, at t = 0.006 s; min F = -5.64 N); the maxima are the same on a
    0.1 ms grid. Asserted: max F < -1e-6 max|F|, i.e. below zero by 10x more than F's
    integration error (~1.4e-7 max|F| against the reference)."""
    r = run(name, (FINE,))
    assert np.all(np.isfinite(r.F))
    assert np.max(r.F) < -1e-6 * np.max(np.abs(r.F)), (name, np.max(r.F))


@pytest.mark.parametrize("name", ("paper-extension-material", "paper-retraction-material"))
def test_axial_force_material_kinematics_touches_zero(name):
    """With the material kinematics (convection + shape_rate) the claim F < 0 holds only weakly:
    F <= 0 but it comes back to zero about once per cycle (F is then nearly minus a perfect square
    in (xi, xi')). Measured max F = -1.6e-9 N (extension) and -5.0e-9 N (retraction) on the 0.5 ms
    grid (-8e-11 and -1.4e-9 on a 0.1 ms grid), against min F = -0.332 N and -5.42 N.
    Asserted what is true: never positive beyond noise (max F <= 1e-7 max|F|) and touching zero
    (max F >= -1e-7 max|F|), unlike the paper kinematics (test above, -1.6e-5 and -1.3e-5 of max|F|)."""
    r = run(name, (FINE,))
    scale = np.max(np.abs(r.F))
    assert np.max(r.F) <= 1e-7 * scale, (name, np.max(r.F))
    assert np.max(r.F) >= -1e-7 * scale, (name, np.max(r.F))


def _frozen_eigenvalues(pr: Problem, l: float, U: float) -> np.ndarray:
    Ap, Av, _ = (np.array(x) for x in pr.model["linearized"](U, 0.0, pr.table(l)))
    n = pr.n
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Ap, -Av]])
    ev = np.linalg.eigvals(A)
    return ev[np.argsort(np.abs(ev.imag))]        # mode 1: the lowest frequency pair first


@pytest.mark.parametrize("name", PAPER_ALL)
def test_frozen_time_eigenvalue_sign(name):
    """Frozen-time eigenvalues of [[0, I], [-A_p, -A_v]] (eq. 35) at t = 0, 0.5, ..., 4 s.
    Measured Re lambda_1: extension -0.158 (t = 0, l = 0.5) rising to -0.0707 (t = 4, l = 2.5);
    retraction the mirror image, +0.0707 ... +0.158; Im lambda_1 from 6.71 to 114 rad/s.
    Every mode has the sign of mode 1 (extension: all Re in [-0.54, -0.07]). The same numbers
    (to 3 digits) with material kinematics. Also: spec at -U is minus spec at U (A_v odd in U)."""
    pr, r = problem(name, (FINE,)), run(name, (FINE,))
    sign = -1.0 if "extension" in name else 1.0
    for t in np.linspace(0.0, 4.0, 9):
        i = int(np.argmin(np.abs(r.t - t)))
        l, U = float(r.l[i]), float(r.U[i])
        ev = _frozen_eigenvalues(pr, l, U)
        assert sign * ev[0].real > 0, (name, t, ev[0])
        assert abs(ev[0].imag) > 1.0                              # an oscillatory pair
        assert np.all(sign * ev.real > 0), (name, t, ev)
        mirrored = np.sort_complex(-_frozen_eigenvalues(pr, l, -U))
        assert np.allclose(np.sort_complex(ev), mirrored, rtol=1e-10, atol=1e-12)


def _vibration_energy(r, scene):
    """E minus the rigid kinetic energy of the whole beam and the tip mass (constant U)."""
    b = scene.beam
    return r.E - 0.5 * (b.rho_A * b.l0 + b.M_L) * r.U ** 2


@pytest.mark.parametrize("name", PAPER_ALL)
def test_vibration_energy_and_amplitude_trend(name):
    """MODEL.md's energy statement: the vibration energy falls monotonically while extending and
    rises while retracting (dE_vib/dt = F U at constant U, and F < 0), while |xi_1| grows while
    extending and shrinks while retracting -- the opposite of what the frozen eigenvalues suggest.
    Measured E_vib(4)/E_vib(0): extension 0.0580 (paper) / 0.0599 (material), retraction 17.0 / 16.9.
    max|xi_1| over the first 0.5 s -> last 0.5 s: extension 3.3e-3 -> 8.4e-3, retraction
    3.55e-2 -> 1.25e-2 (paper kinematics; material within 1 %)."""
    pr, r = problem(name, (FINE,)), run(name, (FINE,))
    Ev = _vibration_energy(r, pr.scene)
    step = np.diff(Ev)
    a = np.abs(r.xi[:, 0])
    early, late = np.max(a[r.t <= 0.5]), np.max(a[r.t >= 3.5])
    if "extension" in name:
        assert np.all(step < 0), np.max(step)
        assert Ev[-1] / Ev[0] < 0.1, Ev[-1] / Ev[0]
        assert late / early > 2, (early, late)
    else:
        assert np.all(step > 0), np.min(step)
        assert Ev[-1] / Ev[0] > 10, Ev[-1] / Ev[0]
        assert early / late > 2, (early, late)
    # dE_vib/dt = F U: each increment is the work of F over the step (W integrated as a state)
    assert np.max(np.abs(step - np.diff(r.W))) < 1e-7 * np.max(np.abs(Ev))


# --------------------------------------------------------------------------------------------
# 4. Against the independent reference trajectories

def _reference(name):
    path = REFERENCE / f"{name}.csv"
    if not path.exists():
        pytest.fail(f"reference trajectory {path} is missing (it ships in axbeam/data/reference)")
    return np.genfromtxt(path, delimiter=",", names=True)


@pytest.mark.parametrize("name", PAPER_ALL)
def test_against_reference(name):
    """tip within 1e-8 max|tip|, F within 1e-6 max|F| at the shipped rtol 1e-10, dt_out 0.01.
    Measured (cvodes-adams): tip 1.3e-9 / 7.3e-11 / 3.5e-10 / 1.6e-10 and F 6.5e-8 / 1.4e-7 /
    1.3e-8 / 5.8e-8 for extension / retraction / extension-material / retraction-material;
    E within 6.2e-11 of max E, beta within 2.4e-13, xi within 3.0e-9 of max|xi_1|."""
    ref = _reference(name)
    r = run(name, ("time.dt_out=0.01",))
    assert r.t[-1] == pytest.approx(ref["t"][-1])

    def at_ref(y):
        return y if r.t.shape == ref["t"].shape and np.allclose(r.t, ref["t"]) else np.interp(ref["t"], r.t, y)

    assert rel_max(at_ref(r.tip), ref["tip"]) <= 1e-8
    assert rel_max(at_ref(r.F), ref["F"]) <= 1e-6
    assert rel_max(at_ref(r.E), ref["E"]) <= 1e-8
    assert rel_max(at_ref(r.W), ref["W"], ref["E"]) <= 1e-8
    assert rel_max(at_ref(r.l), ref["l"]) <= 1e-14
    for i in range(4):
        assert rel_max(at_ref(r.xi[:, i]), ref[f"xi_{i + 1}"], ref["xi_1"]) <= 1e-7
        assert np.max(np.abs(at_ref(r.beta[:, i]) - ref[f"beta_{i + 1}"])) <= 1e-10


# --------------------------------------------------------------------------------------------
# 5. Convergence in the number of modes

CONVERGENCE = {   # measured max|tip_n - tip_8| (m), n = 2, 4, 6
    "paper-extension": (3.250e-5, 6.569e-6, 1.868e-6),      # max|tip| = 0.01686 m
    "paper-retraction": (4.168e-5, 9.207e-6, 2.704e-6),     # max|tip| = 0.07164 m
}


@pytest.mark.parametrize("name", PAPER)
def test_tip_converges_in_n(name):
    """|tip_n - tip_8| over the whole run decreases monotonically for n = 2, 4, 6 (see CONVERGENCE:
    relative to max|tip| 1.9e-3, 3.9e-4, 1.1e-4 extension; 5.8e-4, 1.3e-4, 3.8e-5 retraction),
    by a factor >= 2 per step (measured 4.9, 3.5 and 4.5, 3.4)."""
    tips = {n: run(name, (f"modes.n={n}",)).tip for n in (2, 4, 6, 8)}
    diff = [float(np.max(np.abs(tips[n] - tips[8]))) for n in (2, 4, 6)]
    assert diff[0] > diff[1] > diff[2] > 0, diff
    assert diff[0] / diff[1] >= 2 and diff[1] / diff[2] >= 2, diff
    assert diff[2] < 2e-4 * np.max(np.abs(tips[8])), diff
    # the n = 4 shipped run is the same as the n = 4 override
    assert np.array_equal(tips[4], run(name, ("modes.n=4",)).tip)


# --------------------------------------------------------------------------------------------
# 6. The two solver families agree

FAMILY = ("time.t_end=1", "solver.rtol=1e-10")


@pytest.mark.parametrize("name", PAPER)
@pytest.mark.parametrize("cvodes", ("cvodes-adams", "cvodes-bdf"))
def test_solver_families_agree(name, cvodes):
    """CVODES vs scipy DOP853 (and LSODA), rtol 1e-10, 0-1 s: max|Delta tip| / max|tip|.
    Measured vs dop853: cvodes-adams 2.2e-10 (ext) / 1.4e-10 (ret), cvodes-bdf 2.6e-9 / 6.0e-10,
    lsoda 5.6e-10 / 1.4e-10 (bound 1e-6)."""
    a = run(name, FAMILY, cvodes)
    for scipy_method in ("dop853", "lsoda"):
        b = run(name, FAMILY, scipy_method)
        assert rel_max(a.tip, b.tip) <= 1e-6, (cvodes, scipy_method, rel_max(a.tip, b.tip))
        assert a.method == cvodes and b.method == scipy_method


def test_radau_with_jacobian_agrees():
    """scipy Radau (implicit, compiled Jacobian supplied) on the retraction, 0-1 s, rtol 1e-10:
    measured 2.8e-12 of max|tip| from dop853, 1.4e-10 from cvodes-adams (bound 1e-6)."""
    a = run("paper-retraction", FAMILY, "cvodes-adams")
    b = run("paper-retraction", FAMILY, "radau")
    assert rel_max(b.tip, a.tip) <= 1e-6
    assert b.stats["njevals"] > 0


# --------------------------------------------------------------------------------------------
# 7. Force-driven runs

def _rigid(scene, t):
    """Rigid estimate for F = A sin(w t): U = A/(m w)(1 - cos w t), l = l(0) + A/(m w)(t - sin(w t)/w)."""
    A, w = 0.6, np.pi / 2
    m = scene.beam.rho_A * scene.beam.l0 + scene.beam.M_L
    return scene.motion.l_init + A / (m * w) * (t - np.sin(w * t) / w), A / (m * w) * (1 - np.cos(w * t))


def test_force_deployment_rigid_limit_and_vibration_scaling():
    """The force-driven length differs from the rigid estimate by O(vibration), i.e. O(xi(0)^2).
    Measured max|l - l_rigid|: xi_1(0) = 0 -> 3.6e-11 m; 1e-4 -> 3.5093e-5 m; 1e-3 -> 3.5064e-3 m;
    as shipped (0.01) -> 0.3265 m: l(4) = 2.267 m, not the 1.94 m of the rigid estimate the scene
    describes -- the vibration energy (0.0623 J -> 0.0143 J) goes into the axial motion, as in the
    prescribed extension where F < 0 holds the beam back. Ratio dev(1e-3)/dev(1e-4) = 99.9."""
    assert run("force-deployment").energy_error <= 1e-7          # also in test 1
    dev = {}
    for xi in ("0.0", "1e-4", "1e-3"):
        ov = (f"initial.xi=[{xi}]",)
        r = run("force-deployment", ov)
        assert r.energy_error <= 1e-7 or xi == "0.0"
        l_r, U_r = _rigid(problem("force-deployment", ov).scene, r.t)
        dev[xi] = float(np.max(np.abs(r.l - l_r)))
        if xi == "0.0":
            assert np.max(np.abs(r.U - U_r)) <= 1e-8
            # xi = 0 is invariant (the flexible rows vanish there exactly; dop853 keeps xi == 0);
            # CVODES's corrector leaves noise at its atol (1e-12): measured 7e-13 (Adams)
            assert np.max(np.abs(r.xi)) <= 1e-10
    assert dev["0.0"] <= 1e-8, dev
    assert dev["1e-3"] / dev["1e-4"] == pytest.approx(100.0, rel=0.02), dev
    shipped = run("force-deployment")
    l_r, _ = _rigid(problem("force-deployment").scene, shipped.t)
    assert np.max(np.abs(shipped.l - l_r)) == pytest.approx(dev["1e-3"] * 100, rel=0.1)


def test_force_driving_length_out_of_range_raises():
    """F = 5 N pushes l past l0 = 3 m: a clear error naming motion.F, not a silent result."""
    pr = problem("force-deployment", ('motion.F="5.0"',))
    with pytest.raises(SolverError, match="motion.F"):
        simulate(pr.scene, problem=pr)


# --------------------------------------------------------------------------------------------
# 8. A failed integration is never silent

@pytest.mark.parametrize("method", ("cvodes-adams", "cvodes-bdf"))
def test_max_steps_failure_reported(method):
    """solver.max_steps = 10: CVODES stops with CV_TOO_MUCH_WORK; status -1, the message says so,
    the outputs after t = 0 are NaN and the energy error is NaN (not a number that looks good)."""
    pr = problem("paper-retraction", ("solver.max_steps=10", "time.t_end=1"))
    r = simulate(pr.scene, method=method, problem=pr)
    assert r.status != 0 and not r.success
    assert "CVODES" in r.message and "TOO_MUCH_WORK" in r.message, r.message
    assert np.all(np.isnan(r.tip[1:])) and np.isnan(r.energy_error)


@pytest.mark.parametrize("method", ("dop853", "lsoda", "radau"))
def test_max_steps_honoured_by_scipy_methods(method):
    """max_steps bounds the steps between two output times, as CVODES' max_num_steps does."""
    pr = problem("paper-retraction", ("solver.max_steps=3", "time.t_end=1"))
    r = simulate(pr.scene, method=method, problem=pr)
    assert r.status != 0 and "max_steps" in r.message, r.message
