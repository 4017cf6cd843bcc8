"""The bodies of a 3D scene (:class:`Geometry`, :class:`Visual`, :class:`Body`) and the
transforms both scene builders use (:mod:`mobman.viz.scene` for shapes from the robot
description, :mod:`mobman.viz.urdf_scene` for a URDF's meshes)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

# the transforms live in robots/kinematics.py (the collision model uses them too); importable from here
from mobman.robots.kinematics import axis_rotations, base_transforms  # noqa: F401

__all__ = ["Geometry", "Visual", "Body", "axis_rotations", "base_transforms"]


@dataclass(frozen=True, eq=False)
class Geometry:
    """A shape in its own frame: ``box`` (size), ``cylinder`` (radius, length; axis z),
    ``sphere`` (radius) or ``mesh`` (vertices, faces)."""

    kind: str
    size: tuple[float, ...] = ()
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None
    label: str = ""
    normals: np.ndarray | None = None

    @classmethod
    def box(cls, size: Sequence[float]) -> "Geometry":
        """A box of edge lengths ``size`` (x, y, z), centred on the origin."""
        return cls("box", tuple(float(s) for s in size))

    @classmethod
    def cylinder(cls, radius: float, length: float) -> "Geometry":
        """A cylinder along z, centred on the origin (URDF's convention)."""
        return cls("cylinder", (float(radius), float(length)))

    @classmethod
    def sphere(cls, radius: float) -> "Geometry":
        """A sphere on the origin."""
        return cls("sphere", (float(radius),))

    @classmethod
    def mesh(cls, vertices: np.ndarray, faces: np.ndarray, label: str = "",
             normals: np.ndarray | None = None) -> "Geometry":
        """A triangle mesh: (V, 3) vertices, (F, 3) vertex indices, optional (V, 3) unit normals."""
        return cls("mesh", (), np.asarray(vertices, dtype=np.float32), np.asarray(faces, dtype=np.uint32), label,
                   None if normals is None else np.asarray(normals, dtype=np.float32))

    @property
    def triangles(self) -> int:
        """Triangles of a mesh (0 for the shapes, which the viewer tessellates)."""
        return 0 if self.faces is None else int(len(self.faces))


@dataclass(frozen=True, eq=False)
class Visual:
    """A geometry placed in its body's frame (``pose``, 4x4) with an RGBA colour."""

    geometry: Geometry
    pose: np.ndarray
    color: tuple[float, ...] = (0.7, 0.7, 0.72, 1.0)


@dataclass(frozen=True, eq=False)
class Body:
    """A rigid body of the robot (a URDF link, or a part of the shapes' robot) and its visuals."""

    name: str
    visuals: tuple[Visual, ...]
