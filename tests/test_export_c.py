"""`axbeam export` (alias `export-c`): the scene as a C program with no Python, against axbeam.simulate."""

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import axbeam
from axbeam.cli import main
from axbeam.runtime.integrate.simulate import Problem

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "scenes" / "paper-retraction.toml"
SET = ["--set", "time.t_end=0.5"]

pytestmark = pytest.mark.skipif(
    shutil.which("make") is None or shutil.which("cc") is None, reason="needs make and a C compiler"
)


def _no_python_path(folder: Path) -> str:
    """A PATH holding only the build tools (make, cc and what cc runs), and no python."""
    folder.mkdir()
    for tool in ("make", "cc", "gcc", "as", "ld", "ar", "collect2", "ld.bfd"):
        found = shutil.which(tool)
        if found:
            (folder / tool).symlink_to(found)
    assert shutil.which("python3", path=str(folder)) is None and shutil.which("python", path=str(folder)) is None
    return str(folder)


def _columns(csv: str) -> dict[str, np.ndarray]:
    """simulate's CSV by column name (its header line)."""
    lines = csv.splitlines()
    data = np.loadtxt(lines[1:], delimiter=",", ndmin=2)
    return {name: data[:, j] for j, name in enumerate(lines[0].split(","))}


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    base = tmp_path_factory.mktemp("export")
    out = base / "c"
    assert main(["export", str(SCENE), *SET, "--out", str(out)]) == 0
    env = {"PATH": _no_python_path(base / "bin"), "HOME": str(base), "LANG": "C"}
    make = subprocess.run(["make", "-C", str(out)], capture_output=True, text=True, env=env)
    assert make.returncode == 0, make.stderr
    return out, make.stdout + make.stderr


def test_no_warnings_from_our_files(built):
    out, log = built
    kinds = ("table", "motion", "scene", "solver", "outputs")
    ours = ["simulate.c"] + [p.name for k in kinds for p in out.glob(f"*_{k}.c")]
    assert len(ours) == 6
    for name in ours:
        assert not re.search(re.escape(name) + r":\d+:\d+: (warning|error)", log), log
    assert "warning" not in log, log
    assert "-Wall -Wextra -O2" in log


def test_tip_matches_axbeam_simulate(built):
    out, _ = built
    scene = axbeam.load_scene(SCENE, {"time.t_end": 0.5})
    ref = axbeam.simulate(scene)
    run = subprocess.run(
        [str(out / "simulate"), "--columns", "tip", "20"], capture_output=True, text=True, check=True, env={}
    )
    assert run.stdout.startswith("t,tip\n")
    t, tip = np.loadtxt(run.stdout.splitlines(), delimiter=",", skiprows=1).T
    np.testing.assert_allclose(t, ref.t, rtol=0, atol=1e-15)
    err = np.max(np.abs(tip - ref.tip)) / np.max(np.abs(ref.tip))
    print(f"C RK4 (20 steps per output) vs axbeam.simulate: max|tip error| / max|tip| = {err:.3g}")
    assert err < 1e-6
    default = subprocess.run([str(out / "simulate"), "--columns", "tip"], capture_output=True, text=True, check=True)
    tip_d = np.loadtxt(default.stdout.splitlines(), delimiter=",", skiprows=1)[:, 1]
    assert np.max(np.abs(tip_d - ref.tip)) / np.max(np.abs(ref.tip)) < 1e-6


def test_coef_matches_table(built):
    out, _ = built
    prob = Problem(axbeam.load_scene(SCENE, {"time.t_end": 0.5}))
    lo, hi = prob.table.l_range
    worst = worst_d = 0.0
    for l in np.linspace(lo, hi, 5)[::-1]:
        run = subprocess.run(
            [str(out / "simulate"), "--coef", repr(float(l))], capture_output=True, text=True, check=True
        )
        c, dc = np.loadtxt(run.stdout.splitlines()).T
        ref, dref = prob.table(l), prob.table.d_l(l)
        big = np.abs(ref) > 1e-12 * np.max(np.abs(ref))  # entry-wise, but not of rounding noise
        worst = max(worst, np.max(np.abs(c - ref)[big] / np.abs(ref)[big]))
        worst_d = max(worst_d, np.max(np.abs(dc - dref)) / np.max(np.abs(dref)))
    print(f"coef vs Problem.table: {worst:.3g}, dcoef vs d_l: {worst_d:.3g} (entry-wise relative; d: to the max entry)")
    assert worst < 1e-14 and worst_d < 1e-12
    bad = subprocess.run([str(out / "simulate"), "--coef", repr(hi * 1.01)], capture_output=True, text=True)
    assert bad.returncode == 2


def test_public_header_is_plain_c_and_names_carry_the_hash(built):
    """One public header of double arrays (no CasADi types) documenting inputs and outputs with
    units; every exported symbol and the library carry the model's hash."""
    out, _ = built
    key = axbeam.model(axbeam.load_scene(SCENE, {"time.t_end": 0.5})).key
    digest = key.rsplit("-", 1)[-1]
    (header,) = out.glob("*scene.h")
    prefix = header.name[: -len("scene.h")]
    assert digest in prefix
    text = header.read_text()
    code = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    assert "casadi" not in code.lower() and "#include" not in code
    for needle in ("[m]", "[s]", "[m/s]", "xdot", "scene_x0", "scene_rhs", "scene_tip", "Each returns 0"):
        assert needle in text, needle
    assert (out / f"lib{prefix}scene.a").is_file()
    nm = shutil.which("nm")
    if nm:
        names = subprocess.run(
            [nm, "-g", "--defined-only", str(out / f"lib{prefix}scene.a")], capture_output=True, text=True, check=True
        ).stdout
        symbols = [line.split()[-1] for line in names.splitlines() if len(line.split()) == 3]
        assert symbols and all(digest in sym for sym in symbols), [s_ for s_ in symbols if digest not in s_]


def test_export_c_is_an_alias(tmp_path):
    assert main(["export-c", str(SCENE), *SET, "--out", str(tmp_path / "c")]) == 0
    assert (tmp_path / "c" / "Makefile").is_file()


def test_refuses_nonempty_out(tmp_path, capsys):
    (tmp_path / "x").write_text("mine")
    assert main(["export-c", str(SCENE), *SET, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not empty" in err[0]
    assert (tmp_path / "x").read_text() == "mine" and len(list(tmp_path.iterdir())) == 1


def test_force_table_scene_exports_and_matches(tmp_path):
    """A force-driven scene with motion.F_table: the table goes into the C motion function as data
    (casadi low + index); simulate's tip against axbeam.simulate (measured 2.9e-9 of max|tip|)."""
    t = np.linspace(0, 1, 101)
    np.savetxt(tmp_path / "F.csv", np.c_[t, 0.6 * np.sin(np.pi * t / 2)], delimiter=",", header="t,F", comments="")
    force = ROOT / "scenes" / "force-deployment.toml"
    sets = ["modes.n=2", "time.t_end=1", "time.dt_out=0.01", f"motion.F_table={tmp_path / 'F.csv'}"]
    assert main(["export", str(force), *[a for s in sets for a in ("--set", s)], "--out", str(tmp_path / "c")]) == 0
    make = subprocess.run(["make", "-C", str(tmp_path / "c")], capture_output=True, text=True)
    assert make.returncode == 0 and "warning" not in make.stdout + make.stderr, make.stderr
    run = subprocess.run([str(tmp_path / "c" / "simulate")], capture_output=True, text=True, check=True)
    tip = _columns(run.stdout)["tip"]
    ref = axbeam.simulate(axbeam.load_scene(force, sets))
    assert np.max(np.abs(tip - ref.tip)) / np.max(np.abs(ref.tip)) < 3e-8
