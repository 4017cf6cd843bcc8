"""SimResult: the arrays, metadata and status of one closed-loop run; save and load."""

from __future__ import annotations

import io
import json
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from mobman._io import atomic_write_bytes, atomic_write_text

__all__ = ["SimResult"]

_ARRAYS = ("t", "q", "eta", "eta_c", "eta_c_dot", "tau", "tau_bar", "p_hat", "ee", "ee_d",
           "base_vel", "base_vel_d", "zeta", "zeta_d")
_EXTRA = "extra__"


@dataclass
class SimResult:
    """Result of :func:`mobman.simulate`, on a uniform time grid.

    Attributes
    ----------
    t : (N,) ndarray
        Output times.
    q : (N, nq) ndarray
        Coordinates [x, y, theta_b, theta_1..theta_n].
    eta : (N, n_eta) ndarray
        Reduced velocities.
    eta_c, eta_c_dot : (N, n_eta) ndarray
        Commanded velocity of the kinematic level and its derivative (zeros for
        controllers without a kinematic level).
    tau : (N, n_eta) ndarray
        Actuator torques [tau_R, tau_L, tau_1..tau_n].
    tau_bar : (N, n_eta) ndarray
        Reduced input H^T B tau.
    p_hat : (N, n_p) ndarray
        Parameter estimates (width 0 without adaptation).
    ee, ee_d : (N, 3) ndarray
        End-effector position, actual and desired (NaN where the reference has none).
    base_vel, base_vel_d : (N, 2) ndarray
        (x_dot, y_dot) of the axle midpoint, actual and desired (NaN where none).
    zeta, zeta_d : (N, k) ndarray
        Joint-space tracking coordinates of the model-based controller (width 0 otherwise).
    status : str
        "success", "diverged" or "failed".
    message : str
        What happened; for a diverged run, the time and the quantity.
    nfev : int
        Number of closed-loop right-hand-side evaluations.
    wall_time : float
        Seconds spent integrating.
    metadata : dict
        Scenario, robot, gains, integrator, tolerances, versions.
    extras : dict of str to ndarray
        What a plant records beyond the model's state, one row per sample (an engine
        plant's roll and pitch, wheel slip, constraint violation, wheel loads: see
        :mod:`mobman.plants.mujoco`); empty for the ideal plant. Saved as ``extra__NAME``
        entries of ``result.npz``.
    """

    t: np.ndarray
    q: np.ndarray
    eta: np.ndarray
    eta_c: np.ndarray
    eta_c_dot: np.ndarray
    tau: np.ndarray
    tau_bar: np.ndarray
    p_hat: np.ndarray
    ee: np.ndarray
    ee_d: np.ndarray
    base_vel: np.ndarray
    base_vel_d: np.ndarray
    zeta: np.ndarray
    zeta_d: np.ndarray
    status: str = "success"
    message: str = ""
    nfev: int = 0
    wall_time: float = 0.0
    metadata: dict[str, Any] = field(default_factory=dict)
    extras: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def success(self) -> bool:
        """True if the run reached its final time."""
        return self.status == "success"

    @property
    def eta_error(self) -> np.ndarray:
        """eta - eta_c, (N, n_eta)."""
        return self.eta - self.eta_c

    @property
    def ee_error(self) -> np.ndarray:
        """p_EE - p_EEd, (N, 3)."""
        return self.ee - self.ee_d

    def save(self, folder: str | Path) -> None:
        """Write ``result.npz`` and ``metadata.json`` into ``folder`` atomically."""
        folder = Path(folder)
        buf = io.BytesIO()
        np.savez_compressed(buf, **{k: getattr(self, k) for k in _ARRAYS},
                            **{f"{_EXTRA}{k}": np.asarray(v) for k, v in self.extras.items()})
        atomic_write_bytes(folder / "result.npz", buf.getvalue())
        meta = {"status": self.status, "message": self.message, "nfev": int(self.nfev),
                "wall_time": float(self.wall_time), **self.metadata}
        atomic_write_text(folder / "metadata.json", json.dumps(meta, indent=2, default=_jsonable))

    @classmethod
    def load(cls, folder: str | Path) -> "SimResult":
        """Load a result written by :meth:`save`."""
        folder = Path(folder)
        with np.load(folder / "result.npz") as data:
            arrays = {k: data[k] for k in _ARRAYS}
            extras = {k[len(_EXTRA):]: data[k] for k in data.files if k.startswith(_EXTRA)}
        meta = json.loads((folder / "metadata.json").read_text())
        status, message = meta.pop("status"), meta.pop("message")
        nfev, wall = meta.pop("nfev"), meta.pop("wall_time")
        return cls(**arrays, status=status, message=message, nfev=nfev, wall_time=wall, metadata=meta,
                   extras=extras)

    # ------------------------------------------------------------------ exports
    def to_pandas(self):
        """All arrays as a :class:`pandas.DataFrame` (see :mod:`mobman.export` for column names)."""
        from mobman.export import to_pandas

        return to_pandas(self)

    def to_csv(self, path: str | Path) -> Path:
        """Write the arrays as CSV (see :func:`mobman.export.to_csv`)."""
        from mobman.export import to_csv

        return to_csv(self, path)

    def to_mat(self, path: str | Path) -> Path:
        """Write a MATLAB .mat file (see :func:`mobman.export.to_mat`)."""
        from mobman.export import to_mat

        return to_mat(self, path)

    @classmethod
    def from_mat(cls, path: str | Path) -> "SimResult":
        """Read a .mat file written by :meth:`to_mat`."""
        from mobman.export import read_mat

        return read_mat(path)

    @classmethod
    def from_csv(cls, path: str | Path, metadata: dict | None = None) -> "SimResult":
        """Read a CSV file written by :meth:`to_csv` (metadata is not in the CSV)."""
        from mobman.export import read_csv

        return read_csv(path, metadata=metadata)

    # ----------------------------------------------------------------- equality
    def differences(self, other: "SimResult", *, arrays_only: bool = False) -> list[str]:
        """What differs from ``other``, one line each (empty if equal).

        Arrays must have equal shapes and equal values (NaN equal to NaN). Unless
        ``arrays_only``, status, message, nfev, wall_time and metadata must be equal too,
        metadata compared as JSON (tuples and lists alike).
        """
        out = []
        if sorted(self.extras) != sorted(other.extras):
            out.append(f"extras: {sorted(self.extras)} vs {sorted(other.extras)}")
        pairs = [(k, getattr(self, k), getattr(other, k)) for k in _ARRAYS]
        pairs += [(f"extras[{k!r}]", self.extras[k], other.extras[k]) for k in sorted(self.extras)
                  if k in other.extras]
        for k, a, b in pairs:
            a, b = np.asarray(a), np.asarray(b)
            if a.shape != b.shape:
                out.append(f"{k}: shape {a.shape} vs {b.shape}")
            elif not np.array_equal(a, b, equal_nan=True):
                bad = np.flatnonzero(~((a == b) | (np.isnan(a) & np.isnan(b))).ravel())
                out.append(f"{k}: {bad.size} of {a.size} values differ (first at flat index {bad[0]})")
        if arrays_only:
            return out
        for k in ("status", "message", "nfev", "wall_time"):
            if getattr(self, k) != getattr(other, k):
                out.append(f"{k}: {getattr(self, k)!r} vs {getattr(other, k)!r}")
        ma, mb = (json.loads(json.dumps(m, default=_jsonable, sort_keys=True))
                  for m in (self.metadata, other.metadata))
        if ma != mb:
            keys = sorted(k for k in set(ma) | set(mb) if ma.get(k) != mb.get(k))
            out.append(f"metadata: differs in {', '.join(keys)}")
        return out

    def equals(self, other: "SimResult", *, arrays_only: bool = False) -> bool:
        """True if :meth:`differences` finds nothing."""
        return not self.differences(other, arrays_only=arrays_only)


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    return str(x)


assert {f.name for f in fields(SimResult)} >= set(_ARRAYS)
