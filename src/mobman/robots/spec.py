"""Robot description: a differential-drive base carrying a serial arm of revolute and prismatic joints.

The description is pure data: frozen, keyword-only dataclasses that validate
themselves at construction and report every problem at once, naming the field.
A :class:`RobotSpec` loads from and saves to TOML with an exact round trip.

Frames
------
The base frame has its origin on the ground under the midpoint of the wheel axle,
x forward, z up (world z = 0 is the ground); the wheels' centres sit at (0, +-D, R). Each link frame is obtained from its parent's
frame by the fixed joint origin (``origin_xyz``, ``origin_rpy``: translation,
then roll-pitch-yaw as in URDF) followed by the joint's motion along ``axis``: a
rotation by the joint angle (``joint = "revolute"``) or a translation by the joint
displacement (``joint = "prismatic"``), as in URDF. The first link's parent is the mount frame, itself placed on the base
frame by ``mount_xyz`` and ``mount_rpy``.
"""

from __future__ import annotations

import hashlib
import json
import math
import numbers
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np


__all__ = ["DiffDriveBase", "Link", "RobotSpec", "links_from_dh", "rpy_from_matrix"]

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


@dataclass(frozen=True, kw_only=True)
class RobotSpec:
    """A mobile manipulator: a differential-drive base and a serial arm.

    Parameters
    ----------
    name : str
        Robot name.
    base : DiffDriveBase
        The wheeled base.
    links : sequence of Link
        The arm, from the base outwards; at least one link.
    mount_xyz, mount_rpy : tuple of 3 float
        Placement of the arm's mount frame in the base frame (origin at the axle midpoint).
    ee_xyz : tuple of 3 float
        End-effector point in the last link's frame.
    gravity : float
        Gravitational acceleration g in m/s^2 along -z (non-negative).
    source : str, optional
        Where the description came from and how (``from_urdf`` records its summary: the
        file, the chain, the locked and merged joints, R and D); at most 20,000 characters.
    """

    name: str
    base: DiffDriveBase
    links: tuple[Link, ...]
    mount_xyz: Vec3 = (0.0, 0.0, 0.0)
    mount_rpy: Vec3 = (0.0, 0.0, 0.0)
    ee_xyz: Vec3 = (0.0, 0.0, 0.0)
    gravity: float = 9.81
    source: str | None = None

    def __post_init__(self) -> None:
        errors: list[str] = []
        s = object.__setattr__
        if not _valid_name(self.name):
            errors.append(f"name: expected a non-empty printable string of at most 100 characters, "
                          f"got {self.name!r:.60}")
        if not isinstance(self.base, DiffDriveBase):
            errors.append(f"base: expected a DiffDriveBase, got {type(self.base).__name__}")
        links = tuple(self.links) if isinstance(self.links, (list, tuple)) else None
        if links is None:
            errors.append(f"links: expected a sequence of Link, got {type(self.links).__name__}")
            links = ()
        elif len(links) < 1:
            errors.append("links: expected at least 1 link (n >= 1), got 0")
        elif len(links) > MAX_LINKS:
            errors.append(f"links: expected at most {MAX_LINKS} links, got {len(links)}")
        names = set()
        for i, link in enumerate(links):
            if not isinstance(link, Link):
                errors.append(f"links[{i}]: expected a Link, got {type(link).__name__}")
            elif link.name in names:
                errors.append(f"links[{i}].name: duplicate link name {link.name!r}")
            else:
                names.add(link.name)
        s(self, "links", links)
        s(self, "mount_xyz", _vec3(self.mount_xyz, "mount_xyz", errors))
        s(self, "mount_rpy", _vec3(self.mount_rpy, "mount_rpy", errors))
        s(self, "ee_xyz", _vec3(self.ee_xyz, "ee_xyz", errors))
        s(self, "gravity", _scalar(self.gravity, "gravity", errors, nonnegative=True))
        if self.source is not None and not (isinstance(self.source, str) and len(self.source) <= 20000):
            errors.append(f"source: expected a string of at most 20000 characters, got {type(self.source).__name__}"
                          + (f" of {len(self.source)}" if isinstance(self.source, str) else ""))
        _raise(errors, "robot")

    # ------------------------------------------------------------------ dims
    @property
    def n_links(self) -> int:
        """Number of arm links n."""
        return len(self.links)

    @property
    def nq(self) -> int:
        """Number of generalized coordinates, 3 + n."""
        return 3 + len(self.links)

    # ---------------------------------------------------------------- limits
    def position_limits(self) -> np.ndarray:
        """The arm joints' ranges.

        Returns
        -------
        (n, 2) ndarray
            [lower, upper] per arm joint in chain order (q[3:]); -inf, inf where none is given.
        """
        return np.array([link.position_limits if link.position_limits is not None else (-np.inf, np.inf)
                         for link in self.links], dtype=float)

    def effort_limits(self) -> np.ndarray:
        """The actuators' torque limits in mobman's actuator order.

        Returns
        -------
        (2 + n,) ndarray
            [right wheel, left wheel, arm joints...] in N m (N for a prismatic joint); inf
            where none is given. Usable as ``[actuators] saturation``.
        """
        w = np.inf if self.base.wheel_effort_limit is None else self.base.wheel_effort_limit
        return np.array([w, w] + [np.inf if link.effort_limit is None else link.effort_limit
                                  for link in self.links], dtype=float)

    def velocity_limits(self) -> np.ndarray:
        """The actuators' rate limits in the same order (rad/s, m/s; inf where none is given).

        Returns
        -------
        (2 + n,) ndarray
        """
        w = np.inf if self.base.wheel_velocity_limit is None else self.base.wheel_velocity_limit
        return np.array([w, w] + [np.inf if link.velocity_limit is None else link.velocity_limit
                                  for link in self.links], dtype=float)

    # ------------------------------------------------------------- TOML I/O
    def to_dict(self) -> dict[str, Any]:
        """Return the description as plain nested dicts and lists (TOML-ready)."""
        d = asdict(self)
        if d["source"] is None:
            del d["source"]
        # optional limits appear only when given (TOML has no null; an absent key reads back as None)
        d["base"] = {k: v for k, v in d["base"].items() if v is not None}
        d["links"] = [{k: v for k, v in link.items() if v is not None} for link in d["links"]]

        def lists(x: Any) -> Any:
            if isinstance(x, tuple):
                return [lists(v) for v in x]
            if isinstance(x, list):
                return [lists(v) for v in x]
            if isinstance(x, dict):
                return {k: lists(v) for k, v in x.items()}
            return x

        return lists(d)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "RobotSpec":
        """Build a RobotSpec from nested mappings, rejecting unknown keys.

        Raises
        ------
        ValueError
            On unknown or missing keys or invalid values; the message names every field.
        """
        from dataclasses import MISSING

        errors: list[str] = []

        def check_keys(d: Any, klass: type, where: str) -> dict[str, Any]:
            if not isinstance(d, Mapping):
                errors.append(f"{where or 'robot'}: expected a table, got {type(d).__name__}")
                return {}
            allowed = {f.name for f in fields(klass)}
            out = {}
            for k, v in d.items():
                if k not in allowed:
                    errors.append(f"{where}{k}: unknown key (allowed: {', '.join(sorted(allowed))})")
                else:
                    out[k] = v
            for f in fields(klass):
                if f.default is MISSING and f.default_factory is MISSING and f.name not in out:
                    errors.append(f"{where}{f.name}: missing required key")
            return out

        def build(klass: type, kw: dict[str, Any], prefix: str) -> Any:
            try:
                obj = klass.__new__(klass)
                for f in fields(klass):
                    object.__setattr__(obj, f.name, kw.get(f.name, f.default))
                obj._normalize(prefix, errors)
                return obj
            except Exception as exc:  # noqa: BLE001 - reported with its field
                errors.append(f"{prefix.rstrip('.')}: {exc}")
                return None

        top = check_keys(data, cls, "")
        base_obj = None
        if "base" in top:
            n_err = len(errors)
            kw = check_keys(top["base"], DiffDriveBase, "base.")
            if len(errors) == n_err:
                base_obj = build(DiffDriveBase, kw, "base.")
        raw_links = top.get("links", [])
        if not isinstance(raw_links, list):
            errors.append(f"links: expected an array of tables, got {type(raw_links).__name__}")
            raw_links = []
        elif len(raw_links) > MAX_LINKS:
            errors.append(f"links: expected at most {MAX_LINKS} links, got {len(raw_links)}")
            raw_links = []
        links = []
        for i, raw in enumerate(raw_links):
            n_err = len(errors)
            kw = check_keys(raw, Link, f"links[{i}].")
            if len(errors) == n_err:
                links.append(build(Link, kw, f"links[{i}]."))
        rest = {k: v for k, v in top.items() if k not in ("base", "links")}
        if errors:  # collect the top-level fields' problems too, then report all at once
            for k in ("mount_xyz", "mount_rpy", "ee_xyz"):
                if k in rest:
                    _vec3(rest[k], k, errors)
            if "gravity" in rest:
                _scalar(rest["gravity"], "gravity", errors, nonnegative=True)
            if "name" in rest and not _valid_name(rest["name"]):
                errors.append(f"name: expected a non-empty printable string of at most 100 characters, "
                              f"got {rest['name']!r:.60}")
        _raise(errors, "robot description")
        return cls(base=base_obj, links=tuple(links), **rest)  # type: ignore[arg-type]

    def to_toml(self) -> str:
        """Serialize to a TOML string (exact round trip with :meth:`from_toml`)."""
        import tomli_w

        return tomli_w.dumps(self.to_dict())

    @classmethod
    def from_toml(cls, text: str) -> "RobotSpec":
        """Parse a TOML string into a RobotSpec."""
        from mobman._io import parse_toml

        return cls.from_dict(parse_toml(text, "robot description"))

    def save(self, path: str | Path) -> None:
        """Write the description to a TOML file atomically."""
        from mobman._io import atomic_write_text

        atomic_write_text(Path(path), self.to_toml())

    @classmethod
    def load(cls, path: str | Path, *, what: str = "robot file") -> "RobotSpec":
        """Load a description from a TOML file.

        Parameters
        ----------
        path : path
        what : str
            How errors name the file's origin (e.g. ``"robot.file"`` for a scenario's field).

        Raises
        ------
        ValueError
            Naming the file: missing, not a regular file, too large, not UTF-8 or invalid content.
        """
        from mobman._io import read_text_file

        text = read_text_file(path, what)
        try:
            return cls.from_toml(text)
        except ValueError as exc:
            raise ValueError(f"{what} {path}: {exc}") from None

    def replace(self, **changes: Any) -> "RobotSpec":
        """Return a copy with some top-level fields changed (validated again)."""
        return replace(self, **changes)

    def digest(self) -> str:
        """A stable hash of the whole description (inertias included).

        The model cache is keyed by geometry only (see :class:`mobman.Model`), so robots that
        differ in inertial parameters share generated code.
        """
        blob = json.dumps(self.to_dict(), sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:16]


# ---------------------------------------------------------------- DH support
def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def rpy_from_matrix(rot: np.ndarray) -> Vec3:
    """Roll-pitch-yaw (URDF convention, R = Rz(yaw) Ry(pitch) Rx(roll)) of a rotation matrix.

    Parameters
    ----------
    rot : (3, 3) array_like
        A rotation matrix.

    Returns
    -------
    tuple of 3 float
        (roll, pitch, yaw) in radians.
    """
    r = np.asarray(rot, dtype=float)
    pitch = math.atan2(-r[2, 0], math.hypot(r[0, 0], r[1, 0]))
    if abs(math.cos(pitch)) < 1e-12:
        roll = 0.0
        yaw = math.atan2(-r[0, 1], r[1, 1])
    else:
        roll = math.atan2(r[2, 1], r[2, 2])
        yaw = math.atan2(r[1, 0], r[0, 0])
    return (roll, pitch, yaw)


def links_from_dh(rows: Sequence[Mapping[str, Any]], *, convention: str = "modified"
                  ) -> tuple[tuple[Link, ...], Vec3, Vec3]:
    """Build links from Denavit-Hartenberg rows.

    Parameters
    ----------
    rows : sequence of mappings
        One per link with keys ``a``, ``alpha``, ``d``, ``offset`` (joint angle offset,
        default 0), ``name``, ``mass``, ``com`` and ``inertia`` (about the CoM), the
        latter two expressed in the link's DH frame.
    convention : {"modified", "standard"}
        Craig's modified DH (T = Rx(alpha) Tx(a) Rz(theta) Tz(d)) or standard DH
        (T = Rz(theta) Tz(d) Tx(a) Rx(alpha)).

    Returns
    -------
    links : tuple of Link
        The links in this package's joint-origin form.
    ee_xyz, ee_rpy : tuple of 3 float
        End-effector point in the last link frame and the rotation of the last DH frame
        relative to it (zero for modified DH).
    """
    if convention not in ("modified", "standard"):
        raise ValueError(f"convention: expected 'modified' or 'standard', got {convention!r}")
    links = []
    prev_fixed = np.eye(4)
    ee = np.zeros(3)
    ee_rpy: Vec3 = (0.0, 0.0, 0.0)
    for i, row in enumerate(rows):
        a = float(row.get("a", 0.0))
        alpha = float(row.get("alpha", 0.0))
        d = float(row.get("d", 0.0))
        off = float(row.get("offset", 0.0))
        if convention == "modified":
            origin = np.eye(4)
            origin[:3, :3] = _rot_x(alpha) @ _rot_z(off)
            origin[:3, 3] = [a, -math.sin(alpha) * d, math.cos(alpha) * d]
            com = np.asarray(row["com"], float)
            inertia = np.asarray(row["inertia"], float)
        else:
            # joint frame J_i = DH frame_{i-1} * Rz(q_i); the link's DH frame is J_i * F_i
            origin = prev_fixed.copy()
            origin[:3, :3] = origin[:3, :3] @ _rot_z(off)
            fixed = np.eye(4)
            fixed[:3, :3] = _rot_x(alpha)
            fixed[:3, 3] = [a, 0.0, d]
            com = fixed[:3, :3] @ np.asarray(row["com"], float) + fixed[:3, 3]
            rf = fixed[:3, :3]
            inertia = rf @ np.asarray(row["inertia"], float) @ rf.T
            prev_fixed = fixed
            ee = fixed[:3, 3]
            ee_rpy = rpy_from_matrix(rf)
        links.append(Link(name=str(row.get("name", f"link{i + 1}")), mass=row["mass"],
                          com=tuple(com), inertia=tuple(map(tuple, inertia)),
                          origin_xyz=tuple(origin[:3, 3]),
                          origin_rpy=rpy_from_matrix(origin[:3, :3]), axis=(0.0, 0.0, 1.0)))
    return tuple(links), tuple(float(x) for x in ee), ee_rpy  # type: ignore[return-value]
