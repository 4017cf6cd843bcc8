"""The robot's collision geometry as coal shapes, each riding on one of the robot's frames.

:func:`robot_geometry` gives the shapes :class:`mobman.model.collision.CollisionModel`
measures: a URDF's ``<collision>`` elements when the robot was imported from a URDF that can
be found (:func:`mobman.robots.urdf_origin.find_urdf`): boxes, cylinders and spheres as
coal's primitives, meshes as coal's convex hulls (read by coal's loader: faster than a
triangle mesh, never nearer than the mesh itself); otherwise the shapes the 3D view draws
from the robot description (:func:`mobman.robots.shapes.primitive_layout`: the base box,
the wheel discs, a sphere per joint, a cylinder per link, a sphere at the end effector).

Each shape rides on a *carrier*: -1 the base frame (everything the import merged into the
base: casters, wheels, a fixed torso column), i the frame of arm link i after its joint
(a URDF link rides on the nearest chain joint above it; links behind locked joints ride
on that joint's carrier, at the locked values). Wheels ride on the base: their collision
shapes are discs about the axle, unchanged by the spin.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mobman.robots._urdf_xml import pose, rpy_matrix
from mobman.robots.kinematics import base_transforms, link_frames
from mobman.robots.shapes import primitive_layout

__all__ = ["RobotShape", "robot_geometry", "reference_q", "coal_shape"]


@dataclass(frozen=True, eq=False)
class RobotShape:
    """One collision shape of the robot.

    Attributes
    ----------
    name : str
        ``<link>_<k>`` (the k-th collision element of a URDF link, as Pinocchio names them)
        or ``<body>/<role>`` for shapes made from the description.
    carrier : int
        -1: the base frame; i: arm link i's frame.
    offset : (4, 4) ndarray
        The shape's frame in its carrier's frame.
    geometry : coal.CollisionGeometry
    kind : str
        ``sphere``, ``box``, ``cylinder`` or ``convex`` (a mesh's hull).
    center : (3,) ndarray
        The centre of a sphere holding the shape, in the carrier's frame.
    radius : float
        That sphere's radius.
    """

    name: str
    carrier: int
    offset: np.ndarray
    geometry: Any
    kind: str
    center: np.ndarray
    radius: float


def coal_shape(kind: str, size: Any) -> Any:
    """A coal primitive: ``sphere`` (radius), ``box`` (edge lengths), ``cylinder`` (radius, length; axis z).

    Parameters
    ----------
    kind : str
    size : float or sequence of float

    Returns
    -------
    coal.CollisionGeometry
    """
    import coal

    s = np.atleast_1d(np.asarray(size, dtype=float))
    if kind == "sphere":
        return coal.Sphere(float(s[0]))
    if kind == "box":
        return coal.Box(float(s[0]), float(s[1]), float(s[2]))
    if kind == "cylinder":
        return coal.Cylinder(float(s[0]), float(s[1]))
    raise ValueError(f"shape: expected sphere, box or cylinder, got {kind!r}")


def _shape(name: str, carrier: int, offset: np.ndarray, geometry: Any, kind: str) -> RobotShape:
    geometry.computeLocalAABB()
    center = offset[:3, :3] @ np.asarray(geometry.aabb_center, dtype=float) + offset[:3, 3]
    return RobotShape(name=name, carrier=carrier, offset=offset, geometry=geometry, kind=kind,
                      center=center, radius=float(geometry.aabb_radius))


def reference_q(robot: Any) -> np.ndarray:
    """The configuration at which the shapes are placed and self-contacts looked for.

    The base at the origin, every arm joint at 0 clipped into its limits.

    Parameters
    ----------
    robot : RobotSpec

    Returns
    -------
    (nq,) ndarray
    """
    q = np.zeros(robot.nq)
    lim = robot.position_limits()
    q[3:] = np.clip(0.0, lim[:, 0], lim[:, 1])
    return q


def robot_geometry(robot: Any, *, urdf: Any = None) -> tuple[list[RobotShape], str]:
    """The robot's collision shapes and a note saying where they came from.

    Parameters
    ----------
    robot : RobotSpec
    urdf : str or Path, optional
        The robot's URDF, when it is not where its import found it.

    Returns
    -------
    (list of RobotShape, str)

    Raises
    ------
    ValueError
        If a URDF is found but does not give the robot, or its collision shapes do not follow
        the robot's joints.
    """
    from mobman.robots.urdf_origin import find_urdf

    origin, note = find_urdf(robot.to_dict(), urdf)
    if origin is None:
        return _primitive_shapes(robot), f"shapes from the robot description ({note})"
    shapes, problems = _urdf_shapes(robot, origin)
    if not shapes:
        return _primitive_shapes(robot), f"shapes from the robot description ({origin.path.name} has no collision elements)"
    note = f"the <collision> elements of {origin.path.name}"
    if problems:
        note += "; left out: " + "; ".join(problems[:5]) + (f" (and {len(problems) - 5} more)"
                                                           if len(problems) > 5 else "")
    return shapes, note


def _primitive_shapes(robot: Any) -> list[RobotShape]:
    out = []
    for body in primitive_layout(robot):
        for s in body.shapes:
            if s.role == "mark":           # the wheel's spin mark: drawn, not a collision shape
                continue
            out.append(_shape(f"{body.name}/{s.role}", body.carrier, body.offset @ s.pose,
                              coal_shape(s.kind, s.size), s.kind))
    return out


def _floats(text: str | None, n: int, default: float) -> tuple[float, ...] | None:
    if text is None:
        return (default,) * n
    try:
        vals = tuple(float(v) for v in text.split())
    except ValueError:
        return None
    return vals if len(vals) == n and all(np.isfinite(vals)) else None


def _urdf_shapes(robot: Any, origin: Any) -> tuple[list[RobotShape], list[str]]:
    import coal

    from mobman.robots.urdf_origin import resolve_mesh, urdf_link_poses

    q0 = reference_q(robot)
    rng = np.random.default_rng(0)
    lim = robot.position_limits()
    q1 = q0.copy()
    q1[:3] = (0.3, -0.2, 0.7)
    q1[3:] = np.where(np.isfinite(lim).all(axis=1), rng.uniform(lim[:, 0], lim[:, 1]), rng.uniform(-1, 1, robot.n_links))
    qs = np.stack([q0, q1])
    fk = urdf_link_poses(origin, robot.to_dict(), qs, np.zeros((2, 2)))
    carriers = np.concatenate([base_transforms(qs)[:, None], link_frames(robot, qs)], axis=1)   # (2, n + 1, 4, 4)
    chain = list(fk.imp.chain)
    elems = {e.get("name"): e for e in fk.root.findall("link")}
    loader = coal.MeshLoader()
    out: list[RobotShape] = []
    problems: list[str] = []
    for link in fk.tree.order:
        carrier, up = -1, link
        while up != fk.tree.root:
            j = fk.tree.joints[fk.tree.parent_joint[up]]
            if j.name in chain:
                carrier = chain.index(j.name)
                break
            up = j.parent
        rel = np.linalg.inv(carriers[:, carrier + 1]) @ fk.world[link]             # (2, 4, 4)
        if not np.allclose(rel[0], rel[1], atol=1e-9):
            raise ValueError(f"urdf {origin.path.name}: link {link} does not move with the robot's "
                             f"{'base' if carrier < 0 else robot.links[carrier].name} (another chain?)")
        for k, col in enumerate(elems[link].findall("collision")):
            geom = col.find("geometry")
            name = f"{link}_{k}"
            if geom is None or len(geom) == 0:
                continue
            o = col.find("origin")
            rpy = _floats(o.get("rpy") if o is not None else None, 3, 0.0)
            xyz = _floats(o.get("xyz") if o is not None else None, 3, 0.0)
            g = geom[0]
            try:
                if rpy is None or xyz is None:
                    raise ValueError("its origin is not 3 numbers")
                shape, kind = _urdf_geometry(g, origin.path, loader, resolve_mesh)
            except (ValueError, OSError, RuntimeError) as exc:
                problems.append(f"{name}: {str(exc)[:120]}")
                continue
            out.append(_shape(name, carrier, rel[0] @ pose(rpy_matrix(rpy), xyz), shape, kind))
    return out, problems


def _urdf_geometry(g: Any, urdf: Any, loader: Any, resolve_mesh: Any) -> tuple[Any, str]:
    def positive(text: str | None, n: int) -> tuple[float, ...]:
        vals = _floats(text, n, float("nan")) if text is not None else None
        if vals is None or not all(v > 0 for v in vals):
            raise ValueError(f"{g.tag}: expected {n} positive number(s), got {str(text)[:40]!r}")
        return vals

    if g.tag == "box":
        return coal_shape("box", positive(g.get("size"), 3)), "box"
    if g.tag == "cylinder":
        return coal_shape("cylinder", positive(g.get("radius"), 1) + positive(g.get("length"), 1)), "cylinder"
    if g.tag == "sphere":
        return coal_shape("sphere", positive(g.get("radius"), 1)), "sphere"
    if g.tag == "mesh":
        fn = g.get("filename") or ""
        path = resolve_mesh(fn, urdf)
        if path is None:
            raise ValueError(f"mesh {fn[-80:]} not found")
        scale = _floats(g.get("scale"), 3, 1.0)
        if scale is None:
            raise ValueError("mesh scale: expected 3 numbers")
        bvh = loader.load(str(path), np.asarray(scale, dtype=float))
        if bvh.num_vertices < 4:
            raise ValueError(f"mesh {path.name}: fewer than 4 vertices")
        bvh.buildConvexHull(True, "Qt")
        return bvh.convex, "convex"
    raise ValueError(f"unknown geometry <{g.tag}>")
