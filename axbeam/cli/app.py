"""The `axbeam` command's parser, `main` and signal handling.

Exit status: 0 ok, 2 bad input (any `AxbeamError`, or a bad command line),
reported as one line `axbeam: error: <message>` on stderr, without a traceback.
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from axbeam import interrupt
from axbeam.errors import AxbeamError

__all__ = ["main", "build_parser"]

EXIT_OK, EXIT_BAD_INPUT = 0, 2


_Terminated = interrupt.Terminated  # SIGTERM, raised like Ctrl-C (status 143): axbeam/interrupt.py


def _interrupt_in(exc: BaseException):
    """The KeyboardInterrupt (SIGINT, or SIGTERM as _Terminated) behind exc, or None. A signal that
    lands inside a C extension's callback (casadi's SWIG layer) surfaces as a SystemError whose
    cause is the interrupt; one that the C code turned into its own error (CVODES' "right-hand side
    failed", IPOPT's NonIpopt_Exception_Thrown) is known from the record in axbeam.interrupt."""
    if interrupt.received() is not None:
        return interrupt.exception()
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def _lazy(module: str, name: str, hub: bool = True):
    """A command handler imported only when its command runs (keeps `axbeam --help` fast);
    hub=False: the command refuses a scene with a rotating hub (it does not model one yet)."""

    def handler(args):
        import importlib

        if not hub:
            refuse_hub(args)
        return getattr(importlib.import_module(module), name)(args)

    return handler


def refuse_hub(args) -> None:
    """SceneError (exit 2) for a scene with a rotating hub in a command that does not model it."""
    from axbeam.runtime.system.hub import check_supported
    from axbeam.scene import load_scene

    if getattr(args, "scene", None) is not None:
        command = getattr(args, "command", None) or "this command"
        check_supported(load_scene(args.scene, getattr(args, "set", None) or ()), f"`axbeam {command}`")


class _UsageError(Exception):
    """argparse's complaint, turned into our one-line error instead of SystemExit."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise _UsageError(f"{message} (see `{self.prog} --help`)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="axbeam",
        description="Flexible beams sliding through a prismatic joint.",
        epilog="Scene keys, outputs and units: docs/scenes.md (or `axbeam keys`); the physics: docs/model.md.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def out_arg(p, help="output folder"):
        p.add_argument("--out", required=True, metavar="DIR", help=help)

    def scene_args(p, overrides=True):
        p.add_argument("scene", metavar="SCENE.toml", help="scene file (docs/scenes.md; `axbeam keys` lists the keys)")
        if overrides:
            p.add_argument(
                "--set",
                action="append",
                default=[],
                metavar="KEY=VALUE",
                help="override a scene key, e.g. --set modes.n=8 (repeatable)",
            )

    p = sub.add_parser(
        "run",
        help="simulate one scene",
        description="Simulate one scene and write trajectory.csv, summary.json and PNG plots into DIR.",
        epilog="Every scene key with its default, unit and allowed range, the expression "
        "grammar and the output columns with their units: docs/scenes.md in the "
        "repository, or `axbeam keys`. The physics and conventions: docs/model.md.",
    )
    scene_args(p)
    out_arg(p)
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--animate", action="store_true", help="also shape.gif, an animation of the deflected beam")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    p.set_defaults(handler=_lazy("axbeam.cli.run", "run"))

    p = sub.add_parser(
        "accuracy",
        help="error against wall time over a grid of model knobs",
        description="Run the scene over a grid of knobs (basis, n, elements, effects, "
        "method, rtol) from one physical initial state and write accuracy.csv, "
        ".json, .md and .png into DIR (runtime/studies/accuracy.py).",
    )
    scene_args(p)
    out_arg(p)
    p.add_argument(
        "--grid",
        action="append",
        default=None,
        metavar="FAMILY[=VALUES]",
        help="clamped-mass[=1-8], hermite-fe[=2,4,...,64 elements], effects, method, rtol (repeatable; default: all)",
    )
    p.add_argument(
        "--budget",
        type=float,
        default=300.0,
        metavar="SECONDS",
        help="stop starting runs after this many seconds (default 300)",
    )
    p.set_defaults(handler=_lazy("axbeam.cli.accuracy", "accuracy"))

    p = sub.add_parser("keys", help="list the scene keys: default, unit, allowed values (docs/scenes.md)")
    p.add_argument("--markdown", action="store_true", help="the Markdown tables of docs/scenes.md")
    p.set_defaults(handler=_lazy("axbeam.cli.info", "keys"))

    p = sub.add_parser("derive", help="derive and generate the model of a scene")
    p.add_argument(
        "scene", metavar="SCENE.toml", nargs="?", help="scene file (docs/scenes.md; `axbeam keys` lists the keys)"
    )
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a scene key (repeatable)")
    p.add_argument("--force", action="store_true", help="regenerate even if the manifest matches")
    p.add_argument(
        "--update",
        action="store_true",
        help="rewrite generated/ to exactly the shipped scenes' models (developers: after a change to derive/)",
    )
    p.set_defaults(handler=_lazy("axbeam.cli.derive", "derive"))

    p = sub.add_parser("paper", help="regenerate the paper's figures from the shipped scenes")
    out_arg(p)
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(handler=_lazy("axbeam.cli.paper", "paper"))

    p = sub.add_parser("modes", help="mode roots and frequencies of a scene's basis at one length")
    scene_args(p)
    p.add_argument("--l", type=float, metavar="L", help="length in (0, l0] (default: l at t = 0)")
    p.add_argument("--n", type=int, metavar="N", help="number of modes (default: the scene's modes.n)")
    p.add_argument(
        "--json", action="store_true", help='print {"l": L, "beta": [...], "omega": [...], "f": [...], "zeta": [...]}'
    )
    p.set_defaults(handler=_lazy("axbeam.cli.info", "modes"))

    p = sub.add_parser("floquet", help="Floquet multipliers of the vibration along a periodic prescribed l(t)")
    scene_args(p)
    p.add_argument("--period", type=float, metavar="P", help="period of l(t) in s (one point)")
    p.add_argument("--json", action="store_true", help='print {"period", "modulus", "multipliers", ...}')
    p.add_argument(
        "--chart",
        metavar="a=A0:A1:NA,Omega=W0:W1:NW",
        help="a stability chart of l = LM - a cos(Omega t), Omega in units of omega_1(LM): "
        "chart.csv, chart.png, chart.json in --out DIR",
    )
    p.add_argument("--lm", type=float, metavar="LM", help="mean length of the chart [m]")
    p.add_argument("--out", metavar="DIR", help="output folder of the chart")
    p.add_argument("--jobs", type=int, metavar="J", help="worker processes of the chart (default: CPU count)")
    p.set_defaults(handler=_lazy("axbeam.cli.floquet", "floquet"))

    p = sub.add_parser(
        "cache",
        help="where the compile cache is and how big; --clear or --older-than DAYS prunes it",
        description="The compile cache ($AXBEAM_CACHE, default ~/.cache/axbeam) holds compiled "
        "libraries and models that are rebuilt when missing; it only grows unless pruned.",
    )
    p.add_argument("--clear", action="store_true", help="remove every entry axbeam wrote")
    p.add_argument("--older-than", type=float, metavar="DAYS", help="remove entries unused for DAYS days")
    p.set_defaults(handler=_lazy("axbeam.cli.info", "cache"))

    p = sub.add_parser(
        "linearize",
        help="state-space (A, B, C, D) of the scene frozen at one length",
        description="Linearise the force-driven scene at rest (static equilibrium) at length L: "
        "input F (and tau with a torque-driven hub), outputs tip and M_root; writes linearize.json, "
        "A/B/C/D.csv, bode.png, frequencies.csv/.png (natural frequencies against l; a torque-driven hub's "
        "swing apart as f_hub) into DIR.",
    )
    scene_args(p)
    p.add_argument("--l", type=float, required=True, metavar="L", help="length in (0, l0] [m]")
    p.add_argument("--lengths", metavar="LO:HI:COUNT", help="lengths of the frequency plot (default 0.2 l0:l0:25)")
    out_arg(p)
    p.set_defaults(handler=_lazy("axbeam.cli.linearize", "linearize"))

    p = sub.add_parser(
        "sweep",
        help="run a grid of scenes: sweep.csv (max tip, root moment, energy error, time)",
        description="Run the scene at every point of a grid of keys (KEY=START:STOP:COUNT, comma "
        "separated) on worker processes or a Dask cluster; writes sweep.csv, sweep.png, "
        "sweep.json into DIR.",
    )
    scene_args(p)
    p.add_argument("--grid", required=True, metavar="KEY=A:B:N[,KEY=A:B:N...]", help="the swept keys")
    out_arg(p)
    p.add_argument("--jobs", type=int, metavar="J", help="worker processes (default: CPU count; 1: in-process)")
    p.add_argument(
        "--dask",
        metavar="ADDRESS",
        help="run the tasks on a Dask scheduler (tcp://HOST:PORT, or `local` for a LocalCluster of --jobs workers)",
    )
    p.set_defaults(handler=_lazy("axbeam.cli.sweep", "sweep"))

    p = sub.add_parser(
        "fit",
        help="estimate beam numbers from a measured tip signal (least squares, 95 %% intervals)",
        description="Least squares on the tip deflection of a prescribed-motion scene, sensitivities "
        "by CVODES through CasADi; fit.json ({NAME: {value, ci95}}) and fit.png in DIR. "
        "The scene's values (and --set) are the starting point.",
    )
    scene_args(p)
    p.add_argument(
        "--data", required=True, metavar="TIP.csv", help="CSV with a header naming columns t [s] and tip [m]"
    )
    p.add_argument("--params", required=True, metavar="NAMES", help="comma-separated: EI, rho_A, kv, M_L, J_L, g")
    out_arg(p)
    p.set_defaults(handler=_lazy("axbeam.cli.fit", "fit"))

    p = sub.add_parser(
        "export",
        aliases=["export-c"],
        help="the scene as C with no Python: model, table, motion, integrators, simulate.c",
        description="Write the model's C, the scene's coefficient table, motion and output columns as C, "
        "a plain-C API with Radau IIA (stiff-safe, error control) and RK4, simulate.c (prints every "
        "output column; --columns, --rtol, --method) and a Makefile into DIR (docs/export.md).",
    )
    scene_args(p)
    out_arg(p, "output folder (new or empty)")
    p.add_argument(
        "--fmu", action="store_true", help="also DIR/<scene name>.fmu (FMI 2.0, model exchange and co-simulation)"
    )
    p.add_argument(
        "--drive",
        choices=("scene", "rate"),
        default="scene",
        help="scene: the scene's motion compiled in (default); rate: a prescribed scene's length rate as the "
        "inputs U_in, dUdt_in (l a state; docs/export.md)",
    )
    p.set_defaults(handler=_lazy("axbeam.cli.export", "export"))

    p = sub.add_parser(
        "optimize",
        help="rest-to-rest deployment by optimal control ([ocp] table), re-simulated",
        description="Solve the scene's [ocp] problem (multiple shooting, IPOPT) from static "
        "equilibrium at l(0) to static equilibrium at ocp.l_end; re-run the optimal F "
        "and the rigid-body baseline through the runtime; write control.csv, "
        "trajectory.csv, baseline.csv, summary.json and optimize.png into DIR.",
    )
    scene_args(p)
    out_arg(p)
    p.add_argument("--no-plots", action="store_true", help="skip optimize.png")
    p.add_argument("--quiet", action="store_true", help="no iteration display or summary")
    p.set_defaults(handler=_lazy("axbeam.cli.optimize", "optimize"))  # refuses all but a torque hub itself

    p = sub.add_parser(
        "mpc",
        help="closed-loop deployment: the [ocp] problem re-solved from a perturbed plant's state ([mpc] table)",
        description="Receding-horizon control: re-solve the scene's [ocp] problem by collocation every "
        "ocp.T / mpc.steps from the measured state of a plant that is the scene at modes.n + "
        "mpc.plant_extra_modes with EI and M_L off by mpc.EI_error, mpc.M_L_error; write the closed "
        "loop (trajectory.csv), summary.json (solve_time_s) and mpc.png into DIR.",
    )
    scene_args(p)
    out_arg(p)
    p.add_argument("--no-plots", action="store_true", help="skip mpc.png")
    p.add_argument("--quiet", action="store_true", help="no progress display or summary")
    p.set_defaults(handler=_lazy("axbeam.cli.mpc", "mpc"))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    restore = interrupt.install()  # SIGTERM and SIGINT unwind like Ctrl-C and are recorded
    try:
        args = parser.parse_args(argv)
        code = int(args.handler(args) or EXIT_OK)
        interrupt.check()  # a signal that C code swallowed on the way
        return code
    except (_UsageError, AxbeamError) as exc:
        if interrupt.received() is not None:  # an error that a swallowed signal caused
            return _interrupted(interrupt.exception())
        message = " | ".join(line.strip() for line in str(exc).splitlines() if line.strip())
        print(f"axbeam: error: {message}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # `axbeam ... | head`: the reader left; no traceback
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except SystemExit as exc:  # --help
        return exc.code if isinstance(exc.code, int) else EXIT_OK
    except (KeyboardInterrupt, Exception) as exc:  # SIGINT 130, SIGTERM 143: nothing half-written is left
        stop = _interrupt_in(exc)
        if stop is None:
            raise
        return _interrupted(stop)
    finally:
        restore()


def _interrupted(stop: KeyboardInterrupt) -> int:
    interrupt.say()  # the one line, after whatever C code wrote since the signal is dropped
    interrupt.forget_unhandled()  # exit with 130 / 143, not by SIGINT (an interrupt inside an import)
    return 143 if isinstance(stop, _Terminated) else 130
