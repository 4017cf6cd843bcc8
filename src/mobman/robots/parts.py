"""The parts of a robot description: the wheeled base, an arm link, and the checks they and the
robot share (each problem named by its field, all reported at once).

Frames and conventions are those of :mod:`mobman.robots.spec`.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np


__all__ = ["DiffDriveBase", "Link", "JOINT_TYPES", "MAX_LINKS", "join_errors"]

Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]


JOINT_TYPES = ("revolute", "prismatic")
"""The joint types of an arm link."""

MAX_LINKS = 12
"""Most arm links a robot may have."""

_MAX_MAGNITUDE = 1e9
"""Largest magnitude of any number in a robot description (SI units)."""


def _numbers_only(value: Any) -> bool:
    """True if ``value`` is a number or a nested list/tuple/array of numbers (no booleans, no strings)."""
    if isinstance(value, np.ndarray):
        return value.dtype.kind in "iuf"
    if isinstance(value, (list, tuple)):
        return len(value) <= 16 and all(_numbers_only(v) for v in value)
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _valid_name(name: Any) -> bool:
    """A robot or link name: a non-empty printable string (no control characters) of at most 100
    characters. Names are data: exports escape them, generated code never holds them."""
    return isinstance(name, str) and 0 < len(name) <= 100 and name.isprintable()


def _too_large(arr: np.ndarray) -> bool:
    return bool(np.any(np.abs(arr[np.isfinite(arr)]) > _MAX_MAGNITUDE))


def _vec3(value: Any, name: str, errors: list[str]) -> Vec3:
    if not _numbers_only(value):
        errors.append(f"{name}: expected 3 numbers, got {value!r:.60}")
        return (0.0, 0.0, 0.0)
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        errors.append(f"{name}: expected 3 numbers, got {value!r}")
        return (0.0, 0.0, 0.0)
    if arr.shape != (3,):
        errors.append(f"{name}: expected 3 numbers, got shape {arr.shape}")
        return (0.0, 0.0, 0.0)
    if not np.all(np.isfinite(arr)):
        errors.append(f"{name}: expected finite numbers, got {arr.tolist()}")
    elif _too_large(arr):
        errors.append(f"{name}: expected numbers of magnitude at most {_MAX_MAGNITUDE:g}, got {arr.tolist()}")
    return tuple(float(x) for x in arr)  # type: ignore[return-value]


def _mat3(value: Any, name: str, errors: list[str]) -> Mat3:
    if not _numbers_only(value):
        errors.append(f"{name}: expected a 3x3 matrix of numbers, got {value!r:.60}")
        return ((0.0,) * 3,) * 3  # type: ignore[return-value]
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        errors.append(f"{name}: expected a 3x3 matrix, got {value!r}")
        return ((0.0,) * 3,) * 3  # type: ignore[return-value]
    if arr.shape != (3, 3):
        errors.append(f"{name}: expected a 3x3 matrix, got shape {arr.shape}")
        return ((0.0,) * 3,) * 3  # type: ignore[return-value]
    if not np.all(np.isfinite(arr)):
        errors.append(f"{name}: expected finite numbers, got {arr.tolist()}")
    elif _too_large(arr):
        errors.append(f"{name}: expected numbers of magnitude at most {_MAX_MAGNITUDE:g}")
    return tuple(tuple(float(x) for x in row) for row in arr)  # type: ignore[return-value]


def _scalar(value: Any, name: str, errors: list[str], *, positive: bool = False,
            nonnegative: bool = False) -> float:
    if not isinstance(value, numbers.Real) or isinstance(value, (bool, np.bool_)):
        errors.append(f"{name}: expected a number, got {value!r:.60}")
        return 0.0
    try:
        x = float(value)
    except (TypeError, ValueError, OverflowError):
        errors.append(f"{name}: expected a number of magnitude at most {_MAX_MAGNITUDE:g}, got {str(value)[:20]}...")
        return 0.0
    if not math.isfinite(x):
        errors.append(f"{name}: expected a finite number, got {x}")
    elif abs(x) > _MAX_MAGNITUDE:
        errors.append(f"{name}: expected a number of magnitude at most {_MAX_MAGNITUDE:g}, got {x!r}")
    elif positive and not x > 0:
        errors.append(f"{name}: expected a positive number, got {x}")
    elif nonnegative and x < 0:
        errors.append(f"{name}: expected a non-negative number, got {x}")
    return x


def _check_inertia(inertia: Mat3, name: str, errors: list[str]) -> None:
    arr = np.asarray(inertia, dtype=float)
    if not np.all(np.isfinite(arr)):
        return
    scale = max(1.0, float(np.max(np.abs(arr))))
    tol = 1e-12 * scale
    if np.max(np.abs(arr - arr.T)) > tol:
        errors.append(f"{name}: expected a symmetric matrix, got {arr.tolist()}")
        return
    eig = np.linalg.eigvalsh(arr)
    if eig[0] < -tol:
        errors.append(f"{name}: expected a positive semi-definite matrix, "
                      f"got eigenvalues {eig.tolist()}")
        return
    a, b, c = eig
    if a + b < c - tol:
        errors.append(f"{name}: principal moments {eig.tolist()} violate the triangle "
                      "inequality (each must be at most the sum of the other two)")


def join_errors(errors: Sequence[str], limit: int = 20) -> str:
    """The problems as one line: the first ``limit`` of them, then how many more."""
    more = len(errors) - limit
    return "; ".join(errors[:limit]) + (f"; ... and {more} more" if more > 0 else "")


def _raise(errors: list[str], what: str) -> None:
    if errors:
        raise ValueError(f"invalid {what}: " + join_errors(errors))


@dataclass(frozen=True, kw_only=True)
class DiffDriveBase:
    """Differential-drive base.

    Parameters
    ----------
    wheel_radius : float
        Wheel radius R in m.
    half_track : float
        Half the distance between the wheels, D in m (the thesis's 2D is the track).
    mass : float
        Mass of the base (body and wheels) in kg.
    yaw_inertia : float
        Moment of inertia of the base about the vertical axis through its CoM, kg m^2.
        The wheels' contribution to the yaw inertia belongs here.
    com : tuple of 3 float
        CoM of the base in the base frame (origin at the axle midpoint), m.
    wheel_inertia : float
        Spin inertia Iw of each wheel about its axle, kg m^2 (default 0).
    wheel_effort_limit, wheel_velocity_limit : float, optional
        Each wheel motor's torque limit (N m) and spin rate limit (rad/s); None: none given.
    """

    wheel_radius: float
    half_track: float
    mass: float
    yaw_inertia: float
    com: Vec3 = (0.0, 0.0, 0.0)
    wheel_inertia: float = 0.0
    wheel_effort_limit: float | None = None
    wheel_velocity_limit: float | None = None

    def __post_init__(self) -> None:
        errors: list[str] = []
        self._normalize("base.", errors)
        _raise(errors, "base")

    def _normalize(self, prefix: str, errors: list[str]) -> None:
        s = object.__setattr__
        s(self, "wheel_radius", _scalar(self.wheel_radius, prefix + "wheel_radius", errors, positive=True))
        s(self, "half_track", _scalar(self.half_track, prefix + "half_track", errors, positive=True))
        s(self, "mass", _scalar(self.mass, prefix + "mass", errors, positive=True))
        s(self, "yaw_inertia", _scalar(self.yaw_inertia, prefix + "yaw_inertia", errors, nonnegative=True))
        s(self, "com", _vec3(self.com, prefix + "com", errors))
        s(self, "wheel_inertia", _scalar(self.wheel_inertia, prefix + "wheel_inertia", errors, nonnegative=True))
        for key in ("wheel_effort_limit", "wheel_velocity_limit"):
            if getattr(self, key) is not None:
                s(self, key, _scalar(getattr(self, key), prefix + key, errors, positive=True))


@dataclass(frozen=True, kw_only=True)
class Link:
    """One arm link with the joint that drives it.

    Parameters
    ----------
    name : str
        Link name (used in URDF export and printing).
    mass : float
        Link mass in kg, positive.
    com : tuple of 3 float
        CoM in the link frame, m.
    inertia : 3x3 tuple
        Inertia tensor about the CoM, expressed in the link frame, kg m^2. Symmetric,
        positive semi-definite, principal moments satisfying the triangle inequality.
    origin_xyz, origin_rpy : tuple of 3 float
        Joint origin in the parent frame: translation (m), then roll-pitch-yaw (rad).
    axis : tuple of 3 float
        Joint axis in the joint frame; normalized on construction.
    joint : {"revolute", "prismatic"}
        The joint's type: a rotation about ``axis`` by q_i (rad) or a translation along it
        by q_i (m).
    position_limits : 2 floats, optional
        The joint's range [lower, upper] (rad or m), lower < upper; None: unlimited.
    velocity_limit, effort_limit : float, optional
        Largest |q_i_dot| (rad/s or m/s) and |tau_i| (N m or N); None: none given.
    """

    name: str
    mass: float
    com: Vec3
    inertia: Mat3
    origin_xyz: Vec3 = (0.0, 0.0, 0.0)
    origin_rpy: Vec3 = (0.0, 0.0, 0.0)
    axis: Vec3 = (0.0, 0.0, 1.0)
    joint: str = "revolute"
    position_limits: tuple[float, float] | None = None
    velocity_limit: float | None = None
    effort_limit: float | None = None

    def __post_init__(self) -> None:
        errors: list[str] = []
        self._normalize(f"link {self.name!r}.", errors)
        _raise(errors, f"link {self.name!r}")

    def _normalize(self, prefix: str, errors: list[str]) -> None:
        s = object.__setattr__
        if not _valid_name(self.name):
            errors.append(f"{prefix}name: expected a non-empty printable string of at most 100 characters, "
                          f"got {self.name!r:.60}")
        s(self, "mass", _scalar(self.mass, prefix + "mass", errors, positive=True))
        s(self, "com", _vec3(self.com, prefix + "com", errors))
        s(self, "inertia", _mat3(self.inertia, prefix + "inertia", errors))
        _check_inertia(self.inertia, prefix + "inertia", errors)
        s(self, "origin_xyz", _vec3(self.origin_xyz, prefix + "origin_xyz", errors))
        s(self, "origin_rpy", _vec3(self.origin_rpy, prefix + "origin_rpy", errors))
        axis = _vec3(self.axis, prefix + "axis", errors)
        norm = float(np.linalg.norm(axis))
        if norm < 1e-12:
            errors.append(f"{prefix}axis: expected a non-zero vector, got {list(axis)}")
        elif abs(norm - 1.0) > 1e-15:
            axis = tuple(float(a / norm) for a in axis)  # type: ignore[assignment]
        s(self, "axis", axis)
        if self.joint not in JOINT_TYPES:
            errors.append(f"{prefix}joint: expected one of {', '.join(JOINT_TYPES)}, got {self.joint!r:.60}")
        if self.position_limits is not None:
            lim = self.position_limits
            if isinstance(lim, (str, bytes)) or not isinstance(lim, Sequence) or len(lim) != 2:
                errors.append(f"{prefix}position_limits: expected [lower, upper], got {lim!r:.60}")
            else:
                n_err = len(errors)
                lo = _scalar(lim[0], prefix + "position_limits[0]", errors)
                hi = _scalar(lim[1], prefix + "position_limits[1]", errors)
                if len(errors) == n_err and not lo < hi:
                    errors.append(f"{prefix}position_limits: expected lower < upper, got [{lo}, {hi}]")
                s(self, "position_limits", (lo, hi))
        for key in ("velocity_limit", "effort_limit"):
            if getattr(self, key) is not None:
                s(self, key, _scalar(getattr(self, key), prefix + key, errors, positive=True))
