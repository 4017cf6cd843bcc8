"""``mobman bench``: time the compiled fast path against Pinocchio and a plain sympy/numpy/scipy implementation."""

from __future__ import annotations

import argparse
import sys

__all__ = ["add_bench_command"]


def _cmd_bench(args: argparse.Namespace) -> int:
    from mobman.benchmarks import format_table, main_json, run_bench

    if args.repeats < 1 or args.number < 1:
        raise ValueError("bench: --repeats and --number must be >= 1")
    log = None if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    from mobman.cli.common import robot_of

    specs = [(name, robot_of(name)) for name in args.robot]      # each checked before anything runs
    res = run_bench(repeats=args.repeats, number=args.number, baseline_repeats=args.baseline_repeats,
                    links=tuple(args.links), baseline=not args.no_baseline, scaling=not args.no_scaling,
                    cold=args.cold, log=log, robots=specs)
    res["command"] = "mobman bench " + " ".join(sys.argv[2:]) if sys.argv[1:2] == ["bench"] else "mobman bench"
    if args.json:
        main_json(res, args.json)
    if not args.quiet:
        print(format_table(res))
        if args.json:
            print(f"wrote {args.json}")
    return 0


def add_bench_command(sub) -> None:
    """Register ``bench`` on the CLI's sub-parsers."""
    b = sub.add_parser("bench", help="time the compiled fast path (RHS, case 1) against Pinocchio and a "
                                     "sympy/numpy/scipy implementation; scaling over 2, 4, 6 links")
    b.add_argument("--json", metavar="FILE", help="also write the results (medians) as JSON")
    b.add_argument("--repeats", type=int, default=7, help="repeats per timing, medians reported (default 7)")
    b.add_argument("--number", type=int, default=20000, help="RHS calls per timing repeat (default 20000)")
    b.add_argument("--baseline-repeats", type=int, default=3, help="runs of the slow baseline (default 3)")
    b.add_argument("--links", type=int, nargs="*", default=[2, 4, 6], help="arm sizes of the scaling study")
    b.add_argument("--robot", action="append", default=[], metavar="ROBOT",
                   help="also time the closed-loop RHS on this robot (a preset or a robot TOML) against "
                        "Pinocchio on the same robot; repeatable")
    b.add_argument("--no-baseline", action="store_true", help="skip the sympy/numpy/scipy baseline")
    b.add_argument("--no-scaling", action="store_true", help="skip the scaling study")
    b.add_argument("--cold", action="store_true",
                   help="also time generation + compilation from an empty cache (fresh process)")
    b.add_argument("--quiet", action="store_true", help="print nothing (use with --json)")
    b.set_defaults(func=_cmd_bench)
