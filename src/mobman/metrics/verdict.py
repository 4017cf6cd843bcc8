"""The verdict of a closed-loop run: did it track, and did it stay inside the robot's limits?

:func:`verdict_of` is a pure function of a :class:`~mobman.sim.result.SimResult`'s arrays
and metadata, so a saved ``result.npz`` + ``metadata.json`` gives the same verdict again.
``metrics.json`` carries it as ``"verdict"`` (:func:`mobman.metrics.compute_metrics`).

The rule (docs/user-guide.md, "Verdicts"): a run is ``"tracking"`` only if all of

1. it completed: status ``"success"`` (it reached ``t_final``);
2. its tracking error, the maximum over the samples with t >= ``after``, is at most the
   tolerance: the end-effector error |p_EE - p_EE,d| <= ``ee_tol`` (m); a run without an
   end-effector reference is judged on |zeta - zeta_d| <= ``zeta_tol`` (m and rad);
3. no arm joint left its range (``RobotSpec`` position limits) by more than ``range_tol``
   at any time;
4. no actuator chattered at its limit at any time: fewer than ``chatter_rate`` sign
   switches of the torque at the limit (|tau| >= (1 - ``saturation_band``) limit) within
   any window of :data:`CHATTER_WINDOW` = 1 s; the limit is ``[actuators] saturation``
   (the run's effects), else the robot's effort limit, or the controller's own command limit
   where that is lower (``metadata["controller"]["command_limits"]``: the improved
   controller's traction limit on the wheels);
5. no actuator's rate (wheel spin rate, joint rate) exceeded its velocity limit, and no
   torque its effort limit, by more than the relative ``limit_tol``.

Otherwise the result is, first match wins: ``"diverged"`` (status diverged),
``"failed"`` (stopped by a budget, a singular matrix, ...), ``"lost"`` (rule 2 broken),
``"limits"`` (it tracks but breaks rule 3, 4 or 5), ``"inconclusive"`` (it completed
inside its limits but cannot be judged: its span is shorter than ``after``, or it has no
reference to track). ``reasons`` lists every rule broken, each a JSON-ready record with
its figures, whatever the result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

if TYPE_CHECKING:
    from mobman.sim.result import SimResult

__all__ = ["Verdict", "verdict_of", "verdict_settings", "describe_reason", "RESULTS", "DEFAULTS", "EE_TOL",
           "AFTER", "ZETA_TOL", "CHATTER_RATE", "CHATTER_WINDOW", "SATURATION_BAND", "RANGE_TOL", "LIMIT_TOL"]

#: The results, in the order of precedence after "tracking".
RESULTS = ("tracking", "diverged", "failed", "lost", "limits", "inconclusive")
#: End-effector tolerance [m].
EE_TOL = 0.01
#: Start of the judged window [s]; a run shorter than 2 * AFTER is judged after half its span.
AFTER = 5.0
#: Tolerance on |zeta - zeta_d| for a run without an end-effector reference [m, rad].
ZETA_TOL = 0.01
#: Sign switches at a limit within one CHATTER_WINDOW that make chattering [1/s].
CHATTER_RATE = 5.0
#: The window of the chattering count [s].
CHATTER_WINDOW = 1.0
#: A torque within this share of its limit is at the limit (at most 0.5).
SATURATION_BAND = 0.01
#: How far a joint may pass its range before it has left it [rad or m].
RANGE_TOL = 1e-3
#: Relative excess over a velocity or effort limit that is tolerated.
LIMIT_TOL = 0.02

#: The settings and their defaults (``after`` None: min(AFTER, span / 2)).
DEFAULTS: dict[str, float | None] = {"ee_tol": EE_TOL, "after": None, "zeta_tol": ZETA_TOL,
                                     "chatter_rate": CHATTER_RATE, "saturation_band": SATURATION_BAND,
                                     "range_tol": RANGE_TOL, "limit_tol": LIMIT_TOL}
_POSITIVE = ("ee_tol", "zeta_tol", "chatter_rate")
_SLACK = 1e-9   # grid times equal to `after` up to rounding count as t >= after


@dataclass(frozen=True)
class Verdict:
    """What a run earned (see the module's docstring for the rule).

    Attributes
    ----------
    result : str
        One of :data:`RESULTS`.
    ee_tol : float
        The end-effector tolerance applied [m].
    after : float
        Start of the judged window [s].
    reasons : tuple of dict
        Every rule broken, each with ``"kind"`` (diverged, failed, lost, chattering,
        joint_range, velocity, effort, short, no_reference) and its figures.
    checked : dict of str to bool
        Which limit checks had limits to check (joint_range, chattering, velocity, effort).
    """

    result: str
    ee_tol: float
    after: float
    reasons: tuple[dict, ...] = ()
    checked: dict[str, bool] = field(default_factory=dict)

    @property
    def tracking(self) -> bool:
        """True if the run passed as tracking."""
        return self.result == "tracking"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready ``{"result", "ee_tol", "after", "reasons", "checked"}``."""
        return {"result": self.result, "ee_tol": self.ee_tol, "after": self.after,
                "reasons": [dict(r) for r in self.reasons], "checked": dict(self.checked)}

    def summary(self) -> str:
        """One line: the result and, if any, its reasons in words."""
        if not self.reasons:
            return self.result
        return f"{self.result}: " + "; ".join(describe_reason(r) for r in self.reasons)


def describe_reason(reason: Mapping[str, Any]) -> str:
    """A reason record in a few words (``"EE error 1.52 m > 0.01 m after 5 s"``).

    Parameters
    ----------
    reason : mapping
        A record of :attr:`Verdict.reasons`.

    Returns
    -------
    str
    """
    r, kind = reason, reason.get("kind")
    if kind in ("diverged", "failed"):
        return f"{kind} at t = {_g(r.get('t'))} s ({r.get('message', '')})"
    if kind == "lost":
        unit = " m" if r.get("error", "EE") == "EE" else ""
        return (f"{r.get('error', 'EE')} error {_g(r.get('max_after'))}{unit} > {_g(r.get('tol'))}{unit} after "
                f"{_g(r.get('after'))} s")
    if kind == "chattering":
        return (f"{r.get('name')} chatters at {_g(r.get('limit'))}: {r.get('switches_per_window')} sign switches "
                f"in {_g(r.get('window'))} s from t = {_g(r.get('t_first'))} s, {_g(100 * r.get('share_at_limit', 0))} % "
                "of the time at the limit")
    if kind == "joint_range":
        return (f"{r.get('name')} leaves [{_g(r.get('lower'))}, {_g(r.get('upper'))}] by {_g(r.get('by'))} "
                f"(first at t = {_g(r.get('t_first'))} s)")
    if kind in ("velocity", "effort"):
        return (f"{r.get('name')} {kind} {_g(r.get('max'))} over its limit {_g(r.get('limit'))} "
                f"(first at t = {_g(r.get('t_first'))} s)")
    if kind == "short":
        return f"span {_g(r.get('t_final'))} s shorter than after = {_g(r.get('after'))} s"
    if kind == "no_reference":
        return "no end-effector or zeta reference to judge"
    return str(kind)


def _g(x: Any) -> str:
    return "-" if x is None else (f"{x:.3g}" if isinstance(x, float) else str(x))


def _num(x: Any) -> float | None:
    """A JSON-ready float (None for a non-finite one)."""
    x = float(x)
    return x if math.isfinite(x) else None


# ------------------------------------------------------------------------ settings
def verdict_settings(result: SimResult | None = None, **given: float | None) -> dict[str, float | None]:
    """The verdict's settings: those given, else the run's ``[verdict]`` table, else :data:`DEFAULTS`.

    Parameters
    ----------
    result : SimResult, optional
        Its ``metadata["scenario_data"]["verdict"]`` (the scenario as run) fills what is not given.
    **given : float or None
        ``ee_tol``, ``after``, ``zeta_tol``, ``chatter_rate``, ``saturation_band``,
        ``range_tol``, ``limit_tol``; None: not given.

    Returns
    -------
    dict
        Every setting; ``after`` None when the default rule applies.

    Raises
    ------
    ValueError
        ``NAME: expected ..., got ...`` for an unknown name or a value out of range.
    """
    unknown = sorted(set(given) - set(DEFAULTS))
    if unknown:
        raise ValueError(f"verdict.{unknown[0]}: unknown setting (allowed: {', '.join(sorted(DEFAULTS))})")
    table: Any = {}
    if result is not None:
        table = ((result.metadata or {}).get("scenario_data") or {}).get("verdict") or {}
    out: dict[str, float | None] = {}
    for name, default in DEFAULTS.items():
        value = given.get(name)
        if value is None and isinstance(table, Mapping):
            value = table.get(name)
        out[name] = default if value is None else _checked(name, value)
    return out


def _checked(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"verdict.{name}: expected a number, got {type(value).__name__}")
    x = float(value)
    ok = math.isfinite(x) and (x > 0 if name in _POSITIVE else x >= 0)
    if name == "saturation_band":
        ok = ok and x <= 0.5
    if not ok:
        want = "> 0" if name in _POSITIVE else (">= 0 <= 0.5" if name == "saturation_band" else ">= 0")
        raise ValueError(f"verdict.{name}: expected a finite number {want}, got {x!r}")
    return x


# ------------------------------------------------------------------------ the checks
def _robot(result: SimResult):
    data = (result.metadata or {}).get("robot")
    if not isinstance(data, Mapping):
        return None
    from mobman.robots.spec import RobotSpec

    try:
        return RobotSpec.from_dict(data)
    except ValueError:
        return None


def _actuator_names(robot, n: int) -> list[str]:
    arm = [link.name for link in robot.links] if robot is not None else []
    names = ["right wheel", "left wheel"] + arm
    return (names + [f"actuator {j}" for j in range(len(names), n)])[:n]


def _first_time(t: np.ndarray, mask: np.ndarray) -> float | None:
    k = np.flatnonzero(mask)
    return _num(t[k[0]]) if k.size else None


def _tracking_error(result: SimResult, s: Mapping[str, Any]) -> tuple[str, float, np.ndarray | None]:
    from mobman.metrics.errors import error_norm

    err = error_norm(result.ee, result.ee_d)
    if err is not None:
        return "EE", float(s["ee_tol"]), err
    zeta = np.asarray(result.zeta, dtype=float)
    if zeta.ndim == 2 and zeta.shape[1] > 0:
        err = error_norm(zeta, result.zeta_d)
        if err is not None:
            return "zeta", float(s["zeta_tol"]), err
    return "EE", float(s["ee_tol"]), None


def _lost(t: np.ndarray, err: np.ndarray, tol: float, after: float, name: str) -> dict | None:
    """The record of lost tracking over t >= after, or None; None also without such samples."""
    sel = t >= after - _SLACK * max(1.0, abs(after))
    if not sel.any():
        return None
    e = err[sel]
    finite = np.isfinite(e)
    if finite.all() and e.max() <= tol:
        return None
    k = int(np.argmax(np.where(finite, e, np.inf)))
    return {"kind": "lost", "error": name, "max_after": _num(e[k]) if finite[k] else None, "tol": tol,
            "after": after, "t_max": _num(t[sel][k])}


def _chattering(t: np.ndarray, tau: np.ndarray, limit: np.ndarray, names: list[str], rate: float,
                band: float) -> list[dict]:
    """Actuators whose torque switches sign at its limit ``rate * CHATTER_WINDOW`` times or
    more within one window of CHATTER_WINDOW s."""
    out = []
    need = rate * CHATTER_WINDOW
    for j in range(min(tau.shape[1], limit.size)):
        lim = float(limit[j])
        if not (math.isfinite(lim) and lim > 0):
            continue
        col = tau[:, j]
        at = np.isfinite(col) & (np.abs(col) >= (1.0 - band) * lim)
        if not at.any():
            continue
        k = np.flatnonzero(at)
        signs = np.sign(col[k])
        switch_t = t[k[1:][signs[1:] != signs[:-1]]]
        if switch_t.size == 0:
            continue
        # switches in [s_i, s_i + window) for each switch s_i
        ends = np.searchsorted(switch_t, switch_t + CHATTER_WINDOW - _SLACK, side="left")
        counts = ends - np.arange(switch_t.size)
        i = int(np.argmax(counts))
        if counts[i] >= need - 1e-12:
            first = int(np.flatnonzero(counts >= need - 1e-12)[0])
            span = float(t[-1] - t[0]) if t.size > 1 else 0.0
            out.append({"kind": "chattering", "actuator": j, "name": names[j], "limit": lim,
                        "switches_per_window": int(counts[i]), "window": CHATTER_WINDOW,
                        "switches": int(switch_t.size),
                        "switches_per_s": _num(switch_t.size / span) if span > 0 else None,
                        "share_at_limit": _num(np.count_nonzero(at) / at.size), "t_first": _num(switch_t[first])})
    return out


def _joint_ranges(t: np.ndarray, q: np.ndarray, robot, tol: float) -> list[dict]:
    out = []
    lim = robot.position_limits()
    for i, (lo, hi) in enumerate(lim):
        if not (math.isfinite(lo) or math.isfinite(hi)) or q.shape[1] <= 3 + i:
            continue
        qi = q[:, 3 + i]
        excess = np.maximum(np.maximum(lo - qi, qi - hi), 0.0)
        excess = np.where(np.isfinite(qi), excess, 0.0)
        if excess.max(initial=0.0) > tol:
            k = int(np.argmax(excess))
            out.append({"kind": "joint_range", "joint": i + 1, "name": robot.links[i].name,
                        "lower": _num(lo), "upper": _num(hi), "by": _num(excess[k]), "at": _num(qi[k]),
                        "t_first": _first_time(t, excess > tol)})
    return out


def _wheel_rates(result: SimResult, robot) -> np.ndarray:
    """The actuators' rates: eta with the base's (v, omega) turned into wheel rates if need be."""
    eta = np.asarray(result.eta, dtype=float).copy()
    if (result.metadata or {}).get("velocities") == "vw" and eta.shape[1] >= 2:
        R, D = robot.base.wheel_radius, robot.base.half_track
        v, w = eta[:, 0].copy(), eta[:, 1].copy()
        eta[:, 0], eta[:, 1] = (v + D * w) / R, (v - D * w) / R
    return eta


def _over(t: np.ndarray, x: np.ndarray, limit: np.ndarray, names: list[str], tol: float, kind: str) -> list[dict]:
    out = []
    for j in range(min(x.shape[1], limit.size)):
        lim = float(limit[j])
        if not math.isfinite(lim):
            continue
        a = np.where(np.isfinite(x[:, j]), np.abs(x[:, j]), 0.0)
        over = a > (1.0 + tol) * lim
        if over.any():
            out.append({"kind": kind, "actuator": j, "name": names[j], "limit": lim, "max": _num(a.max()),
                        "ratio": _num(a.max() / lim), "t_first": _first_time(t, over)})
    return out


def _command_limits(result: SimResult, n: int) -> np.ndarray:
    """The controller's own limits on the torques it commands (None entries: none), else inf."""
    ctrl = (result.metadata or {}).get("controller")
    lim = ctrl.get("command_limits") if isinstance(ctrl, dict) else None
    out = np.full(n, np.inf)
    if isinstance(lim, (list, tuple)) and len(lim) == n:
        for j, v in enumerate(lim):
            if isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0:
                out[j] = float(v)
    return out


def _saturation(result: SimResult, n: int) -> np.ndarray | None:
    sat = ((result.metadata or {}).get("effects") or {}).get("saturation")
    if sat is None:
        return None
    try:
        return np.broadcast_to(np.asarray(sat, dtype=float), (n,)).copy()
    except ValueError:
        return None


# ------------------------------------------------------------------------ the verdict
def verdict_of(result: SimResult, *, ee_tol: float | None = None, after: float | None = None,
               zeta_tol: float | None = None, chatter_rate: float | None = None,
               saturation_band: float | None = None, range_tol: float | None = None,
               limit_tol: float | None = None) -> Verdict:
    """The verdict of a run, from its arrays and metadata alone.

    Parameters
    ----------
    result : SimResult
        The run (``metadata["robot"]`` gives the robot's ranges and limits,
        ``metadata["effects"]["saturation"]`` the actuator limits, ``metadata["t_final"]``
        the planned span, ``metadata["scenario_data"]["verdict"]`` the scenario's settings).
    ee_tol : float, optional
        End-effector tolerance [m], > 0; default the scenario's, else :data:`EE_TOL`.
    after : float, optional
        Start of the judged window [s], >= 0; default the scenario's, else
        min(:data:`AFTER`, span / 2).
    zeta_tol, chatter_rate, saturation_band, range_tol, limit_tol : float, optional
        The further thresholds (module docstring); defaults the scenario's, else
        :data:`ZETA_TOL`, :data:`CHATTER_RATE`, :data:`SATURATION_BAND`, :data:`RANGE_TOL`,
        :data:`LIMIT_TOL`.

    Returns
    -------
    Verdict

    Raises
    ------
    ValueError
        A setting out of range (``verdict.ee_tol: expected a finite number > 0, got -1.0``).
    """
    s = verdict_settings(result, ee_tol=ee_tol, after=after, zeta_tol=zeta_tol, chatter_rate=chatter_rate,
                         saturation_band=saturation_band, range_tol=range_tol, limit_tol=limit_tol)
    t = np.asarray(result.t, dtype=float)
    reached = float(t[-1]) if t.size else 0.0
    span = (result.metadata or {}).get("t_final")
    span = float(span) if isinstance(span, (int, float)) and math.isfinite(span) and span > 0 else reached
    when = float(s["after"]) if s["after"] is not None else min(AFTER, 0.5 * span)
    reasons: list[dict] = []
    stopped = None if result.status == "success" else ("diverged" if result.status == "diverged" else "failed")
    if stopped is not None:
        reasons.append({"kind": stopped, "t": _num(reached), "message": str(result.message)})
    name, tol, err = _tracking_error(result, s)
    lost = _lost(t, err, tol, when, name) if err is not None and t.size else None
    if lost is not None:
        reasons.append(lost)
    robot = _robot(result)
    tau = np.asarray(result.tau, dtype=float)
    tau = tau[:, None] if tau.ndim == 1 else tau
    n = tau.shape[1]
    names = _actuator_names(robot, n)
    effort = robot.effort_limits() if robot is not None else np.full(n, np.inf)
    sat = _saturation(result, n)
    chatter_limit = np.minimum(sat if sat is not None else effort, _command_limits(result, n))
    limits: list[dict] = []
    limits += _chattering(t, tau, chatter_limit, names, float(s["chatter_rate"]), float(s["saturation_band"]))
    if robot is not None:
        limits += _joint_ranges(t, np.asarray(result.q, dtype=float), robot, float(s["range_tol"]))
        limits += _over(t, _wheel_rates(result, robot), robot.velocity_limits(), names, float(s["limit_tol"]),
                        "velocity")
        limits += _over(t, tau, effort, names, float(s["limit_tol"]), "effort")
    reasons += limits
    checked = {"joint_range": robot is not None and bool(np.isfinite(robot.position_limits()).any()),
               "chattering": bool(np.isfinite(chatter_limit).any()),
               "velocity": robot is not None and bool(np.isfinite(robot.velocity_limits()).any()),
               "effort": robot is not None and bool(np.isfinite(effort).any())}
    inconclusive = []
    if stopped is None:
        if err is None:
            inconclusive.append({"kind": "no_reference"})
        elif when > span * (1.0 + _SLACK) + _SLACK:
            inconclusive.append({"kind": "short", "t_final": _num(span), "after": when})
    reasons += inconclusive
    if stopped is not None:
        verdict = stopped
    elif lost is not None:
        verdict = "lost"
    elif limits:
        verdict = "limits"
    elif inconclusive:
        verdict = "inconclusive"
    else:
        verdict = "tracking"
    return Verdict(verdict, float(s["ee_tol"]), when, tuple(reasons), checked)
