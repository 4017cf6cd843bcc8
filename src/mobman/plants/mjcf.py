"""MJCF export of a :class:`~mobman.robots.spec.RobotSpec`: the robot as a MuJoCo contact model.

The MJCF describes the robot of the :mod:`mobman.robots.spec` frames on a ground plane, so that
its dynamics, restricted to rolling without slip, equal mobman's reduced dynamics
(Mbar, Gbar). The XML is built with :mod:`xml.etree.ElementTree`; numbers are written
with ``repr`` of Python floats. MuJoCo is not imported here.

World and frames
----------------
MJCF world = mobman world: z up, the ground plane at z = 0, gravity ``robot.gravity``
along -z. The body ``base`` is mobman's base frame, its origin at the point of the ground
under the axle midpoint, x forward; everything measured in the base frame (``mount_xyz``,
``base.com``) is measured from that point and the wheel axle runs at height R in it.
mobman's model does not depend on this vertical placement (the base moves in the plane;
theory.md puts its z = 0 at the axle, which shifts the potential by a constant), and with
it the site ``ee`` is at ``Model.ee_position(q)``. ``qpos0`` has the base at the origin
standing on the ground, every joint angle 0; the keyframe ``home`` is
``MjcfOptions.home`` (default q = 0).

Bodies, joints, actuators
-------------------------
- ``base``: free joint ``base`` (qpos: position of the base frame origin, then its
  quaternion; qvel: world-frame velocity of that origin, then the angular velocity in the
  base frame), a collision box ``chassis`` at axle height, and the casters;
- ``wheel_right`` at (0, -D, R) and ``wheel_left`` at (0, +D, R): bodies with a hinge of
  the same name, axis (0, 1, 0), so that a positive rate rolls the base forward (mobman's
  theta_R, theta_L), and a wheel geom of radius R (a cylinder, or an ellipsoid with a
  single contact point);
- casters ``caster_0``, ... (default two, at (+d, 0) and (-d, 0), d = max(D, 1.5 r) with r
  a bound on the horizontal distance of the robot's CoM from the axle midpoint over all
  arm poses): spheres of the base body, no joints, frictionless (``condim=1``, ``priority=1``: a contact takes the
  higher-priority geom's parameters, otherwise MuJoCo would take the larger of the two
  frictions), standing ``caster_clearance`` (default R/50) above the ground. They do not
  touch the ground while the base is level, so they carry no load when the robot's CoM is
  over the axle; otherwise the base tips by about clearance / caster distance onto the
  caster on the CoM's side, which then carries the moment the wheels cannot. Two casters
  (front and back) catch the base whichever side its CoM is on;
- the body ``mount`` (no joint, no mass) at ``mount_xyz`` / ``mount_rpy``, then one body
  per arm link named after it, with a hinge (a slide for a prismatic joint) of the
  same name about the link's ``axis``
  at the link frame origin, the link's mass, CoM and full inertia tensor; the site ``ee``
  at ``ee_xyz`` in the last link;
- motors (torque actuators, gear 1, unlimited) named ``wheel_right``, ``wheel_left`` and
  after each link: ctrl is mobman's tau for that joint in N m with mobman's sign
  (equal positive ctrl on both wheels drives forward, right > left turns towards +yaw).

Rotations (``euler``) are URDF roll-pitch-yaw: ``eulerseq="XYZ"`` (fixed axes),
R = Rz(yaw) Ry(pitch) Rx(roll).

Masses and inertias (:func:`mass_split`)
----------------------------------------
mobman's base holds the body *and the wheels*: mass m_b, CoM c, yaw inertia I_b about the
vertical through c (the wheels' share included), and the spin inertia Iw of each wheel,
which enters the kinetic energy only as 1/2 Iw phi_dot^2. In the MJCF each wheel is a body
of mass m_w at its axle centre (0, -+D, R) with the inertia diag(s/2, s, s/2) about it
(a thin disc: spin s about its axle, the least transverse moment MuJoCo's triangle
inequality allows) and the armature a = Iw' - s on its hinge, Iw' = max(Iw,
``min_wheel_inertia``). The base body holds the rest:

- mass m_b - 2 m_w; CoM (m_b c_xy / (m_b - 2 m_w), (m_b c_z - 2 m_w R) / (m_b - 2 m_w)),
  so the first moments of base + wheels are m_b c;
- yaw inertia about its CoM
  I_b + m_b |c_xy|^2 - (m_b - 2 m_w) |c_body,xy|^2 - 2 (m_w D^2 + s/2),
  so the yaw inertia of base + wheels about the axle midpoint is mobman's
  ``Izz_b`` = I_b + m_b |c_xy|^2 (parallel axes: the wheels at +-D, the base body at its
  CoM); the same value about its x and y axes (mobman's base only yaws: only the vertical
  moment enters its model, as in the URDF export).

With the base level (roll = pitch = 0), a wheel's angular velocity is omega e_z +
phi_dot e_y, and its kinetic energy is 1/2 m_w |v|^2 + 1/2 (s/2) omega^2 + 1/2 (s + a)
phi_dot^2 for any spin angle; the armature adds 1/2 a phi_dot^2 exactly like spin inertia.
So the totals match exactly: the MJCF's kinetic energy on the rolling manifold is
mobman's, with Iw replaced by Iw' (:func:`equivalent_robot`), and its gravity forces are
mobman's G. MuJoCo rejects a body without mass or spin inertia, hence ``min_wheel_inertia``
(default 1e-3 m_b R^2) when Iw is 0 (the thesis robot): compare against
``equivalent_robot(robot, options)``.

Defaults (each overridable): m_w = min(0.05 m_b, 0.05 I_b / (D^2 + 2 |c_xy|^2)) and s =
min(Iw', 0.1 I_b), so the wheel bodies take at most a fifth of I_b; a = Iw' - s is 0
unless the robot's wheels spin heavier than a physical wheel within that budget allows
(``li_ge_ming_2007``: Iw = 1 per wheel, I_b = 0.5: no disc of spin 1 has a transverse
moment below 0.5, so most of Iw becomes armature).

Contacts
--------
The wheels (``priority=1``) give the wheel-ground contacts ``friction`` (sliding,
torsional, rolling), ``condim`` 3, 4 or 6 as the torsional and rolling coefficients are
zero or not. All geoms use ``solref`` and ``solimp``. Collision bits: the floor has
``contype=1, conaffinity=0``, the robot's collision geoms ``contype=0, conaffinity=1``, so
they touch the floor and never each other. The arm's geoms are visual only by default
(``arm_collision="none"``: an arm mounted at floor height, as in the presets, would
otherwise stand in the ground); ``"ground"`` lets them touch the floor, ``"all"`` also the
chassis and each other (bit 2; MuJoCo still skips parent-child pairs). No joint damping,
stiffness or armature except the wheel armature above, unless ``damping`` or ``armature``
is set (these are not part of mobman's model).
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from typing import Any, Sequence

import numpy as np

# the options, and the names of their choices, stay importable from here
from mobman.plants.mjcf_options import ARM_COLLISIONS, CONES, INTEGRATORS, WHEEL_SHAPES, MjcfOptions  # noqa: F401
from mobman.robots.spec import RobotSpec

__all__ = ["MassSplit", "MjcfOptions", "equivalent_robot", "mass_split", "robot_to_mjcf"]

_MJMINVAL = 1e-15                          # MuJoCo's smallest mass / inertia of a moving body
_RESERVED_BODIES = ("world", "base", "wheel_right", "wheel_left", "mount")
_RESERVED_JOINTS = ("base", "wheel_right", "wheel_left")
# characters XML 1.0 cannot hold, even escaped
_XML_INVALID = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ufffe\uffff\ud800-\udfff]")


# ------------------------------------------------------------ mass mapping
@dataclass(frozen=True, kw_only=True)
class MassSplit:
    """How the robot's base mass and inertia are split between the base body and the wheels.

    Attributes
    ----------
    wheel_inertia : float
        Spin inertia Iw' of each wheel written to the MJCF: max(Iw, min_wheel_inertia).
    wheel_mass : float
        Mass m_w of each wheel body.
    wheel_spin : float
        Spin moment s of each wheel body about its axle (its transverse moments are s / 2).
    wheel_armature : float
        Armature a = Iw' - s of each wheel hinge (besides ``MjcfOptions.armature``).
    base_mass : float
        Mass of the base body, m_b - 2 m_w.
    base_com : tuple of 3 float
        CoM of the base body in the base frame.
    base_inertia : float
        Moment of inertia of the base body about each axis through its CoM.
    """

    wheel_inertia: float
    wheel_mass: float
    wheel_spin: float
    wheel_armature: float
    base_mass: float
    base_com: tuple[float, float, float]
    base_inertia: float


def _split(robot: RobotSpec, options: MjcfOptions, errors: list[str]) -> MassSplit | None:
    b = robot.base
    R, D, mb, ib = b.wheel_radius, b.half_track, b.mass, b.yaw_inertia
    c = np.asarray(b.com, dtype=float)
    cxy2 = float(c[0] ** 2 + c[1] ** 2)
    if ib <= 0:
        errors.append("base.yaw_inertia: expected a positive number for the MJCF export (the wheel bodies' "
                      f"yaw inertia comes out of it), got {ib!r}")
        return None
    floor = options.min_wheel_inertia if options.min_wheel_inertia is not None else 1e-3 * mb * R * R
    iw = max(b.wheel_inertia, floor)
    mw = options.wheel_mass if options.wheel_mass is not None else min(0.05 * mb, 0.05 * ib / (D * D + 2 * cxy2))
    if options.wheel_armature is None:
        spin = min(iw, 0.1 * ib)
        arm = iw - spin
    else:
        arm = options.wheel_armature
        spin = iw - arm
    n_err = len(errors)
    if not 2 * mw < mb:
        errors.append(f"wheel_mass: expected less than half the base mass {mb!r}, got {mw!r}")
    if not spin > 2 * _MJMINVAL:
        errors.append(f"wheel_armature: expected less than the wheel spin inertia {iw!r}, got {arm!r}")
    if len(errors) > n_err:
        return None
    m_body = mb - 2 * mw
    com = (mb * c[0] / m_body, mb * c[1] / m_body, (mb * c[2] - 2 * mw * R) / m_body)
    inertia = ib + mb * cxy2 - m_body * (com[0] ** 2 + com[1] ** 2) - 2 * (mw * D * D + 0.5 * spin)
    if not inertia > _MJMINVAL * max(1.0, ib):
        errors.append(f"wheel_mass, wheel_armature: the wheel bodies (mass {mw!r}, spin {spin!r}) take more "
                      f"yaw inertia than the base's {ib!r} (the base body would keep {inertia!r}); "
                      "give a smaller wheel_mass or a larger wheel_armature")
        return None
    return MassSplit(wheel_inertia=float(iw), wheel_mass=float(mw), wheel_spin=float(spin),
                     wheel_armature=float(arm), base_mass=float(m_body),
                     base_com=tuple(float(x) for x in com), base_inertia=float(inertia))  # type: ignore[arg-type]


def mass_split(robot: RobotSpec, options: MjcfOptions | None = None) -> MassSplit:
    """The base body and wheel bodies' masses and inertias written for ``robot``.

    Parameters
    ----------
    robot : RobotSpec
        The robot.
    options : MjcfOptions, optional
        Export options (``wheel_mass``, ``wheel_armature``, ``min_wheel_inertia``).

    Returns
    -------
    MassSplit

    Raises
    ------
    ValueError
        If the wheels cannot be given mass and inertia within the base's (every problem named).
    """
    errors: list[str] = []
    split = _split(robot, options or MjcfOptions(), errors)
    if errors:
        raise ValueError("robot_to_mjcf: " + "; ".join(errors))
    return split  # type: ignore[return-value]


def equivalent_robot(robot: RobotSpec, options: MjcfOptions | None = None) -> RobotSpec:
    """The robot whose mobman model the MJCF of ``robot`` reproduces exactly.

    That is ``robot`` with the wheel spin inertia raised to ``min_wheel_inertia`` where it is
    smaller (MuJoCo cannot spin a wheel without inertia); otherwise ``robot`` itself. Use it
    for the ideal plant of every comparison with the MJCF.

    Parameters
    ----------
    robot : RobotSpec
    options : MjcfOptions, optional

    Returns
    -------
    RobotSpec
    """
    iw = mass_split(robot, options).wheel_inertia
    if iw == robot.base.wheel_inertia:
        return robot
    return robot.replace(base=replace(robot.base, wheel_inertia=iw))


# ------------------------------------------------------------------ writing
def _f(x: float) -> str:
    return repr(float(x) + 0.0)  # + 0.0 turns -0.0 into 0.0


def _v(values: Sequence[float]) -> str:
    return " ".join(_f(x) for x in values)


def _sub(parent: ET.Element, tag: str, **attrs: Any) -> ET.Element:
    return ET.SubElement(parent, tag, {k: v if isinstance(v, str) else _f(v) for k, v in attrs.items()})


def _check_names(robot: RobotSpec, errors: list[str]) -> None:
    for where, name in [("name", robot.name)] + [(f"links[{i}].name", l.name) for i, l in enumerate(robot.links)]:
        bad = _XML_INVALID.search(name)
        if bad:
            errors.append(f"{where}: expected text XML can hold, got {name!r} (character {bad.group()!r})")
    clashes = sorted({l.name for l in robot.links} & (set(_RESERVED_BODIES) | set(_RESERVED_JOINTS)))
    if clashes:
        errors.append(f"links: name(s) {', '.join(map(repr, clashes))} clash with generated MJCF names "
                      f"(reserved: {', '.join(sorted(set(_RESERVED_BODIES)))})")
    for i, link in enumerate(robot.links):
        if float(np.linalg.eigvalsh(np.asarray(link.inertia))[0]) <= _MJMINVAL:
            errors.append(f"links[{i}].inertia: MuJoCo needs positive principal moments (> {_MJMINVAL!r}) "
                          f"for a moving body, got {np.linalg.eigvalsh(np.asarray(link.inertia)).tolist()}")


def _com_reach(robot: RobotSpec) -> float:
    """A bound on the horizontal distance of the robot's CoM from the axle midpoint over all arm poses."""
    moment = robot.base.mass * math.hypot(*robot.base.com[:2])
    reach = float(np.linalg.norm(robot.mount_xyz))
    for link in robot.links:
        reach += float(np.linalg.norm(link.origin_xyz))
        moment += link.mass * (reach + float(np.linalg.norm(link.com)))
    return moment / (robot.base.mass + sum(link.mass for link in robot.links))


def _joint_extras(options: MjcfOptions, armature: float = 0.0) -> dict[str, Any]:
    extra: dict[str, Any] = {}
    if options.damping:
        extra["damping"] = options.damping
    if armature + options.armature:
        extra["armature"] = armature + options.armature
    return extra


def robot_to_mjcf(robot: RobotSpec, *, options: MjcfOptions | None = None) -> str:
    """Return an MJCF document of ``robot`` on a ground plane.

    The bodies, joints, actuators, the world frame and the mass mapping are described in
    the module docstring (:mod:`mobman.plants.mjcf`). Load it with
    ``mujoco.MjModel.from_xml_string(text)``; the free joint is ``base``, the wheel hinges
    ``wheel_right`` / ``wheel_left``, the arm hinges carry the link names, the site ``ee``
    is the end effector and the keyframe ``home`` is ``options.home``.

    Parameters
    ----------
    robot : RobotSpec
        The robot description.
    options : MjcfOptions, optional
        Contact, solver and geometry options (defaults: :class:`MjcfOptions`).

    Returns
    -------
    str
        The MJCF XML text.

    Raises
    ------
    ValueError
        On a name XML cannot hold or one that clashes with a generated name, a ``home`` of
        the wrong length, a link inertia MuJoCo rejects, or wheels that do not fit in the
        base's mass and inertia; every problem at once.
    """
    if not isinstance(robot, RobotSpec):
        raise TypeError(f"robot: expected a RobotSpec, got {type(robot).__name__}")
    opt = options if options is not None else MjcfOptions()
    if not isinstance(opt, MjcfOptions):
        raise TypeError(f"options: expected MjcfOptions, got {type(opt).__name__}")
    errors: list[str] = []
    _check_names(robot, errors)
    if opt.home is not None and len(opt.home) != robot.nq:
        errors.append(f"home: expected {robot.nq} numbers (q = [x, y, theta_b, q_1..q_{robot.n_links}]), "
                      f"got {len(opt.home)}")
    split = _split(robot, opt, errors)
    if errors:
        raise ValueError("robot_to_mjcf: " + "; ".join(errors))
    assert split is not None

    base = robot.base
    R, D = base.wheel_radius, base.half_track
    width = opt.wheel_width if opt.wheel_width is not None else 0.2 * R
    rho = opt.caster_radius if opt.caster_radius is not None else 0.25 * R
    clear = opt.caster_clearance if opt.caster_clearance is not None else R / 50
    if opt.caster_positions is not None:
        casters = opt.caster_positions
    else:
        dc = max(D, 1.5 * _com_reach(robot))
        casters = ((dc, 0.0), (-dc, 0.0))
    home = opt.home if opt.home is not None else (0.0,) * robot.nq
    sliding, torsional, rolling = opt.friction
    condim = "6" if rolling > 0 else "4" if torsional > 0 else "3"
    link_radius = 0.05 * D
    arm_bits = {"none": ("0", "0"), "ground": ("0", "1"), "all": ("2", "3")}[opt.arm_collision]
    chassis_bits = ("2", "3") if opt.arm_collision == "all" else ("0", "1")

    root = ET.Element("mujoco", {"model": robot.name})
    root.append(ET.Comment(" generated by mobman.plants.mjcf.robot_to_mjcf: ctrl is mobman's tau in N m; "
                           "see that module's docstring for frames and the mass mapping "))
    _sub(root, "compiler", angle="radian", eulerseq="XYZ", inertiafromgeom="false", autolimits="true")
    _sub(root, "option", timestep=opt.timestep, gravity=_v((0.0, 0.0, -robot.gravity)),
         integrator=opt.integrator, cone=opt.cone, impratio=opt.impratio,
         noslip_iterations=str(opt.noslip_iterations))
    default = _sub(root, "default")
    _sub(default, "geom", friction=_v((sliding, 0.0, 0.0)), solref=_v(opt.solref), solimp=_v(opt.solimp))
    world = _sub(root, "worldbody")
    _sub(world, "geom", name="floor", type="plane", size="0 0 1", contype="1", conaffinity="0", condim="3",
         rgba="0.8 0.8 0.8 1")

    # ------------------------------------------------------------------ base
    body = _sub(world, "body", name="base", pos="0 0 0")
    _sub(body, "freejoint", name="base")
    ib = split.base_inertia
    _sub(body, "inertial", pos=_v(split.base_com), mass=split.base_mass, diaginertia=_v((ib, ib, ib)))
    hx = max([D] + [abs(x) for x, _ in casters])
    _sub(body, "geom", name="chassis", type="box", pos=_v((0.0, 0.0, R)), size=_v((hx, 0.75 * D, 0.25 * R)),
         contype=chassis_bits[0], conaffinity=chassis_bits[1], rgba="0.55 0.6 0.7 1")
    for k, (x, y) in enumerate(casters):
        _sub(body, "geom", name=f"caster_{k}", type="sphere", size=_f(rho), pos=_v((x, y, rho + clear)),
             contype="0", conaffinity="1", condim="1", priority="1", friction="0 0 0", rgba="0.9 0.9 0.9 1")

    # ---------------------------------------------------------------- wheels
    mw, spin = split.wheel_mass, split.wheel_spin
    for side, y in (("right", -D), ("left", D)):
        wheel = _sub(body, "body", name=f"wheel_{side}", pos=_v((0.0, y, R)))
        _sub(wheel, "joint", name=f"wheel_{side}", type="hinge", axis="0 1 0",
             **_joint_extras(opt, split.wheel_armature))
        _sub(wheel, "inertial", pos="0 0 0", mass=mw, diaginertia=_v((0.5 * spin, spin, 0.5 * spin)))
        shape = ({"type": "cylinder", "size": _v((R, 0.5 * width)), "zaxis": "0 1 0"}
                 if opt.wheel_shape == "cylinder" else {"type": "ellipsoid", "size": _v((R, 0.5 * width, R))})
        _sub(wheel, "geom", name=f"wheel_{side}", **shape, contype="0", conaffinity="1", condim=condim,
             priority="1", friction=_v(opt.friction), rgba="0.15 0.15 0.15 1")

    # ------------------------------------------------------------------- arm
    parent = _sub(body, "body", name="mount", pos=_v(robot.mount_xyz), euler=_v(robot.mount_rpy))
    for i, link in enumerate(robot.links):
        parent = _sub(parent, "body", name=link.name, pos=_v(link.origin_xyz), euler=_v(link.origin_rpy))
        _sub(parent, "joint", name=link.name, type="slide" if link.joint == "prismatic" else "hinge",
             axis=_v(link.axis), **_joint_extras(opt))
        inertia = np.asarray(link.inertia, dtype=float)
        _sub(parent, "inertial", pos=_v(link.com), mass=link.mass,
             fullinertia=_v((inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2],
                             inertia[1, 2])))
        end = np.asarray(robot.links[i + 1].origin_xyz if i + 1 < robot.n_links else robot.ee_xyz, dtype=float)
        shape = ({"type": "capsule", "fromto": _v((0.0, 0.0, 0.0, *end)), "size": _f(link_radius)}
                 if float(np.linalg.norm(end)) > 1e-9 else {"type": "sphere", "size": _f(link_radius)})
        _sub(parent, "geom", **shape, contype=arm_bits[0], conaffinity=arm_bits[1], group="1",
             rgba="0.9 0.55 0.15 1")
    _sub(parent, "site", name="ee", pos=_v(robot.ee_xyz), size=_f(1.5 * link_radius), rgba="0.2 0.4 0.9 1")

    # ---------------------------------------------------- keyframe, actuators
    x, y, th = home[:3]
    qpos = (x, y, 0.0, math.cos(0.5 * th), 0.0, 0.0, math.sin(0.5 * th), 0.0, 0.0, *home[3:])
    _sub(_sub(root, "keyframe"), "key", name="home", qpos=_v(qpos))
    act = _sub(root, "actuator")
    for name in ["wheel_right", "wheel_left"] + [link.name for link in robot.links]:
        _sub(act, "motor", name=name, joint=name, gear="1")

    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
