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
"""

from __future__ import annotations

import math

import numpy as np

from mobman.control import defaults
from mobman.control.base import ControlOutput, as_gain_matrix
from mobman.control.kinematic import BacksteppingKinematic
from mobman.numerics.jit import jit
from mobman.numerics.linalg import matrix_view, solve, spd_solve
from mobman.model import Model
from mobman.reference import RefSample
from mobman.numerics.status import SINGULAR, error_of

__all__ = ["ADAPTATIONS", "AdaptiveController", "KnownParameterController", "adaptive_torque", "adaptation_rate",
           "composite_rate", "composite_sizes", "known_torque", "normalised_share", "saturation_share"]

ADAPTATIONS = ("gradient", "composite")
"""Update laws of :class:`AdaptiveController`: the tracking-error gradient (Eq. 3.34) or composite."""

_EMPTY = np.zeros(0)


# ---------------------------------------------------------------- the laws (compiled, called from both paths)
@jit(inline="always")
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


@jit
def adaptation_rate(Y: np.ndarray, e: np.ndarray, p_hat: np.ndarray, Gamma_inv: np.ndarray, diagonal: bool,
                    dead_zone: float, sigma: float, e_modification: bool, p_hat0: np.ndarray, bounded: bool,
                    lo: np.ndarray, hi: np.ndarray, update: np.ndarray, p_hat_dot: np.ndarray) -> None:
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
    diagonal : bool
        Gamma_inv is diagonal: its product with the update is taken entry by entry (n_p
        operations instead of n_p^2; TIAGo's minimal set has 50 parameters).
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
    if diagonal:
        for j in range(n_p):
            p_hat_dot[j] = Gamma_inv[j, j] * update[j]
    else:
        for j in range(n_p):
            acc = 0.0
            for k in range(n_p):
                acc += Gamma_inv[j, k] * update[k]
            p_hat_dot[j] = acc
    if bounded:
        for j in range(n_p):
            if (p_hat[j] >= hi[j] and p_hat_dot[j] > 0.0) or (p_hat[j] <= lo[j] and p_hat_dot[j] < 0.0):
                p_hat_dot[j] = 0.0


@jit
def normalised_share(Y: np.ndarray, Gamma_inv: np.ndarray, diagonal: bool, K1_inv: np.ndarray, horizon: float,
                     work: np.ndarray) -> float:
    """The share s = 1 / (1 + horizon rho) of the update that keeps the adaptation slower than
    1 / horizon (normalised adaptation, for a sampled or non-stiff loop).

    With eta_e ~ K1^-1 Y p_tilde (the velocity loop settled), the parameter error moves as
    p_tilde_dot = -Gamma^-1 Y^T K1^-1 Y p_tilde: its fastest local rate is the largest
    eigenvalue of K1^-1 Y Gamma^-1 Y^T, at most rho = trace(K1^-1 Y Gamma^-1 Y^T). Scaling
    p_hat_dot by s bounds that rate by 1 / horizon wherever the state excites the estimates
    more than Gamma was designed for, and leaves the law as it is (s -> 1) where it does not.
    Sampled every T, the update p_hat += T p_hat_dot then moves no direction by more than
    T / horizon of its error per sample (docs/theory.md, "Sampled-data design").

    Parameters
    ----------
    Y : (n_eta, n_p) ndarray
    Gamma_inv : (n_p, n_p) ndarray
    diagonal : bool
        Gamma_inv is diagonal.
    K1_inv : (n_eta, n_eta) ndarray
        The inverse of the velocity gain, symmetric positive definite.
    horizon : float
        s; 0 turns the normalisation off (s = 1).
    work : (>= n_p,) ndarray
        Scratch space.

    Returns
    -------
    float
        s in (0, 1].
    """
    if horizon <= 0.0:
        return 1.0
    ne, n_p = Y.shape
    w = work[0:n_p]
    rho = 0.0
    for a in range(ne):
        if diagonal:
            for k in range(n_p):
                w[k] = Y[a, k] * Gamma_inv[k, k]
        else:
            for k in range(n_p):
                acc = 0.0
                for j in range(n_p):
                    acc += Y[a, j] * Gamma_inv[j, k]
                w[k] = acc
        for b in range(ne):
            acc = 0.0
            for k in range(n_p):
                acc += w[k] * Y[b, k]
            rho += K1_inv[b, a] * acc
    return 1.0 / (1.0 + horizon * max(rho, 0.0))


@jit
def saturation_share(HB: np.ndarray, tau_bar: np.ndarray, tau_max: np.ndarray, band: float,
                     work: np.ndarray) -> float:
    """The share f in [0, 1] of the update that the actuator limits leave (anti-windup).

    With tau = solve(H^T B, tau_bar) the commanded actuator torques and
    rho = max_i |tau_i| / tau_max_i, f = smoothstep((1 - rho) / band): 1 while every torque is
    below (1 - band) of its limit, 0 at the limit, C1 in between. Scaling p_hat_dot by f keeps
    Eq. 3.34 (and its V3_dot = -eta_e^T K1 eta_e) wherever the actuators do what the law asks,
    and keeps the estimates from integrating the error that saturation causes.

    Parameters
    ----------
    HB : (n, n) ndarray
        H^T B of the controller's model.
    tau_bar : (n,) ndarray
        The law's reduced input.
    tau_max : (n,) ndarray
        Actuator limits, positive (inf: none).
    band : float
        Width of the transition, a share of the limit in (0, 1].
    work : (>= n * n + 2 n,) ndarray
        Scratch space.

    Returns
    -------
    float
        f; 1 where H^T B is singular (the actuators report that themselves).
    """
    n = tau_bar.shape[0]
    tau = work[0:n]
    if solve(HB, tau_bar, tau, work[n:], 0.0) != 0:
        return 1.0
    rho = 0.0
    for i in range(n):
        rho = max(rho, abs(tau[i]) / tau_max[i])
    s = min(1.0, max(0.0, (1.0 - rho) / band))
    return s * s * (3.0 - 2.0 * s)


def composite_sizes(n_eta: int, n_p: int) -> tuple[int, int, int, int]:
    """Sizes of the composite law's state blocks: p_hat, tau_f, W_z (n_eta x n_p), Q (n_p x n_p).

    Parameters
    ----------
    n_eta, n_p : int
        Reduced velocities and estimated parameters.

    Returns
    -------
    tuple of int
        (n_p, n_eta, n_eta * n_p, n_p * n_p); z = [p_hat, tau_f, W_z, Q] flattened row-major.
    """
    return n_p, n_eta, n_eta * n_p, n_p * n_p


@jit
def composite_rate(Y: np.ndarray, e: np.ndarray, tau_bar: np.ndarray, Ym: np.ndarray, Yr: np.ndarray,
                   z: np.ndarray, lam: float, kappa: float, work: np.ndarray, z_dot: np.ndarray) -> int:
    """Composite adaptation (Slotine-Li) in the momentum form, with the least-squares gain.

    With the momentum form of the reduced dynamics, tau_bar = d/dt (Y_m p) + Y_r p
    (:meth:`mobman.model.Model.momentum_regressor`), the first-order filter
    f = lam / (s + lam) gives, with no acceleration, the filtered regressor and torque

        W = lam Y_m + W_z,   W_z_dot = lam (Y_r - lam Y_m - W_z),   tau_f_dot = lam (tau_bar - tau_f),

    so that W p = tau_f (exactly from rest, W_z(0) = 0, tau_f(0) = 0; else up to
    lam Mbar(q0) eta0 exp(-lam t)). The update uses the tracking error e = eta - eta_c and
    the prediction error eps = W p_hat - tau_f:

        p_hat_dot = -Q^-1 (Y^T e + kappa W^T eps),   Q_dot = kappa W^T W,   Q(0) = Gamma.

    V = 1/2 e^T Mbar e + 1/2 e_p^T Q e_p (e_p = p_hat - p) then has
    V_dot = -e^T K1 e - kappa/2 |W e_p|^2 <= 0 (d/dt Q = kappa W^T W), and the estimates
    converge to the truth when W is persistently exciting (Q grows in every direction).

    Parameters
    ----------
    Y : (n_eta, n_p) ndarray
        The regressor at (q, eta, eta_c, eta_c_dot) (the tracking term).
    e : (n_eta,) ndarray
        eta - eta_c.
    tau_bar : (n_eta,) ndarray
        The law's reduced torque (what the plant is asked for).
    Ym, Yr : (n_eta, n_p) ndarray
        The momentum-form regressors at the measured (q, eta).
    z : ndarray
        The law's state [p_hat, tau_f, W_z, Q] (:func:`composite_sizes`).
    lam, kappa : float
        Filter bandwidth (1/s) and the weight of the prediction error.
    work : (>= n_eta * n_p + n_eta + 3 n_p + n_p * n_p,) ndarray
        Scratch space.
    z_dot : ndarray
        Output, the derivative of z.

    Returns
    -------
    int
        0, or :data:`mobman.status.SINGULAR` if Q is singular (numerically).
    """
    ne, n_p = Y.shape
    o_tf, o_wz = n_p, n_p + ne
    o_q = o_wz + ne * n_p
    p_hat = z[0:n_p]
    tau_f = z[o_tf:o_wz]
    Wz = matrix_view(z[o_wz:], ne, n_p)
    Q = matrix_view(z[o_q:], n_p, n_p)
    W = matrix_view(work, ne, n_p)
    eps = work[ne * n_p:ne * n_p + ne]
    u = work[ne * n_p + ne:ne * n_p + ne + n_p]
    sol = work[ne * n_p + ne + n_p:ne * n_p + ne + 2 * n_p]
    scratch = work[ne * n_p + ne + 2 * n_p:]
    for i in range(ne):
        acc = 0.0
        for j in range(n_p):
            w = lam * Ym[i, j] + Wz[i, j]
            W[i, j] = w
            acc += w * p_hat[j]
        eps[i] = acc - tau_f[i]
        z_dot[o_tf + i] = lam * (tau_bar[i] - tau_f[i])
        for j in range(n_p):
            z_dot[o_wz + i * n_p + j] = lam * (Yr[i, j] - lam * Ym[i, j] - Wz[i, j])
    for j in range(n_p):
        acc = 0.0
        for i in range(ne):
            acc += Y[i, j] * e[i] + kappa * W[i, j] * eps[i]
        u[j] = -acc
    for j in range(n_p):
        for k in range(n_p):
            acc = 0.0
            for i in range(ne):
                acc += W[i, j] * W[i, k]
            z_dot[o_q + j * n_p + k] = kappa * acc
    if spd_solve(Q, u, sol, scratch) != 0:
        return SINGULAR
    for j in range(n_p):
        z_dot[j] = sol[j]
    return 0


@jit(inline="always")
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

    Notes
    -----
    Without the robust options (defaults) this is exactly Eq. 3.34.
    """

    def __init__(self, model: Model, kinematic, *, K1=defaults.K1, Gamma=defaults.GAMMA,
                 parameter_set: str = defaults.PARAMETER_SET, p_hat0=None, adapt: bool = True, sigma: float = defaults.SIGMA,
                 e_modification: bool = defaults.E_MODIFICATION, dead_zone: float = defaults.DEAD_ZONE, bounds=None,
                 adaptation: str = defaults.ADAPTATION, composite_gain: float = defaults.COMPOSITE_GAIN,
                 filter_bandwidth: float = defaults.FILTER_BANDWIDTH, torque_limits=None,
                 windup_band: float = defaults.WINDUP_BAND, adaptation_horizon: float = 0.0) -> None:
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
        self.torque_limits = None
        if torque_limits is not None:
            lim = np.asarray(torque_limits, dtype=float)
            if lim.ndim > 1 or lim.size not in (1, model.n_eta) or np.any(np.isnan(lim)) or np.any(lim <= 0):
                raise ValueError(f"controller.torque_limits: expected a positive number or {model.n_eta} positive "
                                 f"numbers, got {np.ravel(lim).tolist()}")
            self.torque_limits = np.broadcast_to(lim, (model.n_eta,)).astype(float)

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
                **({"torque_limits": self.torque_limits.tolist(), "windup_band": self.windup_band}
                   if self.torque_limits is not None else {}),
                **({"adaptation_horizon": self.adaptation_horizon} if self.adaptation_horizon > 0 else {}),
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
                "tmax": np.full(self.model.n_eta, np.inf) if self.torque_limits is None else self.torque_limits,
                "wband": np.array([0.0 if self.torque_limits is None else self.windup_band]),
                "K1i": self._K1_inv, "nh": np.array([self.adaptation_horizon]),
                **({"kappa": np.array([self.composite_gain]), "lam": np.array([self.filter_bandwidth])}
                   if self.adaptation == "composite" else {})}

    def __call__(self, t: float, q: np.ndarray, eta: np.ndarray, z: np.ndarray, ref: RefSample) -> ControlOutput:
        eta_c, eta_c_dot = self.kinematic.command(q, eta, ref, t)
        Y = np.ascontiguousarray(self.model.regressor(q, eta, eta_c, eta_c_dot, self.parameter_set), dtype=float)
        e = np.ascontiguousarray(eta - eta_c, dtype=float)
        z = np.ascontiguousarray(z, dtype=float)
        tau_bar = np.zeros(e.size)
        adaptive_torque(Y, z, self.K1, e, tau_bar)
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
                z_dot *= normalised_share(Y, self._Gamma_inv, self._diagonal, self._K1_inv, self.adaptation_horizon,
                                          np.zeros(z.size))
        if self.adapt and self.torque_limits is not None:
            n = e.size
            f = saturation_share(np.ascontiguousarray(self.model.reduced_input_map(q), dtype=float), tau_bar,
                                 self.torque_limits, self.windup_band, np.zeros(n * n + 2 * n))
            z_dot[:self._p0.size] *= f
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
