"""Forward kinematics of a robot description in numpy, many configurations at once.

The same kinematics as :mod:`mobman.model.derive` (the base on the ground, the mount, then
each link's joint origin and its rotation about, or translation along, its axis), batched
over rows of q. The 3D view (:mod:`mobman.viz.scene`, :mod:`mobman.viz.urdf_scene`) and the
collision model (:mod:`mobman.model.collision`) place bodies with it.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from mobman.robots._urdf_xml import pose as _pose, rpy_matrix as _rpy

__all__ = ["axis_rotations", "base_transforms", "link_frames"]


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
