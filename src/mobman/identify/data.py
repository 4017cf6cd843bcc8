"""Measured data for identification: :class:`IdentificationData` (t, q, eta, tau) checked at
construction, and :func:`load_data` from ``.npz`` or ``.csv`` files."""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["IdentificationData", "load_data"]


@dataclass(frozen=True)
class IdentificationData:
    """Measured samples for identification, on a uniform time grid.

    Attributes
    ----------
    t : (N,) ndarray
        Times, s, uniformly spaced.
    q : (N, nq) ndarray
        Coordinates [x, y, theta_b, theta_1..theta_n].
    eta : (N, n_eta) ndarray
        Reduced velocities (the model's velocity form, ``velocities``).
    tau : (N, n_eta) ndarray
        Actuator torques [tau_R, tau_L, tau_1..tau_n]; the reduced input is H^T B tau.
    velocities : str or None
        "wheels" or "vw" when the source says which (a run's metadata), else None.
    robot : dict or None
        The robot that produced the data (a run's metadata ``robot``), if known.
    source : str
        Where the data came from (a path, or "arrays").
    """

    t: np.ndarray
    q: np.ndarray
    eta: np.ndarray
    tau: np.ndarray
    velocities: str | None = None
    robot: dict | None = None
    source: str = "arrays"

    def __post_init__(self) -> None:
        t = _array(self.t, "t", 1)
        q, eta, tau = (_array(getattr(self, k), k, 2) for k in ("q", "eta", "tau"))
        n = t.size
        for k, a in (("q", q), ("eta", eta), ("tau", tau)):
            if a.shape[0] != n:
                raise ValueError(f"{k}: expected {n} rows (one per time), got {a.shape[0]}")
        if eta.shape[1] != tau.shape[1] or q.shape[1] != eta.shape[1] + 1:
            raise ValueError(f"data: expected q of width n_eta + 1 and tau of width n_eta, got q {q.shape[1]}, "
                             f"eta {eta.shape[1]}, tau {tau.shape[1]}")
        if n < 50:
            raise ValueError(f"t: expected at least 50 samples, got {n}")
        dt = np.diff(t)
        if not np.all(dt > 0) or np.ptp(dt) > 1e-6 * dt.mean():
            raise ValueError("t: expected uniformly spaced, increasing times, got "
                             f"steps from {dt.min():.6g} to {dt.max():.6g} s")
        for k, a in (("t", t), ("q", q), ("eta", eta), ("tau", tau)):
            a.setflags(write=False)
            object.__setattr__(self, k, a)


def _array(x: Any, name: str, ndim: int) -> np.ndarray:
    try:
        a = np.array(x, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a numeric array, got {type(x).__name__}") from None
    if a.ndim != ndim:
        raise ValueError(f"{name}: expected a {ndim}-d array, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: expected finite values, got {int(np.sum(~np.isfinite(a)))} non-finite")
    return a


def load_data(path: str | Path) -> IdentificationData:
    """Read identification data from a run folder, a ``result.npz`` or a CSV file.

    Parameters
    ----------
    path : str or Path
        A folder written by ``mobman run`` (``result.npz``, and ``metadata.json`` whose
        ``robot`` and ``velocities`` are kept), a ``.npz`` with arrays ``t, q, eta, tau``, or a
        CSV with a header naming the columns as :meth:`SimResult.to_csv` does: ``t``,
        ``q_x, q_y, q_theta_b, q_theta_1..q_theta_n``, ``eta_1..eta_{n+2}`` and
        ``tau_1..tau_{n+2}`` (actuator torques [tau_R, tau_L, tau_1..tau_n]); other columns
        are ignored.

    Returns
    -------
    IdentificationData

    Raises
    ------
    ValueError
        If the file is missing, unreadable or lacks a column (named).
    """
    p = Path(path)
    if p.is_dir():
        npz = p / "result.npz"
        if not npz.is_file():
            raise ValueError(f"data: expected a run folder with result.npz, got {str(p)!r} without one")
        meta: dict = {}
        if (p / "metadata.json").is_file():
            try:
                meta = json.loads((p / "metadata.json").read_text())
            except (OSError, ValueError) as exc:
                raise ValueError(f"data: metadata.json unreadable: {exc}") from None
        arrays = _read_npz(npz)
        vel = meta.get("velocities")
        return IdentificationData(**arrays, velocities=vel if isinstance(vel, str) else None,
                                  robot=meta.get("robot") if isinstance(meta.get("robot"), dict) else None,
                                  source=str(p))
    if not p.is_file():
        raise ValueError(f"data: expected a run folder, a .npz or a .csv file, got {str(p)!r} (not found)")
    if p.suffix.lower() == ".npz":
        return IdentificationData(**_read_npz(p), source=str(p))
    if p.suffix.lower() == ".csv":
        return IdentificationData(**_read_csv(p), source=str(p))
    raise ValueError(f"data: expected a run folder, a .npz or a .csv file, got {str(p)!r}")


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as d:
            missing = [k for k in ("t", "q", "eta", "tau") if k not in d.files]
            if missing:
                raise ValueError(f"data: {path.name} lacks array(s) {', '.join(missing)}")
            return {k: np.asarray(d[k]) for k in ("t", "q", "eta", "tau")}
    except (OSError, EOFError) as exc:
        raise ValueError(f"data: cannot read {str(path)!r}: {exc}") from None
    except Exception as exc:  # zipfile.BadZipFile and friends
        if isinstance(exc, ValueError):
            raise
        raise ValueError(f"data: cannot read {str(path)!r}: {type(exc).__name__}") from None


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"data: cannot read {str(path)!r}: {exc}") from None
    if len(rows) < 2:
        raise ValueError(f"data: expected a header and rows in {str(path)!r}, got {len(rows)} line(s)")
    header = [h.strip() for h in rows[0]]
    col = {h: i for i, h in enumerate(header)}
    n_eta = sum(1 for h in header if h.startswith("eta_") and h[4:].isdigit())
    if n_eta < 3:
        raise ValueError(f"data: expected columns eta_1..eta_N (N >= 3) in {str(path)!r}, got {n_eta}")
    names = {"t": ["t"],
             "q": ["q_x", "q_y", "q_theta_b"] + [f"q_theta_{i}" for i in range(1, n_eta - 1)],
             "eta": [f"eta_{i}" for i in range(1, n_eta + 1)],
             "tau": [f"tau_{i}" for i in range(1, n_eta + 1)]}
    used = [c for cs in names.values() for c in cs]
    missing = [c for c in used if c not in col]
    if missing:
        raise ValueError(f"data: {path.name} lacks column(s) {', '.join(missing)}")
    try:
        body = np.array([[float(r[col[c]]) for c in used] for r in rows[1:] if r],
                        dtype=float)
    except (ValueError, IndexError):
        raise ValueError(f"data: expected numbers in every used column of {str(path)!r}") from None
    out, j = {}, 0
    for k, cs in names.items():
        out[k] = body[:, j] if k == "t" else body[:, j:j + len(cs)]
        j += len(cs)
    return out
