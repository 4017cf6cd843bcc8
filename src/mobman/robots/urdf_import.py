"""URDF import: a mobile manipulator (or an arm on a given base) as a :class:`~mobman.robots.spec.RobotSpec`.

What :func:`from_urdf` does with a URDF
---------------------------------------
- **Reads it as data from someone else.** A regular UTF-8 file of at most
  :data:`MAX_URDF_BYTES`; DOCTYPE and ENTITY declarations are refused before the XML is
  parsed (a URDF needs none, and entity expansion is how a small file becomes a huge
  one); only the direct ``<link>`` and ``<joint>`` children of ``<robot>`` are read
  (``<transmission>`` and ``ros2_control`` blocks also name joints). Every problem is one
  ``ValueError`` line naming the element: ``joint 'arm_3_joint': origin xyz: expected 3
  finite numbers, got 'nan 0 0'``.
- **Checks the tree.** One root link, one parent joint per link, no loop, every joint's
  links present.
- **Keeps the chain** of joints from ``base_link`` (default: the root link) to ``ee_link``:
  its revolute, continuous and prismatic joints (TIAGo's ``torso_lift_joint``) become the
  arm's links, in chain order, and fixed joints on it fold into the next link's joint
  origin. A chain joint named in ``lock`` becomes fixed at that value; floating and planar
  joints and mimic joints on the chain are refused.
- **Finds the differential drive** (when ``base`` is not given): two continuous (or
  revolute without limits) joints off the chain, attached rigidly to the root link, with
  parallel horizontal axes lying on one line, one left (+y of the root) and one right. The
  wheel radius R comes from each wheel link's collision cylinder (along the axle) or
  sphere, unless ``wheel_radius`` is given; the half track D is half the distance between
  the two joint origins; the spin inertia Iw is the wheel body's moment about its axle
  (parallel-axis theorem included; the mean of the two wheels).
- **Locks every other joint** (casters, TIAGo's head, grippers) at its value in ``lock``
  (default 0) and **merges** each rigid group of links into one body: the base (root
  link, everything fixed or locked to it, and the wheels' mass and inertia) or the arm
  link it hangs on (TIAGo's ``arm_tool_link`` and force-torque links fold into
  ``arm_7_link``), with the composite mass, CoM and inertia (parallel-axis theorem,
  rotations respected). Links without ``<inertial>`` have no mass. Merged bodies are
  validated, not each URDF link (TIAGo's antenna links have slightly negative inertia
  eigenvalues at 1e-6 kg).

Frames
------
mobman's base frame has x forward, y to the left wheel, z up, and its origin on the ground
under the wheel-axle midpoint: ``q = [x, y, theta, chain joints]`` with (x, y) that point
and world z = 0 the ground on which the robot stands (the axle is at height R). The root
link's z axis is taken as up; TIAGo's ``base_footprint`` is that frame already. The arm's
mount frame (``mount_xyz``, ``mount_rpy``) is the ``base_link`` frame placed in the base
frame, and the end effector is the origin of ``ee_link`` (``RobotSpec.ee_xyz`` in the last
link's frame). Only the end-effector and joint heights depend on where z = 0 is (the base
moves in the plane, so M and G do not): mobman's URDF and MJCF exports and this import all
put z = 0 at the ground, the base frame's origin under the axle midpoint.

Masses
------
``DiffDriveBase.mass`` is the base body *with* the wheels, ``com`` their joint CoM and
``yaw_inertia`` their joint moment about the vertical through that CoM; the wheels' spin
about the axle is ``wheel_inertia`` (see :mod:`mobman.model.derive`). The wheels are
merged at spin angle 0; for axisymmetric wheels this is exact at every angle. For an arm
URDF mounted on ``base=``, mass fixed at the arm's root (a UR5's ``base_link``) belongs to
the base and is added to it.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from mobman.robots import _urdf_joints as J
from mobman.robots._urdf_xml import (MAX_URDF_BYTES, MAX_URDF_ELEMENTS, UrdfTree, inverse, names_list, parse_urdf, pose,
                                     read_urdf, rpy_matrix)
from mobman.robots.parts import MAX_LINKS, DiffDriveBase, Link, _check_inertia, _valid_name
from mobman.robots.spec import RobotSpec, rpy_from_matrix
from mobman.robots.urdf_result import UrdfImport

__all__ = ["from_urdf", "import_urdf", "UrdfImport", "MAX_URDF_BYTES", "MAX_URDF_ELEMENTS"]

_PARALLEL_TOL = 1e-6     # rad: axes parallel, horizontal, collinear
_MAX_MAGNITUDE = 1e9


def import_urdf(path: str | Path, *, ee_link: str, base_link: str | None = None,
                lock: Mapping[str, float] | None = None, base: DiffDriveBase | None = None,
                mount_xyz: Sequence[float] = (0.0, 0.0, 0.0), mount_rpy: Sequence[float] = (0.0, 0.0, 0.0),
                name: str | None = None, wheel_radius: float | None = None, gravity: float = 9.81) -> UrdfImport:
    """Import a URDF and say what was done: :func:`from_urdf` with its record.

    Parameters are those of :func:`from_urdf`.

    Returns
    -------
    UrdfImport
        The RobotSpec with the chain, wheels, locked and merged joints and joint limits.

    Raises
    ------
    ValueError
        One line naming the element for every problem of the file or the arguments.
    """
    root_elem = read_urdf(path)
    urdf_name, links, joints = parse_urdf(root_elem)
    tree = UrdfTree(links, joints)
    locks = J.check_lock(lock, joints)

    if not isinstance(ee_link, str) or ee_link not in links:
        raise ValueError(f"ee_link: no link {str(ee_link)[:100]!r} in the URDF (links: {names_list(sorted(links))})")
    if base_link is None:
        base_link = tree.root
    elif not isinstance(base_link, str) or base_link not in links:
        raise ValueError(f"base_link: no link {str(base_link)[:100]!r} in the URDF "
                         f"(links: {names_list(sorted(links))})")
    if base is not None and not isinstance(base, DiffDriveBase):
        raise ValueError(f"base: expected a DiffDriveBase, got {type(base).__name__}")
    if wheel_radius is not None and (not isinstance(wheel_radius, numbers.Real) or isinstance(wheel_radius, bool)
                                     or not math.isfinite(wheel_radius) or not wheel_radius > 0):
        raise ValueError(f"wheel_radius: expected a positive number, got {wheel_radius!r:.60}")

    m_xyz_arg, m_rpy_arg = J.vec_arg(mount_xyz, "mount_xyz"), J.vec_arg(mount_rpy, "mount_rpy")
    if base is None and any(m_xyz_arg + m_rpy_arg):
        raise ValueError("mount_xyz, mount_rpy: only with base= (an arm URDF); a mobile URDF's mount comes from "
                         "its wheels")

    # ----------------------------------------------------------- the chain
    for jn in tree.path(tree.root, base_link) or []:
        j = joints[jn]
        if j.type != "fixed" and jn not in locks:
            raise ValueError(f"base_link: joint {jn!r} ({j.type}) lies between the root link {tree.root!r} and "
                             f"{base_link!r}; lock it or choose a base_link nearer the root")
    chain_path = tree.path(base_link, ee_link)
    if chain_path is None:
        raise ValueError(f"ee_link: link {ee_link!r} is not below base_link {base_link!r}")
    on_chain = set(chain_path)
    moving: list[str] = []
    for jn in chain_path:
        j = joints[jn]
        if jn in locks or j.type == "fixed":
            continue
        if j.mimic is not None:
            raise ValueError(f"joint {jn!r}: a mimic joint (of {j.mimic[0]!r}) on the chain is not supported; lock it")
        if j.type in ("floating", "planar"):
            raise ValueError(f"joint {jn!r}: {j.type} joints are not supported on the chain")
        moving.append(jn)
    if not moving:
        raise ValueError(f"ee_link: no revolute, continuous or prismatic joint between base_link {base_link!r} "
                         f"and {ee_link!r}")
    if len(moving) > MAX_LINKS:
        raise ValueError(f"ee_link: the chain to {ee_link!r} has {len(moving)} moving joints, at most {MAX_LINKS}")

    # -------------------------------------------------- rigid with the root
    def rigid_to_root(link: str, rigid: set[str]) -> bool:
        jn = tree.parent_joint.get(link)
        while jn is not None:
            if jn not in rigid:
                return False
            jn = tree.parent_joint.get(joints[jn].parent)
        return True

    # ----------------------------------------------------------- the wheels
    declared_rigid = {jn for jn, j in joints.items() if j.type == "fixed" or jn in locks}
    t_root: dict[str, np.ndarray] = {tree.root: np.eye(4)}        # link poses at the locked/zero values
    values: dict[str, float] = {}

    def value_of(jn: str, stack: tuple[str, ...] = ()) -> float:
        if jn in locks:
            return locks[jn]
        j = joints[jn]
        if j.mimic is not None:
            master, mult, off = j.mimic
            if master not in joints:
                raise ValueError(f"joint {jn!r}: mimic: no joint {master[:100]!r} in the URDF")
            if master in moving:
                raise ValueError(f"joint {jn!r}: mimics the chain joint {master!r}; mimic joints are not supported")
            if master in stack or len(stack) > 50:
                raise ValueError(f"joint {jn!r}: mimic joints form a loop ({' -> '.join(stack + (master,))})")
            return mult * value_of(master, stack + (jn,)) + off
        return 0.0

    for link in tree.order[1:]:
        jn = tree.parent_joint[link]
        j = joints[jn]
        if j.type in ("floating", "planar") and jn not in on_chain:
            raise ValueError(f"joint {jn!r}: {j.type} joints are not supported")
        v = 0.0 if (j.type == "fixed" or jn in moving) else value_of(jn)
        if j.type not in ("fixed",) and jn not in moving:
            values[jn] = v
        t_root[link] = t_root[j.parent] @ j.origin @ J.motion(j, v)

    wheel_pair: tuple[str, str] | None = None
    radius_src = "base"
    signs = (1.0, 1.0)
    up = np.array([0.0, 0.0, 1.0])
    cands = [jn for jn, j in joints.items() if jn not in on_chain and jn not in locks and J.is_unlimited(j)
             and j.mimic is None and rigid_to_root(j.parent, declared_rigid)]
    info = {}
    for jn in cands:
        j = joints[jn]
        tj = t_root[j.parent] @ j.origin
        a = tj[:3, :3] @ j.axis
        if abs(a[2]) < _PARALLEL_TOL:
            info[jn] = (tj[:3, 3], a)
    pairs = []
    names = sorted(info)
    for i, ja in enumerate(names):
        for jb in names[i + 1:]:
            (pa, aa), (pb, ab) = info[ja], info[jb]
            d = pb - pa
            dn = float(np.linalg.norm(d))
            if (dn > 1e-6 and np.linalg.norm(np.cross(aa, ab)) < _PARALLEL_TOL
                    and np.linalg.norm(np.cross(d / dn, aa)) < _PARALLEL_TOL):
                pairs.append((ja, jb))
    if base is not None and pairs:
        raise ValueError(f"base: the URDF has drive wheels ({' and '.join(pairs[0])}); base= is for arm URDFs "
                         "without wheels (lock the wheel joints to mount the robot on another base)")
    if base is None:
        if not pairs:
            if cands:
                raise ValueError(f"urdf: no differential drive: no two of the unlimited joints on the base "
                                 f"({names_list(cands)}) have parallel horizontal axes on one line; for an arm URDF "
                                 "pass base=DiffDriveBase(...)")
            raise ValueError("base: the URDF has no wheel joints (continuous joints on the base); for an arm URDF "
                             "pass base=DiffDriveBase(...) (CLI: --base PRESET_OR_TOML)")
        if len(pairs) > 1:
            raise ValueError(f"urdf: several possible wheel pairs ({'; '.join(' and '.join(p) for p in pairs)}); "
                             "lock the joints that are not drive wheels")
        ja, jb = pairs[0]
        (pa, aa), (pb, ab) = info[ja], info[jb]
        # the axle direction, horizontal, pointing from the right wheel to the left one
        y_dir = np.array([aa[0], aa[1], 0.0])
        y_dir /= np.linalg.norm(y_dir)
        if float((pb - pa) @ y_dir) < 0:
            y_dir = -y_dir
        if abs(y_dir[1]) < math.sqrt(0.5):
            raise ValueError(f"urdf: the wheel axle ({ja}, {jb}) runs along the root link's x axis; expected the "
                             "wheels left and right of the base (along y, with x forward)")
        if y_dir[1] < 0:
            y_dir = -y_dir
        right, left = (ja, jb) if float((pb - pa) @ y_dir) > 0 else (jb, ja)
        wheel_pair = (right, left)
        p_r, p_l = info[right][0], info[left][0]
        # radius
        radii = []
        for jn in wheel_pair:
            j = joints[jn]
            axle_pt, axle_dir = info[jn]
            if wheel_radius is not None:
                radii.append((float(wheel_radius), "given"))
                continue
            found = None
            for kind, rad, c_pose in links[j.child].collisions:
                tc = t_root[j.child] @ c_pose
                c = tc[:3, 3] - axle_pt
                off_axle = float(np.linalg.norm(c - (c @ axle_dir) * axle_dir))
                if off_axle > 1e-6 * max(1.0, rad):
                    continue
                if kind == "cylinder" and np.linalg.norm(np.cross(tc[:3, :3][:, 2], axle_dir)) > _PARALLEL_TOL:
                    continue
                found = (rad, f"collision {kind}")
                break
            if found is None:
                raise ValueError(f"joint {jn!r}: the wheel link {j.child!r} has no collision cylinder along the "
                                 "axle or sphere on it; give wheel_radius")
            radii.append(found)
        if abs(radii[0][0] - radii[1][0]) > 1e-9 * max(radii[0][0], radii[1][0]):
            raise ValueError(f"wheels: radii differ ({right}: {radii[0][0]:g}, {left}: {radii[1][0]:g}); "
                             "give wheel_radius")
        R = 0.5 * (radii[0][0] + radii[1][0])
        radius_src = radii[0][1]
        mid = 0.5 * (p_r + p_l)
        half_track = 0.5 * float(np.linalg.norm(p_l - p_r))
        x_dir = np.cross(y_dir, up)
        t_base = pose(np.column_stack([x_dir, y_dir, up]), [mid[0], mid[1], mid[2] - R])
        signs = tuple(1.0 if float(info[jn][1] @ y_dir) > 0 else -1.0 for jn in wheel_pair)  # type: ignore[assignment]
    else:
        R = base.wheel_radius
        half_track = base.half_track
        mount = pose(rpy_matrix(m_rpy_arg), m_xyz_arg)
        # the base frame in the root frame: base_link sits at the mount pose
        t_base = t_root[base_link] @ inverse(mount)

    # ------------------------------------------------------- rigid bodies
    wheel_set = set(wheel_pair or ())
    breaks = set(moving) | wheel_set
    body_of: dict[str, str] = {tree.root: ""}          # "" is the base body (no URDF name is empty)
    for link in tree.order[1:]:
        jn = tree.parent_joint[link]
        body_of[link] = link if jn in breaks else body_of[joints[jn].parent]
    members: dict[str, list[str]] = {}
    for link in tree.order:
        members.setdefault(body_of[link], []).append(link)

    # each link's pose in its body's frame (the child frame of the joint that moves the body; the root
    # link's frame for the base), composed within the body only so that no round-off enters
    t_body: dict[str, np.ndarray] = {}
    for link in tree.order:
        if body_of[link] == link or link == tree.root:
            t_body[link] = np.eye(4)
        else:
            j = joints[tree.parent_joint[link]]
            t_body[link] = t_body[j.parent] @ j.origin @ J.motion(j, values.get(j.name, 0.0))

    t_inv_base = inverse(t_base)
    # the base: root group plus the wheel groups at spin angle 0, in the base frame
    base_parts, base_members = [], list(members[""])
    for link in members[""]:
        base_parts.append(J.in_frame(links[link], t_inv_base @ t_body[link]))
    wheel_iw = []
    for jn in wheel_pair or ():
        j = joints[jn]
        # in the wheel's own frame: the axle is j.axis through the origin
        m_w, c_w, i_w = J.composite([J.in_frame(links[lk], t_body[lk]) for lk in members[j.child]])
        d_perp = c_w - (c_w @ j.axis) * j.axis
        wheel_iw.append(float(j.axis @ i_w @ j.axis) + m_w * float(d_perp @ d_perp))
        t_w = t_inv_base @ t_root[j.parent] @ j.origin
        base_parts += [J.in_frame(links[lk], t_w @ t_body[lk]) for lk in members[j.child]]
        base_members += members[j.child]
    m_b, c_b, i_b = J.composite(base_parts)
    if base is None:
        if m_b <= 0:
            raise ValueError(f"base: the base body ({names_list(base_members)}) has no mass")
        errors: list[str] = []
        _check_inertia(tuple(map(tuple, i_b)), f"base (merged {names_list(base_members)}): inertia", errors)
        if errors:
            raise ValueError(errors[0])
        iw = 0.5 * (wheel_iw[0] + wheel_iw[1])
        if abs(wheel_iw[0] - wheel_iw[1]) > 1e-6 * max(abs(iw), 1e-300):
            right, left = wheel_pair  # type: ignore[misc]
            raise ValueError(f"wheels: spin inertias differ ({right}: {wheel_iw[0]:g}, {left}: {wheel_iw[1]:g} "
                             "kg m^2); mobman's two wheels are alike")
        try:
            # one limit for both motors: the smaller of the two wheel joints' (mobman's wheels are alike)
            w_lim = {}
            for key, field_name in (("effort", "wheel_effort_limit"), ("velocity", "wheel_velocity_limit")):
                vals = [J.rate_limit(joints[jw].limits[key]) for jw in wheel_pair]  # type: ignore[union-attr]
                w_lim[field_name] = None if None in vals else min(vals)
            the_base = DiffDriveBase(wheel_radius=R, half_track=half_track, mass=m_b, yaw_inertia=float(i_b[2, 2]),
                                     com=J.tuple3(c_b), wheel_inertia=iw, **w_lim)
        except ValueError as exc:
            raise ValueError(f"base (merged {names_list(base_members)}): {exc}") from None
    elif m_b > 0:
        # mass fixed at the arm's root belongs to the base it is mounted on
        m0, c0 = base.mass, np.asarray(base.com, dtype=float)
        i0 = np.diag([0.0, 0.0, base.yaw_inertia])
        m_t, c_t, i_t = J.composite([(m0, c0, i0), (m_b, c_b, i_b)])
        the_base = DiffDriveBase(wheel_radius=base.wheel_radius, half_track=base.half_track, mass=m_t,
                                 yaw_inertia=float(i_t[2, 2]), com=J.tuple3(c_t), wheel_inertia=base.wheel_inertia,
                                 wheel_effort_limit=base.wheel_effort_limit,
                                 wheel_velocity_limit=base.wheel_velocity_limit)
    else:
        the_base = base

    # -------------------------------------------------------- the arm links
    t_mount = t_inv_base @ t_body[base_link]
    if base is None:
        m_xyz, m_rpy = J.tuple3(t_mount[:3, 3]), J.tuple3(rpy_from_matrix(t_mount[:3, :3]))
    else:
        m_xyz, m_rpy = m_xyz_arg, m_rpy_arg
    arm: list[Link] = []
    frame_link = base_link                 # the link whose frame is the previous arm frame
    merged: dict[str, tuple[str, ...]] = {"base": tuple(base_members)}
    for jn in moving:
        j = joints[jn]
        if frame_link == base_link and j.parent != base_link:
            prefix = inverse(t_body[base_link]) @ t_body[j.parent]
        else:
            prefix = t_body[j.parent]
        if j.parent == frame_link:
            o_xyz, o_rpy = tuple(j.xyz), tuple(j.rpy)
        else:
            t = prefix @ j.origin
            o_xyz, o_rpy = J.tuple3(t[:3, 3]), J.tuple3(rpy_from_matrix(t[:3, :3]))
        body = members[j.child]
        mass, com, inertia = J.composite([J.in_frame(links[lk], t_body[lk]) for lk in body])
        if mass <= 0:
            raise ValueError(f"joint {jn!r}: its link {j.child!r} (with {names_list(body[1:]) or 'nothing'} fixed "
                             "to it) has no mass; mobman needs a positive mass on every moving link")
        if not _valid_name(j.child):
            raise ValueError(f"joint {jn!r}: child link name: expected a printable string of at most 100 "
                             f"characters, got {j.child[:60]!r}")
        try:
            arm.append(Link(name=j.child, mass=mass, com=J.tuple3(com), inertia=tuple(map(tuple, inertia)),
                            origin_xyz=o_xyz, origin_rpy=o_rpy, axis=J.tuple3(j.axis),
                            joint="prismatic" if j.type == "prismatic" else "revolute", position_limits=J.joint_range(j),
                            velocity_limit=J.rate_limit(j.limits["velocity"]),
                            effort_limit=J.rate_limit(j.limits["effort"])))
        except ValueError as exc:
            raise ValueError(f"joint {jn!r} (link {j.child!r}, merged {names_list(body)}): {exc}") from None
        merged[j.child] = tuple(body)
        frame_link = j.child
    ee_xyz = J.tuple3(t_body[ee_link][:3, 3])

    robot_name = name if name is not None else (urdf_name or Path(path).stem)
    if not _valid_name(robot_name):
        raise ValueError(f"name: expected a non-empty printable string of at most 100 characters, "
                         f"got {str(robot_name)[:60]!r}")
    spec = RobotSpec(name=robot_name, base=the_base, links=tuple(arm), mount_xyz=m_xyz, mount_rpy=m_rpy,
                     ee_xyz=ee_xyz, gravity=gravity)
    locked = {jn: v for jn, v in values.items() if jn not in wheel_set}
    locked.update({jn: v for jn, v in locks.items() if jn in on_chain})
    limits = {jn: dict(joints[jn].limits) for jn in moving}
    imp = UrdfImport(spec=spec, chain=tuple(moving), locked=locked, merged=merged, wheels=wheel_pair,
                     wheel_signs=signs, wheel_radius_source=radius_src,
                     base_pose=(J.tuple3(t_base[:3, 3]), tuple(map(J.tuple3, t_base[:3, :3]))), limits=limits)
    # the RobotSpec records what the import did (its TOML keeps it)
    source = f"imported from the URDF {Path(path).name} (ee_link {ee_link})\n{imp.summary()}"
    return dataclasses.replace(imp, spec=dataclasses.replace(spec, source=source[:20000]))


def from_urdf(path: str | Path, *, ee_link: str, base_link: str | None = None,
              lock: Mapping[str, float] | None = None, base: DiffDriveBase | None = None,
              mount_xyz: Sequence[float] = (0.0, 0.0, 0.0), mount_rpy: Sequence[float] = (0.0, 0.0, 0.0),
              name: str | None = None, wheel_radius: float | None = None, gravity: float = 9.81) -> RobotSpec:
    """A robot from a URDF: a mobile manipulator, or an arm mounted on a given base.

    Parameters
    ----------
    path : str or Path
        The URDF file (UTF-8, at most :data:`MAX_URDF_BYTES`, no DOCTYPE or ENTITY).
    ee_link : str
        The end-effector link; its origin is the end-effector point.
    base_link : str, optional
        Where the chain starts (default: the root link). Joints between the root and it
        must be fixed or locked. Its frame is the arm's mount frame.
    lock : mapping of str to float, optional
        Joint values to lock at (rad or m). Every joint off the chain is locked, at 0
        unless given here; a chain joint given here becomes fixed at that value. Values
        must lie within the joint's limits.
    base : DiffDriveBase, optional
        For an arm URDF without wheels (required then; refused when the URDF has a drive,
        unless its wheel joints are locked). Mass fixed at the arm's root is added to it.
    mount_xyz, mount_rpy : 3 floats
        With ``base``: the pose of ``base_link``'s frame in mobman's base frame (origin on
        the ground under the axle midpoint). Ignored for a mobile URDF, whose mount comes
        from the wheels.
    name : str, optional
        Robot name (default: the URDF's robot name, else the file stem).
    wheel_radius : float, optional
        Wheel radius R in m, instead of the wheels' collision cylinders or spheres.
    gravity : float
        Gravitational acceleration along -z in m/s^2 (URDF has none; default 9.81).

    Returns
    -------
    RobotSpec
        ``q = [x, y, theta, chain joints]``; :func:`import_urdf` also says what was done.

    Raises
    ------
    ValueError
        One line naming the element: the file (size, encoding, DOCTYPE/ENTITY, XML), a
        link or joint (numbers, masses, inertias, types, tree), the arguments (``ee_link:
        no link 'foo' in the URDF (links: ...)``), or what mobman cannot represent (a
        mimic, floating or planar joint on the chain, no wheels and no ``base``).

    Examples
    --------
    >>> robot = from_urdf("tiago_no_hand.urdf", ee_link="arm_tool_link",
    ...                   lock={"torso_lift_joint": 0.15})           # doctest: +SKIP
    """
    return import_urdf(path, ee_link=ee_link, base_link=base_link, lock=lock, base=base, mount_xyz=mount_xyz,
                       mount_rpy=mount_rpy, name=name, wheel_radius=wheel_radius, gravity=gravity).spec
