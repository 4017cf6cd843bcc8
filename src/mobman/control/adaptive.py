"""Adaptive torque control (thesis Eq. 3.34) and its known-parameter counterpart (Eq. 3.31).

tau_bar = Y(q, q_dot, eta_c, eta_c_dot) p_hat - K1 eta_e,  p_hat_dot = -Gamma^-1 Y^T eta_e,
eta_e = eta - eta_c. Gamma is symmetric positive definite: with
V3 = 1/2 eta_e^T Mbar eta_e + 1/2 e_p^T Gamma e_p (e_p = p_hat - p) this gives
V3_dot = -eta_e^T K1 eta_e (the thesis's tables print Gamma = -10 I and Eq. 3.37 an
inequality; ERRATA C1, C2).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from mobman.control import defaults
from mobman.control.base import ControlOutput, as_gain_matrix
from mobman.control.kinematic import BacksteppingKinematic
from mobman.model import Model
from mobman.reference import RefSample

__all__ = ["AdaptiveController", "KnownParameterController", "adaptive_torque", "adaptation_rate",
           "known_torque"]

_EMPTY = np.zeros(0)


# ---------------------------------------------------------------- the laws (compiled, called from both paths)
@njit(cache=True, inline="always")
def adaptive_torque(Y: np.ndarray, p_hat: np.ndarray, K1: np.ndarray, e: np.ndarray, tau_bar: np.ndarray) -> None:
    """tau_bar = Y p_hat - K1 e (Eq. 3.34), e = eta - eta_c.

    Parameters
    ----------
    Y : (n_eta, n_p) ndarray
        The regressor at (q, eta, eta_c, eta_c_dot).
    p_hat : (n_p,) ndarray
    K1 : (n_eta, n_eta) ndarray
    e : (n_eta,) ndarray
    tau_bar : (n_eta,) ndarray
        Output.
    """
    ne, n_p = Y.shape
    for i in range(ne):
        acc = 0.0
        for j in range(n_p):
            acc += Y[i, j] * p_hat[j]
        for j in range(ne):
            acc -= K1[i, j] * e[j]
        tau_bar[i] = acc


@njit(cache=True)
def adaptation_rate(Y: np.ndarray, e: np.ndarray, p_hat: np.ndarray, Gamma_inv: np.ndarray, dead_zone: float,
                    sigma: float, e_modification: bool, p_hat0: np.ndarray, bounded: bool, lo: np.ndarray,
                    hi: np.ndarray, update: np.ndarray, p_hat_dot: np.ndarray) -> None:
    """p_hat_dot = Gamma^-1 u, u = -Y^T e with the robust options.

    Dead zone: u is scaled by min(1, max(0, |e| / dz - 1)) (no adaptation while |e| <= dz, a
    ramp over [dz, 2 dz]); sigma-modification: u -= sigma (p_hat - p_hat0), scaled by |e|
    with the e-modification; projection: an entry at a bound of the box [lo, hi] does not
    move outward (Gamma diagonal).

    Parameters
    ----------
    Y : (n_eta, n_p) ndarray
    e : (n_eta,) ndarray
    p_hat, p_hat0 : (n_p,) ndarray
    Gamma_inv : (n_p, n_p) ndarray
    dead_zone, sigma : float
        0: off.
    e_modification, bounded : bool
    lo, hi : (n_p,) ndarray
        The box (read only when ``bounded``).
    update : (n_p,) ndarray
        Scratch space.
    p_hat_dot : (n_p,) ndarray
        Output.
    """
    ne, n_p = Y.shape
    for j in range(n_p):
        acc = 0.0
        for i in range(ne):
            acc += Y[i, j] * e[i]
        update[j] = -acc
    norm = 0.0
    if dead_zone > 0.0 or (sigma > 0.0 and e_modification):
        for i in range(ne):
            norm += e[i] * e[i]
        norm = math.sqrt(norm)
    if dead_zone > 0.0:
        f = min(1.0, max(0.0, norm / dead_zone - 1.0))
        for j in range(n_p):
            update[j] *= f
    if sigma > 0.0:
        for j in range(n_p):
            leak = sigma * (p_hat[j] - p_hat0[j])
            update[j] -= leak * norm if e_modification else leak
    for j in range(n_p):
        acc = 0.0
        for k in range(n_p):
            acc += Gamma_inv[j, k] * update[k]
        p_hat_dot[j] = acc
    if bounded:
        for j in range(n_p):
            if (p_hat[j] >= hi[j] and p_hat_dot[j] > 0.0) or (p_hat[j] <= lo[j] and p_hat_dot[j] < 0.0):
                p_hat_dot[j] = 0.0


@njit(cache=True, inline="always")
def known_torque(tau_model: np.ndarray, K1: np.ndarray, e: np.ndarray, tau_bar: np.ndarray) -> None:
    """tau_bar = (Mbar eta_c_dot + Cbar eta_c + Gbar) - K1 e (Eq. 3.31), the first term given.

    Parameters
    ----------
    tau_model : (n_eta,) ndarray
        The controller model's inverse dynamics at (eta_c, eta_c_dot).
    K1 : (n_eta, n_eta) ndarray
    e : (n_eta,) ndarray
        eta - eta_c.
    tau_bar : (n_eta,) ndarray
        Output.
    """
    ne = e.shape[0]
    for i in range(ne):
        acc = tau_model[i]
        for j in range(ne):
            acc -= K1[i, j] * e[j]
        tau_bar[i] = acc


class AdaptiveController:
    """Backstepping kinematic level plus adaptive torque level.

    Parameters
    ----------
    model : Model
        The controller's own model: only its geometry and regressor are used, never
        its parameter values.
    kinematic : BacksteppingKinematic
    K1 : float or array
        Velocity-error gain (n_eta, n_eta), positive definite.
    Gamma : float or array
        Adaptation gain matrix, positive definite, of the parameter set's size.
    parameter_set : str
        "standard", "minimal", "thesis6" or "thesis8".
    p_hat0 : array_like or None
        Initial estimates; None means zero (parameters completely unknown).
    adapt : bool
        False freezes p_hat (p_hat_dot = 0).
    sigma : float
        sigma-modification: p_hat_dot += -sigma Gamma^-1 (p_hat - p_hat0) (0: off).
    e_modification : bool
        Scale the leakage by |eta_e| (Narendra-Annaswamy e-modification) instead.
    dead_zone : float
        No adaptation while |eta_e| <= dead_zone; smooth ramp over [dz, 2 dz].
    bounds : (2, n_p) array_like, optional
        Box [lo, hi] onto which p_hat is projected (requires a diagonal Gamma).

    Notes
    -----
    Without the robust options (defaults) this is exactly Eq. 3.34.
    """

    def __init__(self, model: Model, kinematic, *, K1=defaults.K1, Gamma=defaults.GAMMA,
                 parameter_set: str = defaults.PARAMETER_SET, p_hat0=None, adapt: bool = True, sigma: float = defaults.SIGMA,
                 e_modification: bool = defaults.E_MODIFICATION, dead_zone: float = defaults.DEAD_ZONE, bounds=None) -> None:
        self.model = model
        self.kinematic = kinematic
        self.parameter_set = parameter_set
        n_p = model.n_p if parameter_set == "standard" else model.parameter_set(parameter_set).size
        self.n_state = n_p
        self.K1 = as_gain_matrix(K1, model.n_eta, "controller.K1")
        self.Gamma = as_gain_matrix(Gamma, n_p, "controller.Gamma")
        self._Gamma_inv = np.linalg.inv(self.Gamma)
        if p_hat0 is None:
            p0 = np.zeros(n_p)
        else:
            p0 = np.asarray(p_hat0, dtype=float)
            if p0.shape != (n_p,) or not np.all(np.isfinite(p0)):
                raise ValueError(f"controller.p_hat0: expected {n_p} finite numbers, got {p0.tolist()}")
        self._p0 = p0
        self.adapt = bool(adapt)
        for name, val in (("sigma", sigma), ("dead_zone", dead_zone)):
            if not np.isfinite(val) or val < 0:
                raise ValueError(f"controller.{name}: expected a non-negative number, got {val}")
        self.sigma, self.e_modification, self.dead_zone = float(sigma), bool(e_modification), float(dead_zone)
        self.bounds = None
        if bounds is not None:
            b = np.asarray(bounds, dtype=float)
            if b.shape != (2, n_p) or np.any(b[0] > b[1]) or np.any(np.isnan(b)):
                raise ValueError(f"controller.bounds: expected [lo, hi] of {n_p} numbers each with lo <= hi")
            if np.any(np.abs(self.Gamma - np.diag(np.diag(self.Gamma))) > 0):
                raise ValueError("controller.bounds: projection onto a box needs a diagonal Gamma")
            if np.any(p0 < b[0]) or np.any(p0 > b[1]):
                raise ValueError("controller.p_hat0: must lie inside controller.bounds")
            self.bounds = b

    def initial_state(self) -> np.ndarray:
        """p_hat(0)."""
        return self._p0.copy()

    def parameter_names(self) -> list[str]:
        """Names of the estimated parameters."""
        if self.parameter_set == "standard":
            return list(self.model.param_names)
        return list(self.model.parameter_set(self.parameter_set).names)

    def describe(self) -> dict:
        """Gains and options, JSON-ready."""
        return {"kind": "backstepping_adaptive", **self.kinematic.describe(), "K1": self.K1.tolist(),
                "Gamma": self.Gamma.tolist(), "parameter_set": self.parameter_set,
                "p_hat0": self._p0.tolist(), "adapt": self.adapt, "sigma": self.sigma,
                "e_modification": self.e_modification, "dead_zone": self.dead_zone,
                "bounds": None if self.bounds is None else self.bounds.tolist(),
                "gamma_convention": "p_hat_dot = -Gamma^-1 Y^T (eta - eta_c), Gamma SPD"}

    @property
    def Gamma_inv(self) -> np.ndarray:
        """Gamma^-1, the gain of the update law."""
        return self._Gamma_inv

    @property
    def p_hat0(self) -> np.ndarray:
        """p_hat(0), also the centre of the sigma-modification."""
        return self._p0.copy()

    def law_inputs(self) -> dict[str, np.ndarray]:
        """The run-time inputs of the compiled law (gains and options), by name."""
        n_p = self._p0.size
        lo, hi = (np.full(n_p, -np.inf), np.full(n_p, np.inf)) if self.bounds is None else self.bounds
        return {"K1": self.K1, "Gi": self._Gamma_inv, "adapt": np.array([float(self.adapt)]),
                "dz": np.array([self.dead_zone]), "sigma": np.array([self.sigma]),
                "emod": np.array([float(self.e_modification)]), "p0": self._p0,
                "bounded": np.array([float(self.bounds is not None)]), "lo": lo, "hi": hi}

    def __call__(self, t: float, q: np.ndarray, eta: np.ndarray, z: np.ndarray, ref: RefSample) -> ControlOutput:
        eta_c, eta_c_dot = self.kinematic.command(q, eta, ref, t)
        Y = np.ascontiguousarray(self.model.regressor(q, eta, eta_c, eta_c_dot, self.parameter_set), dtype=float)
        e = np.ascontiguousarray(eta - eta_c, dtype=float)
        z = np.ascontiguousarray(z, dtype=float)
        tau_bar = np.zeros(e.size)
        adaptive_torque(Y, z, self.K1, e, tau_bar)
        z_dot = np.zeros_like(z)
        if self.adapt:
            lo, hi = (self._p0, self._p0) if self.bounds is None else self.bounds
            adaptation_rate(Y, e, z, self._Gamma_inv, self.dead_zone, self.sigma, self.e_modification, self._p0,
                            self.bounds is not None, lo, hi, np.zeros_like(z), z_dot)
        return ControlOutput(tau_bar, z_dot, eta_c, eta_c_dot, _EMPTY, _EMPTY)


class KnownParameterController:
    """Known-parameter law (Eq. 3.31): tau_bar = Mbar eta_c_dot + Cbar eta_c + Gbar - K1 eta_e.

    Uses the controller model's own parameter values (exact or mismatched).
    """

    n_state = 0

    def __init__(self, model: Model, kinematic: BacksteppingKinematic, *, K1=defaults.K1) -> None:
        self.model = model
        self.kinematic = kinematic
        self.K1 = as_gain_matrix(K1, model.n_eta, "controller.K1")

    def initial_state(self) -> np.ndarray:
        """No internal state."""
        return np.zeros(0)

    def describe(self) -> dict:
        """Gains and options, JSON-ready."""
        return {"kind": "backstepping_known", **self.kinematic.describe(), "K1": self.K1.tolist()}

    def law_inputs(self) -> dict[str, np.ndarray]:
        """The run-time inputs of the compiled law (the gain and the model's parameters), by name."""
        return {"K1": self.K1, "pc": self.model.parameter_vector()}

    def __call__(self, t: float, q: np.ndarray, eta: np.ndarray, z: np.ndarray, ref: RefSample) -> ControlOutput:
        eta_c, eta_c_dot = self.kinematic.command(q, eta, ref, t)
        mbar, cbar, gbar = self.model.reduced_dynamics(q, eta)
        tau_bar = np.zeros(eta_c.size)
        known_torque(np.ascontiguousarray(mbar @ eta_c_dot + cbar @ eta_c + gbar, dtype=float), self.K1,
                     np.ascontiguousarray(eta - eta_c, dtype=float), tau_bar)
        return ControlOutput(tau_bar, np.zeros(0), eta_c, eta_c_dot, _EMPTY, _EMPTY)
