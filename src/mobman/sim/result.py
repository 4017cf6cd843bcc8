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
        np.savez_compressed(buf, **{k: getattr(self, k) for k in _ARRAYS})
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
        meta = json.loads((folder / "metadata.json").read_text())
        status, message = meta.pop("status"), meta.pop("message")
        nfev, wall = meta.pop("nfev"), meta.pop("wall_time")
        return cls(**arrays, status=status, message=message, nfev=nfev, wall_time=wall, metadata=meta)


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    return str(x)


assert {f.name for f in fields(SimResult)} >= set(_ARRAYS)
