"""The adiabatic integrator (runtime/integrate/adiabatic.py) against CVODES, its order, its energy balance.

Independent route: cvodes-adams (cvodes-bdf for the damped scene) at rtol 1e-12, atol 1e-14,
sharing only the model and its table. Bounds are ~10x the values measured when the test was
written (in the docstrings)."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest

import axbeam
from axbeam.errors import SceneError
from axbeam.modes.table import SERIAL_PRODUCT
from axbeam.runtime.integrate import adiabatic as ad
from axbeam.runtime.integrate.simulate import Problem, simulate

SCENES = Path(__file__).resolve().parents[3] / "scenes"
# measured at rtol 1e-8 (steps, tip error, F error, energy-balance error): extension 800, 8.8e-10,
# 4.1e-9, 2.3e-8; retraction 800, 1.0e-9, 4.3e-9, 9.5e-8; extension-material 800, 8.8e-10, 2.3e-9,
# 2.3e-8; retraction-material 800, 1.0e-9, 2.8e-9, 9.3e-8; gravity-damping-inertia 400, 4.1e-10,
# 7.4e-10, 6.8e-7 (the BDF reference's own tip error: 4.1e-10 against the adiabatic run at 3200
# steps); free-vibration (t_end 0.5) 100, 1.2e-11, 1.1e-10, 1.3e-13 (rounding). The error control is
# on xi; W and D converge at the same order with a larger constant (the balance is reported).
MOVING = {
    "paper-extension": {},
    "paper-retraction": {},
    "paper-extension-material": {},
    "paper-retraction-material": {},
    "gravity-damping-inertia": {},
    "free-vibration": {"time.t_end": 0.5, "time.dt_out": 0.005},
}
# (tip, F) bounds ~10x the measured errors above
TIP_F = {
    "paper-extension": (1e-8, 5e-8),
    "paper-retraction": (1e-8, 5e-8),
    "paper-extension-material": (1e-8, 3e-8),
    "paper-retraction-material": (1e-8, 3e-8),
    "gravity-damping-inertia": (4e-9, 7e-9),
    "free-vibration": (1.2e-10, 1.1e-9),
}
# tip errors of the references themselves, where they exceed the adiabatic run's: the damped
# scene's BDF reference is 4.1e-10 from the adiabatic run at 3200 steps; free-vibration ~1e-11
REFERENCE_ERROR = {"gravity-damping-inertia": 6e-10, "free-vibration": 2e-11}
BALANCE = {
    "paper-extension": 2e-7,
    "paper-retraction": 1e-6,
    "paper-extension-material": 2e-7,
    "paper-retraction-material": 1e-6,
    "gravity-damping-inertia": 5e-6,
    "free-vibration": 1e-12,
}


@functools.lru_cache(maxsize=None)
def problem(name):
    return Problem(axbeam.load_scene(SCENES / f"{name}.toml", MOVING[name]))


@functools.lru_cache(maxsize=None)
def reference(name):
    pb = problem(name)
    method = "cvodes-bdf" if pb.scene.effects.damping else "cvodes-adams"
    return simulate(pb.scene, problem=pb, method=method, rtol=1e-12, atol=1e-14)


def rel(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


@pytest.mark.parametrize("name", sorted(MOVING))
def test_adiabatic_matches_cvodes_on_shipped_prescribed_scenes(name):
    """Tip and F against CVODES at rtol 1e-12 (TIP_F: ~10x the measured values above), the balance
    E - E(0) = W - D, W and D themselves against CVODES' (to the balance bound), and the tip error
    within 10x of the method's own estimate."""
    pb, ref = problem(name), reference(name)
    r = simulate(pb.scene, problem=pb, method="adiabatic", rtol=1e-8)
    assert r.success and r.method == "adiabatic", r.message
    tip_bound, F_bound = TIP_F[name]
    assert rel(r.tip, ref.tip) < tip_bound, rel(r.tip, ref.tip)
    assert rel(r.F, ref.F) < F_bound, rel(r.F, ref.F)
    assert r.energy_error < BALANCE[name], r.energy_error
    assert np.max(np.abs(r.W - ref.W)) < BALANCE[name] * np.max(np.abs(ref.E))
    if pb.scene.effects.damping:
        assert r.D[-1] > 0 and np.max(np.abs(r.D - ref.D)) < BALANCE[name] * np.max(np.abs(ref.E))
    # far fewer steps than the fastest mode asks of Adams (17 000 on the paper retraction at this
    # rtol): 4 per output interval, which W and D's error control sets (issue 22; xi alone took 2)
    assert r.stats["nsteps"] <= (pb.t_out.size - 1) * 4
    # W and D under the error control: the balance within rtol (measured 1.3e-13 to 6.2e-9), and
    # the energy estimate not optimistic (estimate / balance measured 1.0-1.1; 0.4 with damping)
    assert r.energy_error < 1e-8 and r.stats["energy_error_estimate"] <= 1e-8
    assert r.stats["energy_error_estimate"] >= 0.3 * r.energy_error or r.energy_error < 1e-12
    # the estimate is honest: tip error / estimate measured 0.6-1.1 on the paper runs; where the
    # reference's own error is larger (REFERENCE_ERROR) the tip error is that
    floor = REFERENCE_ERROR.get(name, 5e-11)
    assert rel(r.tip, ref.tip) < 2 * r.stats["error_estimate"] + floor, (rel(r.tip, ref.tip), r.stats)


def test_adiabatic_estimate_is_not_optimistic_before_the_asymptotic_range():
    """On the paper retraction 100 / 200 / 400 steps are not yet in the 4th-order range (the errors
    fall 8.8x per doubling, not 16x): the 2^4 - 1 estimate took 400 steps at rtol 1e-8 with a tip
    error of 1.3e-8 > rtol; with the observed order (3.08) xi alone was accepted at 800 steps (tip
    1.0e-9, estimate 1.7e-9). W and D converge with a larger constant (the balance was 9.5e-8 at 800
    steps): under their control (issue 22) the run goes on to 1600 steps, where the energy estimate
    6.8e-9 meets the balance 6.2e-9 and xi's 7.7e-11 its tip error 6.9e-11."""
    pb, ref = problem("paper-retraction"), reference("paper-retraction")
    r = simulate(pb.scene, problem=pb, method="adiabatic", rtol=1e-8)
    assert r.stats["nsteps"] == 1600 and 3.4 < r.stats["observed_order"] < 4.0, r.stats
    assert rel(r.tip, ref.tip) < 1e-8 and r.stats["error_estimate"] > rel(r.tip, ref.tip) / 2
    assert r.energy_error < 1e-8 and r.stats["energy_error_estimate"] > r.energy_error / 2


@pytest.mark.parametrize("p", [1.5, 2.0, 3.0, 3.7])
@pytest.mark.parametrize("levels", [(0.25, 0.5, 1), (0.5, 2, 4), (1, 2, 4)])
def test_observed_order_recovers_a_planted_order(levels, p):
    """Errors C a^-p at three step levels a: _observed_order returns p (to 1e-3); orders above 4
    are clipped to the method's 4, and differences that do not fall give 1 (no convergence)."""
    e = lambda a: 3e-5 * a**-p
    diffs = [e(levels[0]) - e(levels[1]), e(levels[1]) - e(levels[2])]
    assert abs(ad._observed_order(levels, diffs) - p) < 1e-3
    high = [e(levels[0]) ** 2 - e(levels[1]) ** 2, e(levels[1]) ** 2 - e(levels[2]) ** 2]  # order 2p
    assert ad._observed_order(levels, high) == (4.0 if 2 * p > 4 else pytest.approx(2 * p, abs=1e-3))
    assert ad._observed_order(levels, [1e-6, 2e-6]) == 1.0
    assert ad._observed_order(levels, [1e-6, float("nan")]) == 4.0


def test_adiabatic_error_falls_at_fourth_order():
    """Fixed steps per output interval 1, 2, 4 on the retraction's first 2 s: the tip error falls
    with slope ~4 in log-log (measured 3.7 and 4.1 over the full run; fitted here in [3.4, 4.8])."""
    scene = axbeam.load_scene(SCENES / "paper-retraction.toml", {"time.t_end": 2.0})
    pb = Problem(scene)
    ref = simulate(scene, problem=pb, method="cvodes-adams", rtol=1e-13, atol=1e-15)
    frame, x0 = ad.Frame(pb), pb.initial_state()
    steps, errs = [], []
    for s in (1, 2, 4):
        X = ad.run(pb, x0, frame, s)
        steps.append(s)
        errs.append(rel(pb.outputs(pb.t_out, X)[:, 3], ref.tip))
    slope = -np.polyfit(np.log(steps), np.log(errs), 1)[0]
    assert 3.4 < slope < 4.8, (errs, slope)
    assert errs[-1] < 1e-9


def test_adiabatic_tolerance_tightens_the_error():
    """rtol 1e-6 -> 1e-10 on the extension: the estimated and the actual error both fall."""
    pb, ref = problem("paper-extension"), reference("paper-extension")
    loose = simulate(pb.scene, problem=pb, method="adiabatic", rtol=1e-6)
    tight = simulate(pb.scene, problem=pb, method="adiabatic", rtol=1e-10)
    assert tight.stats["nsteps"] > loose.stats["nsteps"]
    assert rel(tight.tip, ref.tip) < rel(loose.tip, ref.tip) / 10
    assert rel(tight.tip, ref.tip) < 1e-9


def test_adiabatic_filon_moments_and_double_integrals():
    """The compiled kernels' mu_p (moments) and double integrals (triple) against brute-force
    quadrature, for frequencies on both sides of the switch between closed forms and series."""
    rng = np.random.default_rng(1)
    u = (rng.normal(size=(1, 3)) + 1j * rng.normal(size=(1, 3))) * np.array([0.05, 0.7, 30.0])
    w = (rng.normal(size=(1, 3)) + 1j * rng.normal(size=(1, 3))) * np.array([0.3, 2.0, 50.0])
    k = u[0][:, None] + w[0][None, :]
    s, ws = np.polynomial.legendre.leggauss(400)
    s, ws = s / 2, ws / 2
    brute = np.einsum("q,qp,qjk->jkp", ws, s[:, None] ** np.arange(4), np.exp(k[None] * s[:, None, None]))
    assert np.max(np.abs(ad.moments(u[0], w[0]) - brute) / np.abs(brute)) < 1e-11
    # double integral: L = a exp(kL s), R = b exp(kR s) with kL_jk + kR_kl additive
    kL, kR = k[None], (-w[0][:, None] + u[0][None, :])[None]
    L0, L1, R0, R1 = (rng.normal(size=(1, 3, 3)) + 0j for _ in range(4))
    got = ad.triple(L0[0], L1[0], u[0], w[0], R0[0], R1[0], -w[0], u[0], u[0], u[0])
    # brute force: T = 2 ∫∫_{s2<s1} L(s1) R(s2) - ∫L ∫R by nested Gauss-Legendre (300 x 300)
    x, wx = np.polynomial.legendre.leggauss(300)
    s1, w1 = x / 2, wx / 2
    s2 = -0.5 + (s1[:, None] + 0.5) * (x[None] + 1) / 2  # inner nodes on [-1/2, s1]
    w2 = (s1[:, None] + 0.5) / 2 * wx[None]
    val = lambda A0, A1, k, t: (A0[0] + A1[0] * t[..., None, None]) * np.exp(k[0] * t[..., None, None])
    Lv, Rv = val(L0, L1, kL, s1), val(R0, R1, kR, s2)
    inner = np.einsum("qr,qrkl->qkl", w2, Rv)
    E = np.einsum("q,qjk,qkl->jl", w1, Lv, inner)
    total = 2 * E - np.einsum("q,qjk->jk", w1, Lv) @ np.einsum("q,qkl->kl", w1, val(R0, R1, kR, s1))
    assert np.max(np.abs(got - total)) < 1e-6 * np.max(np.abs(total))


def test_adiabatic_compiled_step_is_exact_at_fixed_length():
    """At a fixed length the frame is constant and has no couplings (B = 0), so the compiled step
    map (phases, mirrored conjugate rows, assembly V exp(Lambda h) V^-1) must be expm(A h) of the
    flexible rows: measured 1.7e-15 (h = 5 ms) and 3.8e-14 (h = 50 ms, phases to ~30 rad) relative."""
    from scipy.linalg import expm

    pb = problem("free-vibration")
    n, m = pb.n, 2 * pb.n
    frame = ad.Frame(pb)
    for h in (0.005, 0.05):
        edges = 0.3 + h * np.arange(3)
        P, SW, SD, ys = ad.step_maps(frame, edges)
        raw = frame.raw(edges[:1])[0]
        A_p, A_v = raw[: n * n].reshape(n, n), raw[n * n : 2 * n * n].reshape(n, n)
        E = expm(np.block([[np.zeros((n, n)), np.eye(n)], [-A_p, -A_v]]) * h)
        assert np.max(np.abs(P[:, :m, :m] - E)) < 1e-12 * np.max(np.abs(E))
        assert np.allclose(P[:, m], np.r_[np.zeros(m), 1.0], rtol=0, atol=1e-14)
        assert np.max(np.abs(P[:, :m, m])) < 1e-14 and not np.any(SW) and not np.any(SD)


def test_adiabatic_needs_a_prescribed_motion():
    scene = axbeam.load_scene(SCENES / "force-deployment.toml")
    with pytest.raises(SceneError, match="prescribed"):
        simulate(scene, method="adiabatic")
    assert (
        axbeam.load_scene(SCENES / "paper-extension.toml", {"solver.method": "adiabatic"}).solver.method == "adiabatic"
    )


def test_adiabatic_step_batches_match_one_batch(monkeypatch):
    """The step maps built in batches of STEP_CHUNK steps equal those built in one batch (each step
    depends on the motion only): 300 steps in batches of 128 (two full, one partial) against one
    of 300; measured difference 3e-15 relative (the expm scaling is chosen per batch)."""
    pb = problem("paper-retraction")
    frame = ad.Frame(pb)
    edges = np.linspace(pb.t_out[0], pb.t_out[-1], 301)
    batched = ad.step_maps(frame, edges)
    monkeypatch.setattr(ad, "STEP_CHUNK", 10**6)
    whole = ad.step_maps(frame, edges)
    for a, b in zip(batched, whole):
        assert a.shape == b.shape
        assert np.max(np.abs(a - b)) <= 1e-13 * np.max(np.abs(b))


def test_adiabatic_frame_rates_match_finite_differences():
    """The frame's t-derivatives (dA_p/dt, dA_v/dt, xs', xs'', from the table's rates computed in
    numpy) against central differences (h = 1e-4 s) of its own A_p, A_v, xs, xs': measured 1.4e-8
    (retraction, dA_p) and 2e-9 (gravity-damping-inertia, where xs != 0) relative, falling as h^2."""
    for name, pairs in (
        ("paper-retraction", ((0, 3), (1, 4))),
        ("gravity-damping-inertia", ((0, 3), (1, 4), (11, 12), (12, 13))),
    ):
        frame = ad.Frame(problem(name))
        t, h = np.array([0.7, 1.9, 3.1]), 1e-4
        cols = np.cumsum([0] + frame.sizes())
        mid, up, down = frame.raw(t), frame.raw(t + h), frame.raw(t - h)
        for value, rate in pairs:
            fd = (up[:, cols[value] : cols[value + 1]] - down[:, cols[value] : cols[value + 1]]) / (2 * h)
            exact = mid[:, cols[rate] : cols[rate + 1]]
            assert np.max(np.abs(fd - exact)) < 1e-7 * np.max(np.abs(exact)), (name, value, rate)


def test_adiabatic_frame_graph_is_shared_and_keeps_no_numbers():
    """Two scenes of one model and motion with different beam numbers share the frame graph (kept
    per process), and the second scene's frame equals one from a graph built for it alone."""
    name = "paper-retraction"
    other = Problem(axbeam.load_scene(SCENES / f"{name}.toml", {"beam.EI": 150.0}))
    first, second = ad.Frame(problem(name)), ad.Frame(other)
    assert first.f is second.f
    t = np.array([0.3, 2.2])
    fresh = ad._frame_function(other).map(t.size)(t, t, second._table_rates(t))
    shared = second.maps.get(t.size) or second.f.map(t.size)
    for a, b in zip(shared(t, t, second._table_rates(t)), fresh):
        assert np.array_equal(np.asarray(a), np.asarray(b))
    assert not np.allclose(first.raw(t), second.raw(t))


def test_adiabatic_frame_kept_on_the_problem_gives_the_states_of_a_fresh_one(monkeypatch):
    """frame_of keeps one fitted Frame per Problem (and span), as CVODES' integrators are kept: a
    second run on the Problem reuses it, and the runs of two Problems of one model and motion
    (different EI) give bit for bit the states of runs through a Frame built afresh for each."""
    name = "paper-retraction"
    pbs = [problem(name), Problem(axbeam.load_scene(SCENES / f"{name}.toml", {"beam.EI": 150.0}))]
    kept = [simulate(pb.scene, problem=pb, method="adiabatic", rtol=1e-6) for pb in pbs]
    assert ad.frame_of(pbs[0]) is ad.frame_of(pbs[0]) and ad.frame_of(pbs[0]) is not ad.frame_of(pbs[1])
    monkeypatch.setattr(ad, "frame_of", ad.Frame)
    fresh = [simulate(pb.scene, problem=pb, method="adiabatic", rtol=1e-6) for pb in pbs]
    for a, b in zip(kept, fresh):
        assert np.array_equal(a.y, b.y) and a.stats["nsteps"] == b.stats["nsteps"]
    assert not np.allclose(kept[0].tip, kept[1].tip)


def test_adiabatic_error_control_stops_at_a_rounding_floor(monkeypatch):
    """Runs whose differences stop falling on refinement (as the frame's rounding makes them at
    hermite-fe 64 elements) end the refinement with `rounding_limited` in the stats; runs that
    converge at 4th order go on to rtol as before."""
    from types import SimpleNamespace

    t = np.linspace(0.0, 1.0, 11)
    pb = SimpleNamespace(n=1, t_out=t, outputs=lambda t, X: np.ones((t.size, 5)))  # E = 1; W = D = 0
    monkeypatch.setattr(ad, "frame_of", lambda problem: None)

    def runs(floor):
        def run(problem, x0, frame, s, stride=1, forms=True):
            k = 2 * s // stride  # steps per two output intervals
            X = np.zeros((t.size, 4))
            X[:, 0] = np.sin(t) + 1e-7 / k**4 + floor * (-1) ** k.bit_length()
            return X

        return run

    monkeypatch.setattr(ad, "run", runs(1e-6))
    X, stats = ad.adiabatic_flow(pb, np.zeros(4), 1e-12, 10**6)
    assert "rounding_limited" in stats and stats["steps_per_output"] < 1000, stats
    monkeypatch.setattr(ad, "run", runs(0.0))
    X, stats = ad.adiabatic_flow(pb, np.zeros(4), 1e-12, 10**6)
    assert "rounding_limited" not in stats and stats["error_estimate"] <= 1e-12, stats


@pytest.mark.parametrize("name", ["paper-retraction", "paper-extension-material", "gravity-damping-inertia"])
def test_frame_interpolant_matches_direct_evaluation_between_its_nodes(name):
    """Frame._fit accepts its Chebyshev interpolant on the size of the last coefficients (the
    tail); at 41 points between the nodes the interpolant matches a direct evaluation of the frame
    to 1e-12 of each quantity's largest entry (measured <= 3e-14 on these scenes)."""
    pb = problem(name)
    frame = ad.Frame(pb)
    a, b = frame.span
    t = a + (b - a) * (np.arange(41) + 0.37) / 41
    keys = ("d", "B", "V", "W", "ys", "power", "dissipation")
    fitted, direct = frame(t, keys), frame.process(frame.raw(t))
    for key in keys:
        size = np.max(np.abs(direct[key])) or 1.0
        assert np.max(np.abs(fitted[key] - direct[key])) < 1e-12 * size, key


def test_kernel_falls_back_to_the_portable_build(monkeypatch):
    """A compiler that refuses -O3 -march=native (planted) gets the portable -O2 build of the step
    kernel, which gives the same steps (to rounding: measured 2.6e-15 between the two)."""
    from axbeam.errors import BuildError

    real, asked = ad.compile_library, []

    def picky(source, link=(), native=False):
        asked.append(native)
        if native:
            raise BuildError("compiling adiabatic_kernels.c failed: -march=native (planted)")
        return real(source, link)

    monkeypatch.setattr(ad, "compile_library", picky)
    monkeypatch.setattr(ad, "_LIB", None)
    pb = problem("paper-retraction")
    frame, x0 = ad.Frame(pb), pb.initial_state()
    portable = ad.run(pb, x0, frame, 1)
    assert asked == [True, False]
    monkeypatch.setattr(ad, "_LIB", None)
    monkeypatch.setattr(ad, "compile_library", real)
    native = ad.run(pb, x0, frame, 1)
    assert np.max(np.abs(portable - native)) < 1e-12 * np.max(np.abs(native))


def test_frame_entries_in_serial_products_match_clenshaw(monkeypatch):
    """Frame.entries evaluates the interpolants in row pieces whose products have at most
    SERIAL_PRODUCT multiply-adds (OpenBLAS keeps them on one thread: threaded, they made the runs
    2.5-4x slower on a busy 2-core machine). On a planted two-panel interpolant with random
    coefficients, 1001 sorted times (many pieces, the panel edge among them) match numpy's chebval
    (Clenshaw) column by column to 4 K eps sum_k |c_k| (both routes' rounding bound for |x| <= 1, K
    = 40 terms; measured 0.17 of it); every product the entries make stays within SERIAL_PRODUCT."""
    frame = ad.Frame(problem("paper-retraction"))
    frame.entries(np.array([frame.span[0]]), ("d",))  # the fit: the shapes of the quantities
    width = sum(int(np.prod(s)) for s in frame.shapes.values())
    rng = np.random.default_rng(7)
    coef = rng.standard_normal((2, 40, width)) + 1j * rng.standard_normal((2, 40, width))
    a, b = frame.span
    edges = np.array([a, (a + b) / 2, b])
    frame.cheb, frame.columns = (edges, coef), {}
    t = np.sort(np.r_[np.linspace(a, b, 1000), edges[1]])
    keys = ("d", "B", "power")
    shapes = []
    real_matmul = np.matmul

    def spy(x, y, **kw):
        shapes.append((x.shape, y.shape))
        return real_matmul(x, y, **kw)

    monkeypatch.setattr(np, "matmul", spy)
    values, layout = frame.entries(t, keys)
    monkeypatch.setattr(np, "matmul", real_matmul)
    assert len(shapes) > 2 and all(x[0] * x[1] * y[1] <= SERIAL_PRODUCT for x, y in shapes), shapes[:3]
    starts = dict(zip(frame.shapes, np.cumsum([0] + [int(np.prod(s)) for s in frame.shapes.values()])))
    panel = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, 1)
    x = (2 * t - edges[panel] - edges[panel + 1]) / (edges[panel + 1] - edges[panel])
    for key in keys:
        at, idx = layout[key]
        assert idx.size
        for p in (0, 1):
            c = coef[p][:, starts[key] + idx]
            ref = np.polynomial.chebyshev.chebval(x[panel == p], c)  # (columns, times)
            bound = 4 * 40 * np.finfo(float).eps * np.abs(c).sum(axis=0)
            assert np.all(np.abs(values[panel == p, at : at + idx.size] - ref.T) <= bound), (key, p)


def test_a_kinked_motion_fails_with_its_message_not_a_traceback():
    """The aluminium link's l(t) has a kink at t = 0.5 s (dU/dt jumps): the adiabatic method's
    coarse probe diverges there, and its error estimate compared the start alone (0, then
    log2(0): a traceback). It now ends the run with status -1 and a message naming the cure
    (an estimate from one row would have passed a tip 8.8e-6 off BDF and Radau, which agree to
    2e-11)."""
    r = axbeam.simulate(SCENES / "booms" / "aluminium-link.toml", method="adiabatic")
    assert r.status == -1 and "kink in `motion.l`" in r.message and "cvodes-bdf" in r.message
