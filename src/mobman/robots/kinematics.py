"""Forward kinematics of a robot description in numpy, many configurations at once.

The same kinematics as :mod:`mobman.model.derive` (the base on the ground, the mount, then
each link's joint origin and its rotation about, or translation along, its axis), batched
over rows of q. The 3D view (:mod:`mobman.viz.scene`, :mod:`mobman.viz.urdf_scene`) and the
collision model (:mod:`mobman.model.collision`) place bodies with it.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from mobman.robots._urdf_xml import pose as _pose, rpy_matrix as _rpy

__all__ = ["Chain", "axis_rotations", "base_transforms", "link_frames"]


def axis_rotations(axis: Sequence[float], angles: np.ndarray) -> np.ndarray:
    """Rotations by each of ``angles`` about the unit ``axis`` (Rodrigues), (F, 3, 3).

    Parameters
    ----------
    axis : 3 floats
        A unit vector.
    angles : (F,) ndarray

    Returns
    -------
    (F, 3, 3) ndarray
    """
    k = np.asarray(axis, dtype=float)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    s, c = np.sin(angles)[:, None, None], np.cos(angles)[:, None, None]
    return np.eye(3) + s * kx + (1 - c) * (kx @ kx)


def base_transforms(q: np.ndarray) -> np.ndarray:
    """mobman's base frame in the world for each row of q: (F, 4, 4).

    The origin on the ground (z = 0) under the axle midpoint (x, y), rotated by theta
    about the vertical.

    Parameters
    ----------
    q : (F, nq) or (nq,) ndarray

    Returns
    -------
    (F, 4, 4) ndarray
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    out = np.repeat(np.eye(4)[None], len(q), axis=0)
    c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
    out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1] = c, -s, s, c
    out[:, 0, 3], out[:, 1, 3] = q[:, 0], q[:, 1]
    return out


def link_frames(robot: Any, q: np.ndarray) -> np.ndarray:
    """World frames of the arm's links (after each joint's motion) per row of q: (F, n, 4, 4).

    Parameters
    ----------
    robot : RobotSpec
    q : (F, nq) or (nq,) ndarray

    Returns
    -------
    (F, n, 4, 4) ndarray
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    t = base_transforms(q) @ _pose(_rpy(robot.mount_rpy), robot.mount_xyz)[None]
    out = []
    for i, link in enumerate(robot.links):
        t = t @ _pose(_rpy(link.origin_rpy), link.origin_xyz)[None]
        m = np.repeat(np.eye(4)[None], len(q), axis=0)
        if link.joint == "prismatic":
            m[:, :3, 3] = q[:, 3 + i, None] * np.asarray(link.axis)[None]
        else:
            m[:, :3, :3] = axis_rotations(link.axis, q[:, 3 + i])
        t = t @ m
        out.append(t)
    return np.stack(out, axis=1)


class Chain:
    """The same kinematics for one configuration at a time, with the constant transforms made
    once (the collision model and the whole-body QP call it every control step).

    Parameters
    ----------
    robot : RobotSpec
    """

    def __init__(self, robot: Any) -> None:
        self.mount = _pose(_rpy(robot.mount_rpy), robot.mount_xyz)
        self.origins = [_pose(_rpy(ln.origin_rpy), ln.origin_xyz) for ln in robot.links]
        self.axes = np.array([ln.axis for ln in robot.links], dtype=float).reshape(-1, 3)
        self.prismatic = np.array([ln.joint == "prismatic" for ln in robot.links], dtype=bool)
        self._kx = [np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]]) for k in self.axes]

    def frames(self, q: np.ndarray) -> np.ndarray:
        """The base frame and each link's frame (after its joint) in the world: (n + 1, 4, 4).

        Parameters
        ----------
        q : (nq,) ndarray

        Returns
        -------
        (n + 1, 4, 4) ndarray
        """
        c, s = math.cos(q[2]), math.sin(q[2])
        t = np.array([[c, -s, 0.0, q[0]], [s, c, 0.0, q[1]], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
        out = np.empty((len(self.origins) + 1, 4, 4))
        out[0] = t
        t = t @ self.mount
        m = np.eye(4)
        for i, origin in enumerate(self.origins):
            v = float(q[3 + i])
            if self.prismatic[i]:
                m[:3, :3] = np.eye(3)
                m[:3, 3] = v * self.axes[i]
            else:
                kx = self._kx[i]
                m[:3, :3] = np.eye(3) + math.sin(v) * kx + (1.0 - math.cos(v)) * (kx @ kx)
                m[:3, 3] = 0.0
            t = t @ origin @ m
            out[i + 1] = t
        return out

    def angular_jacobian(self, frames: np.ndarray) -> np.ndarray:
        """d omega / d q_dot of the last link (world frame), (3, nq): the base's yaw about z, each
        revolute joint's world axis, zero for x, y and the prismatic joints.

        Parameters
        ----------
        frames : (n + 1, 4, 4) ndarray
            :meth:`frames` at the configuration.

        Returns
        -------
        (3, nq) ndarray
        """
        n = len(self.origins)
        J = np.zeros((3, n + 3))
        J[2, 2] = 1.0
        axes = np.einsum("lij,lj->li", frames[1:, :3, :3], self.axes)
        J[:, 3:] = np.where(self.prismatic[:, None], 0.0, axes).T
        return J
