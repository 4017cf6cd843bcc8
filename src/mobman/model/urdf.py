"""URDF export of a :class:`~mobman.robots.spec.RobotSpec` (for Pinocchio, RViz, meshcat, simulators).

Convention (the same as :mod:`mobman.robots.urdf_import` and the MJCF export): mobman's base frame
has its origin on the ground under the wheel-axle midpoint, x forward, z up; the wheels'
centres are at (0, -+D, R).

``base="planar"`` (default) describes exactly the robot of the :mod:`mobman.robots.spec` frames
with virtual joints, as Pinocchio checks it:

- a root link ``world``;
- the base as a planar chain ``world -> base_x (prismatic, x) -> base_y (prismatic, y) ->
  base_yaw (revolute, z) -> base_link``. The intermediate links ``base_x_link`` and
  ``base_y_link`` are massless with zero inertia. ``base_link`` has its origin at mobman's
  base frame (world z = 0 is the ground), and carries the base mass at ``base.com`` with inertia
  diag(yaw_inertia, yaw_inertia, yaw_inertia) about the CoM: the base only turns about
  the vertical, so only izz = yaw_inertia enters the dynamics; ixx = iyy = yaw_inertia
  are an arbitrary choice that keeps the tensor physically valid;
- optionally (``wheels=True`` and ``base.wheel_inertia > 0``) the wheel joints
  ``wheel_right`` at (0, -D, R) and ``wheel_left`` at (0, +D, R) of the base frame, axis
  (0, 1, 0), so that a positive rate rolls the base forward. The wheel links are
  massless (the wheels' mass and yaw inertia belong to the base) and have the inertia
  diag(0, Iw, 0): only the spin inertia, which is invariant under the spin, so the wheels
  add exactly 1/2 Iw phi_dot^2 to the kinetic energy and nothing else. This tensor is
  not physically consistent (it violates the triangle inequality); Pinocchio accepts it,
  but a physics engine such as Gazebo may not (use ``base="wheels"``);
- a fixed joint ``mount`` from ``base_link`` to the link ``mount`` at ``mount_xyz`` /
  ``mount_rpy``, then for each arm link i (1-based) a joint ``joint{i}`` (revolute or
  prismatic) with the link's origin and axis whose child link is named after the link and
  carries its mass, CoM and full inertia tensor about the CoM in the link frame; then a
  fixed joint ``end_effector_joint`` to a massless link ``end_effector`` at ``ee_xyz``.

``base="wheels"`` is the physical robot, for simulators (MuJoCo's URDF loader refuses
massless moving links) and for :func:`mobman.robots.from_urdf`, which gives back the same
model: the root link ``base_link`` (its origin on the ground), the continuous joints
``wheel_right_joint`` / ``wheel_left_joint`` at (0, -+D, R) with wheel links of positive
mass and inertia diag(s/2, s, s/2) (a thin disc, spin s = Iw raised to the MJCF export's
floor where smaller) and collision cylinders of radius R, fixed caster spheres
``caster_front`` / ``caster_back`` just clear of the ground, and the same arm. The base
link holds the rest of the base's mass and yaw inertia
(:func:`mobman.plants.mjcf.mass_split` with no armature), so base and wheels together have
mobman's mass, first moments and yaw inertia about the axle midpoint.

In the planar form all joints are of type ``revolute`` / ``prismatic`` with huge limits
(+-1e9, which :mod:`mobman.robots.urdf_import` reads as none), never ``continuous``: Pinocchio
maps a ``continuous`` joint to a 2-dimensional unbounded revolute joint (nq = 2, nv = 1),
a ``revolute`` one to a 1-dof joint (nq = nv = 1).

Joint order in Pinocchio. Pinocchio numbers joints depth first, visiting the child joints
of a link in alphabetical order of the joint name (not in file order). Here that gives
``base_x, base_y, base_yaw, joint1 .. joint_n, wheel_left, wheel_right``: the arm comes
first, but the left wheel precedes the right one. Look joints up by name
(``model.getJointId(name)``, ``model.idx_vs[...]``) rather than relying on positions.

Gravity is not part of URDF: set it on the loaded model, e.g. in Pinocchio
``model.gravity.linear = np.array([0.0, 0.0, -robot.gravity])`` (Pinocchio's default is
-9.81 along z).

Numbers are printed with ``repr`` of Python floats, so a parser that rounds correctly
reads back exactly the numbers of the description.
"""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

import numpy as np

from mobman.robots.spec import RobotSpec, rpy_from_matrix

__all__ = ["robot_to_urdf", "BASE_FORMS"]

BASE_FORMS = ("planar", "wheels")
"""The base forms of the URDF export: virtual planar joints, or the physical wheeled root link."""

_LIMIT = 1e9
_ZERO3 = (0.0, 0.0, 0.0)


def _f(x: float) -> str:
    return repr(float(x) + 0.0)  # + 0.0 turns -0.0 into 0.0


def _v(v) -> str:
    return " ".join(_f(x) for x in v)


def _origin(xyz=_ZERO3, rpy=_ZERO3) -> str:
    return f'<origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/>'


def _inertial(mass: float, com, inertia) -> list[str]:
    i = np.asarray(inertia, dtype=float)
    return [
        "    <inertial>",
        f"      {_origin(com)}",
        f'      <mass value="{_f(mass)}"/>',
        f'      <inertia ixx="{_f(i[0, 0])}" ixy="{_f(i[0, 1])}" ixz="{_f(i[0, 2])}" '
        f'iyy="{_f(i[1, 1])}" iyz="{_f(i[1, 2])}" izz="{_f(i[2, 2])}"/>',
        "    </inertial>",
    ]


def _visual(geometry: str, material: str, xyz=_ZERO3, rpy=_ZERO3) -> list[str]:
    return [
        "    <visual>",
        f"      {_origin(xyz, rpy)}",
        f"      <geometry>{geometry}</geometry>",
        f'      <material name="{material}"/>',
        "    </visual>",
    ]


def _segment(start: np.ndarray, end: np.ndarray, radius: float, material: str) -> list[str]:
    """A cylinder visual from ``start`` to ``end`` (empty when they coincide)."""
    d = end - start
    length = float(np.linalg.norm(d))
    if length < 1e-9:
        return []
    z = d / length
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = helper - (helper @ z) * z
    x /= np.linalg.norm(x)
    rot = np.column_stack([x, np.cross(z, x), z])
    geometry = f'<cylinder radius="{_f(radius)}" length="{_f(length)}"/>'
    return _visual(geometry, material, 0.5 * (start + end), rpy_from_matrix(rot))


def _link(name: str, body: list[str]) -> list[str]:
    if not body:
        return [f"  <link name={quoteattr(name)}/>"]
    return [f"  <link name={quoteattr(name)}>", *body, "  </link>"]


def _joint(name: str, kind: str, parent: str, child: str, xyz=_ZERO3, rpy=_ZERO3,
           axis=None, position=None, effort=None, velocity=None) -> list[str]:
    """A joint; the limits given (RobotSpec's position_limits, effort_limit, velocity_limit),
    +-_LIMIT for those not given."""
    out = [f"  <joint name={quoteattr(name)} type={quoteattr(kind)}>",
           f"    <parent link={quoteattr(parent)}/>",
           f"    <child link={quoteattr(child)}/>",
           f"    {_origin(xyz, rpy)}"]
    if axis is not None:
        out.append(f'    <axis xyz="{_v(axis)}"/>')
    eff = _f(_LIMIT if effort is None else effort)
    vel = _f(_LIMIT if velocity is None else velocity)
    if kind not in ("fixed", "continuous"):
        lo, hi = (-_LIMIT, _LIMIT) if position is None else position
        out.append(f'    <limit lower="{_f(lo)}" upper="{_f(hi)}" effort="{eff}" velocity="{vel}"/>')
    elif kind == "continuous" and (effort is not None or velocity is not None):
        out.append(f'    <limit effort="{eff}" velocity="{vel}"/>')
    out.append("  </joint>")
    return out


def robot_to_urdf(robot: RobotSpec, *, wheels: bool = True, base: str = "planar") -> str:
    """Return a URDF document describing ``robot``.

    The frames, names and conventions are described in the module docstring
    (:mod:`mobman.model.urdf`). ``base="planar"``: a planar base chain ``base_x``,
    ``base_y``, ``base_yaw`` (1-dof prismatic/revolute joints, so Pinocchio has nq == nv),
    the arm joints ``joint1`` .. ``joint{n}``, the fixed ``mount`` and ``end_effector``
    frames, and optionally the wheel joints ``wheel_right`` / ``wheel_left``.
    ``base="wheels"``: the physical robot, the root link ``base_link`` on the ground with
    continuous wheel joints, caster spheres and positive mass on every moving link, for
    simulators (MuJoCo, Gazebo) and :func:`mobman.robots.from_urdf`. Simple visual geometry
    (a box for the base, cylinders for the wheels and links, spheres at the link CoMs)
    is included for RViz and meshcat.

    Parameters
    ----------
    robot : RobotSpec
        The robot description.
    wheels : bool, optional
        ``base="planar"`` only: add the two wheel joints carrying the wheel spin inertia
        (default True). They are left out, whatever this flag, when
        ``robot.base.wheel_inertia`` is 0.
    base : {"planar", "wheels"}
        The base as virtual planar joints (default) or as the physical wheeled root link.

    Returns
    -------
    str
        The URDF XML text.

    Raises
    ------
    ValueError
        If a link name collides with one of the generated link or joint names, ``base`` is
        not one of the two forms, or (``base="wheels"``) the wheels cannot be given mass and
        inertia within the base's.

    Notes
    -----
    URDF has no gravity: set it on the loaded model (Pinocchio:
    ``model.gravity.linear = np.array([0, 0, -robot.gravity])``). In Pinocchio the joint
    order is ``base_x, base_y, base_yaw, joint1 .. joint{n}, wheel_left, wheel_right``.
    """
    if base not in BASE_FORMS:
        raise ValueError(f"base: expected one of {', '.join(BASE_FORMS)}, got {base!r:.60}")
    if base == "wheels":
        return _physical_urdf(robot)
    bb = robot.base
    n = robot.n_links
    with_wheels = bool(wheels) and bb.wheel_inertia > 0
    joint_names = ["base_x", "base_y", "base_yaw", "mount", "end_effector_joint",
                   *(f"joint{i + 1}" for i in range(n))]
    link_names = ["world", "base_x_link", "base_y_link", "base_link", "mount", "end_effector"]
    if with_wheels:
        joint_names += ["wheel_right", "wheel_left"]
        link_names += ["wheel_right_link", "wheel_left_link"]
    reserved = set(joint_names) | set(link_names)
    clashes = sorted({link.name for link in robot.links} & reserved)
    if clashes:
        raise ValueError(f"robot_to_urdf: link name(s) {', '.join(map(repr, clashes))} clash with "
                         f"generated URDF names (reserved: {', '.join(sorted(reserved))})")

    R, D = bb.wheel_radius, bb.half_track
    radius = 0.05 * D
    zero_inertial = _inertial(0.0, _ZERO3, np.zeros((3, 3)))
    lines = ['<?xml version="1.0"?>',
             f"<robot name={quoteattr(robot.name)}>",
             "  <!-- generated by mobman.model.urdf.robot_to_urdf; gravity is not part of URDF:",
             f"       set it on the loaded model to {_f(robot.gravity)} m/s^2 along -z -->",
             '  <material name="mobman_base"><color rgba="0.55 0.6 0.7 1"/></material>',
             '  <material name="mobman_wheel"><color rgba="0.15 0.15 0.15 1"/></material>',
             '  <material name="mobman_link"><color rgba="0.9 0.55 0.15 1"/></material>',
             '  <material name="mobman_com"><color rgba="0.2 0.4 0.9 1"/></material>']

    # ------------------------------------------------------------------ base
    lines += _link("world", [])
    lines += _joint("base_x", "prismatic", "world", "base_x_link", axis=(1.0, 0.0, 0.0))
    lines += _link("base_x_link", zero_inertial)
    lines += _joint("base_y", "prismatic", "base_x_link", "base_y_link", axis=(0.0, 1.0, 0.0))
    lines += _link("base_y_link", zero_inertial)
    lines += _joint("base_yaw", "revolute", "base_y_link", "base_link", axis=(0.0, 0.0, 1.0))
    ib = bb.yaw_inertia
    body = _inertial(bb.mass, bb.com, np.diag([ib, ib, ib]))
    body += _visual(f'<box size="{_v((1.6 * D, 1.6 * D, 0.5 * R))}"/>', "mobman_base")
    lines += _link("base_link", body)

    lines += _arm(robot, "base_link", radius)

    # ---------------------------------------------------------------- wheels
    if with_wheels:
        iw = bb.wheel_inertia
        for side, y in (("right", -D), ("left", D)):
            lines += _joint(f"wheel_{side}", "revolute", "base_link", f"wheel_{side}_link",
                            (0.0, y, R), axis=(0.0, 1.0, 0.0))
            body = _inertial(0.0, _ZERO3, np.diag([0.0, iw, 0.0]))
            body += _wheel_geometry(R)
            lines += _link(f"wheel_{side}_link", body)

    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def _wheel_geometry(R: float) -> list[str]:
    """Visual and collision cylinder of a wheel (radius R, along the axle y)."""
    cyl = f'<cylinder radius="{_f(R)}" length="{_f(0.2 * R)}"/>'
    return _visual(cyl, "mobman_wheel", rpy=(0.5 * math.pi, 0.0, 0.0)) + [
        "    <collision>", f"      {_origin(_ZERO3, (0.5 * math.pi, 0.0, 0.0))}", f"      <geometry>{cyl}</geometry>",
        "    </collision>"]


def _arm(robot: RobotSpec, root: str, radius: float) -> list[str]:
    """The fixed mount, the arm's joints and links, the end-effector frame."""
    n = robot.n_links
    lines: list[str] = []
    # ------------------------------------------------------------------- arm
    lines += _joint("mount", "fixed", root, "mount", robot.mount_xyz, robot.mount_rpy)
    lines += _link("mount", [])
    parent = "mount"
    for i, link in enumerate(robot.links):
        lines += _joint(f"joint{i + 1}", link.joint, parent, link.name, link.origin_xyz,
                        link.origin_rpy, link.axis, link.position_limits, link.effort_limit, link.velocity_limit)
        end = (robot.links[i + 1].origin_xyz if i + 1 < n else robot.ee_xyz)
        body = _inertial(link.mass, link.com, link.inertia)
        body += _segment(np.zeros(3), np.asarray(end, dtype=float), radius, "mobman_link")
        body += _visual(f'<sphere radius="{_f(1.5 * radius)}"/>', "mobman_com", link.com)
        lines += _link(link.name, body)
        parent = link.name
    lines += _joint("end_effector_joint", "fixed", parent, "end_effector", robot.ee_xyz)
    lines += _link("end_effector", [])

    return lines


def _physical_urdf(robot: RobotSpec) -> str:
    """The ``base="wheels"`` form (see :func:`robot_to_urdf`)."""
    from mobman.plants.mjcf import MjcfOptions, mass_split

    n = robot.n_links
    reserved = {"base_link", "mount", "end_effector", "end_effector_joint", "wheel_right_joint",
                "wheel_left_joint", "wheel_right_link", "wheel_left_link", "caster_front", "caster_back",
                "caster_front_link", "caster_back_link", *(f"joint{i + 1}" for i in range(n))}
    clashes = sorted({link.name for link in robot.links} & reserved)
    if clashes:
        raise ValueError(f"robot_to_urdf: link name(s) {', '.join(map(repr, clashes))} clash with "
                         f"generated URDF names (reserved: {', '.join(sorted(reserved))})")
    bb = robot.base
    R, D = bb.wheel_radius, bb.half_track
    # the wheels' spin inertia all in the wheel bodies (URDF has no armature)
    split = mass_split(robot, MjcfOptions(wheel_armature=0.0))
    s, mw = split.wheel_spin, split.wheel_mass
    reach = float(np.linalg.norm(robot.mount_xyz[:2])) + sum(float(np.linalg.norm(link.origin_xyz))
                                                               for link in robot.links)
    rc = R / 4
    xc = max(D, 1.5 * reach)
    ib = split.base_inertia
    lines = ['<?xml version="1.0"?>',
             f"<robot name={quoteattr(robot.name)}>",
             "  <!-- generated by mobman.model.urdf.robot_to_urdf(base='wheels'): the root link's origin is on the",
             "       ground under the wheel-axle midpoint; gravity is not part of URDF:",
             f"       set it on the loaded model to {_f(robot.gravity)} m/s^2 along -z -->",
             '  <material name="mobman_base"><color rgba="0.55 0.6 0.7 1"/></material>',
             '  <material name="mobman_wheel"><color rgba="0.15 0.15 0.15 1"/></material>',
             '  <material name="mobman_link"><color rgba="0.9 0.55 0.15 1"/></material>',
             '  <material name="mobman_com"><color rgba="0.2 0.4 0.9 1"/></material>']
    body = _inertial(split.base_mass, split.base_com, np.diag([ib, ib, ib]))
    body += _visual(f'<box size="{_v((1.6 * D, 1.6 * D, 0.5 * R))}"/>', "mobman_base", (0.0, 0.0, R))
    lines += _link("base_link", body)
    for side, y in (("right", -D), ("left", D)):
        lines += _joint(f"wheel_{side}_joint", "continuous", "base_link", f"wheel_{side}_link", (0.0, y, R),
                        axis=(0.0, 1.0, 0.0), effort=bb.wheel_effort_limit, velocity=bb.wheel_velocity_limit)
        lines += _link(f"wheel_{side}_link", _inertial(mw, _ZERO3, np.diag([s / 2, s, s / 2])) + _wheel_geometry(R))
    for name, x in (("caster_front", xc), ("caster_back", -xc)):
        lines += _joint(name, "fixed", "base_link", f"{name}_link", (x, 0.0, rc + R / 50))
        sphere = f'<sphere radius="{_f(rc)}"/>'
        lines += _link(f"{name}_link", _visual(sphere, "mobman_wheel") + [
            "    <collision>", f"      {_origin()}", f"      <geometry>{sphere}</geometry>", "    </collision>"])
    lines += _arm(robot, "base_link", 0.05 * D)
    lines.append("</robot>")
    return "\n".join(lines) + "\n"
