"""``mobman identify DATA --robot ROBOT --out DIR``: minimal parameters from measured data;
``mobman excite ROBOT --t-final T -o FILE``: a scenario with an exciting trajectory."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

__all__ = ["add_excite_command", "add_identify_command"]


def _cmd_identify(args: argparse.Namespace) -> int:
    from mobman._io import atomic_write_text
    from mobman.cli.common import CLIError, robot_of
    from mobman.identify import identify, load_data, true_minimal, validate
    from mobman.identify.report import add_noise, write_report
    from mobman.model.model import Model

    robot = robot_of(args.robot)
    data = load_data(args.data)
    velocities = args.velocities or data.velocities or "wheels"
    if data.velocities is not None and args.velocities is not None and args.velocities != data.velocities:
        raise CLIError(f"--velocities: the run used {data.velocities!r}, got {args.velocities!r}")
    if args.cutoff is not None and not args.cutoff > 0:
        raise CLIError(f"--cutoff: expected a positive frequency in Hz, got {args.cutoff}")
    model = Model(robot, velocities=velocities)
    data = type(data)(data.t, data.q, data.eta, data.tau, velocities=velocities, robot=data.robot,
                      source=data.source)
    noise = _noise(args.add_noise)
    if noise is not None:
        data = add_noise(data, *noise, seed=args.seed)
    result = identify(model, data, method=args.method, cutoff=args.cutoff, standard=not args.no_standard)
    true = None
    if data.robot is not None:
        try:
            true = true_minimal(model, data.robot)
        except (ValueError, TypeError) as exc:
            raise CLIError(f"data: metadata.json robot unreadable: {str(exc).splitlines()[0]}") from None
    check = None
    if args.validate is not None:
        vdata = load_data(args.validate)
        if vdata.velocities is not None and vdata.velocities != velocities:
            raise CLIError(f"--validate: the run used {vdata.velocities!r} velocities, the data {velocities!r}")
        vdata = type(vdata)(vdata.t, vdata.q, vdata.eta, vdata.tau, velocities=velocities, robot=vdata.robot,
                            source=vdata.source)
        if noise is not None:
            vdata = add_noise(vdata, *noise, seed=args.seed + 1)
        check = validate(model, vdata, result.estimate, cutoff=args.cutoff)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "identified.json"
    d = result.to_dict(true)
    if check is not None:
        d["validation"] = {"source": vdata.source, "relative_rms_error": check["relative_rms_error"],
                           "rms_error": check["rms_error"].tolist(), "rms_torque": check["rms_torque"].tolist()}
    atomic_write_text(path, json.dumps(d, indent=2) + "\n")
    report = write_report(out, result, true, check, vdata.source if check is not None else "")
    if not args.quiet:
        print(f"wrote {path} and {report}")
    return 0


def _noise(text: str | None) -> tuple[float, float, float] | None:
    from mobman.cli.common import CLIError

    if text is None:
        return None
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 3 or not all(v >= 0 for v in vals):
        raise CLIError(f"--add-noise: expected Q_STD,ETA_STD,TAU_REL (non-negative numbers), got {text!r}")
    return vals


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
                    "DIR/identified.json (with `true` when DATA is a run folder of a known robot) and DIR/report.md "
                    "(estimates against truth, the fit, a validation run's torque prediction).")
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
    p.add_argument("--validate", metavar="RUN", help="a validation run (other reference): the report gives the "
                                                     "identified parameters' torque prediction on it")
    p.add_argument("--add-noise", metavar="Q_STD,ETA_STD,TAU_REL",
                   help="simulated measurement noise on the data (and the validation run): std on q and eta, and "
                        "on each torque as a fraction of its RMS (run folders hold noise-free states)")
    p.add_argument("--seed", type=int, default=0, help="seed of --add-noise")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=_cmd_identify)


def _limits(text: str) -> tuple[tuple[float, float], ...]:
    from mobman.cli.common import CLIError

    out = []
    for i, part in enumerate(text.split(",")):
        try:
            lo, hi = (float(v) for v in part.split(":"))
        except ValueError:
            raise CLIError(f"--joint-limits: expected LO:HI pairs separated by commas, got {part!r} "
                           f"(pair {i + 1})") from None
        out.append((lo, hi))
    return tuple(out)


def _cmd_excite(args: argparse.Namespace) -> int:
    from mobman import robots
    from mobman._io import atomic_write_text
    from mobman.cli.common import CLIError, robot_of
    from mobman.identify.excite import (
        ExciteOptions,
        excite_scenario,
        exciting_trajectory,
    )
    from mobman.model.model import Model

    robot = robot_of(args.robot)
    if not args.t_final > 0:
        raise CLIError(f"--t-final: expected a positive number of seconds, got {args.t_final}")
    opts = {"period": args.period, "harmonics": args.harmonics, "joint_rate": args.joint_rate, "speed": args.speed,
            "seed": args.seed, "max_iter": args.iterations, "samples": args.samples}
    if args.joint_limits is not None:
        opts["joint_limits"] = _limits(args.joint_limits)
    try:
        options = ExciteOptions(**opts)
    except ValueError as exc:
        raise CLIError(f"excite: {exc}") from None
    model = Model(robot, velocities=args.velocities)
    traj = exciting_trajectory(model, options)
    table = {"preset": args.robot} if args.robot in robots.PRESETS else {"spec": robot.to_dict()}
    cfg = excite_scenario(table, model, traj, t_final=args.t_final, name=args.name, adaptation=args.adaptation)
    atomic_write_text(Path(args.output), cfg.to_toml())
    if not args.quiet:
        print(f"wrote {args.output}: condition number {traj.condition_number:.4g} "
              f"(start {traj.info['initial_condition_number']:.4g}), period {traj.period:g} s")
    return 0


def add_excite_command(sub: argparse._SubParsersAction) -> None:
    """Register ``mobman excite`` on the top-level sub-command parser ``sub``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``mobman`` parser's sub-commands.
    """
    p = sub.add_parser(
        "excite", help="write a scenario with an exciting trajectory (Fourier series, well-conditioned regressor)",
        description="A finite Fourier series in zeta = [y, theta_b, theta_1..] whose stacked minimal regressor has "
                    "a small condition number, inside the joint, rate, speed and wheel-rate limits; the scenario "
                    "tracks it with the adaptive law on zeta (kind zeta_adaptive) from p_hat = 0, and its run "
                    "folder is data for mobman identify.")
    p.add_argument("robot", help="preset name or robot TOML file")
    p.add_argument("--t-final", type=float, default=30.0, help="length of the run, s (default 30)")
    p.add_argument("-o", "--output", required=True, help="scenario TOML file to write")
    p.add_argument("--period", type=float, default=10.0, help="fundamental period, s (default 10)")
    p.add_argument("--harmonics", type=int, default=4, help="number of harmonics (default 4)")
    p.add_argument("--joint-limits", metavar="LO:HI,...", help="arm joint limits, rad (default -pi/2:pi/2 each)")
    p.add_argument("--joint-rate", type=float, default=1.5, help="joint rate limit, rad/s (default 1.5)")
    p.add_argument("--speed", type=float, default=0.6, help="base speed limit, m/s (default 0.6)")
    p.add_argument("--velocities", choices=("wheels", "vw"), default="wheels", help="velocity form of eta")
    p.add_argument("--adaptation", choices=("composite", "gradient"), default="composite",
                   help="the scenario's update law (default composite)")
    p.add_argument("--name", default="excite", help="the scenario's name (default excite)")
    p.add_argument("--seed", type=int, default=0, help="seed of the optimiser's start")
    p.add_argument("--iterations", type=int, default=150, help="optimiser iterations (default 150)")
    p.add_argument("--samples", type=int, default=120, help="regressor samples per period (default 120)")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=_cmd_excite)
