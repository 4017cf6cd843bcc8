"""Running a sweep's tasks: one run, the cache warm-up, and the serial, process-pool and Dask executors.

A task is one entry of :meth:`mobman.sweep.SweepSpec.tasks` plus "data" (the base
scenario's data), "source" and "controller". Every executor yields one row per task, in
any order; :func:`run_task` never raises.
"""

from __future__ import annotations

import json
import logging
import os
import time
from typing import Any, Callable, Iterator, Mapping, Sequence

from mobman.scenarios.fields import set_fields
from mobman.sweep.journal import json_default

__all__ = ["EXECUTORS", "EXECUTOR_FUNCS", "TIMING_KEYS", "run_task", "warm_cache"]

log = logging.getLogger("mobman.sweep")

EXECUTORS = ("serial", "processes", "dask")
#: Per-run timings, kept out of the table (they differ from run to run).
TIMING_KEYS = ("wall_time", "model_build_s")


# ---------------------------------------------------------------------------- one run
def _flatten(prefix: str, value: Any, out: dict) -> None:
    if isinstance(value, Mapping):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}" if prefix else str(k), v, out)
    elif isinstance(value, (list, tuple)):
        if all(not isinstance(v, (Mapping, list, tuple)) for v in value):
            for i, v in enumerate(value):
                out[f"{prefix}.{i}"] = v
        else:
            out[prefix] = json.dumps(value, default=str)
    else:
        out[prefix] = value


def run_task(task: Mapping[str, Any]) -> dict:
    """Run one sweep task (from :meth:`SweepSpec.tasks` plus "data", "source", "controller").

    The task's inputs are set into its data and the result validated once. Never raises
    for a failing run: the row carries status "error" and the message.

    Parameters
    ----------
    task : mapping

    Returns
    -------
    dict
        {"run", "grid_index", "sample", "inputs", "status", "message", "metrics", "timing"}.
    """
    loggers = [logging.getLogger(name) for name in ("mobman", "numba")]
    levels = [lg.level for lg in loggers]
    for lg in loggers:      # a sweep of many runs would flood the log: silenced for the task only
        lg.setLevel(logging.ERROR)
    try:
        return _run_task(task)
    finally:
        for lg, level in zip(loggers, levels):
            lg.setLevel(level)


def _run_task(task: Mapping[str, Any]) -> dict:
    from mobman.scenarios import scenario_from_data

    t0 = time.perf_counter()
    row = {"run": task["run"], "grid_index": task["grid_index"], "sample": task["sample"],
           "inputs": dict(task["inputs"])}
    try:
        from mobman.runner import run_scenario

        scn = scenario_from_data(task["data"], task["source"], task["inputs"])
        result, metrics = run_scenario(scn, None, controller=task["controller"], figures=False)
        flat: dict = {}
        timing = {k: metrics.pop(k, None) for k in TIMING_KEYS}
        status, message = metrics.pop("status", result.status), metrics.pop("message", result.message)
        _flatten("", metrics, flat)
        if "verdict" in metrics:   # the reasons as one JSON column, "[]" for none
            flat["verdict.reasons"] = json.dumps(metrics["verdict"].get("reasons", []), default=str)
        flat["backend"] = result.metadata.get("backend", "")
        row.update(status=status, message=message, metrics=flat, timing=timing)
    except Exception as exc:  # a failing run is a row, never a crash of the sweep
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        row.update(status="error", message=f"{type(exc).__name__}: {msg}", metrics={}, timing={})
    row["timing"]["task_s"] = time.perf_counter() - t0
    row["timing"]["pid"] = os.getpid()
    return row


def _run_batch(tasks: Sequence[Mapping[str, Any]]) -> list[dict]:
    return [run_task(t) for t in tasks]


# ---------------------------------------------------------------------------- cache warm-up
def _short(task: Mapping[str, Any]) -> dict:
    """The task shortened to two output steps (same compiled structure)."""
    data = set_fields(task["data"], task["inputs"])
    sim = dict(data.get("sim", {}))
    sim["t_final"] = 2 * float(sim.get("dt", 0.01))
    data["sim"] = sim
    return dict(task, data=data, inputs={})


def _warm_batch(tasks: Sequence[Mapping[str, Any]]) -> None:
    for t in tasks:
        run_task(_short(t))


def warm_cache(tasks: Sequence[Mapping[str, Any]]) -> None:
    """Compile the closed loops ``tasks`` need into the on-disk cache, in a child process.

    Every process runs a loop's cached machine code (:func:`mobman.fast.loopgen.load_loop`
    compiles a new one in a child process first), so the table does not depend on the
    executor; compiling ahead, once, keeps the workers from compiling the same loop side by
    side (with ``--scheduler``, on every worker's machine).

    Parameters
    ----------
    tasks : sequence of mapping
        Tasks as :func:`run_task` takes them; each runs for two output steps.
    """
    if not tasks or os.environ.get("MOBMAN_FAST", "1") == "0":
        return
    import subprocess
    import sys

    # a plain subprocess, not multiprocessing: Dask workers are daemonic and may not fork children
    payload = json.dumps(list(tasks), default=json_default)
    code = ("import json, sys; from mobman.sweep.executors import _warm_batch; "
            "_warm_batch(json.load(sys.stdin))")
    proc = subprocess.run([sys.executable, "-c", code], input=payload, text=True, capture_output=True)
    if proc.returncode != 0:   # the runs themselves will report what is wrong
        log.warning("sweep: compiling ahead in a child process failed: %s",
                    (proc.stderr.strip().splitlines() or ["?"])[-1])


# ---------------------------------------------------------------------------- executors
def _batches(tasks: list, size: int) -> list[list]:
    return [tasks[i:i + size] for i in range(0, len(tasks), size)]


def _serial(tasks: list, **_: Any) -> Iterator[dict]:
    # in this process, in run order: every process runs the cached machine code of a loop
    # (mobman.fast.loopgen compiles it in a child first), so this equals the workers' rows;
    # run_sweep does not compile ahead for it (one process compiles each loop once anyway)
    for task in tasks:
        yield run_task(task)


def _processes(tasks: list, *, workers: int, batch: int, **_: Any) -> Iterator[dict]:
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    ctx = mp.get_context("spawn")   # no fork of a process holding LLVM and threads
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        pending = {pool.submit(_run_batch, b) for b in _batches(tasks, batch)}
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    yield from fut.result()
        finally:
            for fut in pending:
                fut.cancel()


def _dask(tasks: list, *, workers: int, batch: int, scheduler: str | None, warm: Sequence = (),
          **_: Any) -> Iterator[dict]:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ValueError("executor: 'dask' needs Dask distributed (pip install 'mobman[dask]')") from None
    cluster = None
    if scheduler:
        client = Client(scheduler, timeout="30s")
        if warm:   # each worker's machine gets the compiled loops into its own cache first
            client.run(warm_cache, list(warm))
    else:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR)
        client = Client(cluster)
    try:
        futures = [client.submit(_run_batch, b, pure=False) for b in _batches(tasks, batch)]
        try:
            for fut in as_completed(futures):
                yield from fut.result()
        finally:
            client.cancel([f for f in futures if not f.done()])
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


#: Executor name -> generator of rows, called as ``f(todo, workers=, batch=, scheduler=, warm=)``.
EXECUTOR_FUNCS: dict[str, Callable[..., Iterator[dict]]] = {"serial": _serial, "processes": _processes,
                                                            "dask": _dask}
