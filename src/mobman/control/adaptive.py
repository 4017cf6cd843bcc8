"""Adaptive torque control (thesis Eq. 3.34) and its known-parameter counterpart (Eq. 3.31).

tau_bar = Y(q, q_dot, eta_c, eta_c_dot) p_hat - K1 eta_e,  p_hat_dot = -Gamma^-1 Y^T eta_e,
eta_e = eta - eta_c. Gamma is symmetric positive definite: with
V3 = 1/2 eta_e^T Mbar eta_e + 1/2 e_p^T Gamma e_p (e_p = p_hat - p) this gives
V3_dot = -eta_e^T K1 eta_e (the thesis's tables print Gamma = -10 I and Eq. 3.37 an
inequality; ERRATA C1, C2).

Normalised adaptation (an option, off by default; the improved controller's defaults set it):
the update is scaled by :func:`normalised_share`, which bounds the estimates' fastest rate by
1 / horizon, so that a sampled loop's update moves no direction by more than T / horizon of
its error per sample, and a continuous loop is not stiff where the state excites the
estimates far more than Gamma was designed for.

Anti-windup (an option, off by default): a controller that knows its actuators' limits scales
the update by the share :func:`saturation_share` the actuators leave: the law above while every
commanded actuator torque stays below (1 - band) of its limit, no adaptation at the limit,
where the tracking error is the saturation's and not the parameters'.

Command limits (an option, off by default; the improved controller's sampled design sets the
wheels' traction, docs/theory.md section 14): the controller clips the actuator torques it
commands to its own limits (:func:`command_limit`), and its anti-windup pauses the update at
them as at the actuators' limits.
"""

from __future__ import annotations


import numpy as np

from mobman.control import defaults
from mobman.control.base import ControlOutput, as_gain_matrix
from mobman.control.kinematic import BacksteppingKinematic
from mobman.control.laws import (adaptation_rate, adaptive_torque, command_limit, composite_rate, composite_sizes,
                                configuration_gain, known_torque, normalised_share, saturation_share)
from mobman.model import Model
from mobman.reference import RefSample
from mobman.numerics.status import error_of

__all__ = ["ADAPTATIONS", "AdaptiveController", "KnownParameterController", "adaptive_torque", "adaptation_rate",
           "command_limit", "composite_rate", "composite_sizes", "configuration_gain", "known_torque", "normalised_share",
           "saturation_share"]

ADAPTATIONS = ("gradient", "composite")
"""Update laws of :class:`AdaptiveController`: the tracking-error gradient (Eq. 3.34) or composite."""

_EMPTY = np.zeros(0)


def _limits(value, n: int, name: str) -> np.ndarray | None:
    """Positive per-actuator limits from a number or n numbers (None: none)."""
    if value is None:
        return None
    lim = np.asarray(value, dtype=float)
    if lim.ndim > 1 or lim.size not in (1, n) or np.any(np.isnan(lim)) or np.any(lim <= 0):
        raise ValueError(f"controller.{name}: expected a positive number or {n} positive numbers, "
                         f"got {np.ravel(lim).tolist()}")
    return np.broadcast_to(lim, (n,)).astype(float)


def _command_described(limits: np.ndarray | None, origin) -> dict:
    """describe()'s entries of the command limits."""
    if limits is None:
        return {}
    return {"command_limits": [float(v) if np.isfinite(v) else None for v in limits],
            **({"command_limits_origin": dict(origin)} if origin else {})}


def _limit_command(model, q: np.ndarray, tau_bar: np.ndarray, limits: np.ndarray, HB: np.ndarray | None = None) -> None:
    """tau_bar limited in place to the actuator torques ``limits`` (:func:`command_limit`)."""
    n = tau_bar.size
    HB = np.ascontiguousarray(model.reduced_input_map(q), dtype=float) if HB is None else HB
    command_limit(HB, tau_bar, limits, np.zeros(n * n + 2 * n))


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
    adaptation : {"gradient", "composite"}
        The update law: the tracking-error gradient (Eq. 3.34, with the robust options) or
        composite adaptation (:func:`composite_rate`: tracking error plus the prediction error
        of the filtered torque, least-squares gain Q with Q(0) = Gamma; the robust options do
        not apply). Composite adds the filter and gain states to z: [p_hat, tau_f, W_z, Q].
    composite_gain : float
        kappa > 0, the weight of the prediction error (composite).
    filter_bandwidth : float
        lam > 0 (1/s), the bandwidth of the filter lam / (s + lam) (composite).
    torque_limits : float or (n_eta,) array_like, optional
        The actuators' limits |tau_i| <= tau_max_i, known to the controller: the estimates'
        rate is scaled by :func:`saturation_share` (anti-windup; for composite adaptation the
        rate of p_hat only). None (default): no limits known, Eq. 3.34 as it is.
    windup_band : float
        The share of a limit over which the update fades out, in (0, 1].
    adaptation_horizon : float
        s >= 0: the update is scaled by :func:`normalised_share`, which keeps the estimates'
        fastest rate under 1 / adaptation_horizon (gradient adaptation only); 0 (default): off.
    gain_bandwidth : float
        1/s >= 0: the velocity gain is K1(q) = gain_bandwidth Mbar(q), scheduled on the
        controller model's inertia at its nominal parameters (:func:`configuration_gain`), in
        place of the constant K1; 0 (default): the constant K1.
    command_limits : float or (n_eta,) array_like, optional
        The controller's own limits |tau_i| <= c_i on the actuator torques it commands (inf:
        none for that actuator): tau_bar is clipped by :func:`command_limit`, and the update
        pauses at them as at ``torque_limits``. None (default): none.
    command_origin : mapping, optional
        Where the command limits come from (the traction rule's inputs), recorded by
        :meth:`describe`.

    Notes
    -----
    Without the robust options (defaults) this is exactly Eq. 3.34.
    """

    def __init__(self, model: Model, kinematic, *, K1=defaults.K1, Gamma=defaults.GAMMA,
                 parameter_set: str = defaults.PARAMETER_SET, p_hat0=None, adapt: bool = True, sigma: float = defaults.SIGMA,
                 e_modification: bool = defaults.E_MODIFICATION, dead_zone: float = defaults.DEAD_ZONE, bounds=None,
                 adaptation: str = defaults.ADAPTATION, composite_gain: float = defaults.COMPOSITE_GAIN,
                 filter_bandwidth: float = defaults.FILTER_BANDWIDTH, torque_limits=None,
                 windup_band: float = defaults.WINDUP_BAND, adaptation_horizon: float = 0.0,
                 gain_bandwidth: float = 0.0, command_limits=None, command_origin=None) -> None:
        self.model = model
        self.kinematic = kinematic
        self.parameter_set = parameter_set
        n_p = model.n_p if parameter_set == "standard" else model.parameter_set(parameter_set).size
        self.n_state = n_p
        self.K1 = as_gain_matrix(K1, model.n_eta, "controller.K1")
        self.Gamma = as_gain_matrix(Gamma, n_p, "controller.Gamma")
        self._Gamma_inv = np.linalg.inv(self.Gamma)
        self._diagonal = bool(np.all(self._Gamma_inv == np.diag(np.diag(self._Gamma_inv))))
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
        if adaptation not in ADAPTATIONS:
            raise ValueError(f"controller.adaptation: expected one of {', '.join(ADAPTATIONS)}, got {adaptation!r}")
        for name, val in (("composite_gain", composite_gain), ("filter_bandwidth", filter_bandwidth)):
            if not (isinstance(val, (int, float)) and np.isfinite(val) and val > 0):
                raise ValueError(f"controller.{name}: expected a positive number, got {val!r}")
        self.adaptation = adaptation
        self.composite_gain, self.filter_bandwidth = float(composite_gain), float(filter_bandwidth)
        if adaptation == "composite":
            if self.sigma > 0 or self.dead_zone > 0 or self.bounds is not None:
                raise ValueError("controller.adaptation: 'composite' does not combine with sigma, dead_zone or "
                                 "bounds (its least-squares gain keeps the estimates bounded)")
            self.n_state = sum(composite_sizes(model.n_eta, n_p))
        if not (isinstance(windup_band, (int, float)) and 0 < windup_band <= 1):
            raise ValueError(f"controller.windup_band: expected a number in (0, 1], got {windup_band!r}")
        self.windup_band = float(windup_band)
        if not (isinstance(adaptation_horizon, (int, float)) and np.isfinite(adaptation_horizon)
                and adaptation_horizon >= 0):
            raise ValueError(f"controller.adaptation_horizon: expected a non-negative number, got {adaptation_horizon!r}")
        if adaptation_horizon > 0 and adaptation == "composite":
            raise ValueError("controller.adaptation_horizon: normalises the gradient update only, not 'composite'")
        self.adaptation_horizon = float(adaptation_horizon)
        self._K1_inv = np.linalg.inv(self.K1)
        if not (isinstance(gain_bandwidth, (int, float)) and np.isfinite(gain_bandwidth) and gain_bandwidth >= 0):
            raise ValueError(f"controller.gain_bandwidth: expected a non-negative number, got {gain_bandwidth!r}")
        self.gain_bandwidth = float(gain_bandwidth)
        self.torque_limits = _limits(torque_limits, model.n_eta, "torque_limits")
        self.command_limits = _limits(command_limits, model.n_eta, "command_limits")
        self.command_origin = None if command_origin is None else dict(command_origin)
        # the anti-windup pauses at the actuators' limits it knows and at its own, whichever is lower
        known = [lim for lim in (self.torque_limits, self.command_limits) if lim is not None]
        self._windup_limits = np.minimum.reduce(known) if known else None

    def initial_state(self) -> np.ndarray:
        """z(0): p_hat(0); for composite adaptation also tau_f(0) = 0, W_z(0) = 0 and Q(0) = Gamma."""
        if self.adaptation == "composite":
            _, n_tf, n_wz, _ = composite_sizes(self.model.n_eta, self._p0.size)
            return np.concatenate([self._p0, np.zeros(n_tf + n_wz), self.Gamma.ravel()])
        return self._p0.copy()

    def parameter_names(self) -> list[str]:
        """Names of the estimated parameters."""
        if self.parameter_set == "standard":
            return list(self.model.param_names)
        return list(self.model.parameter_set(self.parameter_set).names)

    def describe(self) -> dict:
        """Gains and options, JSON-ready."""
        kin = self.kinematic.describe()
        kind = "zeta_adaptive" if kin.get("kinematic") == "zeta" else "backstepping_adaptive"
        return {"kind": kind, **kin, "K1": self.K1.tolist(),
                "Gamma": self.Gamma.tolist(), "parameter_set": self.parameter_set,
                "p_hat0": self._p0.tolist(), "adapt": self.adapt, "sigma": self.sigma,
                "e_modification": self.e_modification, "dead_zone": self.dead_zone,
                "bounds": None if self.bounds is None else self.bounds.tolist(),
                "gamma_convention": "p_hat_dot = -Gamma^-1 Y^T (eta - eta_c), Gamma SPD",
                **({"torque_limits": self.torque_limits.tolist()} if self.torque_limits is not None else {}),
                **({"windup_band": self.windup_band} if self._windup_limits is not None else {}),
                **_command_described(self.command_limits, self.command_origin),
                **({"adaptation_horizon": self.adaptation_horizon} if self.adaptation_horizon > 0 else {}),
                **({"gain_bandwidth": self.gain_bandwidth, "K1_rule": "K1(q) = gain_bandwidth Mbar(q; p nominal)"}
                   if self.gain_bandwidth > 0 else {}),
                **({"adaptation": "composite", "composite_gain": self.composite_gain,
                    "filter_bandwidth": self.filter_bandwidth, "state": "[p_hat, tau_f, W_z, Q]"}
                   if self.adaptation == "composite" else {})}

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
        return {"K1": self.K1, "Gi": self._Gamma_inv, "gdiag": np.array([float(self._diagonal)]),
                "adapt": np.array([float(self.adapt)]),
                "dz": np.array([self.dead_zone]), "sigma": np.array([self.sigma]),
                "emod": np.array([float(self.e_modification)]), "p0": self._p0,
                "bounded": np.array([float(self.bounds is not None)]), "lo": lo, "hi": hi,
                "tmax": np.full(self.model.n_eta, np.inf) if self._windup_limits is None else self._windup_limits,
                "wband": np.array([0.0 if self._windup_limits is None else self.windup_band]),
                "K1i": self._K1_inv, "nh": np.array([self.adaptation_horizon]),
                "gbw": np.array([self.gain_bandwidth]), "pn": np.asarray(self.model.parameter_vector(), dtype=float),
                **({"kappa": np.array([self.composite_gain]), "lam": np.array([self.filter_bandwidth])}
                   if self.adaptation == "composite" else {}),
                **({"cmax": self.command_limits} if self.command_limits is not None else {})}

    def gains_at(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The velocity gain K1 and its inverse at q (constant, or scheduled on Mbar(q)).

        Parameters
        ----------
        q : (nq,) ndarray

        Returns
        -------
        K1, K1_inv : (n_eta, n_eta) ndarray
        """
        if self.gain_bandwidth <= 0:
            return self.K1, self._K1_inv
        n = self.model.n_eta
        Mb = np.ascontiguousarray(self.model.reduced_mass(np.asarray(q, dtype=float)), dtype=float)
        K1, K1_inv = np.zeros((n, n)), np.zeros((n, n))
        if configuration_gain(Mb, self.gain_bandwidth, K1, K1_inv, np.zeros(n * n + 2 * n)) != 0:
            raise ValueError(f"controller.gain_bandwidth: Mbar(q) is not positive definite at q = {np.asarray(q).tolist()}")
        return K1, K1_inv

    def __call__(self, t: float, q: np.ndarray, eta: np.ndarray, z: np.ndarray, ref: RefSample) -> ControlOutput:
        eta_c, eta_c_dot = self.kinematic.command(q, eta, ref, t)
        Y = np.ascontiguousarray(self.model.regressor(q, eta, eta_c, eta_c_dot, self.parameter_set), dtype=float)
        e = np.ascontiguousarray(eta - eta_c, dtype=float)
        z = np.ascontiguousarray(z, dtype=float)
        tau_bar = np.zeros(e.size)
        K1, K1_inv = self.gains_at(q)
        adaptive_torque(Y, z, K1, e, tau_bar)
        z_dot = np.zeros_like(z)
        if self.adapt and self.adaptation == "composite":
            ne, n_p = Y.shape
            ym, yr = self.model.momentum_regressor(q, eta, self.parameter_set)
            work = np.zeros(ne * n_p + ne + 3 * n_p + n_p * n_p)
            code = composite_rate(Y, e, tau_bar, np.ascontiguousarray(ym), np.ascontiguousarray(yr), z,
                                  self.filter_bandwidth, self.composite_gain, work, z_dot)
            if code != 0:
                raise error_of(code)
        elif self.adapt:
            lo, hi = (self._p0, self._p0) if self.bounds is None else self.bounds
            adaptation_rate(Y, e, z, self._Gamma_inv, self._diagonal, self.dead_zone, self.sigma, self.e_modification,
                            self._p0,
                            self.bounds is not None, lo, hi, np.zeros_like(z), z_dot)
            if self.adaptation_horizon > 0:
                z_dot *= normalised_share(Y, self._Gamma_inv, self._diagonal, K1_inv, self.adaptation_horizon,
                                          np.zeros(z.size))
        HB = None
        if self.adapt and self._windup_limits is not None:
            n = e.size
            HB = np.ascontiguousarray(self.model.reduced_input_map(q), dtype=float)
            f = saturation_share(HB, tau_bar, self._windup_limits, self.windup_band, np.zeros(n * n + 2 * n))
            z_dot[:self._p0.size] *= f
        if self.command_limits is not None:
            _limit_command(self.model, q, tau_bar, self.command_limits, HB)
        return ControlOutput(tau_bar, z_dot, eta_c, eta_c_dot, _EMPTY, _EMPTY)


class KnownParameterController:
    """Known-parameter law (Eq. 3.31): tau_bar = Mbar eta_c_dot + Cbar eta_c + Gbar - K1 eta_e.

    Uses the controller model's own parameter values (exact or mismatched). ``command_limits``
    and ``command_origin`` as :class:`AdaptiveController`'s: the actuator torques it commands
    clipped to its own limits.
    """

    n_state = 0

    def __init__(self, model: Model, kinematic: BacksteppingKinematic, *, K1=defaults.K1, command_limits=None,
                 command_origin=None) -> None:
        self.model = model
        self.kinematic = kinematic
        self.K1 = as_gain_matrix(K1, model.n_eta, "controller.K1")
        self.command_limits = _limits(command_limits, model.n_eta, "command_limits")
        self.command_origin = None if command_origin is None else dict(command_origin)

    def initial_state(self) -> np.ndarray:
        """No internal state."""
        return np.zeros(0)

    def describe(self) -> dict:
        """Gains and options, JSON-ready."""
        return {"kind": "backstepping_known", **self.kinematic.describe(), "K1": self.K1.tolist(),
                **_command_described(self.command_limits, self.command_origin)}

    def law_inputs(self) -> dict[str, np.ndarray]:
        """The run-time inputs of the compiled law (the gain and the model's parameters), by name."""
        return {"K1": self.K1, "pc": self.model.parameter_vector(),
                **({"cmax": self.command_limits} if self.command_limits is not None else {})}

    def __call__(self, t: float, q: np.ndarray, eta: np.ndarray, z: np.ndarray, ref: RefSample) -> ControlOutput:
        eta_c, eta_c_dot = self.kinematic.command(q, eta, ref, t)
        mbar, cbar, gbar = self.model.reduced_dynamics(q, eta)
        tau_bar = np.zeros(eta_c.size)
        known_torque(np.ascontiguousarray(mbar @ eta_c_dot + cbar @ eta_c + gbar, dtype=float), self.K1,
                     np.ascontiguousarray(eta - eta_c, dtype=float), tau_bar)
        if self.command_limits is not None:
            _limit_command(self.model, q, tau_bar, self.command_limits)
        return ControlOutput(tau_bar, np.zeros(0), eta_c, eta_c_dot, _EMPTY, _EMPTY)
