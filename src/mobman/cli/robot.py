"""``mobman robot import``: a RobotSpec TOML from a URDF (:func:`mobman.robots.urdf_import.import_urdf`)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

__all__ = ["add_robot_command"]


def _triple(text: str | None, flag: str, what: str) -> tuple[float, float, float]:
    if text is None:
        return (0.0, 0.0, 0.0)
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        raise ValueError(f"{flag}: expected {what} (three numbers separated by commas), got {text[:60]!r}")
    return vals  # type: ignore[return-value]


def _locks(items: list[str] | None) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        try:
            number = float(value)
        except ValueError:
            number = math.nan
        if not sep or not name or not math.isfinite(number):
            raise ValueError(f"--lock: expected JOINT=VALUE with a finite number, got {item[:60]!r}")
        if name in out:
            raise ValueError(f"--lock: joint {name[:60]!r} given twice")
        out[name] = number
    return out


def _base(arg: str | None):
    if arg is None:
        return None
    from mobman import robots
    from mobman.robots.spec import RobotSpec

    if arg in robots.PRESETS:
        return robots.get(arg).base
    path = Path(arg)
    if path.suffix == ".toml" or path.exists():
        return RobotSpec.load(path).base
    raise ValueError(f"--base: expected a preset ({', '.join(robots.PRESETS)}) or a robot TOML file, got {arg[:60]!r}")


def _cmd_robot_import(args: argparse.Namespace) -> int:
    from mobman._io import atomic_write_text
    from mobman.robots.urdf_import import import_urdf

    mount_xyz = _triple(args.mount_xyz, "--mount-xyz", "X,Y,Z")
    mount_rpy = _triple(args.mount_rpy, "--mount-rpy", "R,P,Y")
    lock = _locks(args.lock)
    base = _base(args.base)
    imp = import_urdf(args.urdf, ee_link=args.ee_link, base_link=args.base_link, lock=lock, base=base,
                      mount_xyz=mount_xyz, mount_rpy=mount_rpy, name=args.name, wheel_radius=args.wheel_radius)
    text = imp.spec.to_toml()
    to_stdout = args.output == "-"
    info = sys.stderr if to_stdout else sys.stdout
    print(imp.summary(), file=info)
    if to_stdout:
        sys.stdout.write(text)
    else:
        atomic_write_text(Path(args.output), text)
        print(f"wrote {args.output}", file=info)
    return 0


def add_robot_command(sub) -> None:
    """Register ``robot import`` on the CLI's sub-parsers."""
    robot = sub.add_parser("robot", help="robot descriptions: import a URDF")
    rsub = robot.add_subparsers(dest="robot_command", required=True, parser_class=type(robot))
    imp = rsub.add_parser(
        "import", help="write a robot TOML from a URDF (wheels found, fixed joints and casters merged)",
        description="Import a URDF as a mobman robot: for a mobile manipulator the two drive wheels are "
                    "found (R from their collision cylinders, D from the joint origins), fixed joints and "
                    "casters are merged into their bodies, joints off the chain are locked (at 0 unless "
                    "--lock gives a value) and the revolute/continuous joints from the base to --ee-link "
                    "become the arm. An arm URDF without wheels needs --base. Prints what it did.")
    imp.add_argument("urdf", help="the URDF file")
    imp.add_argument("--ee-link", required=True, metavar="NAME", help="end-effector link (its origin is the EE point)")
    imp.add_argument("--base-link", metavar="NAME", help="link where the chain starts (default: the root link)")
    imp.add_argument("--lock", action="append", metavar="JOINT=VALUE",
                     help="lock a joint at a value in rad or m (repeatable); a locked chain joint becomes fixed")
    imp.add_argument("--wheel-radius", type=float, metavar="R",
                     help="wheel radius in m instead of the collision geometry")
    imp.add_argument("--base", metavar="PRESET_OR_TOML",
                     help="for an arm URDF without wheels: use this robot's base (a preset or a robot TOML file)")
    imp.add_argument("--mount-xyz", metavar="X,Y,Z", help="with --base: the arm's root link in the base frame, m")
    imp.add_argument("--mount-rpy", metavar="R,P,Y", help="with --base: its roll, pitch, yaw, rad")
    imp.add_argument("--name", help="robot name (default: the URDF's)")
    imp.add_argument("-o", "--output", required=True, help="output robot TOML file, or - for stdout")
    imp.set_defaults(func=_cmd_robot_import)
