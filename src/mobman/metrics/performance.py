"""Scalar performance metrics of a closed-loop run (tracking errors, torques, cost).

All quantities are computed from a :class:`~mobman.sim.result.SimResult` and returned as
a JSON-ready dict (plain Python floats, ints, strings, lists and ``None``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from mobman._io import atomic_write_text
from mobman.metrics.errors import error_norm
from mobman.sim.result import SimResult

__all__ = ["compute_metrics", "slip_metrics", "write_metrics", "settling_time", "error_norm", "error_summary",
           "MAX_AFTER_TIMES"]

#: Times T [s] for which ``max_after[T]`` = max of the error over t >= T is reported.
MAX_AFTER_TIMES: tuple[float, ...] = (1.0, 2.0, 5.0, 10.0, 20.0, 40.0)

# Relative slack when comparing grid times with T, so that a grid point that is T up to
# rounding (e.g. 1.9999999999999998) still counts as t >= T.
_T_SLACK = 1e-9


def _float_or_none(x: Any) -> float | None:
    """``float(x)``, or ``None`` if ``x`` is not finite."""
    x = float(x)
    return x if math.isfinite(x) else None


def _key(T: float) -> str:
    """JSON key of a time: ``"2"`` for 2.0, ``"2.5"`` for 2.5."""
    return str(int(T)) if float(T).is_integer() else repr(float(T))


def _trapezoid(y: np.ndarray, x: np.ndarray) -> float:
    """Trapezoidal integral (independent of the NumPy 1/2 ``trapz``/``trapezoid`` rename)."""
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x)))


def error_summary(t: np.ndarray, err: np.ndarray | None,
                  times: tuple[float, ...] = MAX_AFTER_TIMES) -> dict[str, Any] | None:
    """Final, RMS and late-time maximum of an error signal.

    Parameters
    ----------
    t : (N,) array_like
        Sample times.
    err : (N,) array_like or None
        Non-negative error, NaN where undefined (such samples are ignored).
    times : tuple of float
        The T of ``max_after``; a T is reported only if T <= t[-1].

    Returns
    -------
    dict or None
        ``{"final", "rms", "max_after": {str(T): max over t >= T}}``; ``None`` if ``err``
        is ``None`` or nowhere finite. ``final`` is the error at the last sample where it
        is defined; ``rms = sqrt(int err^2 dt / duration)`` (trapezoidal rule over the
        defined samples; the value itself for a single sample).
    """
    if err is None:
        return None
    t = np.asarray(t, dtype=float)
    err = np.asarray(err, dtype=float)
    ok = np.isfinite(err) & np.isfinite(t)
    if not ok.any():
        return None
    tt, ee = t[ok], err[ok]
    if tt.size >= 2 and tt[-1] > tt[0]:
        rms = math.sqrt(_trapezoid(ee ** 2, tt) / (tt[-1] - tt[0]))
    else:
        rms = float(np.sqrt(np.mean(ee ** 2)))
    t_final = float(t[np.isfinite(t)][-1])
    max_after: dict[str, float | None] = {}
    for T in times:
        if T > t_final * (1.0 + _T_SLACK) + _T_SLACK:
            continue
        sel = tt >= T - _T_SLACK * max(1.0, abs(T))
        max_after[_key(T)] = _float_or_none(ee[sel].max()) if sel.any() else None
    return {"final": _float_or_none(ee[-1]), "rms": _float_or_none(rms), "max_after": max_after}


def settling_time(t: np.ndarray, err: np.ndarray, tol: float) -> float | None:
    """First time after which ``err`` stays below ``tol``.

    Parameters
    ----------
    t : (N,) array_like
        Sample times (increasing).
    err : (N,) array_like
        Error signal; NaN counts as not below ``tol``.
    tol : float
        Threshold (strict: ``err < tol``).

    Returns
    -------
    float or None
        ``t[k]`` for the smallest k with ``err[j] < tol`` for all j >= k; ``None`` if the
        last sample is not below ``tol`` (or there are no samples).
    """
    t = np.asarray(t, dtype=float)
    err = np.asarray(err, dtype=float)
    if t.shape != err.shape or t.ndim != 1:
        raise ValueError(f"t and err: expected equal 1-D shapes, got {t.shape} and {err.shape}")
    below = err < tol  # False for NaN
    if below.size == 0 or not below[-1]:
        return None
    bad = np.flatnonzero(~below)
    k = 0 if bad.size == 0 else int(bad[-1]) + 1
    return float(t[k])


def _torque_metrics(tau: np.ndarray) -> dict[str, Any]:
    tau = np.asarray(tau, dtype=float)
    if tau.ndim == 1:
        tau = tau[:, None]
    if tau.size == 0:
        return {"peak": None, "peak_per_actuator": [None] * tau.shape[1], "total_variation": 0.0}
    absf = np.where(np.isfinite(tau), np.abs(tau), np.nan)
    per = [(_float_or_none(np.nanmax(col)) if np.isfinite(col).any() else None) for col in absf.T]
    finite_peaks = [p for p in per if p is not None]
    tv = float(np.nansum(np.abs(np.diff(tau, axis=0)))) if tau.shape[0] >= 2 else 0.0
    return {"peak": max(finite_peaks) if finite_peaks else None,
            "peak_per_actuator": per,
            "total_variation": _float_or_none(tv)}


def _is_model_based(result: SimResult) -> bool:
    """True for a run of the model-based (joint-space) controller: zeta used, no eta_c."""
    return np.asarray(result.zeta).shape[1] > 0 and not np.any(np.asarray(result.eta_c))


def compute_metrics(result: SimResult) -> dict[str, Any]:
    """Performance metrics of one run.

    Parameters
    ----------
    result : SimResult
        The run.

    Returns
    -------
    dict
        JSON-ready dict with keys

        - ``"ee_error"``: summary (see :func:`error_summary`) of ``|ee - ee_d|`` [m] over
          the components that have a reference; ``None`` if none has.
        - ``"base_velocity_error"``: same for ``|base_vel - base_vel_d|`` [m/s].
        - ``"eta_error"``: same for ``|eta - eta_c|``; ``None`` for a model-based run
          (``eta_c`` all zero and ``zeta`` of width > 0).
        - ``"zeta_error"``: same for ``|zeta - zeta_d|``; ``None`` if ``zeta`` has width 0.
        - ``"torque"``: ``{"peak": max |tau|, "peak_per_actuator": [...],
          "total_variation": sum_k sum_j |tau[k+1, j] - tau[k, j]|}`` [N m].
        - ``"wall_time"``, ``"nfev"``, ``"status"``, ``"message"``, ``"t_final"`` (last
          time reached), ``"n_samples"``.
        - ``"slip"`` (a plant that records wheel slip, :mod:`mobman.plants.mujoco`; absent
          otherwise): see :func:`slip_metrics`.
        - ``"verdict"``: ``{"result", "ee_tol", "after", "reasons", "checked"}``, the run's
          verdict with the scenario's [verdict] settings (:func:`mobman.metrics.verdict.verdict_of`).
        - ``"control"``: ``{"step_mean_s", "step_p95_s", "step_first_s", "steps"}``, the controller's wall time
          per control step (a sampled run; absent in continuous time, where the controller is
          called inside the integrator's stages), and ``"interface"``: the command interface.

        Non-finite numbers are reported as ``None``.
    """
    t = np.asarray(result.t, dtype=float)
    model_based = _is_model_based(result)
    zeta = np.asarray(result.zeta, dtype=float)
    zeta_width = zeta.shape[1] if zeta.ndim == 2 else 0
    metrics: dict[str, Any] = {
        "ee_error": error_summary(t, error_norm(result.ee, result.ee_d)),
        "base_velocity_error": error_summary(t, error_norm(result.base_vel, result.base_vel_d)),
        "eta_error": None if model_based else error_summary(t, error_norm(result.eta, result.eta_c)),
        "zeta_error": error_summary(t, error_norm(zeta, result.zeta_d)) if zeta_width > 0 else None,
        "torque": _torque_metrics(result.tau),
        "wall_time": float(result.wall_time),
        "nfev": int(result.nfev),
        "status": str(result.status),
        "message": str(result.message),
        "t_final": _float_or_none(t[-1]) if t.size else None,
        "n_samples": int(t.size),
    }
    if "slip" in result.extras:
        metrics["slip"] = slip_metrics(result)
    meta = result.metadata if isinstance(result.metadata, dict) else {}
    if "control" in meta:
        metrics["control"] = dict(meta["control"])
    if "interface" in meta:
        metrics["interface"] = meta["interface"].get("command", "torque")
    from mobman.metrics.verdict import verdict_of

    metrics["verdict"] = verdict_of(result).to_dict()
    return metrics


def slip_metrics(result: SimResult) -> dict[str, Any]:
    """What the contact did in a run on a plant that records it (the MuJoCo plant).

    Parameters
    ----------
    result : SimResult
        With ``extras`` ``slip`` (N, 4), ``constraint`` (N,), ``wheel_load`` (N, 2) and
        ``roll_pitch`` (N, 2).

    Returns
    -------
    dict
        ``longitudinal_max``, ``lateral_max``, ``longitudinal_rms``, ``lateral_rms`` (m/s,
        over both wheels), ``constraint_max``, ``constraint_rms`` (|A(q) q_dot|, m/s),
        ``contact_loss_time`` (s: output samples after t = 0 with a wheel unloaded, times the
        output step; at t = 0 the robot is set on the ground, its contacts carry nothing yet),
        ``roll_pitch_max`` (rad), each also ``..._after_1s`` for the ones after the start-up
        transient.
    """
    t = np.asarray(result.t, dtype=float)
    ex = result.extras
    slip = np.asarray(ex["slip"], dtype=float).reshape(-1, 4)
    lon, lat = slip[:, [0, 2]], slip[:, [1, 3]]
    con = np.asarray(ex.get("constraint", np.zeros(t.size)), dtype=float)
    load = np.asarray(ex.get("wheel_load", np.ones((t.size, 2))), dtype=float).reshape(-1, 2)
    rp = np.asarray(ex.get("roll_pitch", np.zeros((t.size, 2))), dtype=float).reshape(-1, 2)
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0

    def part(mask: np.ndarray, tag: str) -> dict[str, Any]:
        if not mask.any():
            return {}
        return {f"longitudinal_max{tag}": _float_or_none(np.abs(lon[mask]).max()),
                f"lateral_max{tag}": _float_or_none(np.abs(lat[mask]).max()),
                f"longitudinal_rms{tag}": _float_or_none(np.sqrt(np.mean(lon[mask] ** 2))),
                f"lateral_rms{tag}": _float_or_none(np.sqrt(np.mean(lat[mask] ** 2))),
                f"constraint_max{tag}": _float_or_none(con[mask].max()),
                f"constraint_rms{tag}": _float_or_none(np.sqrt(np.mean(con[mask] ** 2))),
                f"contact_loss_time{tag}": float(np.count_nonzero((load[mask & (t > 0)] <= 0).any(axis=1))
                                                 * dt),
                f"roll_pitch_max{tag}": _float_or_none(np.abs(rp[mask]).max())}

    n = min(t.size, slip.shape[0])
    t = t[:n]
    lon, lat, con, load, rp = lon[:n], lat[:n], con[:n], load[:n], rp[:n]
    return {**part(np.ones(n, dtype=bool), ""), **part(t >= 1.0, "_after_1s")}


def write_metrics(result: SimResult, path: str | Path) -> dict[str, Any]:
    """Compute the metrics of ``result`` and write them as JSON to ``path`` atomically.

    Parameters
    ----------
    result : SimResult
        The run.
    path : str or Path
        Output file (parent folders are created).

    Returns
    -------
    dict
        The metrics written (see :func:`compute_metrics`).
    """
    metrics = compute_metrics(result)
    atomic_write_text(Path(path), json.dumps(metrics, indent=2, allow_nan=False) + "\n")
    return metrics
