"""What the thesis claims for each seed case, and the same quantity measured on a run.

The claims are those of ``docs/reproduction.md`` (figures and tables of the thesis). Each
:class:`Claim` knows how to measure its quantity on a :class:`~mobman.sim.result.SimResult`
and its metrics, so the report can show the claim beside the value this run produced;
where the run is too short for the quantity (for example a shortened test run), the
measured value says so instead of inventing one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from mobman.metrics import settling_time
from mobman.sim.result import SimResult

__all__ = ["Claim", "CLAIMS", "claims_for", "measure_claims"]

Measure = Callable[[SimResult, dict], str]


@dataclass(frozen=True)
class Claim:
    """One claim of the thesis about a case.

    Attributes
    ----------
    quantity : str
        What is compared.
    thesis : str
        The thesis's claim, with its source.
    measure : callable
        ``measure(result, metrics) -> str``: the value on this run, with units.
    """

    quantity: str
    thesis: str
    measure: Measure


def _fmt(x: float | None, unit: str = "m") -> str:
    if x is None or not np.isfinite(x):
        return "n/a"
    return f"{x:.3g} {unit}".strip()


def _vec(v: np.ndarray) -> str:
    return "[" + ", ".join(f"{x:.3f}" if np.isfinite(x) else "-" for x in v) + "]"


def _short(result: SimResult, T: float) -> str | None:
    t_end = float(result.t[-1]) if len(result.t) else 0.0
    return None if t_end >= T - 1e-9 else f"n/a (run ends at {t_end:.3g} s, before {T:g} s)"


def _max_after(T: float, key: str = "ee_error", unit: str = "m") -> Measure:
    def f(result: SimResult, metrics: dict) -> str:
        short = _short(result, T)
        if short:
            return short
        summary = metrics.get(key) or {}
        return _fmt((summary.get("max_after") or {}).get(f"{T:g}"), unit)
    return f


def _final(key: str = "ee_error", unit: str = "m") -> Measure:
    def f(result: SimResult, metrics: dict) -> str:
        summary = metrics.get(key) or {}
        return f"{_fmt(summary.get('final'), unit)} at t = {float(result.t[-1]):.3g} s"
    return f


def _final_positions(result: SimResult, metrics: dict) -> str:
    return (f"actual {_vec(result.ee[-1])}, desired {_vec(result.ee_d[-1])} "
            f"at t = {float(result.t[-1]):.3g} s")


def _settle(axis: int, tol: float) -> Measure:
    def f(result: SimResult, metrics: dict) -> str:
        err = np.abs(np.asarray(result.ee[:, axis] - result.ee_d[:, axis], dtype=float))
        ts = settling_time(np.asarray(result.t, float), np.where(np.isfinite(err), err, np.inf), tol)
        if ts is None:
            return f"not within {tol:g} m by t = {float(result.t[-1]):.3g} s (|e| = {err[-1]:.3g} m at the end)"
        return f"{ts:.3g} s (|e| < {tol:g} m from then on)"
    return f


def _relative_error_at(axis: int, T: float) -> Measure:
    def f(result: SimResult, metrics: dict) -> str:
        short = _short(result, T)
        if short:
            return short
        k = int(np.argmin(np.abs(np.asarray(result.t) - T)))
        d = float(result.ee_d[k, axis])
        e = abs(float(result.ee[k, axis]) - d)
        rel = f" ({100 * e / abs(d):.3g} % of the desired {d:.3g} m)" if abs(d) > 1e-9 else ""
        return f"{e:.3g} m{rel}"
    return f


def _torque_late(result: SimResult, metrics: dict) -> str:
    tau = np.asarray(result.tau, dtype=float)
    t = np.asarray(result.t, dtype=float)
    if tau.size == 0:
        return "n/a (no torques)"
    peak = (metrics.get("torque") or {}).get("peak")
    window = min(5.0, 0.5 * float(t[-1] - t[0]))
    late = tau[t >= t[-1] - window]
    spread = float(np.max(late.max(axis=0) - late.min(axis=0)))
    return (f"peak {_fmt(peak, 'N m')}; over the last {window:.3g} s each torque varies by at most "
            f"{spread:.3g} N m; final |tau| max {float(np.max(np.abs(tau[-1]))):.3g} N m")


def _p_hat_settled(result: SimResult, metrics: dict) -> str:
    p = np.asarray(result.p_hat, dtype=float)
    if p.shape[1] == 0 or len(result.t) < 3:
        return "n/a (no estimates)"
    n = len(result.t)
    k0 = int(0.9 * (n - 1))
    span = float(result.t[-1] - result.t[k0])
    change = np.abs(p[-1] - p[k0])
    scale = np.maximum(np.abs(p[-1]), 1e-12)
    return (f"largest change over the last {span:.3g} s: {change.max():.3g} "
            f"({100 * float(np.max(change / scale)):.3g} % of its value)")


def _torque(result: SimResult, metrics: dict) -> str:
    tq = metrics.get("torque") or {}
    duration = max(float(result.t[-1] - result.t[0]), 1e-12) if len(result.t) > 1 else 1.0
    tv = tq.get("total_variation")
    tau = np.asarray(result.tau, dtype=float)
    flips = ""
    if tau.shape[0] > 2:
        d = np.diff(tau, axis=0)
        n = int(np.sum(np.sign(d[1:]) * np.sign(d[:-1]) < 0))
        flips = f", {n / duration / tau.shape[1]:.3g} slope reversals per actuator per s"
    per_s = f", total variation {tv / duration:.3g} N m/s" if tv is not None else ""
    return f"peak {_fmt(tq.get('peak'), 'N m')}{per_s}{flips}"


def _zeta(result: SimResult, metrics: dict) -> str:
    z = metrics.get("zeta_error") or {}
    after5 = (z.get("max_after") or {}).get("5")
    parts = [f"final {_fmt(z.get('final'), '')}"]
    if after5 is not None:
        parts.append(f"max after 5 s {_fmt(after5, '')}")
    parts.append(f"initial {float(np.linalg.norm(np.nan_to_num(result.zeta[0] - result.zeta_d[0]))):.3g}")
    return "zeta error norm: " + ", ".join(parts)


_CASE1 = [
    Claim("EE error max after 2 s", "converges \"quickly with zero error\", in \"around 2 seconds\" "
          "(Figs. 5.8-5.11)", _max_after(2.0)),
    Claim("EE error max after 5 s", "errors \"quickly converged to zero\" (Fig. 5.11)", _max_after(5.0)),
    Claim("final EE position", "actual [2.091, 2.022, 1] vs desired [2.092, 2.023, 1] after 10 s "
          "(section 5.2.1, Fig. 5.13)", _final_positions),
    Claim("EE error at the end", "about 1e-3 m (from the positions above)", _final()),
    Claim("base velocity error max after 2 s", "x velocity converges after 1.5 s; \"a small error\" remains "
          "(Figs. 5.14-5.15)", _max_after(2.0, "base_velocity_error", "m/s")),
    Claim("velocity error eta - eta_c max after 2 s", "\"the error is zero\" (Fig. 5.18)",
          _max_after(2.0, "eta_error", "rad/s")),
    Claim("torques", "\"quickly converge to constant values\" and stay bounded (Figs. 5.20-5.21)", _torque_late),
    Claim("parameter estimates", "not the true values; constant once the velocity error is zero (Fig. 5.19)",
          _p_hat_settled),
]

#: Seed case name -> its claims (docs/reproduction.md; figures and sections of the thesis).
CLAIMS: dict[str, list[Claim]] = {
    "case1": _CASE1,
    "case1-z1": _CASE1,
    "case2": [
        Claim("time for x to converge (|e_x| < 0.05 m from then on)", "20 s (Fig. 5.23)", _settle(0, 0.05)),
        Claim("time for y to converge (|e_y| < 0.05 m from then on)", "25 s (Fig. 5.24)", _settle(1, 0.05)),
        Claim("time for z to converge (|e_z| < 0.05 m from then on)", "about 40 s (Fig. 5.25)", _settle(2, 0.05)),
        Claim("error in y at 50 s", "5 % of the desired value (Fig. 5.26)", _relative_error_at(1, 50.0)),
        Claim("error in y at 70 s", "2 % of the desired value, then constant (Fig. 5.26)",
              _relative_error_at(1, 70.0)),
        Claim("EE error at the end", "x and z errors converge to zero, y to about 2 % (Fig. 5.26)", _final()),
        Claim("base velocity error max after 40 s", "converges in 25 s (Figs. 5.30-5.31)",
              _max_after(40.0, "base_velocity_error", "m/s")),
        Claim("parameter estimates", "converge to constants in less than 40 s (Fig. 5.35)", _p_hat_settled),
    ],
    "case3": [
        Claim("EE error max after 2 s", "slower than case 1, but converges \"smoothly and accurately with less "
              "error\" (Figs. 5.37-5.38)", _max_after(2.0)),
        Claim("EE error max after 5 s", "\"the errors converge to zero smoothly\" (Fig. 5.39)", _max_after(5.0)),
        Claim("EE error at the end (x, y)", "zero (Fig. 5.39)", _final()),
        Claim("base velocity error max after 5 s", "converges, smaller peaks than case 1 (Figs. 5.40-5.41)",
              _max_after(5.0, "base_velocity_error", "m/s")),
        Claim("velocity error eta - eta_c max after 2 s", "\"almost zero\" (Fig. 5.44)",
              _max_after(2.0, "eta_error", "rad/s")),
        Claim("torques", "large at first, then converge to 9.434 and stay bounded (Fig. 5.46)", _torque_late),
    ],
    "mbc": [
        Claim("tracking of zeta = [y, theta_b, theta_1, theta_2]",
              "\"achieves the desired responses\" \"with some tracking error\" (Figs. 4.5-4.6)", _zeta),
        Claim("smoothness of errors and torques", "errors \"fluctuating throughout\" (Fig. 4.7); torque bounded "
              "with \"a high fluctuation\" (Fig. 4.8)", _torque),
    ],
}


def claims_for(name: str | None) -> list[Claim]:
    """The claims of seed case ``name`` (empty for any other scenario)."""
    return list(CLAIMS.get(str(name), [])) if name else []


def measure_claims(result: SimResult, metrics: dict[str, Any]) -> list[tuple[str, str, str]]:
    """(quantity, thesis, measured) rows for the run's scenario (empty if not a seed case)."""
    rows = []
    for c in claims_for((result.metadata or {}).get("scenario")):
        try:
            measured = c.measure(result, metrics)
        except (ValueError, IndexError, KeyError, TypeError) as exc:  # a malformed or partial run
            measured = f"n/a ({type(exc).__name__})"
        rows.append((c.quantity, c.thesis, measured))
    return rows
