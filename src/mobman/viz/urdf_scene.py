"""A robot's URDF visuals as 3D-view bodies: meshes (STL, DAE, OBJ), boxes, cylinders, spheres.

:func:`urdf_bodies` reads the ``<visual>`` elements of every link (through the same
untrusted-data reader as the import, :mod:`mobman._urdf_xml`), loads the meshes with
trimesh (``mobman[viz]``), decimates them to a triangle budget with fast-simplification,
and returns one :class:`~mobman.viz.scene.Body` per link that has a visual, with the link
poses of every frame: forward kinematics over the whole tree, the chain joints at the
run's q, the locked joints at their values, the wheels at their spin angle.

:func:`find_urdf` says which URDF a run's robot came from (``RobotSpec.source``, written by
:func:`mobman.urdf_import.import_urdf`): the file is looked for where it was given, then
among example-robot-data's robots. A mesh is resolved from ``package://PKG/...`` against
an ancestor folder of the URDF named PKG (or ``$ROS_PACKAGE_PATH``), ``file://`` and
relative paths against the URDF's folder.
"""

from __future__ import annotations

import logging
import math
import os
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from mobman.robots._urdf_xml import UrdfJoint, UrdfTree, parse_urdf, pose, read_urdf, rpy_matrix
from mobman.viz.bodies import Body, Geometry, Visual, axis_rotations, base_transforms

__all__ = ["UrdfOrigin", "find_urdf", "urdf_bodies", "crease_normals", "MESH_SUFFIXES", "MAX_MESH_BYTES"]

log = logging.getLogger(__name__)

#: Mesh formats read (by suffix).
MESH_SUFFIXES = (".stl", ".dae", ".obj")

#: Largest mesh file read (64 MiB).
MAX_MESH_BYTES = 64 << 20

_GREY = (0.7, 0.7, 0.72, 1.0)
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


# ------------------------------------------------------------------ visuals
def _materials(root: ET.Element) -> dict[str, tuple[float, ...]]:
    out = {}
    for m in root.findall("material"):
        c = m.find("color")
        rgba = _rgba(c.get("rgba") if c is not None else None)
        if m.get("name") and rgba is not None:
            out[m.get("name")] = rgba
    return out


def _rgba(text: str | None) -> tuple[float, ...] | None:
    try:
        vals = tuple(float(v) for v in (text or "").split())
    except ValueError:
        return None
    if len(vals) != 4 or not all(0.0 <= v <= 1.0 for v in vals):
        return None
    return vals


def _floats(text: str | None, n: int, default: float) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in (text or "").split())
    except ValueError:
        vals = ()
    return vals if len(vals) == n and all(np.isfinite(vals)) else (default,) * n


def _resolve(filename: str, urdf: Path) -> Path | None:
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


def _load_mesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    if path.suffix.lower() not in MESH_SUFFIXES:
        raise ValueError(f"{path.name}: expected a mesh of {', '.join(MESH_SUFFIXES)}")
    if path.stat().st_size > MAX_MESH_BYTES:
        raise ValueError(f"{path.name}: larger than {MAX_MESH_BYTES >> 20} MiB")
    loaded = trimesh.load(str(path), force="mesh", process=True)
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise ValueError(f"{path.name}: no triangles")
    return np.asarray(loaded.vertices, dtype=np.float64), np.asarray(loaded.faces, dtype=np.int64)


def _decimate(vertices: np.ndarray, faces: np.ndarray, target: int) -> tuple[np.ndarray, np.ndarray]:
    if len(faces) <= target:
        return vertices, faces
    import fast_simplification

    v, f = fast_simplification.simplify(vertices.astype(np.float32), faces.astype(np.int32),
                                        target_reduction=1.0 - target / len(faces))
    return np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64)


def crease_normals(vertices: np.ndarray, faces: np.ndarray, crease: float = math.pi / 6
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split a mesh's vertices where faces meet at more than ``crease`` and give each a normal.

    Each corner's normal is the area-weighted mean of the normals of the faces around its
    vertex that lie within ``crease`` of its own face (smooth on curved surfaces, sharp on
    edges, as three.js's ``toCreasedNormals``); corners of one vertex with the same normal
    share one vertex again.

    Parameters
    ----------
    vertices : (V, 3) ndarray
    faces : (F, 3) ndarray of int
    crease : float
        Angle in radians.

    Returns
    -------
    (vertices (V', 3), faces (F, 3), normals (V', 3)) ndarrays
    """
    v, f = np.asarray(vertices, dtype=float), np.asarray(faces, dtype=np.int64)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])      # length: twice the area
    unit = fn / np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
    corners = f.ravel()                                                  # corner c = 3 * face + k
    order = np.argsort(corners, kind="stable")
    starts = np.searchsorted(corners[order], np.arange(len(v) + 1))
    counts = np.diff(starts)[corners]                                    # faces around each corner's vertex
    c_idx = np.repeat(np.arange(len(corners)), counts)
    offs = np.arange(len(c_idx)) - np.repeat(np.cumsum(counts) - counts, counts)
    g = order[starts[corners][c_idx] + offs] // 3                        # a face around the vertex
    keep = np.einsum("ij,ij->i", unit[c_idx // 3], unit[g]) >= math.cos(crease)
    normals = np.zeros((len(corners), 3))
    np.add.at(normals, c_idx[keep], fn[g[keep]])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    key = np.column_stack([corners, np.round(normals * 1000).astype(np.int64)])
    uniq, inverse = np.unique(key, axis=0, return_inverse=True)
    first = np.zeros(len(uniq), dtype=np.int64)
    first[inverse.ravel()[::-1]] = np.arange(len(corners))[::-1]
    return v[uniq[:, 0]], inverse.reshape(-1, 3), normals[first]


def _visuals(root: ET.Element, urdf: Path, links: Sequence[str], max_triangles: int,
             notes: list[str]) -> dict[str, list[Visual]]:
    """Each link's visuals; meshes decimated so that all of them have at most ``max_triangles``."""
    materials = _materials(root)
    raw: dict[str, list[tuple[Any, np.ndarray, tuple[float, ...], Any]]] = {}
    meshes: dict[tuple[str, tuple[float, ...]], tuple[np.ndarray, np.ndarray] | None] = {}
    elems = {e.get("name"): e for e in root.findall("link")}
    for name in links:
        for vis in elems[name].findall("visual"):
            geom = vis.find("geometry")
            if geom is None or len(geom) == 0:
                continue
            o = vis.find("origin")
            local = pose(rpy_matrix(_floats(o.get("rpy") if o is not None else None, 3, 0.0)),
                         _floats(o.get("xyz") if o is not None else None, 3, 0.0))
            mat = vis.find("material")
            color = None
            if mat is not None:
                c = mat.find("color")
                color = _rgba(c.get("rgba")) if c is not None else materials.get(mat.get("name") or "")
            g = geom[0]
            if g.tag == "mesh":
                fn = g.get("filename") or ""
                scale = _floats(g.get("scale"), 3, 1.0)
                key = (fn, scale)
                if key not in meshes:
                    path = _resolve(fn, urdf)
                    try:
                        if path is None:
                            raise ValueError("not found")
                        v, f = _load_mesh(path)
                        meshes[key] = (v * np.asarray(scale), f)
                    except ImportError:
                        raise
                    except Exception as exc:    # a broken mesh file: the link keeps its other visuals
                        notes.append(f"mesh {fn[-80:]} of link {name}: {str(exc)[:120]}")
                        meshes[key] = None
                if meshes[key] is not None:
                    raw.setdefault(name, []).append(("mesh", local, color or _GREY, key))
            elif g.tag == "box":
                raw.setdefault(name, []).append((Geometry.box(_floats(g.get("size"), 3, 0.05)), local,
                                                 color or _GREY, None))
            elif g.tag == "cylinder":
                r, h = _floats(g.get("radius"), 1, 0.02)[0], _floats(g.get("length"), 1, 0.02)[0]
                raw.setdefault(name, []).append((Geometry.cylinder(r, h), local, color or _GREY, None))
            elif g.tag == "sphere":
                raw.setdefault(name, []).append((Geometry.sphere(_floats(g.get("radius"), 1, 0.02)[0]), local,
                                                 color or _GREY, None))
    total = sum(len(m[1]) for m in meshes.values() if m is not None)
    geoms: dict[tuple[str, tuple[float, ...]], Geometry] = {}
    for key, m in meshes.items():
        if m is None:
            continue
        target = max(200, int(max_triangles * len(m[1]) / max(total, 1)))
        v, f, n = crease_normals(*_decimate(m[0], m[1], target))
        geoms[key] = Geometry.mesh(v, f, label=Path(key[0]).name, normals=n)
    out: dict[str, list[Visual]] = {}
    for name, items in raw.items():
        out[name] = [Visual(geometry=geoms[key] if kind == "mesh" else kind, pose=local, color=color)
                     for kind, local, color, key in items]
    return out


# ------------------------------------------------------------------ kinematics
def _motions(j: UrdfJoint, values: np.ndarray) -> np.ndarray:
    """The joint's motion for each value, (F, 4, 4)."""
    out = np.repeat(np.eye(4)[None], len(values), axis=0)
    if j.type == "prismatic":
        out[:, :3, 3] = values[:, None] * j.axis[None, :]
    elif j.type in ("revolute", "continuous"):
        out[:, :3, :3] = axis_rotations(j.axis, values)
    return out


def urdf_bodies(origin: UrdfOrigin, robot: Mapping[str, Any], q: np.ndarray, wheel_angles: np.ndarray, *,
                max_triangles: int) -> tuple[list[Body], np.ndarray, list[str]]:
    """The URDF's links with visuals and their world poses per frame.

    Parameters
    ----------
    origin : UrdfOrigin
        The URDF and its import's arguments (:func:`find_urdf`).
    robot : mapping
        The run's robot (``metadata["robot"]``); its links must be the import's chain.
    q : (F, nq) ndarray
        Coordinates at the frames.
    wheel_angles : (F, 2) ndarray
        Right and left wheel spin angles at the frames (rad; positive rolls forward).
    max_triangles : int
        Triangle budget of all meshes together.

    Returns
    -------
    (list of Body, (F, B, 4, 4) ndarray, list of str)
        The bodies, their world poses, and notes (meshes that could not be read).

    Raises
    ------
    ValueError
        If the URDF does not give the run's robot (another chain), or cannot be read.
    ImportError
        If trimesh or fast-simplification is missing (``pip install "mobman[viz]"``).
    """
    import trimesh  # noqa: F401  (fail early, before any work, when the extra is missing)
    import fast_simplification  # noqa: F401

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
    notes: list[str] = []
    visuals = _visuals(root_elem, origin.path, tree.order, max_triangles, notes)
    bodies = [Body(name=link, visuals=tuple(visuals[link])) for link in tree.order if link in visuals]
    poses = np.stack([world[b.name] for b in bodies], axis=1) if bodies else np.zeros((n_frames, 0, 4, 4))
    return bodies, poses, notes
