"""Which URDF a robot came from, and its links' world poses at configurations.

:func:`find_urdf` says which URDF a run's robot came from (``RobotSpec.source``, written by
:func:`mobman.robots.urdf_import.import_urdf`): the file is looked for where it was given, then
among example-robot-data's robots. :func:`resolve_mesh` finds a mesh file named by a URDF:
``package://PKG/...`` against an ancestor folder of the URDF named PKG (or
``$ROS_PACKAGE_PATH``), ``file://`` and relative paths against the URDF's folder.
:func:`urdf_link_poses` is forward kinematics over the whole tree: the chain joints at q, the
locked joints at their values, the wheels at their spin angle. The 3D view
(:mod:`mobman.viz.urdf_scene`: visuals) and the collision model
(:mod:`mobman.model.collision_geometry`: collision elements) both place a URDF's links with it.
"""

from __future__ import annotations

import os
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from mobman.robots._urdf_xml import UrdfJoint, UrdfTree, parse_urdf, pose, read_urdf
from mobman.robots.kinematics import axis_rotations, base_transforms

__all__ = ["UrdfOrigin", "UrdfPoses", "find_urdf", "resolve_mesh", "urdf_link_poses", "urdf_poser"]

_SOURCE = re.compile(r"^imported from the URDF (?P<file>.+) \(ee_link (?P<ee>.+)\)$")


@dataclass(frozen=True)
class UrdfOrigin:
    """Where a run's robot came from: the URDF and what its import was told.

    Parameters
    ----------
    path : Path
        The URDF file.
    ee_link : str
        The import's end-effector link.
    lock : dict of str to float
        The locked joints and their values (as the import recorded them).
    wheel_radius : float or None
        R when it was given to the import.
    """

    path: Path
    ee_link: str
    lock: Mapping[str, float]
    wheel_radius: float | None = None


def find_urdf(robot: Mapping[str, Any], urdf: str | Path | None = None) -> tuple[UrdfOrigin | None, str]:
    """The URDF a run's robot was imported from, and a note saying how (or why none).

    Parameters
    ----------
    robot : mapping
        The run's robot (``metadata["robot"]``, a :meth:`RobotSpec.to_dict`).
    urdf : str or Path, optional
        The URDF file, when the caller knows it (``mobman report --urdf``).

    Returns
    -------
    (UrdfOrigin or None, str)
        None when the robot was not imported from a URDF, or its file is not found.
    """
    source = str(robot.get("source") or "")
    lines = source.splitlines()
    m = _SOURCE.match(lines[0]) if lines else None
    if m is None:
        if urdf is not None:
            return None, "the robot was not imported from a URDF (RobotSpec.source says so), so --urdf is ignored"
        return None, "the robot was not imported from a URDF"
    lock: dict[str, float] = {}
    radius = None
    for line in lines[1:]:
        if line.startswith("locked: "):
            for item in line[len("locked: "):].split(", "):
                name, _, value = item.partition(" = ")
                try:
                    lock[name] = float(value)
                except ValueError:
                    pass
        elif line.startswith("wheels: ") and "(given)" in line:
            rm = re.search(r"R = ([0-9.eE+-]+) m", line)
            radius = float(rm.group(1)) if rm else None
    if urdf is not None:
        path = Path(urdf)
        if not path.is_file():
            raise FileNotFoundError(f"urdf: no such file {str(path)[:200]}")
    else:
        path = _locate(m.group("file"))
        if path is None:
            return None, (f"{m.group('file')} (the robot's URDF) was not found: give it with --urdf "
                          "(or urdf= to write_report)")
    return UrdfOrigin(path=path, ee_link=m.group("ee"), lock=lock, wheel_radius=radius), f"meshes from {path.name}"


def _locate(name: str) -> Path | None:
    p = Path(name)
    if p.is_absolute() and p.is_file():
        return p
    try:
        from mobman.robots import example_robot_data_file

        return example_robot_data_file(p.name)
    except (ModuleNotFoundError, FileNotFoundError, ValueError):
        return None


def resolve_mesh(filename: str, urdf: Path) -> Path | None:
    """The file a URDF names (``package://``, ``file://`` or relative to the URDF), or None if none is found.

    Parameters
    ----------
    filename : str
    urdf : Path
        The URDF file.

    Returns
    -------
    Path or None
    """
    if filename.startswith("package://"):
        pkg, _, rest = filename[len("package://"):].partition("/")
        roots = [a for a in urdf.resolve().parents if a.name == pkg]
        roots += [Path(d) / pkg for d in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if d]
        for r in roots:
            if (r / rest).is_file():
                return r / rest
        return None
    if filename.startswith("file://"):
        filename = filename[len("file://"):]
    p = Path(filename)
    p = p if p.is_absolute() else urdf.parent / p
    return p if p.is_file() else None


def _motions(j: UrdfJoint, values: np.ndarray) -> np.ndarray:
    """The joint's motion for each value, (F, 4, 4)."""
    out = np.repeat(np.eye(4)[None], len(values), axis=0)
    if j.type == "prismatic":
        out[:, :3, 3] = values[:, None] * j.axis[None, :]
    elif j.type in ("revolute", "continuous"):
        out[:, :3, :3] = axis_rotations(j.axis, values)
    return out


@dataclass(frozen=True, eq=False)
class UrdfPoses:
    """A URDF's tree and its links' world poses.

    Attributes
    ----------
    imp : UrdfImport
        The import that gave the run's robot (its chain, locked joints, wheels, base pose).
    root : xml.etree.ElementTree.Element
        The URDF's ``<robot>`` element.
    tree : UrdfTree
        Links and joints (``tree.order``: breadth first from the root).
    world : dict of str to (F, 4, 4) ndarray
        Every link's world pose at each configuration.
    """

    imp: Any
    root: ET.Element
    tree: UrdfTree
    world: dict[str, np.ndarray]


def urdf_link_poses(origin: UrdfOrigin, robot: Mapping[str, Any], q: np.ndarray,
                    wheel_angles: np.ndarray) -> UrdfPoses:
    """Every link of the URDF at each row of q (forward kinematics over the whole tree).

    Parameters
    ----------
    origin : UrdfOrigin
        The URDF and its import's arguments (:func:`find_urdf`).
    robot : mapping
        The run's robot (``RobotSpec.to_dict()``); its links must be the import's chain.
    q : (F, nq) ndarray
    wheel_angles : (F, 2) ndarray
        Right and left wheel spin angles (rad; positive rolls forward).

    Returns
    -------
    UrdfPoses

    Raises
    ------
    ValueError
        If the URDF does not give the robot (another chain), or cannot be read.
    """
    from mobman.robots.parts import DiffDriveBase
    from mobman.robots.urdf_import import import_urdf

    spec_links = [ln["name"] for ln in robot.get("links", [])]
    kwargs: dict[str, Any] = {"ee_link": origin.ee_link, "lock": dict(origin.lock)}
    if origin.wheel_radius is not None:
        kwargs["wheel_radius"] = origin.wheel_radius
    try:
        imp = import_urdf(origin.path, **kwargs)
    except ValueError:
        b = robot.get("base", {})
        imp = import_urdf(origin.path, ee_link=origin.ee_link, lock=dict(origin.lock),
                          base=DiffDriveBase(**b), mount_xyz=tuple(robot.get("mount_xyz", (0, 0, 0))),
                          mount_rpy=tuple(robot.get("mount_rpy", (0, 0, 0))))
    if [ln.name for ln in imp.spec.links] != spec_links:
        raise ValueError(f"urdf {origin.path.name}: its chain {[ln.name for ln in imp.spec.links]} is not the "
                         f"run's robot's {spec_links}")
    root_elem = read_urdf(origin.path)
    _, links, joints = parse_urdf(root_elem)
    tree = UrdfTree(links, joints)
    return UrdfPoses(imp=imp, root=root_elem, tree=tree, world=_tree_poses(imp, tree, joints, q, wheel_angles))


def urdf_poser(origin: UrdfOrigin, robot: Mapping[str, Any]
               ) -> tuple[UrdfPoses, Callable[[np.ndarray, np.ndarray], dict[str, np.ndarray]]]:
    """The URDF read once, and a function of its links' world poses at any configurations.

    Parameters
    ----------
    origin : UrdfOrigin
        The URDF and its import's arguments (:func:`find_urdf`).
    robot : mapping
        The run's robot (``RobotSpec.to_dict()``).

    Returns
    -------
    (UrdfPoses, callable)
        The tree at the robot's zero configuration, and ``poses(q (F, nq), wheel_angles (F, 2))
        -> {link: (F, 4, 4)}`` (what :func:`urdf_link_poses` computes, without reading the
        URDF again: ``mobman run --view`` poses each streamed sample).

    Raises
    ------
    ValueError
        As :func:`urdf_link_poses`.
    """
    n = 3 + len(robot.get("links", []))
    fk = urdf_link_poses(origin, robot, np.zeros((1, n)), np.zeros((1, 2)))
    joints = parse_urdf(fk.root)[2]

    def poses(q: np.ndarray, wheel_angles: np.ndarray) -> dict[str, np.ndarray]:
        return _tree_poses(fk.imp, fk.tree, joints, np.atleast_2d(q), np.atleast_2d(wheel_angles))

    return fk, poses


def _tree_poses(imp: Any, tree: UrdfTree, joints: Mapping[str, Any], q: np.ndarray,
                wheel_angles: np.ndarray) -> dict[str, np.ndarray]:
    n_frames = len(q)
    values: dict[str, np.ndarray] = {jn: np.full(n_frames, float(v)) for jn, v in imp.locked.items()}
    for i, jn in enumerate(imp.chain):
        values[jn] = np.asarray(q[:, 3 + i], dtype=float)
    if imp.wheels is not None:
        for k, jn in enumerate(imp.wheels):
            values[jn] = imp.wheel_signs[k] * np.asarray(wheel_angles[:, k], dtype=float)
    pos, rot = imp.base_pose
    t_base_in_root = pose(np.asarray(rot), pos)
    t_root = base_transforms(q) @ np.linalg.inv(t_base_in_root)[None]
    world: dict[str, np.ndarray] = {tree.root: t_root}
    for link in tree.order[1:]:
        j = joints[tree.parent_joint[link]]
        v = values.get(j.name, np.zeros(n_frames))
        world[link] = world[j.parent] @ j.origin[None] @ _motions(j, v)
    return world
