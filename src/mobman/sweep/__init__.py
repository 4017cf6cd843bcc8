"""Parameter sweeps and Monte Carlo studies of a scenario, serial, on local processes or on Dask.

A sweep is a scenario, the controller choice, a grid over some of its fields and random
draws of others. Every run's inputs are fixed before anything runs (the draws come from
one generator seeded with ``seed``), so the table is the same whatever executes it: the
serial loop, a local process pool or a Dask cluster, with any number of workers.

    >>> spec = SweepSpec("case1-z1", grid=[parse_grid("controller.K=1:3:3")],   # doctest: +SKIP
    ...                  samples=[parse_sample("robot.m2*=uniform:0.7:1.3")], n_samples=20)
    >>> table = run_sweep(spec, "out/sweep", executor="processes")               # doctest: +SKIP

Fields are dotted scenario keys (``controller.K1``, ``sim.t_final``, ``initial.q[2]``,
``disturbance.torque[0]``, ``noise.seed``); for a preset robot ``robot.m2`` is short for
``robot.overrides.m2`` (:mod:`mobman.scenarios.fields`). ``FIELD*=DIST`` multiplies the
nominal value by the draw. With a grid and draws, every grid point runs the same
``n_samples`` draws (common random numbers), so differences between grid points are not
sampling noise.

The output folder holds ``sweep.json`` (the specification), ``runs.jsonl`` (one line per
finished run, appended as runs finish: an interrupted sweep resumes from it and redoes
nothing), ``table.parquet`` or ``table.csv`` (a row per run: run index, inputs, status,
message and the flattened metrics of :func:`mobman.metrics.compute_metrics`; failed or
diverged runs are rows with their status), ``timings.csv`` (wall times, which differ from
run to run and so stay out of the table), ``summary.json`` and summary figures.

The package's modules: :mod:`~mobman.sweep.spec` (what runs), :mod:`~mobman.sweep.executors`
(how it runs), :mod:`~mobman.sweep.journal` (``sweep.json``, ``runs.jsonl``) and
:mod:`~mobman.sweep.table` (the table, the summary); :func:`run_sweep` ties them together.
"""

from __future__ import annotations

import json
import logging
import os
import time
from pathlib import Path
from typing import Callable

import numpy as np

from mobman._io import atomic_write_text
from mobman.scenarios.fields import set_fields as apply_inputs
from mobman.sweep.executors import EXECUTOR_FUNCS, EXECUTORS, run_task, warm_cache
from mobman.sweep.journal import Journal, claim_folder, json_default, read_rows
from mobman.sweep.spec import DISTRIBUTIONS, Axis, Draw, SweepSpec, iter_fields, parse_grid, parse_sample
from mobman.sweep.table import (DEFAULT_METRIC, SUMMARY_METRICS, build_table, build_timings, load_table,
                                pick_metric, summarize, write_table)

__all__ = ["Axis", "Draw", "SweepSpec", "parse_grid", "parse_sample", "run_sweep", "run_task", "load_table",
           "apply_inputs", "warm_cache",
           "EXECUTORS", "DEFAULT_METRIC", "SUMMARY_METRICS", "DISTRIBUTIONS", "iter_fields"]

log = logging.getLogger(__name__)


def run_sweep(spec: SweepSpec, out_dir: str | Path, *, executor: str = "processes", workers: int | None = None,
              scheduler: str | None = None, table_format: str = "parquet", batch: int | None = None,
              quiet: bool = False, figures: bool = True, metric: str = DEFAULT_METRIC,
              progress: Callable[[int, int], None] | None = None):
    """Run (or resume) a sweep and write its table, summary and figures into ``out_dir``.

    Parameters
    ----------
    spec : SweepSpec
    out_dir : path
        Created if needed. If it holds a sweep already, it must be the same specification:
        finished runs are kept and only the others run.
    executor : {"serial", "processes", "dask"}
        "serial": one worker process, runs in order; "processes": a local process pool;
        "dask": Dask distributed, on the cluster at
        ``scheduler`` or on a LocalCluster of ``workers`` processes.
    workers : int, optional
        Worker processes (default: all cores). Ignored by "serial" and with ``scheduler``.
    scheduler : str, optional
        Address of a Dask scheduler, e.g. ``tcp://10.0.0.5:8786`` (executor "dask" only).
    table_format : {"parquet", "csv"}
    batch : int, optional
        Runs per task sent to a worker (default: chosen from the number of runs and workers).
    quiet : bool
        No progress bar.
    figures : bool
        Write the summary figures.
    metric : str
        Column of the heat map / line plot and of summary.json's "metric".
    progress : callable, optional
        Called as ``progress(done, total)`` after every finished run.

    Returns
    -------
    pandas.DataFrame
        The table (also written to ``out_dir``).

    Raises
    ------
    ValueError
        Bad arguments, an out_dir holding another sweep, or a specification that cannot
        build its first run (reported before anything runs).
    """
    if executor not in EXECUTORS:
        raise ValueError(f"executor: expected one of {', '.join(EXECUTORS)}, got {executor!r}")
    if table_format not in ("parquet", "csv"):
        raise ValueError(f"format: expected 'parquet' or 'csv', got {table_format!r}")
    if scheduler and executor != "dask":
        raise ValueError("scheduler: only with executor 'dask'")
    if workers is not None and (not isinstance(workers, (int, np.integer)) or workers < 1):
        raise ValueError(f"workers: expected a whole number >= 1, got {workers!r}")
    if table_format == "parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise ValueError("format: 'parquet' needs pyarrow (pip install 'mobman[parquet]'), or use csv") from None

    out = Path(out_dir)
    scn = spec.base_scenario()
    tasks = spec.tasks()
    # fail fast: the first run's scenario must validate and build
    try:
        scn.with_overrides(tasks[0]["inputs"]).build(spec.controller)
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"sweep: the first run does not build: {exc}") from None
    out.mkdir(parents=True, exist_ok=True)
    claim_folder(out, {"spec": spec.to_dict(), "digest": spec.digest(), "n_runs": len(tasks)})
    rows_path = out / "runs.jsonl"
    rows = read_rows(rows_path)
    todo = [dict(t, data=scn.data, source=scn.source, controller=spec.controller)
            for t in tasks if t["run"] not in rows]
    warm: list = []
    if todo:   # one task per grid point: the compiled structure can depend on grid fields
        firsts = {t["grid_index"]: t for t in reversed(todo)}
        warm = [firsts[k] for k in sorted(firsts)]
        if executor != "serial":   # one process never compiles a loop twice: nothing to do ahead
            warm_cache(warm)
    n_workers = workers or os.cpu_count() or 1
    if batch is None:
        batch = max(1, min(20, len(todo) // (8 * n_workers) if todo else 1))
    if todo:
        log.info("sweep: %d runs to do (%d already done), executor %s", len(todo), len(rows), executor)
        from mobman.progress import progress_bar

        t_start = time.perf_counter()
        bar = progress_bar(len(tasks), f"sweep {scn.name}", unit="runs", quiet=quiet, delay=0.5)
        bar.to(len(rows))
        with bar, Journal(rows_path) as journal:
            gen = EXECUTOR_FUNCS[executor](todo, workers=n_workers, batch=batch, scheduler=scheduler, warm=warm)
            try:
                for row in gen:
                    journal.write(row)
                    rows[int(row["run"])] = row
                    bar.to(len(rows))
                    if progress is not None:
                        progress(len(rows), len(tasks))
            finally:
                close = getattr(gen, "close", None)
                if close is not None:
                    close()
        log.info("sweep: %d runs in %.1f s", len(todo), time.perf_counter() - t_start)
    table = build_table(spec, tasks, rows)
    write_table(table, out, table_format)
    atomic_write_text(out / "timings.csv", build_timings(tasks, rows).to_csv(index=False))
    metric = pick_metric(table, metric)
    summary = summarize(table, spec, metric)
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2, default=json_default))
    if figures:
        from mobman.viz.sweep_plots import plot_sweep

        plot_sweep(table, spec, out, metric=metric)
    return table
