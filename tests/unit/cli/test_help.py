"""`axbeam --help`, `-h` and `axbeam SUB --help` for every sub-command: exit 0, the usage line,
every option of the sub-command named, nothing on stderr (issue 20: a "%" in a help text made
argparse crash on `axbeam --help`)."""

import argparse
import shutil
import subprocess
import sys

import pytest

from axbeam.cli import build_parser, main


def _commands() -> dict[str, argparse.ArgumentParser]:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


COMMANDS = _commands()


def test_every_command_is_listed():
    """The list the parametrised test below runs over is the parser's own, and holds them all."""
    assert {
        "run",
        "accuracy",
        "keys",
        "derive",
        "paper",
        "modes",
        "floquet",
        "cache",
        "linearize",
        "sweep",
        "fit",
        "export",
        "export-c",
        "optimize",
        "mpc",
    } <= set(COMMANDS)


@pytest.mark.parametrize("flag", ["--help", "-h"])
def test_top_level_help(capsys, flag):
    assert main([flag]) == 0
    out, err = capsys.readouterr()
    assert out.startswith("usage: axbeam") and err == ""
    for name in COMMANDS:
        assert name in out, name


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_sub_command_help(capsys, command):
    assert main([command, "--help"]) == 0
    out, err = capsys.readouterr()
    prog = COMMANDS[command].prog  # an alias (export-c) shows its command's name
    assert prog.startswith("axbeam ") and out.startswith(f"usage: {prog}") and err == ""
    for action in COMMANDS[command]._actions:
        for option in action.option_strings:
            assert option in out, (command, option)


def test_installed_command_help():
    """The console script itself (what a user types), in a fresh process."""
    exe = shutil.which("axbeam")
    cmd = [exe] if exe else [sys.executable, "-m", "axbeam"]
    res = subprocess.run([*cmd, "--help"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and res.stdout.startswith("usage: axbeam") and res.stderr == ""
