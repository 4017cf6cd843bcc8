"""``mobman sweep``: grids and Monte Carlo draws over a scenario's fields."""

from __future__ import annotations

import argparse
import json
import time

from mobman.cli.common import number_arg

from mobman.cli.run import arg_type, set_option

__all__ = ["add_sweep_command"]


def _grid(text: str):
    from mobman.sweep import parse_grid

    return parse_grid(text)


def _sample(text: str):
    from mobman.sweep import parse_sample

    return parse_sample(text)


_positive_int = number_arg(int, lambda v: v >= 1, "a whole number >= 1", "int>=1")
_nonneg_int = number_arg(int, lambda v: v >= 0, "a whole number >= 0", "int>=0")


def _cmd_sweep(args: argparse.Namespace) -> int:
    from mobman.cli.common import CLIError
    from mobman.sweep import SweepSpec, run_sweep

    if args.sample and not args.samples:
        raise CLIError("--sample needs --samples N (the number of draws)")
    if args.samples and not args.sample:
        raise CLIError("--samples needs at least one --sample FIELD=DIST:A:B")
    if args.scheduler and args.executor != "dask":
        raise CLIError("--scheduler needs --executor dask")
    try:
        spec = SweepSpec(args.scenario, controller=args.controller, grid=args.grid or [],
                         samples=args.sample or [], n_samples=args.samples or 0, seed=args.seed,
                         overrides={**dict(args.set or []),
                                    **({"plant.engine": args.plant} if args.plant is not None else {})})
        spec.base_scenario()
    except ValueError as exc:
        raise CLIError(str(exc).strip().splitlines()[0]) from None
    out = args.out or f"out/sweep-{spec.base_scenario().name}"
    t0 = time.perf_counter()
    try:
        table = run_sweep(spec, out, executor=args.executor, workers=args.workers, scheduler=args.scheduler,
                          table_format=args.format, quiet=args.quiet, metric=args.metric)
    except KeyboardInterrupt:
        import sys

        print(f"mobman: interrupted; finished runs are kept in {out}/runs.jsonl, run the same command to resume",
              file=sys.stderr)
        return 130
    wall = time.perf_counter() - t0
    status = table["status"].value_counts().to_dict()
    from mobman.sweep.table import verdict_counts

    summary = {"runs": int(len(table)), "status": {str(k): int(v) for k, v in status.items()},
               "verdict": verdict_counts(table), "wall_time_s": round(wall, 2), "table": f"{out}/table.{args.format}"}
    from pathlib import Path

    metric = json.loads((Path(out) / "summary.json").read_text()).get("metric", args.metric)
    if metric in table.columns and table[metric].dtype.kind == "f":
        x = table.loc[table["status"] == "success", metric]
        if len(x):
            summary[metric] = {"median": float(x.median()), "p95": float(x.quantile(0.95)), "max": float(x.max())}
    if not args.quiet:
        print(json.dumps(summary))
    return 0 if status.get("success", 0) == len(table) else 3


def add_sweep_command(sub) -> None:
    """Register ``sweep`` on the CLI's sub-parsers."""
    from mobman.sweep import DEFAULT_METRIC, EXECUTORS

    sw = sub.add_parser(
        "sweep", help="run a scenario over a grid and/or random draws of its fields",
        description="Run SCENARIO for every point of the grid (--grid, Cartesian product) and, with --samples N, "
                    "for N random draws (--sample) at each point (the same draws at every point). Fields are "
                    "dotted scenario keys: controller.K1, sim.t_final, initial.q[2], disturbance.torque[0]; "
                    "robot.m2 is robot.overrides.m2 for a preset robot; FIELD*=DIST scales the scenario's value. "
                    "Writes table.parquet (or .csv: a row per run with its inputs, status, verdict and metrics), "
                    "summary.json, timings.csv and figures into --out; run the same command again to resume an "
                    "interrupted sweep. Exit code 3 if any run did not succeed.")
    sw.add_argument("scenario", help="scenario name (see `mobman list`) or path to a scenario TOML file")
    sw.add_argument("--grid", action="append", type=arg_type(_grid), metavar="FIELD=START:STOP:COUNT",
                    help="grid axis, both ends included; or FIELD=V1,V2,... (repeatable)")
    sw.add_argument("--sample", action="append", type=arg_type(_sample), metavar="FIELD=DIST:A:B",
                    help="random field: uniform:LOW:HIGH, normal:MEAN:STD, loguniform:LOW:HIGH; FIELD*=... "
                         "multiplies the scenario's value (repeatable)")
    sw.add_argument("--samples", type=_positive_int, metavar="N", help="draws per grid point")
    sw.add_argument("--seed", type=_nonneg_int, default=0, help="seed of the draws (default 0)")
    sw.add_argument("--set", action="append", type=set_option, metavar="KEY=VALUE",
                    help="fixed override of every run, e.g. sim.t_final=5 (repeatable)")
    sw.add_argument("--controller", choices=("seed", "improved"), default="seed")
    sw.add_argument("--plant", choices=("ode", "mujoco", "kinematic"), help="the plant of every run (sets plant.engine)")
    sw.add_argument("--executor", choices=EXECUTORS, default="processes",
                    help="serial, processes (local pool, the default) or dask (Dask distributed)")
    sw.add_argument("--workers", type=_positive_int, help="worker processes (default: all cores)")
    sw.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="join this Dask scheduler (with --executor dask)")
    sw.add_argument("--format", choices=("parquet", "csv"), default="parquet", help="table format")
    sw.add_argument("--metric", default=DEFAULT_METRIC, help=f"metric of the grid figure (default {DEFAULT_METRIC})")
    sw.add_argument("--out", help="output folder (default out/sweep-NAME)")
    sw.add_argument("--quiet", action="store_true", help="print nothing on success, no progress bar")
    sw.set_defaults(func=_cmd_sweep)
