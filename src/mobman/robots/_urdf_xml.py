"""Reading a URDF as untrusted data: the file, its <link> and <joint> elements, and the kinematic tree.

Used by :mod:`mobman.robots.urdf_import`. The file is a regular UTF-8 file of at most
:data:`MAX_URDF_BYTES`; DOCTYPE and ENTITY declarations are refused before the XML is
parsed, so no entity can expand; only the direct ``<link>`` and ``<joint>`` children of
``<robot>`` are read. Every problem is one ``ValueError`` line naming the element.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from mobman._io import read_text_file

__all__ = ["MAX_URDF_BYTES", "MAX_URDF_ELEMENTS", "UrdfLink", "UrdfJoint", "UrdfTree", "read_urdf", "parse_urdf",
           "rpy_matrix", "axis_matrix", "pose", "inverse", "names_list"]

MAX_URDF_BYTES = 4 << 20
"""Largest URDF file read (4 MiB; TIAGo's is 52 kB)."""

MAX_URDF_ELEMENTS = 10_000
"""Most links plus joints in a URDF."""

_MAX_MAGNITUDE = 1e9
_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
_DECL = re.compile(r"<!\s*(DOCTYPE|ENTITY)", re.IGNORECASE)


# ------------------------------------------------------------------ parsing
@dataclass
class UrdfLink:
    name: str
    mass: float = 0.0
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))   # about the CoM, link frame
    collisions: list = field(default_factory=list)     # (kind, radius, 4x4 pose in the link frame)


@dataclass
class UrdfJoint:
    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray                 # 4x4
    rpy: tuple[float, float, float]
    xyz: tuple[float, float, float]
    axis: np.ndarray
    limits: dict
    mimic: tuple[str, float, float] | None


def rpy_matrix(rpy: Sequence[float]) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def axis_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    k = axis
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx


def pose(rot: np.ndarray | None = None, pos: Sequence[float] | None = None) -> np.ndarray:
    t = np.eye(4)
    if rot is not None:
        t[:3, :3] = rot
    if pos is not None:
        t[:3, 3] = pos
    return t


def inverse(t: np.ndarray) -> np.ndarray:
    r = t[:3, :3]
    return pose(r.T, -r.T @ t[:3, 3])


def _floats(text: str | None, n: int, what: str, default: float | None = 0.0) -> tuple[float, ...]:
    if text is None:
        if default is None:
            raise ValueError(f"{what}: missing")
        return (float(default),) * n
    parts = text.split()
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        vals = ()
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise ValueError(f"{what}: expected {n} finite number{'s' if n > 1 else ''}, got {text[:60]!r}")
    if any(abs(v) > _MAX_MAGNITUDE for v in vals):
        raise ValueError(f"{what}: expected numbers of magnitude at most {_MAX_MAGNITUDE:g}, got {text[:60]!r}")
    return vals


def _origin(elem: ET.Element | None, what: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    if elem is None:
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    return _floats(elem.get("xyz"), 3, f"{what} origin xyz"), _floats(elem.get("rpy"), 3, f"{what} origin rpy")


def read_urdf(path: str | Path) -> ET.Element:
    path = Path(path)
    what = f"urdf {str(path)[:200]}"
    text = read_text_file(path, "urdf", max_bytes=MAX_URDF_BYTES)
    m = _DECL.search(text)
    if m:
        raise ValueError(f"{what}: {m.group(1).upper()} declarations are not accepted (a URDF needs none, "
                         "and entity expansion can blow up a small file)")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ValueError(f"{what}: not well-formed XML: {exc}") from None
    if root.tag != "robot":
        raise ValueError(f"{what}: expected a <robot> root element, got <{str(root.tag)[:40]}>")
    return root


def _parse_link(elem: ET.Element) -> UrdfLink:
    name = elem.get("name")
    link = UrdfLink(name=name)
    where = f"link {name!r}"
    inertial = elem.find("inertial")
    if inertial is not None:
        xyz, rpy = _origin(inertial.find("origin"), f"{where}: inertial")
        m_elem = inertial.find("mass")
        if m_elem is None:
            raise ValueError(f"{where}: inertial: missing <mass>")
        (mass,) = _floats(m_elem.get("value"), 1, f"{where}: inertial mass", default=None)
        if mass < 0:
            raise ValueError(f"{where}: inertial mass: expected a non-negative number, got {mass:g}")
        i_elem = inertial.find("inertia")
        if i_elem is None:
            raise ValueError(f"{where}: inertial: missing <inertia>")
        v = {k: _floats(i_elem.get(k), 1, f"{where}: inertia {k}", default=None)[0]
             for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        tensor = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]],
                           [v["ixz"], v["iyz"], v["izz"]]])
        rot = rpy_matrix(rpy)
        link.mass, link.com, link.inertia = mass, np.array(xyz), rot @ tensor @ rot.T
    for col in elem.findall("collision"):
        geom = col.find("geometry")
        if geom is None:
            continue
        xyz, rpy = _origin(col.find("origin"), f"{where}: collision")
        for kind in ("cylinder", "sphere"):
            g = geom.find(kind)
            if g is not None:
                (radius,) = _floats(g.get("radius"), 1, f"{where}: collision {kind} radius", default=None)
                link.collisions.append((kind, radius, pose(rpy_matrix(rpy), xyz)))
    return link


def _parse_joint(elem: ET.Element, links: Mapping[str, UrdfLink]) -> UrdfJoint:
    name = elem.get("name")
    where = f"joint {name!r}"
    kind = elem.get("type")
    if kind not in _JOINT_TYPES:
        raise ValueError(f"{where}: type: expected one of {', '.join(_JOINT_TYPES)}, got {str(kind)[:40]!r}")
    ends = {}
    for tag in ("parent", "child"):
        e = elem.find(tag)
        lk = e.get("link") if e is not None else None
        if lk is None:
            raise ValueError(f"{where}: missing <{tag} link=...>")
        if lk not in links:
            raise ValueError(f"{where}: {tag}: no link {lk[:100]!r} in the URDF")
        ends[tag] = lk
    if ends["parent"] == ends["child"]:
        raise ValueError(f"{where}: parent and child are the same link {ends['child']!r} (a loop)")
    xyz, rpy = _origin(elem.find("origin"), where)
    axis = np.array([1.0, 0.0, 0.0])
    a_elem = elem.find("axis")
    if kind != "fixed":
        if a_elem is not None:
            axis = np.array(_floats(a_elem.get("xyz"), 3, f"{where}: axis xyz", default=None))
        norm = float(np.linalg.norm(axis))
        if norm < 1e-12:
            raise ValueError(f"{where}: axis: expected a non-zero vector, got {axis.tolist()}")
        axis = axis / norm
    limits: dict[str, float | None] = {"lower": None, "upper": None, "velocity": None, "effort": None}
    l_elem = elem.find("limit")
    if l_elem is not None:
        for key in limits:
            if l_elem.get(key) is not None:
                limits[key] = _floats(l_elem.get(key), 1, f"{where}: limit {key}")[0]
        if limits["lower"] is not None and limits["upper"] is not None and limits["lower"] > limits["upper"]:
            raise ValueError(f"{where}: limit: lower {limits['lower']:g} is above upper {limits['upper']:g}")
    mimic = None
    m_elem = elem.find("mimic")
    if m_elem is not None:
        master = m_elem.get("joint")
        if not master:
            raise ValueError(f"{where}: mimic: missing joint=")
        mimic = (master, _floats(m_elem.get("multiplier"), 1, f"{where}: mimic multiplier", 1.0)[0],
                 _floats(m_elem.get("offset"), 1, f"{where}: mimic offset", 0.0)[0])
    return UrdfJoint(name=name, type=kind, parent=ends["parent"], child=ends["child"],
                  origin=pose(rpy_matrix(rpy), xyz), rpy=rpy, xyz=xyz, axis=axis, limits=limits, mimic=mimic)


def names_list(items: Sequence[str], limit: int = 12) -> str:
    items = list(items)
    more = len(items) - limit
    return ", ".join(items[:limit]) + (f", ... ({more} more)" if more > 0 else "")


def _element_name(elem: ET.Element, tag: str) -> str:
    name = elem.get("name")
    if not name:
        raise ValueError(f"urdf: a <{tag}> has no name")
    if len(name) > 200 or not name.isprintable():
        raise ValueError(f"{tag} {name[:60]!r}: name: expected a printable string of at most 200 characters")
    return name


def parse_urdf(root: ET.Element) -> tuple[str | None, dict[str, UrdfLink], dict[str, UrdfJoint]]:
    link_elems, joint_elems = root.findall("link"), root.findall("joint")
    if len(link_elems) + len(joint_elems) > MAX_URDF_ELEMENTS:
        raise ValueError(f"urdf: {len(link_elems)} links and {len(joint_elems)} joints, "
                         f"at most {MAX_URDF_ELEMENTS} in all")
    links: dict[str, UrdfLink] = {}
    for e in link_elems:
        name = _element_name(e, "link")
        if name in links:
            raise ValueError(f"link {name[:100]!r}: defined twice")
        links[name] = _parse_link(e)
    if not links:
        raise ValueError("urdf: no <link> in the URDF")
    joints: dict[str, UrdfJoint] = {}
    for e in joint_elems:
        name = _element_name(e, "joint")
        if name in joints:
            raise ValueError(f"joint {name[:100]!r}: defined twice")
        joints[name] = _parse_joint(e, links)
    return root.get("name"), links, joints


# ------------------------------------------------------------------ the tree
class UrdfTree:
    def __init__(self, links: dict[str, UrdfLink], joints: dict[str, UrdfJoint]) -> None:
        self.links, self.joints = links, joints
        self.parent_joint: dict[str, str] = {}
        self.children: dict[str, list[str]] = {name: [] for name in links}
        for j in joints.values():
            if j.child in self.parent_joint:
                raise ValueError(f"link {j.child!r}: two parent joints ({self.parent_joint[j.child]!r} and "
                                 f"{j.name!r}); a URDF is a tree")
            self.parent_joint[j.child] = j.name
            self.children[j.parent].append(j.name)
        roots = [name for name in links if name not in self.parent_joint]
        if not roots:
            raise ValueError("urdf: no root link (every link has a parent joint: the joints form a loop)")
        if len(roots) > 1:
            raise ValueError(f"urdf: {len(roots)} root links ({names_list(roots)}); expected one tree "
                             "(every link but one has a parent joint)")
        self.root = roots[0]
        self.order = [self.root]            # breadth first from the root
        for name in self.order:
            self.order += [joints[j].child for j in self.children[name]]
        if len(self.order) != len(links):
            lost = sorted(set(links) - set(self.order))
            raise ValueError(f"urdf: the joints form a loop through link(s) {names_list(lost)} "
                             "(not reachable from the root)")

    def path(self, top: str, bottom: str) -> list[str] | None:
        """Joints from ``top`` down to ``bottom`` (None if ``bottom`` is not below ``top``)."""
        out, link = [], bottom
        while link != top:
            j = self.parent_joint.get(link)
            if j is None:
                return None
            out.append(j)
            link = self.joints[j].parent
        return out[::-1]
