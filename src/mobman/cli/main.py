"""Command-line interface: ``mobman model show``, ``mobman export urdf``, ``mobman run``, ``mobman list``.

Errors are one line on stderr, never a traceback. Exit codes: 0 success; 2 bad input (an
argument, a file, a value in a scenario or robot file: a ValueError or OSError naming it);
3 a run that diverged or failed; 1 only for a bug (any other exception); 130 interrupted.
"""

from __future__ import annotations

import argparse
import logging
import sys
import warnings
from typing import Sequence

from mobman.cli.common import CLIError, robot_of, write_output

__all__ = ["main", "build_parser"]


def _cmd_model_show(args: argparse.Namespace) -> int:
    from mobman.model.show import describe

    print(describe(robot_of(args.robot), velocities=args.velocities, simplify=not args.no_simplify))
    return 0


def _cmd_export_urdf(args: argparse.Namespace) -> int:
    from mobman.model.urdf import robot_to_urdf

    return write_output(robot_to_urdf(robot_of(args.robot), base=args.base), args.output)


def _cmd_export_mjcf(args: argparse.Namespace) -> int:
    from mobman.plants.mjcf import MjcfOptions, robot_to_mjcf

    friction = None
    if args.friction is not None:  # MU or MU,TORSIONAL,ROLLING
        try:
            values = [float(v) for v in args.friction.split(",")]
        except ValueError:
            values = []
        if len(values) not in (1, 3):
            raise CLIError(f"--friction: expected MU or MU,TORSIONAL,ROLLING, got {args.friction!r}")
        friction = (values[0], 0.0, 0.0) if len(values) == 1 else tuple(values)
    given = {"friction": friction, "timestep": args.timestep, "cone": args.cone,
             "noslip_iterations": args.noslip_iterations}
    try:
        options = MjcfOptions(**{k: v for k, v in given.items() if v is not None})
    except ValueError as exc:
        raise CLIError(str(exc)) from None
    return write_output(robot_to_mjcf(robot_of(args.robot), options=options), args.output)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        self.exit(2, f"mobman: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``mobman`` command."""
    from mobman import __version__

    parser = _Parser(prog="mobman", description="Model, simulate and control nonholonomic mobile manipulators.")
    parser.add_argument("--version", action="version", version=f"mobman {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    model = sub.add_parser("model", help="inspect a robot's model")
    msub = model.add_subparsers(dest="model_command", required=True, parser_class=_Parser)
    show = msub.add_parser("show", help="print the symbolic M, G, H and the parameter vector")
    show.add_argument("robot", help="preset name or robot TOML file")
    show.add_argument("--velocities", choices=("wheels", "vw"), default="wheels")
    show.add_argument("--no-simplify", action="store_true", help="skip trigonometric simplification")
    show.set_defaults(func=_cmd_model_show)

    export = sub.add_parser("export", help="export a robot")
    esub = export.add_subparsers(dest="export_command", required=True, parser_class=_Parser)
    urdf = esub.add_parser("urdf", help="write the robot as URDF (base as planar x, y, yaw joints, or physical "
                                         "with --base wheels)")
    urdf.add_argument("robot", help="preset name or robot TOML file")
    urdf.add_argument("--base", choices=("planar", "wheels"), default="planar",
                      help="planar: virtual x, y, yaw joints (Pinocchio); wheels: the root link on the ground with "
                           "continuous wheel joints, casters and positive masses (MuJoCo, Gazebo, mobman robot import)")
    urdf.add_argument("-o", "--output", required=True, help="output file, or - for stdout")
    urdf.set_defaults(func=_cmd_export_urdf)
    mjcf = esub.add_parser("mjcf", help="write the robot as MJCF for MuJoCo (free base, wheels on a ground plane)",
                           description="Write the robot as MJCF: a free base with wheels, casters and the arm on a "
                                       "ground plane, torque actuators whose ctrl is mobman's tau (N m).")
    mjcf.add_argument("robot", help="preset name or robot TOML file")
    mjcf.add_argument("-o", "--output", required=True, help="output file, or - for stdout")
    mjcf.add_argument("--friction", metavar="MU[,TORSIONAL,ROLLING]",
                      help="wheel-ground friction: sliding, or sliding,torsional,rolling (default 1,0,0)")
    mjcf.add_argument("--timestep", type=float, metavar="S", help="time step in s (default 0.001)")
    mjcf.add_argument("--cone", choices=("elliptic", "pyramidal"), help="friction cone (default elliptic)")
    mjcf.add_argument("--noslip-iterations", type=int, metavar="N", help="no-slip solver iterations (default 0)")
    mjcf.set_defaults(func=_cmd_export_mjcf)

    import importlib

    for module, register in (("mobman.cli.run", "add_run_commands"), ("mobman.cli.bench", "add_bench_command"),
                             ("mobman.cli.sweep", "add_sweep_command"), ("mobman.cli.view", "add_view_commands"),
                             ("mobman.cli.robot", "add_robot_command"),
                             ("mobman.cli.identify", "add_identify_command"),
                             ("mobman.cli.identify", "add_excite_command")):
        try:
            mod = importlib.import_module(module)
        except ImportError:  # pragma: no cover - during development
            continue
        getattr(mod, register)(sub)
    return parser


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Show a warning as one line on stderr (its first line), never a multi-line message."""
    text = str(message).strip().splitlines()
    print(f"mobman: warning: {text[0] if text else category.__name__}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``mobman`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    warnings.showwarning = _one_line_warning
    if getattr(args, "quiet", False):   # --quiet: nothing on stderr but an error
        logging.getLogger().setLevel(logging.ERROR)
        warnings.simplefilter("ignore")
    try:
        return int(args.func(args) or 0)
    except CLIError as exc:
        print(f"mobman: error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, OSError) as exc:  # bad input: a value, a file (the library names the field)
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"mobman: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mobman: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # anything else is still one line; --verbose logs the traceback
        logging.getLogger("mobman").info("unexpected error", exc_info=True)
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        print(f"mobman: error: {type(exc).__name__}{': ' + msg if msg else ''} (run with -v for details)",
              file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
