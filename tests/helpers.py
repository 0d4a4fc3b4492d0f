"""Helpers of the hostile-input, fault and signal tests (the `user` fixture is in conftest.py):
a base scene to vary, a snapshot of a folder to compare byte for byte, and the refusal check."""

from __future__ import annotations

import os
import signal
from pathlib import Path

from axbeam.cli import main


BASE = {
    "": 'name = "hostile"',
    "beam": "rho_A = 0.5\nEI = 100.0\nl0 = 3.0\nM_L = 0.125",
    "modes": 'basis = "clamped-mass"\nn = 2',
    "motion": 'axial = "prescribed"\nl = "2.0"',
    "initial": "xi = [0.01]",
    "solver": "rtol = 1e-10\natol = 1e-12",
    "time": "t_end = 0.02\ndt_out = 0.001",
}


def scene_text(**sections) -> str:
    """The base scene with whole sections replaced (section=None drops it); `top` is the top level."""
    parts = dict(BASE)
    for name, body in sections.items():
        parts["" if name == "top" else name] = body
    return "\n".join((f"[{k}]\n{v}" if k else v) for k, v in parts.items() if v is not None) + "\n"


def snapshot(root: Path) -> dict:
    """Every entry under root: its kind and content (files), target (links) or mode (folders)."""
    seen = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            rel = str(p.relative_to(root))
            if p.is_symlink():
                seen[rel] = ("link", os.readlink(p))
            elif p.is_dir():
                seen[rel] = ("dir", p.stat().st_mode)
            else:
                seen[rel] = ("file", p.read_bytes() if p.stat().st_size < 10_000_000 else p.stat().st_size)
    return seen


def refused(capsys, argv, root: Path, before: dict | None = None, code: int = 2, needle: str = "") -> str:
    """main(argv) ends with `code`, one stderr line, and nothing under root changed."""
    before = snapshot(root) if before is None else before
    got = main([str(a) for a in argv])
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert got == code, err
    assert len(lines) == 1 and lines[0].startswith("axbeam: error: "), err
    assert len(lines[0]) < 600, lines[0]
    assert snapshot(root) == before, "the user's files changed"
    assert needle in lines[0], lines[0]
    return lines[0]


def run_scene(capsys, user, text: str, *extra, needle: str = "", code: int = 2, name="s.toml") -> str:
    path = user / name
    path.write_text(text)
    return refused(capsys, ["run", path, "--out", user / "out", "--quiet", *extra], user, needle=needle, code=code)


def leftovers(*roots: Path) -> list[str]:
    """Staging, scratch and temporary entries under the roots (an interrupted command left them)."""
    bad = []
    for root in roots:
        for dirpath, dirnames, filenames in os.walk(root):
            for name in dirnames + filenames:
                if name.startswith((".gen-", ".cc-", ".axbeam-probe-")) or ".tmp" in name:
                    bad.append(str(Path(dirpath) / name))
    return bad


def catches_sigterm(pid: int) -> bool:
    """The process has a SIGTERM handler installed (/proc/PID/status SigCgt)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    caught = int(next(line for line in status.splitlines() if line.startswith("SigCgt:")).split()[1], 16)
    return bool(caught & (1 << (signal.SIGTERM - 1)))
