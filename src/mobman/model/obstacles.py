"""Obstacles in the world: a sphere, a box or a cylinder at a fixed pose.

An :class:`Obstacle` is data, checked when it is made, every problem at once with its field
path (``scene.obstacles[2].size: expected a positive radius, got -1``). The scenario table
``[[scene.obstacles]]`` (:mod:`mobman.scenarios.scene_table`) reads into it through
:func:`check_obstacle`; the collision model (:mod:`mobman.model.collision`) measures the
robot's distance to it; :meth:`Obstacle.to_dict` is what a run's metadata, its
``metrics.json`` and the report's 3D view read. This module does not need coal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Mapping

import numpy as np

from mobman.robots._urdf_xml import pose as _pose, rpy_matrix as _rpy
from mobman.robots.parts import join_errors

__all__ = ["Obstacle", "SHAPES", "MAX_OBSTACLES", "check_obstacle"]

SHAPES = ("sphere", "box", "cylinder")
"""The obstacles' shapes."""

MAX_OBSTACLES = 64
"""Most obstacles in a scene."""

_MAX_COORD = 1e4          # m: positions and sizes beyond this are typing errors
_SIZE_WHAT = {"sphere": "a positive radius", "box": "3 positive edge lengths [lx, ly, lz]",
              "cylinder": "2 positive numbers [radius, length]"}


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def _got(v: Any) -> str:
    if isinstance(v, Mapping):
        return "a table"
    if isinstance(v, (bool, np.bool_)):
        return f"a boolean ({'true' if v else 'false'})"
    if isinstance(v, str):
        return f"a string {v[:40]!r}"
    if isinstance(v, (list, tuple)):
        return f"an array of {len(v)}" if not all(_is_number(x) for x in v) or not v else \
            "[" + ", ".join(f"{float(x):g}" for x in v[:6]) + "]"
    if _is_number(v):
        return f"{float(v):g}"
    return f"a {type(v).__name__}"


def _vector(v: Any, n: int, path: str, what: str, errors: list[str], positive: bool = False) -> tuple | None:
    ok = (isinstance(v, (list, tuple)) and len(v) == n and all(_is_number(x) for x in v)
          and all(math.isfinite(float(x)) and abs(float(x)) <= _MAX_COORD for x in v)
          and (not positive or all(float(x) > 0 for x in v)))
    if not ok:
        errors.append(f"{path}: expected {what}, got {_got(v)}")
        return None
    return tuple(float(x) for x in v)


def _checked(shape: Any, position: Any, size: Any, rpy: Any, name: Any, path: str,
             errors: list[str]) -> dict[str, Any]:
    """The fields in their typed form, problems appended to ``errors``."""
    out: dict[str, Any] = {"shape": shape, "position": position, "size": size, "rpy": rpy, "name": name}
    if not (isinstance(shape, str) and shape in SHAPES):
        errors.append(f"{path}.shape: expected one of {', '.join(repr(s) for s in SHAPES)}, got {_got(shape)}")
        shape = None
    out["position"] = _vector(position, 3, f"{path}.position", "3 finite numbers [x, y, z] in m",
                              errors) or position
    out["rpy"] = _vector(rpy, 3, f"{path}.rpy", "3 finite numbers [roll, pitch, yaw] in rad", errors) or rpy
    if shape == "sphere":
        r = size[0] if isinstance(size, (list, tuple)) and len(size) == 1 else size
        if _is_number(r) and math.isfinite(float(r)) and 0 < float(r) <= _MAX_COORD:
            out["size"] = float(r)
        else:
            errors.append(f"{path}.size: expected {_SIZE_WHAT['sphere']}, got {_got(size)}")
    elif shape is not None:
        n = 3 if shape == "box" else 2
        out["size"] = _vector(size, n, f"{path}.size", _SIZE_WHAT[shape], errors, positive=True) or size
    if name is not None and not (isinstance(name, str) and 0 < len(name) <= 100 and name.isprintable()):
        errors.append(f"{path}.name: expected a non-empty printable string of at most 100 characters, "
                      f"got {_got(name)}")
    return out


@dataclass(frozen=True, kw_only=True)
class Obstacle:
    """A fixed obstacle in the world.

    Parameters
    ----------
    shape : {"sphere", "box", "cylinder"}
    position : 3 floats
        The shape's centre in the world, m.
    size : float or tuple of float
        A sphere's radius (a number, or an array of one); a box's edge lengths [lx, ly, lz];
        a cylinder's [radius, length], the length along its own z axis.
    rpy : 3 floats
        Roll, pitch, yaw of the shape's frame in the world (as in URDF), rad; default 0.
    name : str, optional
        How messages and metrics name it (default ``obstacle <index>``).

    Raises
    ------
    ValueError
        Every problem at once, each ``obstacle.field: expected X, got Y``.
    """

    shape: str
    position: tuple[float, float, float]
    size: float | tuple[float, ...]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    name: str | None = None

    def __post_init__(self) -> None:
        errors: list[str] = []
        typed = _checked(self.shape, self.position, self.size, self.rpy, self.name, "obstacle", errors)
        if errors:
            raise ValueError(join_errors(errors))
        for k, v in typed.items():
            object.__setattr__(self, k, v)

    @classmethod
    def from_dict(cls, data: Any, path: str = "obstacle") -> "Obstacle":
        """An obstacle from a table (``shape``, ``position``, ``size``, optional ``rpy`` and ``name``).

        Parameters
        ----------
        data : mapping
        path : str
            The table's field path, for the messages.

        Returns
        -------
        Obstacle

        Raises
        ------
        ValueError
            Every problem at once, with its field path.
        """
        errors: list[str] = []
        out = check_obstacle(data, path, errors)
        if errors:
            raise ValueError(join_errors(errors))
        return out

    def to_dict(self) -> dict[str, Any]:
        """The obstacle as a plain table (what :meth:`from_dict` reads; ``rpy`` and ``name`` when set).

        Returns
        -------
        dict
            ``shape``, ``position``, ``size`` (a number for a sphere, else a list), ``rpy``, ``name``.
        """
        out: dict[str, Any] = {"shape": self.shape, "position": list(self.position),
                               "size": self.size if self.shape == "sphere" else list(self.size)}
        if any(self.rpy):
            out["rpy"] = list(self.rpy)
        if self.name is not None:
            out["name"] = self.name
        return out

    def pose(self) -> np.ndarray:
        """The shape's frame in the world, (4, 4).

        Returns
        -------
        (4, 4) ndarray
        """
        return _pose(_rpy(self.rpy), self.position)

    def bounding_radius(self) -> float:
        """The radius of the smallest sphere about :attr:`position` that holds the shape, m.

        Returns
        -------
        float
        """
        if self.shape == "sphere":
            return float(self.size)
        if self.shape == "box":
            return 0.5 * float(np.linalg.norm(self.size))
        return float(math.hypot(self.size[0], 0.5 * self.size[1]))


def check_obstacle(value: Any, path: str, errors: list[str]) -> Any:
    """Check one obstacle table; its problems appended to ``errors`` with their field paths.

    Parameters
    ----------
    value : mapping or Obstacle
    path : str
        The field path (``scene.obstacles[2]``).
    errors : list of str

    Returns
    -------
    Obstacle, or ``value`` itself when it has problems
    """
    if isinstance(value, Obstacle):
        return value
    if not isinstance(value, Mapping):
        errors.append(f"{path}: expected a table (shape, position, size, optional rpy, name), got {_got(value)}")
        return value
    known = [f.name for f in fields(Obstacle)]
    n = len(errors)
    for key in value:
        if key not in known:
            errors.append(f"{path}.{str(key)[:40]}: unknown key (allowed: {', '.join(sorted(known))})")
    missing = [key for key in ("shape", "position", "size") if key not in value]
    errors += [f"{path}.{key}: missing" for key in missing]
    found: list[str] = []
    typed = _checked(value.get("shape"), value.get("position"), value.get("size"),
                     value.get("rpy", (0.0, 0.0, 0.0)), value.get("name"), path, found)
    errors += [e for e in found if not any(e.startswith(f"{path}.{key}:") for key in missing)]
    if len(errors) > n:
        return value
    obj = Obstacle.__new__(Obstacle)
    for k, v in typed.items():
        object.__setattr__(obj, k, v)
    return obj
