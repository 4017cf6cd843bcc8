"""Least-squares identification of the minimal parameters with the filtered regressor.

Method (docs/theory.md, section 10, "Identification"). The reduced dynamics
Mbar(q) eta_dot + Cbar(q, eta) eta + Gbar(q) = tau_bar = H^T B tau are rewritten with the
generalized momentum m = Mbar(q) eta, whose time derivative is m_dot = Mbar eta_dot + Mbar_dot eta:

    m_dot - Mbar_dot eta + Cbar eta + Gbar = tau_bar .

Every term is linear in the parameters: m = Y_m(q, eta) p and
-Mbar_dot eta + Cbar eta + Gbar = Y_r(q, eta) p, with Y_m and Y_r built from
:meth:`Model.regressor` (Y_r's Mbar_dot is the directional derivative of the smooth
function Y_m(., eta) along q_dot = H eta, by a central difference in q, not in time).
The same zero-phase low-pass filter L (Butterworth, ``scipy.signal.sosfiltfilt``) is applied
to the torque and to every regressor column; the momentum columns go through the band-limited
differentiator L D (D an 8th-order central difference, never used unfiltered; away from the
ends L D = D L, the derivative of the filtered momentum), so the accelerations eta_dot are
never formed and the noise reaches the estimate only through the filter's band. D acts before
L so that the equation holds sample by sample before filtering and stays exact up to the ends:

    (L[D Y_m] + L[Y_r]) p = L[tau_bar],

stacked over the samples (edges trimmed, decimated to about one sample per filter
correlation time so that the rows' errors are nearly independent), is solved by two-step
weighted least squares: ordinary least squares, then each equation's rows scaled by the
inverse of its residual standard deviation. The standard errors come from the weighted
covariance s^2 (A^T A)^-1.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mobman.identify.data import IdentificationData, load_data

__all__ = [
    "METHODS",
    "IdentificationData",
    "IdentificationResult",
    "identify",
    "load_data",
    "true_minimal",
    "validate",
]

#: Least-squares variants of :func:`identify`.
METHODS = ("wls", "ols")

# 8th-order central difference for the first derivative (offsets -4..4).
_D8 = np.array([1 / 280, -4 / 105, 1 / 5, -4 / 5, 0.0, 4 / 5, -1 / 5, 4 / 105, -1 / 280])


@dataclass(frozen=True)
class IdentificationResult:
    """The outcome of :func:`identify`.

    Attributes
    ----------
    parameter_set : str
        "minimal".
    names : tuple of str
        The minimal parameters (combinations of standard ones, ``Model.parameter_set("minimal")``).
    estimate, std_error : (n,) ndarray
        Weighted least-squares estimate and its standard errors.
    condition_number : float
        2-norm condition number of the weighted, column-scaled stacked regressor.
    standard_estimate : (n_p,) ndarray or None
        A physically consistent standard parameter vector (``Model.parameter_vector()``
        order) whose minimal image fits the data, or None if not requested.
    standard_names : tuple of str
        ``Model.param_names``.
    residual_rms : (n_eta,) ndarray
        RMS of the filtered torque residual of each reduced equation.
    torque_rms : (n_eta,) ndarray
        RMS of each filtered reduced torque (the scale for ``residual_rms``).
    info : dict
        Method, filter, sample counts, weights and the consistent fit's status.
    """

    parameter_set: str
    names: tuple[str, ...]
    estimate: np.ndarray
    std_error: np.ndarray
    condition_number: float
    standard_estimate: np.ndarray | None
    standard_names: tuple[str, ...]
    residual_rms: np.ndarray
    torque_rms: np.ndarray
    info: dict = field(default_factory=dict)

    def to_dict(self, true: np.ndarray | None = None) -> dict[str, Any]:
        """Plain JSON-ready dict; with ``true`` (minimal parameters) also ``true`` and relative errors."""
        d: dict[str, Any] = {
            "parameter_set": self.parameter_set, "names": list(self.names),
            "estimate": self.estimate.tolist(), "std_error": self.std_error.tolist(),
            "condition_number": float(self.condition_number),
            "standard_names": list(self.standard_names),
            "standard_estimate": None if self.standard_estimate is None else self.standard_estimate.tolist(),
            "residual_rms": self.residual_rms.tolist(), "torque_rms": self.torque_rms.tolist(),
            "info": self.info,
        }
        if true is not None:
            true = np.asarray(true, dtype=float)
            d["true"] = true.tolist()
            d["error_relative_to_norm"] = (np.abs(self.estimate - true) / np.linalg.norm(true)).tolist()
        return d

    def to_json(self, true: np.ndarray | None = None) -> str:
        """:meth:`to_dict` as indented JSON text."""
        return json.dumps(self.to_dict(true), indent=2)


def _model(model_or_robot: Any, velocities: str | None):
    from mobman.model.model import Model
    from mobman.robots.spec import RobotSpec

    if isinstance(model_or_robot, Model):
        if velocities is not None and velocities != model_or_robot.velocities:
            raise ValueError(f"velocities: expected the data's {velocities!r}, got a model with "
                             f"{model_or_robot.velocities!r}")
        return model_or_robot
    if isinstance(model_or_robot, RobotSpec):
        return Model(model_or_robot, velocities=velocities or "wheels")
    raise TypeError(f"model_or_robot: expected a Model or a RobotSpec, got {type(model_or_robot).__name__}")


def _samples(model, data: IdentificationData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per sample: momentum regressor Y_m, rest regressor Y_r (standard columns), tau_bar.

    :meth:`Model.momentum_regressor`: Y_m p = Mbar eta, Y_r p = Gbar - Cbar^T eta
    (= Cbar eta + Gbar - Mbar_dot eta), both derived.
    """
    n = data.t.size
    ne, npar = model.n_eta, model.n_p
    ym = np.empty((n, ne, npar))
    yr = np.empty((n, ne, npar))
    tb = np.empty((n, ne))
    for k in range(n):
        q, e = data.q[k], data.eta[k]
        tb[k] = model.reduced_input_map(q) @ data.tau[k]
        ym[k], yr[k] = model.momentum_regressor(q, e)
    return ym, yr, tb


def _derivative(x: np.ndarray, dt: float) -> np.ndarray:
    """8th-order central difference along axis 0 (the 4 samples at each end are NaN)."""
    out = np.full_like(x, np.nan)
    n = x.shape[0]
    acc = np.zeros_like(x[4:n - 4])
    for j, c in enumerate(_D8):
        if c:
            acc += c * x[j:n - 8 + j]
    out[4:n - 4] = acc / dt
    return out


def _filtered_equations(model, data: IdentificationData, fc: float, order: int, n_trim: int,
                        k_dec: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The filtered equations (L[D Y_m] + L[Y_r]) theta = L[tau_bar] at the kept samples.

    Returns
    -------
    a : (m, n_eta, n_min) ndarray
    b : (m, n_eta) ndarray
    keep : (m,) ndarray
        The kept samples' indices.
    """
    import scipy.signal

    pset = model.parameter_set("minimal")
    dt = float(np.mean(np.diff(data.t)))
    ym, yr, tb = _samples(model, data)
    sos = scipy.signal.butter(order, fc, fs=1.0 / dt, output="sos")
    n, ne = tb.shape
    inner = slice(4, n - 4)   # where the 8th-order difference exists
    dym = _derivative((ym @ pset.Pi).reshape(n, -1), dt)[inner]

    def filt(x: np.ndarray) -> np.ndarray:
        return scipy.signal.sosfiltfilt(sos, x, axis=0)

    yf = np.full((n, ne * pset.size), np.nan)
    yf[inner] = filt(dym + (yr @ pset.Pi).reshape(n, -1)[inner])
    yf = yf.reshape(n, ne, pset.size)
    tb_f = np.full_like(tb, np.nan)
    tb_f[inner] = filt(tb[inner])
    keep = np.arange(n_trim, n - n_trim, k_dec)
    return yf[keep], tb_f[keep], keep


def _filter_settings(data: IdentificationData, cutoff: float | None, order: int, trim: float | None,
                     decimate: int | None) -> tuple[float, float, int, int]:
    """(dt, cut-off, trimmed samples, decimation) after checking them."""
    dt = float(np.mean(np.diff(data.t)))
    fs = 1.0 / dt
    fc = float(cutoff) if cutoff is not None else min(5.0, 0.1 * fs)
    if not 0 < fc < 0.5 * fs:
        raise ValueError(f"cutoff: expected a frequency in (0, {0.5 * fs:g}) Hz, got {cutoff}")
    if not (isinstance(order, int) and 1 <= order <= 8):
        raise ValueError(f"order: expected an integer in 1..8, got {order!r}")
    n_trim = math.ceil((1.0 / fc if trim is None else float(trim)) * fs) + 4
    k_dec = int(decimate) if decimate is not None else max(1, round(fs / (2 * fc)))
    if k_dec < 1:
        raise ValueError(f"decimate: expected a positive integer, got {decimate!r}")
    return dt, fc, n_trim, k_dec


def _as_data(data: Any) -> IdentificationData:
    from mobman.sim.result import SimResult

    if isinstance(data, (str, Path)):
        return load_data(data)
    if isinstance(data, SimResult):
        return IdentificationData(data.t, data.q, data.eta, data.tau, velocities=data.metadata.get("velocities"),
                                  robot=data.metadata.get("robot"), source="SimResult")
    if not isinstance(data, IdentificationData):
        raise TypeError(f"data: expected IdentificationData, SimResult or a path, got {type(data).__name__}")
    return data


def identify(model_or_robot: Any, data: Any, *, method: str = "wls", cutoff: float | None = None,
             order: int = 4, trim: float | None = None, decimate: int | None = None,
             standard: bool = True, regularization: float = 1e-5) -> IdentificationResult:
    """Identify the minimal parameters from motion and torque data (filtered regressor, WLS).

    The filtered-regressor form is used rather than the energy/power form: it keeps one
    equation per joint and sample (the energy form has one scalar per sample, which loses
    the per-joint information and conditions worse), the noise enters each equation through
    one low-pass filter whose band is chosen once, and the accelerations are never formed:
    the momentum regressor goes through the band-limited differentiator (the filter times a
    central difference). See the module docstring and docs/theory.md, section 10.

    Parameters
    ----------
    model_or_robot : Model or RobotSpec
        Supplies the geometry (and, for ``standard``, the nominal inertial values the
        consistent fit is anchored to in the directions the data do not determine).
    data : IdentificationData, SimResult, str or Path
        Samples, a simulated result, or a path (see :func:`load_data`).
    method : {"wls", "ols"}
        Two-step weighted least squares (rows scaled by 1 / residual std of their equation
        from a first ordinary pass), or ordinary least squares only.
    cutoff : float, optional
        Low-pass cut-off in Hz (default min(5 Hz, 0.1 x sampling rate)).
    order : int
        Butterworth order (applied forward and backward: zero phase, twice the order).
    trim : float, optional
        Seconds dropped at each end (edge transients of the filtered noise; default 1 / cutoff).
    decimate : int, optional
        Keep every k-th filtered sample (default round(fs / (2 cutoff)), about one per
        correlation time of the filtered noise, so the covariance is not overconfident).
    standard : bool
        Also fit a physically consistent standard parameter vector (:func:`physical_parameters`).
    regularization : float
        Relative weight of the pull toward the nominal values in that fit.

    Returns
    -------
    IdentificationResult

    Raises
    ------
    ValueError
        On data that do not fit the model, too few samples or an unknown method.
    """
    if method not in METHODS:
        raise ValueError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    data = _as_data(data)
    model = _model(model_or_robot, data.velocities)
    if data.q.shape[1] != model.nq:
        raise ValueError(f"data: expected q of width {model.nq} for robot {model.robot.name!r}, "
                         f"got {data.q.shape[1]}")
    dt, fc, n_trim, k_dec = _filter_settings(data, cutoff, order, trim, decimate)
    fs = 1.0 / dt
    n = data.t.size
    pset = model.parameter_set("minimal")
    a, b, _ = _filtered_equations(model, data, fc, order, n_trim, k_dec)
    if a.shape[0] * model.n_eta < 3 * pset.size:
        raise ValueError(f"data: expected a longer record; {a.shape[0]} usable samples after trimming "
                         f"{n_trim * dt:.3g} s at each end, need {math.ceil(3 * pset.size / model.n_eta)}")
    tscale = np.sqrt(np.mean(b ** 2, axis=0))

    def solve(w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        aw = (a * w[None, :, None]).reshape(-1, pset.size)
        bw = (b * w[None, :]).reshape(-1)
        x = np.linalg.lstsq(aw, bw, rcond=None)[0]
        return x, aw, bw

    w = 1.0 / np.where(tscale > 0, tscale, 1.0)            # first pass: equations on a common scale
    x, aw, bw = solve(w)
    if method == "wls":
        res = b - np.einsum("mij,j->mi", a, x)
        sig = np.sqrt(np.mean(res ** 2, axis=0))
        floor = 1e-12 * max(float(tscale.max()), 1e-300)
        w = 1.0 / np.maximum(sig, floor)
        x, aw, bw = solve(w)
    r = bw - aw @ x
    dof = max(aw.shape[0] - pset.size, 1)
    s2 = float(r @ r) / dof
    _, rr = np.linalg.qr(aw)
    rinv = np.linalg.solve(rr, np.eye(pset.size))
    cov = s2 * (rinv @ rinv.T)
    se = np.sqrt(np.diag(cov))
    cs = np.linalg.norm(aw, axis=0)
    cond = float(np.linalg.cond(aw / np.where(cs > 0, cs, 1.0)))
    res_rms = np.sqrt(np.mean((b - np.einsum("mij,j->mi", a, x)) ** 2, axis=0))
    info: dict[str, Any] = {
        "method": f"filtered regressor, {'two-step weighted' if method == 'wls' else 'ordinary'} least squares",
        "filter": {"kind": "butterworth, zero phase (sosfiltfilt)", "order": order, "cutoff_hz": fc},
        "sampling_hz": fs, "samples": int(n), "rows_used": int(aw.shape[0]), "decimate": k_dec,
        "trim_s": n_trim * dt, "equation_weights": w.tolist(), "velocities": model.velocities,
        "robot": model.robot.name, "source": data.source,
    }
    std_est = None
    if standard:
        from mobman.identify.physical import physical_parameters

        std_est, fit = physical_parameters(model, x, rr, regularization=regularization)
        info["standard_fit"] = fit
    return IdentificationResult("minimal", tuple(pset.names), x, se, cond, std_est, tuple(model.param_names),
                                res_rms, tscale, info)


def validate(model_or_robot: Any, data: Any, estimate: Any, *, cutoff: float | None = None, order: int = 4,
             trim: float | None = None) -> dict[str, Any]:
    """The torque predicted by identified minimal parameters on other data, against the measured one.

    Both go through the filter of :func:`identify` (the prediction needs no acceleration):
    predicted L[tau_bar] = (L[D Y_m] + L[Y_r]) theta_hat, measured L[tau_bar], at every
    sample after the edge trim.

    Parameters
    ----------
    model_or_robot : Model or RobotSpec
        The geometry (as for :func:`identify`).
    data : IdentificationData, SimResult, str or Path
        A validation run (another reference than the identification's).
    estimate : (n_min,) array_like
        Identified minimal parameters (:attr:`IdentificationResult.estimate`).
    cutoff, order, trim
        As for :func:`identify` (use the same values).

    Returns
    -------
    dict
        ``t`` (m,), ``measured`` and ``predicted`` (m, n_eta) filtered reduced torques,
        ``rms_error`` and ``rms_torque`` per equation (n_eta,), and ``relative_rms_error``:
        the RMS error over all equations divided by the RMS torque over all equations.

    Raises
    ------
    ValueError
        On data that do not fit the model, or an estimate of the wrong size.
    """
    data = _as_data(data)
    model = _model(model_or_robot, data.velocities)
    pset = model.parameter_set("minimal")
    est = np.asarray(estimate, dtype=float)
    if est.shape != (pset.size,) or not np.all(np.isfinite(est)):
        raise ValueError(f"estimate: expected {pset.size} finite numbers (the minimal set), got shape {est.shape}")
    if data.q.shape[1] != model.nq:
        raise ValueError(f"data: expected q of width {model.nq} for robot {model.robot.name!r}, "
                         f"got {data.q.shape[1]}")
    _, fc, n_trim, _ = _filter_settings(data, cutoff, order, trim, 1)
    a, b, keep = _filtered_equations(model, data, fc, order, n_trim, 1)
    if keep.size < 2:
        raise ValueError("data: expected a longer validation record (nothing left after the edge trim)")
    pred = np.einsum("mij,j->mi", a, est)
    err = pred - b
    return {"t": data.t[keep], "measured": b, "predicted": pred,
            "rms_error": np.sqrt(np.mean(err ** 2, axis=0)), "rms_torque": np.sqrt(np.mean(b ** 2, axis=0)),
            "relative_rms_error": float(np.sqrt(np.mean(err ** 2)) / max(np.sqrt(np.mean(b ** 2)), 1e-300)),
            "cutoff_hz": fc}


def true_minimal(model: Any, robot: Mapping | Any) -> np.ndarray | None:
    """The minimal parameters of ``robot`` in ``model``'s minimal set, or None if the geometry differs.

    Parameters
    ----------
    model : Model
        The identification model (geometry and minimal set).
    robot : RobotSpec or dict
        The robot that produced the data (e.g. a run's metadata ``robot``).

    Returns
    -------
    (n_min,) ndarray or None
        T pi_true in ``model``'s minimal set; None if the robot's geometry (or velocity
        form) is not the model's, so that its minimal parameters would not be comparable.

    Raises
    ------
    ValueError
        If ``robot`` is a dict that is not a valid robot description.
    """
    from mobman.model.derive import parameter_values
    from mobman.model.model import _geometry_key
    from mobman.robots.spec import RobotSpec

    spec = robot if isinstance(robot, RobotSpec) else RobotSpec.from_dict(robot)
    if spec.nq != model.nq or _geometry_key(spec, model.velocities) != model.key:
        return None
    return model.parameter_set("minimal").from_standard(parameter_values(spec))
