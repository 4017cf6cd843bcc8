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
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

# the parts and their checks live in parts.py; JOINT_TYPES, MAX_LINKS and join_errors stay importable from here
from mobman.robots.parts import (JOINT_TYPES, MAX_LINKS, DiffDriveBase, Link, Mat3, Vec3,  # noqa: F401
                                 _raise, _scalar, _valid_name, _vec3, join_errors)

__all__ = ["DiffDriveBase", "Link", "RobotSpec", "links_from_dh", "rpy_from_matrix"]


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
