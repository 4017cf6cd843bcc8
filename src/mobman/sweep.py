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
``robot.overrides.m2``. ``FIELD*=DIST`` multiplies the nominal value by the draw. With a
grid and draws, every grid point runs the same ``n_samples`` draws (common random
numbers), so differences between grid points are not sampling noise.

The output folder holds ``sweep.json`` (the specification), ``runs.jsonl`` (one line per
finished run, appended as runs finish: an interrupted sweep resumes from it and redoes
nothing), ``table.parquet`` or ``table.csv`` (a row per run: run index, inputs, status,
message and the flattened metrics of :func:`mobman.metrics.compute_metrics`; failed or
diverged runs are rows with their status), ``timings.csv`` (wall times, which differ from
run to run and so stay out of the table), ``summary.json`` and summary figures.
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

import numpy as np

from mobman._io import atomic_write_bytes, atomic_write_text

__all__ = ["Axis", "Draw", "SweepSpec", "parse_grid", "parse_sample", "run_sweep", "run_task", "load_table",
           "apply_inputs", "warm_cache",
           "EXECUTORS", "DEFAULT_METRIC"]

log = logging.getLogger(__name__)

EXECUTORS = ("serial", "processes", "dask")
DISTRIBUTIONS = ("uniform", "normal", "loguniform")
#: Metric shown in the summary, the heat map and the command's printout by default.
DEFAULT_METRIC = "ee_error.max_after.5"
#: Metrics whose distributions are drawn (those present in the table).
SUMMARY_METRICS = ("ee_error.max_after.2", "ee_error.max_after.5", "ee_error.final", "ee_error.rms",
                   "base_velocity_error.max_after.5", "eta_error.final", "zeta_error.final", "torque.peak")
_TIMING_KEYS = ("wall_time", "model_build_s")
_FIELD_RE = re.compile(r"[A-Za-z_][\w-]*(\[\d+\])?(\.[A-Za-z_][\w-]*(\[\d+\])?)*")
_ROBOT_KEYS = {"preset", "overrides", "file", "spec"}


# ---------------------------------------------------------------------------- specification
@dataclass(frozen=True)
class Axis:
    """A grid axis: a scenario field and the values it takes."""

    field: str
    values: tuple

    def __post_init__(self) -> None:
        _check_field(self.field, "grid")
        if not self.values:
            raise ValueError(f"grid {self.field}: expected at least one value")


@dataclass(frozen=True)
class Draw:
    """Random draws of one field: ``dist`` in {"uniform", "normal", "loguniform"} with
    parameters (a, b) = (low, high) or (mean, std); ``relative`` multiplies the nominal value."""

    field: str
    dist: str
    a: float
    b: float
    relative: bool = False

    def __post_init__(self) -> None:
        _check_field(self.field, "sample")
        if self.dist not in DISTRIBUTIONS:
            raise ValueError(f"sample {self.field}: expected a distribution of {', '.join(DISTRIBUTIONS)}, "
                             f"got {self.dist!r}")
        if not (math.isfinite(self.a) and math.isfinite(self.b)):
            raise ValueError(f"sample {self.field}: expected finite parameters, got {self.a}, {self.b}")
        if self.dist == "normal" and self.b < 0:
            raise ValueError(f"sample {self.field}: normal standard deviation must be >= 0, got {self.b}")
        if self.dist in ("uniform", "loguniform") and self.b < self.a:
            raise ValueError(f"sample {self.field}: {self.dist} needs LOW <= HIGH, got {self.a}:{self.b}")
        if self.dist == "loguniform" and self.a <= 0:
            raise ValueError(f"sample {self.field}: loguniform needs LOW > 0, got {self.a}")

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` draws."""
        if self.dist == "uniform":
            return rng.uniform(self.a, self.b, n)
        if self.dist == "normal":
            return rng.normal(self.a, self.b, n)
        return np.exp(rng.uniform(math.log(self.a), math.log(self.b), n))



def _check_field(name: str, what: str) -> None:
    if not isinstance(name, str) or not _FIELD_RE.fullmatch(name) or "." not in name:
        raise ValueError(f"{what} field {name!r}: expected a dotted scenario key such as controller.K1, "
                         "robot.m2 or initial.q[2]")


def _number(text: str, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"{what}: expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{what}: expected a finite number, got {text!r}")
    return v


def _scalar(text: str) -> Any:
    t = text.strip()
    if re.fullmatch(r"[+-]?\d+", t):
        return int(t)
    try:
        v = float(t)
        return v
    except ValueError:
        pass
    if t.lower() in ("true", "false"):
        return t.lower() == "true"
    return t.strip("'\"")


def _assignment(text: str, what: str, usage: str) -> tuple[str, str]:
    key, sep, spec = text.partition("=")
    if not sep or not key.strip() or not spec.strip():
        raise ValueError(f"{what} {text!r}: expected {usage}")
    return key.strip(), spec.strip()


def parse_grid(text: str) -> Axis:
    """``"controller.K=0.5:5:10"`` (START:STOP:COUNT, both ends included) or
    ``"controller.inverse=dls,pinv"`` (a list) -> :class:`Axis`.

    Raises
    ------
    ValueError
        Naming the part that is wrong.
    """
    key, spec = _assignment(text, "grid", "FIELD=START:STOP:COUNT or FIELD=V1,V2,...")
    _check_field(key, "grid")
    parts = spec.split(":")
    if len(parts) == 3 and "," not in spec:
        start = _number(parts[0], f"grid {key} START")
        stop = _number(parts[1], f"grid {key} STOP")
        try:
            count = int(parts[2])
        except ValueError:
            raise ValueError(f"grid {key} COUNT: expected a whole number >= 1, got {parts[2]!r}") from None
        if count < 1:
            raise ValueError(f"grid {key} COUNT: expected a whole number >= 1, got {count}")
        values = tuple(float(v) for v in np.linspace(start, stop, count))
        return Axis(key, values)
    if len(parts) != 1:
        raise ValueError(f"grid {key}: expected START:STOP:COUNT or a comma-separated list, got {spec!r}")
    values = tuple(_scalar(v) for v in spec.split(",") if v.strip())
    return Axis(key, values)


def parse_sample(text: str) -> Draw:
    """``"robot.m2=uniform:2:4"``, ``"robot.m2=normal:3:0.3"``, ``"controller.K1=loguniform:10:1000"``;
    ``"robot.m2*=uniform:0.7:1.3"`` multiplies the scenario's value -> :class:`Draw`.

    Raises
    ------
    ValueError
        Naming the part that is wrong.
    """
    key, spec = _assignment(text, "sample", f"FIELD=DIST:A:B (DIST one of {', '.join(DISTRIBUTIONS)})")
    relative = key.endswith("*")
    key = key.rstrip("*").strip()
    parts = spec.split(":")
    if len(parts) != 3:
        raise ValueError(f"sample {key}: expected DIST:A:B, e.g. uniform:2:4 or normal:3:0.3, got {spec!r}")
    return Draw(key, parts[0].strip(), _number(parts[1], f"sample {key} A"), _number(parts[2], f"sample {key} B"),
                relative)


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep runs.

    Parameters
    ----------
    scenario : str
        Built-in scenario name or TOML path.
    controller : {"seed", "improved"}
    grid : sequence of Axis
        Cartesian product, first axis slowest.
    samples : sequence of Draw
    n_samples : int
        Draws per grid point (0 without draws; 1 or more with them).
    seed : int
    overrides : mapping
        Fixed overrides of every run (``--set``).
    """

    scenario: str
    controller: str = "seed"
    grid: tuple = ()
    samples: tuple = ()
    n_samples: int = 0
    seed: int = 0
    overrides: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "grid", tuple(self.grid))
        object.__setattr__(self, "samples", tuple(self.samples))
        object.__setattr__(self, "overrides", dict(self.overrides))
        if self.controller not in ("seed", "improved"):
            raise ValueError(f"controller: expected 'seed' or 'improved', got {self.controller!r}")
        if not isinstance(self.n_samples, (int, np.integer)) or self.n_samples < 0:
            raise ValueError(f"samples: expected a whole number >= 0, got {self.n_samples!r}")
        if self.samples and self.n_samples < 1:
            raise ValueError("samples: random draws (--sample) need --samples N with N >= 1")
        if not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ValueError(f"seed: expected a whole number >= 0, got {self.seed!r}")
        names = [a.field for a in self.grid] + [d.field for d in self.samples]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"grid/sample: field {dup[0]!r} is given more than once")

    @property
    def n_runs(self) -> int:
        """Number of runs."""
        n = 1
        for a in self.grid:
            n *= len(a.values)
        return n * max(1, self.n_samples if self.samples else 1)

    def to_dict(self) -> dict:
        """JSON-ready form (what sweep.json holds)."""
        return {"scenario": self.scenario, "controller": self.controller,
                "grid": [{"field": a.field, "values": list(a.values)} for a in self.grid],
                "samples": [{"field": d.field, "dist": d.dist, "a": d.a, "b": d.b, "relative": d.relative}
                            for d in self.samples],
                "n_samples": int(self.n_samples), "seed": int(self.seed), "overrides": dict(self.overrides)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "SweepSpec":
        """Inverse of :meth:`to_dict`."""
        return cls(scenario=data["scenario"], controller=data.get("controller", "seed"),
                   grid=[Axis(a["field"], tuple(a["values"])) for a in data.get("grid", [])],
                   samples=[Draw(d["field"], d["dist"], float(d["a"]), float(d["b"]), bool(d.get("relative")))
                            for d in data.get("samples", [])],
                   n_samples=int(data.get("n_samples", 0)), seed=int(data.get("seed", 0)),
                   overrides=dict(data.get("overrides", {})))

    def base_scenario(self):
        """The scenario with the fixed overrides applied.

        Raises
        ------
        ValueError
            Unknown scenario or overrides it rejects.
        """
        from mobman.scenarios import _validated, load_scenario

        scn = load_scenario(self.scenario)
        if not self.overrides:
            return scn
        return _validated(apply_inputs(scn.data, self.overrides), scn.source)

    def tasks(self) -> list[dict]:
        """Every run's inputs, in run order: dicts with "run", "grid_index", "sample" and
        "inputs" (field -> value), plus the scenario data they apply to."""
        base = self.base_scenario()
        grids = [list(a.values) for a in self.grid]
        points = [()]
        for vals in grids:
            points = [p + (v,) for p in points for v in vals]
        n_s = self.n_samples if self.samples else 0
        rng = np.random.default_rng(self.seed)
        draws = np.array([d.draw(rng, n_s) for d in self.samples]).reshape(len(self.samples), n_s)
        nominal = {d.field: _nominal(base.data, d.field) for d in self.samples if d.relative}
        out = []
        run = 0
        for gi, point in enumerate(points):
            for si in range(max(1, n_s)):
                inputs = {a.field: v for a, v in zip(self.grid, point)}
                for k, d in enumerate(self.samples):
                    v = float(draws[k, si])
                    inputs[d.field] = nominal[d.field] * v if d.relative else v
                out.append({"run": run, "grid_index": gi, "sample": si if n_s else -1, "inputs": inputs})
                run += 1
        return out

    def digest(self) -> str:
        """A hash of the specification (a resumed sweep must have the same)."""
        import hashlib

        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True, default=str).encode()).hexdigest()[:16]


# ---------------------------------------------------------------------------- fields
def _split(field_name: str) -> list:
    parts: list = []
    for part in field_name.split("."):
        m = re.fullmatch(r"([A-Za-z_][\w-]*)(?:\[(\d+)\])?", part)
        if not m:
            raise ValueError(f"field {field_name!r}: cannot read part {part!r}")
        parts.append(m.group(1))
        if m.group(2) is not None:
            parts.append(int(m.group(2)))
    return parts


def _resolve(data: Mapping[str, Any], field_name: str) -> list:
    """The path of ``field_name`` in the scenario data (``robot.m2`` -> robot.overrides.m2 for a preset)."""
    path = _split(field_name)
    rob = data.get("robot", {})
    if path[0] == "robot" and len(path) == 2 and isinstance(path[1], str) and path[1] not in _ROBOT_KEYS:
        if "preset" not in rob:
            raise ValueError(f"field {field_name!r}: robot.NAME is short for robot.overrides.NAME and needs "
                             "a preset robot; give the full path into the robot's table")
        path = ["robot", "overrides", path[1]]
    return path


def _path_text(path: list) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


def _get(data: Any, path: list) -> Any:
    node = data
    for p in path:
        try:
            node = node[p]
        except (KeyError, IndexError, TypeError):
            raise KeyError(p) from None
    return node


def _nominal(data: Mapping[str, Any], field_name: str) -> float:
    """The scenario's value of a field (a preset's default when not overridden)."""
    path = _resolve(data, field_name)
    try:
        value = _get(data, path)
    except KeyError:
        value = None
        if path[:2] == ["robot", "overrides"]:
            from mobman import robots

            value = robots.preset_defaults(data["robot"]["preset"]).get(path[2])
        if value is None:
            raise ValueError(f"sample {field_name}*: relative draws need a value to scale, and the scenario "
                             "has none for this field") from None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"sample {field_name}*: relative draws need a numeric value, the scenario has "
                         f"{value!r}") from None
    return v


def apply_inputs(data: Mapping[str, Any], inputs: Mapping[str, Any]) -> dict:
    """A deep copy of scenario ``data`` with ``inputs`` (field -> value) set.

    Numbers put where the scenario has an expression (reference, disturbance) become the
    expression of that number.
    """
    import copy

    out = copy.deepcopy(dict(data))
    for name, value in inputs.items():
        path = _resolve(out, name)
        node: Any = out
        for i, p in enumerate(path[:-1]):
            nxt = path[i + 1]
            try:
                child = node[p]
            except KeyError:
                if isinstance(p, str) and isinstance(node, dict) and isinstance(nxt, str):
                    child = node[p] = {}
                else:
                    raise ValueError(f"field {name!r}: the scenario has no {_path_text(path[:i + 1])}") from None
            except (IndexError, TypeError):
                raise ValueError(f"field {name!r}: the scenario has no {_path_text(path[:i + 1])}") from None
            node = child
        last = path[-1]
        if isinstance(last, int):
            if not isinstance(node, list) or last >= len(node):
                raise ValueError(f"field {name!r}: index {last} out of range")
            old = node[last]
        else:
            if not isinstance(node, dict):
                raise ValueError(f"field {name!r}: {_path_text(path[:-1])} is not a table")
            old = node.get(last)
        if isinstance(old, str) and isinstance(value, (int, float)) and not isinstance(value, bool):
            value = repr(float(value))
        elif isinstance(value, np.generic):
            value = value.item()
        node[last] = value
    return out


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

    Never raises for a failing run: the row carries status "error" and the message.

    Returns
    -------
    dict
        {"run", "grid_index", "sample", "inputs", "status", "message", "metrics", "timing"}.
    """
    from mobman.scenarios import _validated

    for name in ("mobman", "numba"):
        logging.getLogger(name).setLevel(logging.ERROR)
    t0 = time.perf_counter()
    row = {"run": task["run"], "grid_index": task["grid_index"], "sample": task["sample"],
           "inputs": dict(task["inputs"])}
    try:
        from mobman.runner import run_scenario

        data = apply_inputs(task["data"], task["inputs"])
        scn = _validated(data, task["source"])
        result, metrics = run_scenario(scn, None, controller=task["controller"], figures=False)
        flat: dict = {}
        timing = {k: metrics.pop(k, None) for k in _TIMING_KEYS}
        status, message = metrics.pop("status", result.status), metrics.pop("message", result.message)
        _flatten("", metrics, flat)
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


def _short(task: Mapping[str, Any]) -> dict:
    """The task shortened to two output steps (same compiled structure)."""
    data = apply_inputs(task["data"], task["inputs"])
    sim = dict(data.get("sim", {}))
    sim["t_final"] = 2 * float(sim.get("dt", 0.01))
    data["sim"] = sim
    return dict(task, data=data, inputs={})


def _warm_batch(tasks: Sequence[Mapping[str, Any]]) -> None:
    for t in tasks:
        run_task(_short(t))


def warm_cache(tasks: Sequence[Mapping[str, Any]]) -> None:
    """Compile the closed loops ``tasks`` need into the on-disk cache, in a child process.

    numba's machine code compiled in a process can differ in the last bits from the same
    code loaded from its cache (fused multiply-adds, operation order), and an adaptive
    integrator turns that into a different step sequence. Compiling in a throw-away child
    means every process that runs the sweep (this one for the serial executor, every
    worker) loads the same cached code, so the table does not depend on the executor.
    """
    if not tasks or os.environ.get("MOBMAN_FAST", "1") == "0":
        return
    import subprocess
    import sys

    # a plain subprocess, not multiprocessing: Dask workers are daemonic and may not fork children
    payload = json.dumps(list(tasks), default=_json_default)
    code = "import json, sys; from mobman.sweep import _warm_batch; _warm_batch(json.load(sys.stdin))"
    proc = subprocess.run([sys.executable, "-c", code], input=payload, text=True, capture_output=True)
    if proc.returncode != 0:   # the runs themselves will report what is wrong
        log.warning("sweep: compiling ahead in a child process failed: %s",
                    (proc.stderr.strip().splitlines() or ["?"])[-1])


# ---------------------------------------------------------------------------- executors
def _batches(tasks: list, size: int) -> list[list]:
    return [tasks[i:i + size] for i in range(0, len(tasks), size)]


def _serial(tasks: list, **_: Any) -> Iterator[dict]:
    # one child process, in run order: this process may hold freshly compiled code, which
    # can differ in the last bits from the cached code every worker loads (warm_cache)
    yield from _processes(tasks, workers=1, batch=1)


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


_EXECUTOR_FUNCS: dict[str, Callable[..., Iterator[dict]]] = {"serial": _serial, "processes": _processes,
                                                             "dask": _dask}


# ---------------------------------------------------------------------------- the sweep
def _read_rows(path: Path) -> dict[int, dict]:
    rows: dict[int, dict] = {}
    if not path.exists():
        return rows
    good = 0
    with open(path, "rb") as fh:
        data = fh.read()
    for line in data.split(b"\n"):
        if not line.strip():
            good += len(line) + 1
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError:   # a line cut by an interruption: drop it and what follows
            break
        rows[int(row["run"])] = row
        good += len(line) + 1
    if good < len(data):
        with open(path, "r+b") as fh:
            fh.truncate(min(good, len(data)))
    return rows


def _json_default(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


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
    from mobman.scenarios import _validated

    out = Path(out_dir)
    scn = spec.base_scenario()
    tasks = spec.tasks()
    # fail fast: the first run's scenario must validate and build
    try:
        _validated(apply_inputs(scn.data, tasks[0]["inputs"]), scn.source).build(spec.controller)
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"sweep: the first run does not build: {exc}") from None
    base_data = scn.data
    out.mkdir(parents=True, exist_ok=True)
    spec_path = out / "sweep.json"
    header = {"spec": spec.to_dict(), "digest": spec.digest(), "n_runs": len(tasks)}
    if spec_path.exists():
        try:
            old = json.loads(spec_path.read_text())
        except json.JSONDecodeError:
            raise ValueError(f"out: {spec_path} is not a sweep specification; use another --out") from None
        if old.get("digest") != header["digest"]:
            raise ValueError(f"out: {out} holds a different sweep ({old.get('spec', {}).get('scenario')!r}, "
                             f"{old.get('n_runs')} runs); use another --out or remove it")
    else:
        atomic_write_text(spec_path, json.dumps(header, indent=2, default=_json_default))
    rows_path = out / "runs.jsonl"
    rows = _read_rows(rows_path)
    todo = [dict(t, data=base_data, source=scn.source, controller=spec.controller)
            for t in tasks if t["run"] not in rows]
    warm: list = []
    if todo:   # one task per grid point: the compiled structure can depend on grid fields
        firsts = {t["grid_index"]: t for t in reversed(todo)}
        warm = [firsts[k] for k in sorted(firsts)]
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
        with bar, open(rows_path, "a", encoding="utf-8") as fh:
            gen = _EXECUTOR_FUNCS[executor](todo, workers=n_workers, batch=batch, scheduler=scheduler, warm=warm)
            try:
                for row in gen:
                    fh.write(json.dumps(row, default=_json_default) + "\n")
                    fh.flush()
                    rows[int(row["run"])] = row
                    bar.to(len(rows))
                    if progress is not None:
                        progress(len(rows), len(tasks))
            finally:
                close = getattr(gen, "close", None)
                if close is not None:
                    close()
                os.fsync(fh.fileno())
        log.info("sweep: %d runs in %.1f s", len(todo), time.perf_counter() - t_start)
    table = _table(spec, tasks, rows)
    _write_table(table, out, table_format)
    timings = _timings(tasks, rows)
    atomic_write_text(out / "timings.csv", timings.to_csv(index=False))
    if metric not in table.columns or table[metric].dtype.kind != "f":
        fallback = next((c for c in ("ee_error.final", "zeta_error.final", "eta_error.final")
                         if c in table.columns and table[c].dtype.kind == "f"), None)
        log.warning("sweep: metric %r is not in the table (runs shorter than its time?); using %s",
                    metric, fallback)
        metric = fallback or metric
    summary = _summary(table, spec, metric)
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2, default=_json_default))
    if figures:
        from mobman.viz.sweep_plots import plot_sweep

        plot_sweep(table, spec, out, metric=metric)
    return table


def _table(spec: SweepSpec, tasks: list[dict], rows: Mapping[int, dict]):
    import pandas as pd

    fields = iter_fields(spec)
    records = []
    metric_cols: list[str] = []
    seen: set[str] = set()
    for t in tasks:
        row = rows[t["run"]]
        for k in row.get("metrics", {}):
            if k not in seen:
                seen.add(k)
                metric_cols.append(k)
    for t in tasks:
        row = rows[t["run"]]
        rec = {"run": t["run"], "grid_index": t["grid_index"], "sample": t["sample"]}
        for f in fields:
            rec[f] = t["inputs"][f]
        rec["status"] = row.get("status", "error")
        rec["message"] = row.get("message", "")
        m = row.get("metrics", {})
        for k in metric_cols:
            rec[k] = m.get(k)
        records.append(rec)
    df = pd.DataFrame.from_records(records, columns=["run", "grid_index", "sample", *fields, "status", "message",
                                                     *metric_cols])
    for k in metric_cols:   # numeric metric columns: None -> NaN, one dtype
        col = df[k]
        if col.map(lambda v: v is None or (isinstance(v, (int, float)) and not isinstance(v, bool))).all():
            df[k] = pd.to_numeric(col, errors="coerce").astype(float)
    return df


def _timings(tasks: list[dict], rows: Mapping[int, dict]):
    import pandas as pd

    recs = []
    for t in tasks:
        tm = rows[t["run"]].get("timing", {})
        recs.append({"run": t["run"], **{k: tm.get(k) for k in ("task_s", *_TIMING_KEYS, "pid")}})
    return pd.DataFrame.from_records(recs)


def _write_table(df, out: Path, fmt: str) -> None:
    if fmt == "csv":
        atomic_write_text(out / "table.csv", df.to_csv(index=False))
        return
    import io

    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    atomic_write_bytes(out / "table.parquet", buf.getvalue())


def load_table(out_dir: str | Path):
    """The table of a finished sweep folder (Parquet or CSV).

    Raises
    ------
    FileNotFoundError
        If the folder has no table.
    """
    import pandas as pd

    out = Path(out_dir)
    if (out / "table.parquet").exists():
        return pd.read_parquet(out / "table.parquet")
    if (out / "table.csv").exists():
        return pd.read_csv(out / "table.csv", keep_default_na=True)
    raise FileNotFoundError(f"{out}: no table.parquet or table.csv (run `mobman sweep ... --out {out}`)")


def _quantiles(x: np.ndarray) -> dict:
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"n": 0}
    q = np.quantile(x, [0.0, 0.05, 0.25, 0.5, 0.75, 0.95, 1.0])
    return {"n": int(x.size), "mean": float(x.mean()), "std": float(x.std()), "min": float(q[0]),
            "p05": float(q[1]), "p25": float(q[2]), "median": float(q[3]), "p75": float(q[4]),
            "p95": float(q[5]), "max": float(q[6])}


def _summary(df, spec: SweepSpec, metric: str) -> dict:
    status = df["status"].value_counts().to_dict()
    out: dict[str, Any] = {"scenario": spec.scenario, "controller": spec.controller, "n_runs": int(len(df)),
                           "status": {str(k): int(v) for k, v in status.items()}, "metric": metric,
                           "metrics": {}}
    ok = df[df["status"] == "success"]
    for col in dict.fromkeys([metric, *SUMMARY_METRICS]):
        if col in df.columns and df[col].dtype.kind == "f":
            out["metrics"][col] = _quantiles(ok[col].to_numpy(dtype=float))
    return out


def iter_fields(spec: SweepSpec) -> list[str]:
    """The input columns of the table."""
    return [a.field for a in spec.grid] + [d.field for d in spec.samples]
