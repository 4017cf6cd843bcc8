"""A robot's URDF visuals as 3D-view bodies: meshes (STL, DAE, OBJ), boxes, cylinders, spheres.

:func:`urdf_bodies` reads the ``<visual>`` elements of every link (through the same
untrusted-data reader as the import, :mod:`mobman._urdf_xml`), loads the meshes with
trimesh (``mobman[viz]``), decimates them to a triangle budget with fast-simplification,
and returns one :class:`~mobman.viz.scene.Body` per link that has a visual, with the link
poses of every frame: forward kinematics over the whole tree, the chain joints at the
run's q, the locked joints at their values, the wheels at their spin angle.

:func:`find_urdf` (which URDF a run's robot came from), the mesh paths' resolution and the
tree's kinematics are :mod:`mobman.robots.urdf_origin`'s (the collision model uses them too);
``find_urdf`` and ``UrdfOrigin`` stay importable from here.
"""

from __future__ import annotations

import logging
import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from mobman.robots._urdf_xml import pose, rpy_matrix
from mobman.robots.urdf_origin import UrdfOrigin, find_urdf, resolve_mesh, urdf_link_poses
from mobman.viz.bodies import Body, Geometry, Visual

__all__ = ["UrdfOrigin", "find_urdf", "urdf_bodies", "crease_normals", "MESH_SUFFIXES", "MAX_MESH_BYTES"]

log = logging.getLogger(__name__)

#: Mesh formats read (by suffix).
MESH_SUFFIXES = (".stl", ".dae", ".obj")

#: Largest mesh file read (64 MiB).
MAX_MESH_BYTES = 64 << 20

_GREY = (0.7, 0.7, 0.72, 1.0)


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
                    path = resolve_mesh(fn, urdf)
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

    fk = urdf_link_poses(origin, robot, q, wheel_angles)
    tree, root_elem, world = fk.tree, fk.root, fk.world
    n_frames = len(q)
    notes: list[str] = []
    visuals = _visuals(root_elem, origin.path, tree.order, max_triangles, notes)
    bodies = [Body(name=link, visuals=tuple(visuals[link])) for link in tree.order if link in visuals]
    poses = np.stack([world[b.name] for b in bodies], axis=1) if bodies else np.zeros((n_frames, 0, 4, 4))
    return bodies, poses, notes
