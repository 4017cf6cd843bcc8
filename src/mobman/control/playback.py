"""Torque playback: a recorded actuator-torque history applied open loop, on any plant.

It drives two plants with the same input (the agreement of the MuJoCo plant with the
ideal one, :mod:`mobman.plants.mujoco`) and replays a real robot's logged torques on a
model. The torque at time t is the sample at the latest recorded time <= t (zero-order
hold, as a sampled controller's actuators hold it); past the last sample it stays there.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mobman.control.base import ControlOutput
from mobman.reference import RefSample

__all__ = ["TorquePlayback"]


class TorquePlayback:
    """Actuator torques tau(t) from a table, as a controller: tau_bar = H^T B(q) tau(t).

    Parameters
    ----------
    model : Model
        The robot's model (H^T B at the measured state).
    t : (N,) array_like
        Increasing sample times, s, the first one <= 0 or the run's start.
    tau : (N, n_eta) array_like
        Actuator torques [tau_R, tau_L, tau_1..tau_n] at those times, N m.

    Raises
    ------
    ValueError
        ``t: expected ...`` / ``tau: expected ...`` for a table that does not fit.
    """

    n_state = 0

    def __init__(self, model: Any, t: Any, tau: Any) -> None:
        t_ = np.asarray(t, dtype=float)
        tau_ = np.asarray(tau, dtype=float)
        if t_.ndim != 1 or t_.size < 1 or not np.all(np.isfinite(t_)) or np.any(np.diff(t_) <= 0):
            raise ValueError(f"t: expected an increasing 1-D array of finite times, got shape {t_.shape}")
        if tau_.shape != (t_.size, model.n_eta) or not np.all(np.isfinite(tau_)):
            raise ValueError(f"tau: expected ({t_.size}, {model.n_eta}) finite torques (one row per time), "
                             f"got shape {tau_.shape}")
        self.model, self.t, self.tau = model, t_, tau_
        self._zeros = np.zeros(model.n_eta)

    def initial_state(self) -> np.ndarray:
        """No internal state."""
        return np.zeros(0)

    def torque(self, t: float) -> np.ndarray:
        """The held torque at time t."""
        k = int(np.searchsorted(self.t, t + 1e-9 * max(1.0, abs(t)), side="right")) - 1
        return self.tau[max(k, 0)]

    def __call__(self, t: float, q: np.ndarray, eta: np.ndarray, z: np.ndarray, ref: RefSample) -> ControlOutput:
        tau_bar = self.model.reduced_input_map(q) @ self.torque(t)
        return ControlOutput(tau_bar=tau_bar, z_dot=np.zeros(0), eta_c=self._zeros, eta_c_dot=self._zeros,
                             zeta=np.zeros(0), zeta_d=np.zeros(0))

    def describe(self) -> dict:
        """JSON-ready description."""
        return {"type": "TorquePlayback", "samples": int(self.t.size), "t_start": float(self.t[0]),
                "t_end": float(self.t[-1])}
