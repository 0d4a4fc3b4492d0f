"""SIGINT and SIGTERM end every command promptly (issue 20, item 6): exit status 130 / 143 within
a few seconds, nothing on stderr after the signal but the one line `axbeam: interrupted` (no
traceback, none of CVODES' or CasADi's reports of the failure the signal made inside their C
code), no process of the command left behind, and the user's folder as it was (outputs are staged
under a temporary name and renamed; an interrupted command leaves neither half a file nor the
staging folder).

Each case starts the console command (`python -m axbeam`) in its own session in a temporary
folder, waits until it demonstrably works (its signal handler installed, then a progress line on
stderr or a fixed delay past its set-up), sends the signal to its process only and measures the
time to its exit. The in-process signal points of `axbeam run` are in tests/hostile/test_hostile.py.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import catches_sigterm, leftovers, snapshot

ROOT = Path(__file__).resolve().parents[2]
SCENES = ROOT / "scenes"
MATERIAL = SCENES / "paper-retraction-material.toml"
GRAVITY = SCENES / "gravity-damping-inertia.toml"
MESSAGE = "axbeam: interrupted\n"
STOPPED_WITHIN = 5.0  # s from the signal to the exit (measured 0.1 to 1.5 s on 2 loaded cores)
OCP_SCENE = """name = "ocp-small"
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
"""


class Command:
    """`python -m axbeam ARGV` in folder, in a session of its own; stderr read as it comes."""

    def __init__(self, argv, folder: Path, env=None):
        env = dict(os.environ, MPLBACKEND="Agg", **(env or {}))
        # a shell without job control starts background jobs with SIGINT ignored, and Python then
        # keeps it ignored: the command gets the default disposition, as in a terminal
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "axbeam", *map(str, argv)],
            cwd=folder,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            start_new_session=True,
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )
        self.err, self._lock = [], threading.Lock()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for chunk in iter(lambda: os.read(self.proc.stderr.fileno(), 4096), b""):
            with self._lock:
                self.err.append(chunk)

    def stderr(self) -> str:
        with self._lock:
            return b"".join(self.err).decode(errors="replace")

    def wait_for(self, ready, timeout: float = 60.0):
        """Until main() has installed its handler and ready(stderr so far) holds."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and self.proc.poll() is None:
            if catches_sigterm(self.proc.pid) and ready(self.stderr()):
                return
            time.sleep(0.05)
        self.kill()
        pytest.fail(f"not ready within {timeout} s (exit {self.proc.returncode}): {self.stderr()[-800:]}")

    def stop(self, sig) -> tuple[float, str, str]:
        """Send sig; (seconds to the exit, stderr before the signal, stderr after it)."""
        before = self.stderr()
        t0 = time.monotonic()
        self.proc.send_signal(sig)
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.kill()
            pytest.fail(f"still running 30 s after {sig!r}: {self.stderr()[-800:]}")
        elapsed = time.monotonic() - t0
        self._reader.join(5)
        after = self.stderr()
        assert after.startswith(before)
        return elapsed, before, after[len(before) :]

    def kill(self):
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()

    def session_left(self) -> list[int]:
        """Processes still in the command's session (its worker processes), after it ended."""
        left = []
        for entry in Path("/proc").iterdir():
            if entry.name.isdigit():
                try:
                    fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
                except (OSError, IndexError):
                    continue
                if int(fields[3]) == self.proc.pid and fields[0] != "Z":
                    left.append(int(entry.name))
        return left


def _bars(text: str) -> str:
    """text without tqdm's progress segments (`NAME: ... \\r`, redrawn in place) that were written
    before the signal but read after it."""
    while "\r" in text.split("\n", 1)[0]:
        text = text.split("\r", 1)[1]
    return text


def interrupted(cmd: Command, sig, folder: Path, before: dict, progress: str | None = None) -> float:
    """cmd stopped by sig: its exit status, the one line, no traceback, no process left, folder as
    it was. Returns the seconds from the signal to the exit."""
    elapsed, prior, after = cmd.stop(sig)
    err = prior + after
    assert cmd.proc.returncode == 128 + sig, err
    assert elapsed < STOPPED_WITHIN, (elapsed, err)
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    if progress is None:  # nothing but the one line, ever
        assert err == MESSAGE, err
    else:  # the progress bar, then the one line of its own
        assert all(seg.startswith(progress) or not seg.strip() for seg in prior.replace("\r", "\n").split("\n")), prior
        assert _bars(after) in (MESSAGE, "\n" + MESSAGE), after
    time.sleep(0.2)
    assert not cmd.session_left(), cmd.session_left()
    assert snapshot(folder) == before and not leftovers(folder)
    print(f"{sig.name}: exit {cmd.proc.returncode} {elapsed:.2f} s after the signal")
    return elapsed


def delay(seconds: float):
    """ready() that holds `seconds` after the handler was first seen installed."""
    start = []

    def ready(_err):
        start.append(time.monotonic())
        return time.monotonic() - start[0] >= seconds

    return ready


@pytest.fixture
def folder(tmp_path):
    (tmp_path / "notes.txt").write_text("the user's notes")
    return tmp_path


def test_long_run_with_a_large_l_table(folder):
    """`run` of 200 000 table rows over 20 s: SIGTERM during the integration (CVODES inside the
    CasADi interpolant's calls; once, a swallowed signal made the run retry in chunks for minutes)."""
    t = np.linspace(0.0, 20.0, 200_000)
    np.savetxt(folder / "l.csv", np.c_[t, 1.5 + 0.1 * np.sin(t)], delimiter=",", header="t,l", comments="", fmt="%.10g")
    (folder / "s.toml").write_text(TABLE_SCENE)
    before = snapshot(folder)
    cmd = Command(["run", "s.toml", "--out", "out", "--quiet"], folder)
    cmd.wait_for(delay(3.0))
    interrupted(cmd, signal.SIGTERM, folder, before)


TABLE_SCENE = """name = "table"
[beam]
rho_A = 0.5
EI = 100.0
l0 = 3.0
M_L = 0.125
[modes]
basis = "clamped-mass"
n = 2
[motion]
axial = "prescribed"
l_table = "l.csv"
[initial]
xi = [0.01]
[time]
t_end = 20.0
dt_out = 0.01
"""


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_floquet_inside_the_cvodes_monodromy(folder, sig):
    """A 370 s period: the signal lands in CVODES' right-hand side (a CasADi callback), which
    reports "rhs failed: KeyboardInterrupt" on its own; only the one line is left."""
    before = snapshot(folder)
    cmd = Command(["floquet", MATERIAL, "--period", "370", "--set", "motion.l=1.5", "--json"], folder)
    cmd.wait_for(delay(3.5))
    interrupted(cmd, sig, folder, before)


def test_floquet_chart_on_two_worker_processes(folder):
    """The chart's workers: SIGTERM to the command ends them too (none left in its session) and
    their CVODES reports do not reach stderr. 320 points, so that the signal 4 s in lands while
    they run (80 sometimes ended first with a warm cache)."""
    before = snapshot(folder)
    cmd = Command(
        [
            "floquet",
            MATERIAL,
            "--lm",
            "1.5",
            "--chart",
            "a=0:0.05:16,Omega=1.9:2.1:20",
            "--out",
            "chart",
            "--jobs",
            "2",
        ],
        folder,
    )
    cmd.wait_for(delay(4.0))
    interrupted(cmd, signal.SIGTERM, folder, before)


def test_fit_inside_the_sensitivity_integration(folder):
    """`fit` of a synthetic tip signal: SIGINT in CVODES' forward sensitivities (CasADi dumps the
    integrator's inputs when a callback fails: none of it reaches stderr); no fit.json."""
    t = np.linspace(0.0, 0.3, 61)
    np.savetxt(
        folder / "tip.csv", np.c_[t, 0.01 * np.cos(40 * t) * np.exp(-t)], delimiter=",", header="t,tip", comments=""
    )
    before = snapshot(folder)
    cmd = Command(
        [
            "fit",
            GRAVITY,
            "--data",
            "tip.csv",
            "--params",
            "EI,kv,M_L",
            "--out",
            "fit",
            "--set",
            "time.t_end=0.3",
            "--set",
            "time.dt_out=0.005",
            "--set",
            "beam.EI=110",
        ],
        folder,
    )
    cmd.wait_for(delay(8.0))
    interrupted(cmd, signal.SIGINT, folder, before)


def test_optimize_during_ipopt_iterations_is_interrupted_not_failed(folder):
    """SIGINT after IPOPT's second iteration (its progress bar on stderr): exit 130 and the one
    line, not "optimize failed ... no solution within the limits"; no summary.json."""
    (folder / "s.toml").write_text(OCP_SCENE)
    before = snapshot(folder)
    cmd = Command(["optimize", "s.toml", "--out", "out"], folder)
    cmd.wait_for(lambda err: "IPOPT: 2it" in err, timeout=80)
    interrupted(cmd, signal.SIGINT, folder, before, progress="IPOPT:")


def test_cvodes_shooting_during_its_sensitivities_is_interrupted_not_failed(folder):
    """cvodes-shooting (issue 23 item 5): SIGTERM after IPOPT's second iteration, while CVODES
    integrates the intervals and their sensitivities inside IPOPT's callbacks: exit 143 within
    the grace, the one line, never reported as infeasible, nothing written."""
    (folder / "s.toml").write_text(OCP_SCENE)
    before = snapshot(folder)
    cmd = Command(["optimize", "s.toml", "--out", "out", "--set", "ocp.transcription=cvodes-shooting"], folder)
    cmd.wait_for(lambda err: "IPOPT: 2it" in err, timeout=120)
    interrupted(cmd, signal.SIGTERM, folder, before, progress="IPOPT:")


def test_optimize_during_the_set_up_of_a_large_transcription(folder):
    """ocp.T = 20 s: 10 100 RK4 steps, tens of seconds of set-up (the transcription in Python, then
    IPOPT's set-up in one C call, which a watcher ends after its grace). SIGTERM 4 s in, before the
    first iteration."""
    (folder / "s.toml").write_text(OCP_SCENE)
    before = snapshot(folder)
    cmd = Command(["optimize", "s.toml", "--out", "out", "--set", "ocp.T=20"], folder)
    cmd.wait_for(delay(4.0))
    assert "1it" not in cmd.stderr()
    interrupted(cmd, signal.SIGTERM, folder, before, progress="IPOPT:")


def test_optimize_refuses_a_transcription_beyond_the_limit_up_front(folder):
    """`--set ocp.T=1e6` asked for 5e8 RK4 steps and grew ~3 MB/s: now exit 2 at once, one line
    naming the limit, nothing written."""
    (folder / "s.toml").write_text(OCP_SCENE)
    before = snapshot(folder)
    t0 = time.monotonic()
    r = subprocess.run(
        [sys.executable, "-m", "axbeam", "optimize", "s.toml", "--out", "out", "--quiet", "--set", "ocp.T=1e6"],
        cwd=folder,
        capture_output=True,
        text=True,
        timeout=60,
        env=dict(os.environ, MPLBACKEND="Agg"),
    )
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert "ocp.T" in lines[0] and "the limit is 20000" in lines[0], lines[0]
    assert time.monotonic() - t0 < 30
    assert snapshot(folder) == before


def test_sweep_on_two_worker_processes(folder):
    """`sweep` of 32 runs on 2 workers: SIGINT to the command (its workers ignore a terminal's
    Ctrl-C and are ended by it): 130, no worker left, no sweep.csv. The runs are long (t_end 7.5 s,
    as long as the scene's motion allows: ~40 s of work) so that the signal 5 s in lands while they
    run, also with a warm cache (with t_end 3 s the sweep sometimes ended first)."""
    before = snapshot(folder)
    cmd = Command(
        [
            "sweep",
            GRAVITY,
            "--grid",
            "beam.EI=80:120:8,beam.M_L=0:0.25:4",
            "--set",
            "time.t_end=7.5",
            "--jobs",
            "2",
            "--out",
            "sweep",
        ],
        folder,
    )
    cmd.wait_for(delay(5.0))
    interrupted(cmd, signal.SIGINT, folder, before)


COLLOCATION = ["--set", "ocp.transcription=collocation", "--set", "ocp.intervals=17", "--set", "ocp.elements=3"]


def test_collocation_optimize_during_the_compile_of_its_nlp(folder, tmp_path_factory):
    """Collocation (issue 23): SIGTERM 0.5 s after the command says it compiles the NLP's
    collocation element (gcc on the element's C, 3 s), in a cache of its own so that the element is
    never cached by another test (the library's name no longer depends on the mesh): exit 143
    within 3 s, the one line last, no traceback, the folder as it was."""
    (folder / "s.toml").write_text(OCP_SCENE)
    before = snapshot(folder)
    cache = tmp_path_factory.mktemp("own-cache")
    cmd = Command(["optimize", "s.toml", "--out", "out", *COLLOCATION], folder, {"AXBEAM_CACHE": str(cache)})
    compiling = []

    def ready(err):
        if "compiling the NLP's collocation element" in err and not compiling:
            compiling.append(time.monotonic())
        return bool(compiling) and time.monotonic() - compiling[0] >= 0.5

    cmd.wait_for(ready, timeout=120)
    elapsed, prior, after = cmd.stop(signal.SIGTERM)
    assert cmd.proc.returncode == 143, prior + after
    assert elapsed < 3.0, (elapsed, prior + after)
    assert "Traceback" not in prior + after and (prior + after).endswith(MESSAGE), prior + after
    assert "iterations" not in after and "failed" not in after, after  # never reported as infeasible
    time.sleep(0.2)
    assert not cmd.session_left() and snapshot(folder) == before and not leftovers(folder)
    print(f"SIGTERM: exit 143 {elapsed:.2f} s after the signal; stderr before: {prior.strip()[-200:]!r}")


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupt_inside_an_import_still_exits_with_its_status(tmp_path, sig, code):
    """A Ctrl-C that lands while numpy or scipy is imported runs inside PyRun_String, which leaves
    CPython's record of an unhandled KeyboardInterrupt set although main() handles it: the process
    then killed itself with SIGINT (status -2; 7 of 8 runs signalled 0.3 s after start on a loaded
    machine). Planted here deterministically: an interrupt raised inside PyRun_SimpleString, then
    the command's own exit path, run as `python -m` runs axbeam (a script's SystemExit ends the
    process before CPython looks at the record; `-m` returns through Py_RunMain, which does)."""
    script = tmp_path / "planted.py"
    script.write_text(
        "import ctypes, sys\n"
        "from axbeam import interrupt\n"
        "from axbeam.cli.app import main\n"
        "import axbeam.cli.app as app\n"
        "def planted(args):\n"
        "    ctypes.pythonapi.PyRun_SimpleString(b'raise KeyboardInterrupt')  # sets the record, prints\n"
        f"    interrupt.handler({int(sig)}, None)\n"
        "app._lazy = lambda module, name, hub=True: planted\n"
        "sys.exit(main(['keys']))\n"
    )
    proc = subprocess.run([sys.executable, "-m", "planted"], cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert proc.returncode == code, (proc.returncode, proc.stderr[-400:])
    assert proc.stderr.strip().splitlines()[-1] == "axbeam: interrupted"


def test_a_stopped_pool_leaves_no_resource_tracker_report_on_stderr(tmp_path):
    """A sweep or chart stopped while its pool's semaphores are live (its workers killed, the
    command ending hard after the grace) let multiprocessing's resource tracker print "There appear
    to be N leaked semaphore objects" after our one line (failed once in .ci/run at load 5). Pool
    children started under `pool_children` run the tracker with that report off; the
    control without it shows the report (so the check can fail)."""
    script = tmp_path / "pool.py"
    script.write_text(
        "import contextlib, multiprocessing as mp, os, sys\n"
        "from concurrent.futures import ProcessPoolExecutor\n"
        "if __name__ == '__main__':\n"
        "    from axbeam.runtime.studies.sweep import pool_children\n"
        "    quiet = pool_children() if sys.argv[1] == 'quiet' else contextlib.nullcontext()\n"
        "    with quiet:\n"
        "        pool = ProcessPoolExecutor(2, mp_context=mp.get_context('spawn'))\n"
        "        pool.submit(abs, 1).result()\n"
        "        for p in pool._processes.values():\n"
        "            p.kill()\n"
        "    os._exit(130)\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}
    for mode, reports in (("control", True), ("quiet", False)):
        # run() returns when every holder of the stderr pipe is gone: the tracker, which outlives the parent
        proc = subprocess.run([sys.executable, str(script), mode], capture_output=True, text=True, env=env, timeout=60)
        assert proc.returncode == 130
        assert ("leaked semaphore" in proc.stderr) is reports, (mode, proc.stderr[-300:])
