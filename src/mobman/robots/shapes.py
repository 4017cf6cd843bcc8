"""Shapes made from a robot description, for a robot without meshes.

:func:`primitive_layout` says which shapes make up a robot that has no URDF and where they
sit: a box for the base over the axle, a disc of radius R per wheel at +-D (with a small
mark that shows its spin), per arm link a sphere at its joint (a box for a prismatic joint)
and a cylinder from its joint to the next one (or to the end effector), and a sphere at the
end effector. The 3D view draws them (:func:`mobman.viz.scene.primitive_bodies`) and the
collision model takes them as the robot's collision geometry
(:mod:`mobman.model.collision_geometry`), so both show the same robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mobman.robots._urdf_xml import pose as _pose, rpy_matrix as _rpy

__all__ = ["Shape", "ShapeBody", "primitive_layout"]


@dataclass(frozen=True, eq=False)
class Shape:
    """One shape in its body's frame.

    Attributes
    ----------
    role : str
        ``base``, ``wheel``, ``mark`` (the wheel's spin mark, drawn only), ``joint``, ``link`` or ``ee``.
    kind : str
        ``box`` (size: edge lengths), ``cylinder`` (radius, length; axis z) or ``sphere`` (radius).
    size : tuple of float
    pose : (4, 4) ndarray
        The shape's frame in its body's frame.
    """

    role: str
    kind: str
    size: tuple[float, ...]
    pose: np.ndarray


@dataclass(frozen=True, eq=False)
class ShapeBody:
    """A rigid body of shapes and where it rides.

    Attributes
    ----------
    name : str
        ``base``, ``wheel_right``, ``wheel_left`` or the arm link's name.
    carrier : int
        -1: the body moves with the base frame; i: with arm link i's frame (after its joint).
    offset : (4, 4) ndarray
        The body's frame in its carrier's frame.
    spin : int or None
        For a wheel, its index (0 right, 1 left): its spin turns the body about its y axis.
    shapes : tuple of Shape
    """

    name: str
    carrier: int
    offset: np.ndarray
    spin: int | None
    shapes: tuple[Shape, ...]


def primitive_layout(robot: Any) -> list[ShapeBody]:
    """The shapes of a robot drawn from its description.

    Parameters
    ----------
    robot : RobotSpec

    Returns
    -------
    list of ShapeBody
        The base, the right and left wheels, then one body per arm link.
    """
    b = robot.base
    r, d = b.wheel_radius, b.half_track
    length = max(2.4 * r, 1.1 * d)
    out = [ShapeBody("base", -1, np.eye(4), None,
                     (Shape("base", "box", (length, max(2 * d - 0.5 * r, 1.2 * d), 0.7 * r), _pose(pos=(0.0, 0.0, r))),))]
    spin_axis = _pose(_rpy((math.pi / 2, 0.0, 0.0)))       # the cylinder's z along the axle (y)
    for k, (side, sign) in enumerate((("wheel_right", -1.0), ("wheel_left", 1.0))):
        out.append(ShapeBody(side, -1, _pose(pos=(0.0, sign * d, r)), k,
                             (Shape("wheel", "cylinder", (r, 0.3 * r), spin_axis),
                              Shape("mark", "box", (0.9 * r, 0.32 * r, 0.12 * r),
                                    _pose(pos=(0.5 * r, sign * 0.16 * r, 0.0))))))
    scale = max(r, 0.05 * _reach(robot))
    for i, link in enumerate(robot.links):
        nxt = np.asarray(robot.links[i + 1].origin_xyz if i + 1 < len(robot.links) else robot.ee_xyz, dtype=float)
        shapes = [Shape("joint", "box", (0.5 * scale,) * 3, np.eye(4)) if link.joint == "prismatic"
                  else Shape("joint", "sphere", (0.3 * scale,), np.eye(4))]
        seg = float(np.linalg.norm(nxt))
        if seg > 1e-9:
            shapes.append(Shape("link", "cylinder", (0.16 * scale, seg), _segment_pose(nxt)))
        if i + 1 == len(robot.links):
            shapes.append(Shape("ee", "sphere", (0.22 * scale,), _pose(pos=nxt)))
        out.append(ShapeBody(link.name, i, np.eye(4), None, tuple(shapes)))
    return out


def _reach(robot: Any) -> float:
    total = float(np.linalg.norm(robot.mount_xyz)) + float(np.linalg.norm(robot.ee_xyz))
    return total + sum(float(np.linalg.norm(ln.origin_xyz)) for ln in robot.links)


def _segment_pose(v: np.ndarray) -> np.ndarray:
    """The pose of a z-axis cylinder spanning 0 -> v: centred at v/2, z along v."""
    z = v / np.linalg.norm(v)
    a = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(a, z)
    x /= np.linalg.norm(x)
    return _pose(np.column_stack([x, np.cross(z, x), z]), 0.5 * v)
