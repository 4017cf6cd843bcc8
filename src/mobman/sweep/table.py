"""A sweep's results: the table (a row per run), the timings, the summary and its statistics."""

from __future__ import annotations

import io
import logging
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from mobman._io import atomic_write_bytes, atomic_write_text
from mobman.sweep.executors import TIMING_KEYS
from mobman.sweep.spec import SweepSpec, iter_fields

__all__ = ["DEFAULT_METRIC", "SUMMARY_METRICS", "VERDICT_COLUMN", "verdict_counts", "build_table", "build_timings", "write_table", "load_table",
           "summarize", "pick_metric"]

#: Metric shown in the summary, the heat map and the command's printout by default.
DEFAULT_METRIC = "ee_error.max_after.5"
#: Metrics whose distributions are drawn (those present in the table).
SUMMARY_METRICS = ("ee_error.max_after.2", "ee_error.max_after.5", "ee_error.final", "ee_error.rms",
                   "base_velocity_error.max_after.5", "eta_error.final", "zeta_error.final", "torque.peak")
#: The column of each run's verdict (:func:`mobman.metrics.verdict.verdict_of`'s result).
VERDICT_COLUMN = "verdict.result"
log = logging.getLogger("mobman.sweep")

_FALLBACK_METRICS = ("ee_error.final", "zeta_error.final", "eta_error.final")


def build_table(spec: SweepSpec, tasks: list[dict], rows: Mapping[int, dict]):
    """The table: a row per task with run, grid_index, sample, the inputs, status, message and
    the flattened metrics (numeric metric columns as floats, NaN where a run has none), the
    verdict's result (``verdict.result``) first; ``verdict.reasons`` is the reasons' JSON.

    Parameters
    ----------
    spec : SweepSpec
    tasks : list of dict
        :meth:`SweepSpec.tasks`.
    rows : mapping
        run -> the row :func:`mobman.sweep.run_task` returned.

    Returns
    -------
    pandas.DataFrame
    """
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
    if VERDICT_COLUMN in metric_cols:   # the verdict first, beside the status
        metric_cols.insert(0, metric_cols.pop(metric_cols.index(VERDICT_COLUMN)))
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


def build_timings(tasks: list[dict], rows: Mapping[int, dict]):
    """Wall times per run (task, run, model build) and the worker's pid: ``timings.csv``.

    Returns
    -------
    pandas.DataFrame
    """
    import pandas as pd

    recs = []
    for t in tasks:
        tm = rows[t["run"]].get("timing", {})
        recs.append({"run": t["run"], **{k: tm.get(k) for k in ("task_s", *TIMING_KEYS, "pid")}})
    return pd.DataFrame.from_records(recs)


def write_table(df, out: Path, fmt: str) -> None:
    """Write ``out/table.parquet`` or ``out/table.csv`` (``fmt`` "parquet" or "csv"), atomically."""
    if fmt == "csv":
        atomic_write_text(out / "table.csv", df.to_csv(index=False))
        return
    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    atomic_write_bytes(out / "table.parquet", buf.getvalue())


def load_table(out_dir: str | Path):
    """The table of a finished sweep folder (Parquet or CSV).

    Parameters
    ----------
    out_dir : str or Path

    Returns
    -------
    pandas.DataFrame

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


def pick_metric(df, metric: str) -> str:
    """``metric`` if it is a numeric column of ``df``; else (with a warning) the first numeric
    final error, or ``metric`` itself if there is none either."""
    if metric in df.columns and df[metric].dtype.kind == "f":
        return metric
    fallback = next((c for c in _FALLBACK_METRICS if c in df.columns and df[c].dtype.kind == "f"), None)
    log.warning("sweep: metric %r is not in the table (runs shorter than its time?); using %s", metric, fallback)
    return fallback or metric


def _quantiles(x: np.ndarray) -> dict:
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"n": 0}
    q = np.quantile(x, [0.0, 0.05, 0.25, 0.5, 0.75, 0.95, 1.0])
    return {"n": int(x.size), "mean": float(x.mean()), "std": float(x.std()), "min": float(q[0]),
            "p05": float(q[1]), "p25": float(q[2]), "median": float(q[3]), "p75": float(q[4]),
            "p95": float(q[5]), "max": float(q[6])}


def verdict_counts(df) -> dict[str, int]:
    """How many runs earned each verdict (the ``verdict.result`` column; "none" where a run has none).

    Parameters
    ----------
    df : pandas.DataFrame
        A sweep's table.

    Returns
    -------
    dict of str to int
    """
    if VERDICT_COLUMN not in df.columns:
        return {"none": int(len(df))} if len(df) else {}
    col = df[VERDICT_COLUMN].map(lambda v: v if isinstance(v, str) and v else "none")
    return {str(k): int(v) for k, v in col.value_counts().items()}


def summarize(df, spec: SweepSpec, metric: str) -> dict:
    """``summary.json``: status and verdict counts (``verdict.result``, "none" for a run
    without one) and quantiles of ``metric`` and :data:`SUMMARY_METRICS` over the successful runs.

    Returns
    -------
    dict
    """
    status = df["status"].value_counts().to_dict()
    out: dict[str, Any] = {"scenario": spec.scenario, "controller": spec.controller, "n_runs": int(len(df)),
                           "status": {str(k): int(v) for k, v in status.items()},
                           "verdict": verdict_counts(df), "metric": metric, "metrics": {}}
    ok = df[df["status"] == "success"]
    for col in dict.fromkeys([metric, *SUMMARY_METRICS]):
        if col in df.columns and df[col].dtype.kind == "f":
            out["metrics"][col] = _quantiles(ok[col].to_numpy(dtype=float))
    return out
