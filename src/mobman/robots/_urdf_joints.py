"""The joints of a URDF as mobman reads them: a joint's motion, merged inertias, limits as a
RobotSpec keeps them, and the ``lock`` argument checked (for :mod:`mobman.robots.urdf_import`)."""

from __future__ import annotations

import math
import numbers
from typing import Any, Mapping, Sequence

import numpy as np

from mobman.robots._urdf_xml import UrdfJoint, UrdfLink, axis_matrix, names_list, pose

__all__ = ["motion", "composite", "in_frame", "is_unlimited", "rate_limit", "joint_range", "tuple3", "vec_arg",
           "check_lock", "HUGE_LIMIT"]

_MAX_MAGNITUDE = 1e9


def motion(j: UrdfJoint, value: float) -> np.ndarray:
    """The 4x4 motion of joint ``j`` at ``value`` (rad or m): about or along its axis; identity if fixed."""
    if j.type == "prismatic":
        return pose(None, j.axis * value)
    if j.type in ("revolute", "continuous"):
        return pose(axis_matrix(j.axis, value))
    return np.eye(4)


def composite(parts: Sequence[tuple[float, np.ndarray, np.ndarray]]) -> tuple[float, np.ndarray, np.ndarray]:
    """Total mass, CoM and inertia about the CoM of (mass, com, inertia about own com) in one frame."""
    mass = float(sum(m for m, _, _ in parts))
    if mass <= 0:
        return 0.0, np.zeros(3), sum((i for _, _, i in parts), np.zeros((3, 3)))
    com = sum(m * c for m, c, _ in parts) / mass
    inertia = np.zeros((3, 3))
    for m, c, i in parts:
        d = c - com
        inertia += i + m * (float(d @ d) * np.eye(3) - np.outer(d, d))
    return mass, com, 0.5 * (inertia + inertia.T)


def in_frame(link: UrdfLink, t: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """A link's (mass, CoM, inertia about the CoM) in the frame where the link sits at pose ``t``."""
    r = t[:3, :3]
    return link.mass, r @ link.com + t[:3, 3], r @ link.inertia @ r.T


HUGE_LIMIT = 1e9
"""Revolute limits at least this large count as none (mobman's planar URDF export writes 1e10)."""


def is_unlimited(j: UrdfJoint) -> bool:
    """True for a continuous joint or a revolute one without limits (or with limits of 1e9 and more)."""
    lo, hi = j.limits["lower"], j.limits["upper"]
    return j.type == "continuous" or (j.type == "revolute" and (
        (lo is None and hi is None) or (lo is not None and hi is not None and -lo >= HUGE_LIMIT and hi >= HUGE_LIMIT)))


def rate_limit(value: float | None) -> float | None:
    """A URDF velocity or effort limit as RobotSpec keeps it: None for none (absent, not
    positive, or at least HUGE_LIMIT, the export's stand-in for none)."""
    return None if value is None or not 0 < value < HUGE_LIMIT else float(value)


def joint_range(j: UrdfJoint) -> tuple[float, float] | None:
    """A chain joint's position limits as RobotSpec keeps them (None: unlimited)."""
    lo, hi = j.limits["lower"], j.limits["upper"]
    if is_unlimited(j) or lo is None or hi is None or not lo < hi:
        return None
    return (float(lo), float(hi))


def tuple3(v: np.ndarray) -> tuple[float, float, float]:
    """Three plain floats (no negative zeros) from a vector."""
    return tuple(float(x) + 0.0 for x in v)  # type: ignore[return-value]


def vec_arg(value: Any, what: str) -> tuple[float, float, float]:
    """An argument that must be 3 finite numbers, checked (ValueError naming ``what``)."""
    ok = isinstance(value, (list, tuple, np.ndarray)) and len(value) == 3 and all(
        isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_)) for v in value)
    if not ok or not all(math.isfinite(float(v)) and abs(float(v)) <= _MAX_MAGNITUDE for v in value):
        raise ValueError(f"{what}: expected 3 finite numbers, got {value!r:.60}")
    return tuple(float(v) + 0.0 for v in value)  # type: ignore[return-value]


def check_lock(lock: Mapping[str, float] | None, joints: Mapping[str, UrdfJoint]) -> dict[str, float]:
    """The ``lock`` argument checked against the URDF's joints: names, types, finite values within limits."""
    if lock is None:
        return {}
    if not isinstance(lock, Mapping):
        raise ValueError(f"lock: expected a mapping of joint names to values, got {type(lock).__name__}")
    out = {}
    for name, value in lock.items():
        if name not in joints:
            raise ValueError(f"lock: no joint {str(name)[:100]!r} in the URDF (joints: {names_list(sorted(joints))})")
        j = joints[name]
        if not isinstance(value, numbers.Real) or isinstance(value, (bool, np.bool_)) or not math.isfinite(value):
            raise ValueError(f"lock[{name!r}]: expected a finite number, got {value!r:.60}")
        if j.type in ("fixed", "floating", "planar"):
            raise ValueError(f"lock[{name!r}]: joint {name!r} is {j.type}; only revolute, continuous and "
                             "prismatic joints can be locked")
        lo, hi = j.limits["lower"], j.limits["upper"]
        if j.type != "continuous" and lo is not None and hi is not None and not (lo - 1e-12 <= value <= hi + 1e-12):
            raise ValueError(f"lock[{name!r}]: expected a value within the joint limits [{lo:g}, {hi:g}], "
                             f"got {value:g}")
        out[name] = float(value)
    return out
