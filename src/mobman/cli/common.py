"""What the commands share: the one-line error, the robot argument, checked number arguments,
writing an output."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Callable

if TYPE_CHECKING:
    from mobman.robots.spec import RobotSpec

__all__ = ["CLIError", "robot_of", "write_output", "number_arg"]


class CLIError(Exception):
    """An error reported to the user as one line."""


def number_arg(cast: type, ok: Callable[[float], bool], wanted: str, name: str) -> Callable[[str], float]:
    """An argparse ``type``: the text as ``cast`` (int or float), finite, and ``ok``, or the
    one-line error ``expected <wanted>, got '<text>'``.

    Parameters
    ----------
    cast : type
        int or float.
    ok : callable
        The check of the value.
    wanted : str
        What the message says is expected ("a positive number").
    name : str
        The type's name (argparse shows it for other errors).

    Returns
    -------
    callable
    """
    def parse(text: str):
        try:
            v = cast(text)
        except ValueError:
            v = None
        if v is None or not (math.isfinite(v) and ok(v)):
            raise argparse.ArgumentTypeError(f"expected {wanted}, got {text!r}")
        return v

    parse.__name__ = name
    return parse


def robot_of(arg: str) -> "RobotSpec":
    """The robot an argument names: a preset or a robot TOML file.

    Parameters
    ----------
    arg : str
        A preset name (``thesis_5dof``) or the path of a robot TOML file.

    Returns
    -------
    RobotSpec
    """
    from mobman import robots
    from mobman.robots.spec import RobotSpec

    if arg in robots.PRESETS:
        return robots.get(arg)
    path = Path(arg)
    if path.suffix == ".toml" or path.exists():
        if not path.exists():
            raise CLIError(f"robot: file not found: {arg}")
        return RobotSpec.load(path)
    raise CLIError(f"robot: expected a preset ({', '.join(robots.PRESETS)}) or a TOML file, got {arg!r}")


def write_output(text: str, output: str) -> int:
    """Write an export to ``output`` atomically, or to stdout for ``-``.

    Parameters
    ----------
    text : str
    output : str
        A file path, or ``-`` for stdout.

    Returns
    -------
    int
        The exit code, 0.
    """
    from mobman._io import atomic_write_text

    if output == "-":
        sys.stdout.write(text)
    else:
        atomic_write_text(Path(output), text)
        print(f"wrote {output}")
    return 0
