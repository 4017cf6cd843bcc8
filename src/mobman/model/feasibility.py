"""Reference feasibility: does a reference leave the reachable workspace, sit on its boundary,
or contradict itself?

The arm's workspace is modelled as a sphere of radius r (the sum of the link offsets after
the shoulder and the end-effector offset) around the shoulder: the origin of the first joint
whose axis is not vertical. For arms whose first joint turns about the vertical through the
mount and whose remaining joints are planar (both presets) this sphere is the exact
workspace; for other arms it is an outer bound, so "outside" is still a certain verdict.

Two checks, on a time grid:
- height: |z_d - z_shoulder| <= r, independent of the base (ERRATA S1: case 1's z_d = 2 is
  exactly l1 + l2, the arm straight up, a singular boundary configuration);
- consistency: if the reference also prescribes the base velocity, the base is taken at its
  initial position plus the integral of the desired velocity, with the heading of that
  velocity; the end-effector reference must then lie within reach of the shoulder (ERRATA S3:
  case 2's base circle of radius 2 and end-effector circle of radius 1 are up to 3 m apart
  with a 1 m reach).
"""

from __future__ import annotations

import copy
import logging
import math

import numpy as np

from mobman.model.model import Model
from mobman.reference import Reference

__all__ = ["check_reference"]

log = logging.getLogger(__name__)


def _shoulder(model: Model) -> tuple[int, float]:
    """Index of the shoulder in joint_points (1 = first joint) and the reach radius."""
    robot = model.robot
    from mobman.model.derive import rpy_matrix

    rot = rpy_matrix(*robot.mount_rpy)
    shoulder = 0
    for i, link in enumerate(robot.links):
        rot = rot @ rpy_matrix(*link.origin_rpy)
        axis = rot @ np.asarray(link.axis)
        if abs(axis[2]) < 1 - 1e-9:
            shoulder = i
            break
    else:
        shoulder = len(robot.links) - 1
    reach = sum(float(np.linalg.norm(l.origin_xyz)) for l in robot.links[shoulder + 1:])
    reach += float(np.linalg.norm(robot.ee_xyz))
    return shoulder + 1, reach


def check_reference(model: Model, reference: Reference, q0, t_final: float, *, n: int = 401,
                    rtol: float = 1e-3) -> dict:
    """Check a reference against the workspace.

    Parameters
    ----------
    model : Model
    reference : Reference
    q0 : array_like
        Initial configuration (the base's initial position anchors the consistency check).
    t_final : float
    n : int
        Number of sample times.
    rtol : float
        Relative band around the reach radius counted as "boundary".

    Returns
    -------
    dict
        ``status`` ("feasible", "boundary" or "infeasible"), ``warnings`` (list of str),
        ``reach``, ``max_height_ratio`` and, with a base reference, ``max_distance`` and
        ``time_of_max_distance``. JSON-ready (a fresh copy on every call).

    Notes
    -----
    The verdict depends on the geometry, the reference's expressions, ``q0``, ``t_final``,
    ``n`` and ``rtol`` only, not on inertial parameters: it is computed once per process
    for each of those (a sweep over masses checks its reference once); the warnings are
    logged on every call.
    """
    q0 = np.asarray(q0, dtype=float)
    key = _cache_key(model, reference, q0, t_final, n, rtol)
    out = _CHECKS.get(key) if key is not None else None
    if out is None:
        out = _check(model, reference, q0, t_final, n, rtol)
        if key is not None:
            if len(_CHECKS) >= _MAX_CHECKS:
                _CHECKS.pop(next(iter(_CHECKS)))
            _CHECKS[key] = out
    for w in out["warnings"]:
        log.warning("reference: %s", w)
    return copy.deepcopy(out)


_CHECKS: dict[tuple, dict] = {}
_MAX_CHECKS = 256


def _cache_key(model: Model, reference: Reference, q0: np.ndarray, t_final: float, n: int,
               rtol: float) -> tuple | None:
    """What the verdict depends on: the geometry (the model's key covers the shoulder, the reach
    and joint_points), the reference's expressions, q0, the span and the options; None (no
    caching) for a model or reference of another type."""
    if type(model) is not Model or type(reference) is not Reference:
        return None
    ref = tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in reference.to_dict().items()))
    return (model.key, ref, q0.shape, q0.tobytes(), float(t_final), int(n), float(rtol))


def _check(model: Model, reference: Reference, q0: np.ndarray, t_final: float, n: int, rtol: float) -> dict:
    """check_reference's verdict, computed."""
    rows = reference.ee_rows
    out: dict = {"status": "feasible", "warnings": []}
    if not rows:
        return out
    idx, reach = _shoulder(model)
    out["reach"] = reach
    t = np.linspace(0.0, t_final, n)
    samples = [reference(tk) for tk in t]
    ee = np.array([s.ee for s in samples])
    # shoulder position relative to the base point, at the initial configuration
    pts0 = model.joint_points(q0)
    sh_rel = pts0[idx] - pts0[0]
    z_sh = sh_rel[2]
    level = 0

    def flag(lvl: int, msg: str) -> None:
        nonlocal level
        level = max(level, lvl)
        out["warnings"].append(msg)

    if 2 in rows:
        ratio = float(np.max(np.abs(ee[:, 2] - z_sh)) / reach) if reach > 0 else math.inf
        out["max_height_ratio"] = ratio
        if ratio > 1 + rtol:
            flag(2, f"z_d leaves the workspace: |z_d - z_shoulder| reaches {ratio:.4g} x the reach {reach:.4g} m")
        elif ratio > 1 - rtol:
            flag(1, f"z_d lies on the workspace boundary (|z_d - z_shoulder| = reach = {reach:.4g} m): "
                    "the arm must be fully stretched, a singular configuration")
    if reference.has_base_velocity and {0, 1} <= set(rows):
        bv = np.array([s.base_vel for s in samples])
        base = np.zeros((n, 2))
        base[0] = q0[:2]
        base[1:] = q0[:2] + np.cumsum(0.5 * (bv[1:] + bv[:-1]) * np.diff(t)[:, None], axis=0)
        heading = np.arctan2(bv[:, 1], bv[:, 0])
        # horizontal offset of the shoulder from the base point, turned with the heading
        off = np.hypot(sh_rel[0], sh_rel[1])
        dz = (ee[:, 2] - z_sh) if 2 in rows else np.zeros(n)
        sh_xy = base + off * np.c_[np.cos(heading), np.sin(heading)]
        dist = np.sqrt(np.sum((ee[:, :2] - sh_xy) ** 2, axis=1) + dz ** 2)
        k = int(np.argmax(dist))
        out["max_distance"] = float(dist[k])
        out["time_of_max_distance"] = float(t[k])
        if dist[k] > reach * (1 + rtol):
            flag(2, f"the reference contradicts itself: with the base where its velocity reference takes it, "
                    f"the end-effector reference is {dist[k]:.4g} m from the shoulder at t = {t[k]:.4g} s "
                    f"(reach {reach:.4g} m); only a compromise between base and end effector exists")
        elif dist[k] > reach * (1 - rtol):
            flag(1, f"with the base where its velocity reference takes it, the end-effector reference reaches "
                    f"the workspace boundary ({dist[k]:.4g} m from the shoulder, reach {reach:.4g} m)")
    out["status"] = ("feasible", "boundary", "infeasible")[level]
    return out
