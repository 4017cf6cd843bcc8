"""``mobman identify DATA --robot ROBOT --out DIR``: minimal parameters from measured data."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

__all__ = ["add_identify_command"]


def _cmd_identify(args: argparse.Namespace) -> int:
    from mobman._io import atomic_write_text
    from mobman.cli import CLIError, _robot
    from mobman.identify import identify, load_data, true_minimal
    from mobman.model.model import Model

    robot = _robot(args.robot)
    data = load_data(args.data)
    velocities = args.velocities or data.velocities or "wheels"
    if data.velocities is not None and args.velocities is not None and args.velocities != data.velocities:
        raise CLIError(f"--velocities: the run used {data.velocities!r}, got {args.velocities!r}")
    if args.cutoff is not None and not args.cutoff > 0:
        raise CLIError(f"--cutoff: expected a positive frequency in Hz, got {args.cutoff}")
    model = Model(robot, velocities=velocities)
    data = type(data)(data.t, data.q, data.eta, data.tau, velocities=velocities, robot=data.robot,
                      source=data.source)
    result = identify(model, data, method=args.method, cutoff=args.cutoff, standard=not args.no_standard)
    true = None
    if data.robot is not None:
        try:
            true = true_minimal(model, data.robot)
        except (ValueError, TypeError) as exc:
            raise CLIError(f"data: metadata.json robot unreadable: {str(exc).splitlines()[0]}") from None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "identified.json"
    atomic_write_text(path, json.dumps(result.to_dict(true), indent=2) + "\n")
    if not args.quiet:
        print(f"wrote {path}")
    return 0


def add_identify_command(sub: argparse._SubParsersAction) -> None:
    """Register ``mobman identify`` on the top-level sub-command parser ``sub``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``mobman`` parser's sub-commands.
    """
    p = sub.add_parser(
        "identify", help="identify the minimal inertial parameters from a run folder or a CSV",
        description="Least squares on the minimal parameters with the filtered regressor (two-step weighted), "
                    "standard errors, condition number and a physically consistent standard estimate; writes "
                    "DIR/identified.json (with `true` when DATA is a run folder of a known robot).")
    p.add_argument("data", help="run folder (result.npz, metadata.json), .npz, or CSV with t, q_x, q_y, q_theta_b, "
                                "q_theta_1.., eta_1.., tau_1.. columns")
    p.add_argument("--robot", required=True, help="preset name or robot TOML file (the geometry)")
    p.add_argument("--out", required=True, help="output folder for identified.json")
    p.add_argument("--method", choices=("wls", "ols"), default="wls",
                   help="two-step weighted (default) or ordinary least squares")
    p.add_argument("--cutoff", type=float, metavar="HZ", help="low-pass cut-off (default min(5, fs/10) Hz)")
    p.add_argument("--velocities", choices=("wheels", "vw"),
                   help="velocity form of eta (default: the run's, else wheels)")
    p.add_argument("--no-standard", action="store_true", help="skip the physically consistent standard estimate")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=_cmd_identify)
