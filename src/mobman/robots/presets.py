"""Preset robots: the thesis's chapter-5 robot and the chapter-4 robot of Li, Ge and Ming (2007).

Robots from a URDF: :func:`from_urdf` (re-exported from :mod:`mobman.robots.urdf_import`).
"""

from __future__ import annotations

import math
import numbers
from pathlib import Path
from typing import Any

import numpy as np

from mobman.robots.spec import DiffDriveBase, Link, RobotSpec
from mobman.robots.urdf_import import from_urdf

__all__ = ["thesis_5dof", "li_ge_ming_2007", "tiago", "panda_base", "ARM_BASE", "example_robot_data_file", "PRESETS", "get",
           "preset_defaults",
           "from_urdf"]

_THESIS_RANGES: dict[str, str] = {
    "m_b": "positive", "m1": "positive", "m2": "positive", "I_b": "positive", "I1": "non-negative",
    "I2": "non-negative", "l1": "non-negative", "l2": "non-negative", "lc2": "real", "R": "positive",
    "D": "positive", "g": "non-negative",
}
"""What each thesis_5dof override must be (masses and the base's yaw inertia positive, ...)."""
_MAX_OVERRIDE = 1e9

_THESIS_DEFAULTS: dict[str, float] = {
    "m_b": 32.0, "m1": 3.0, "m2": 3.0, "I_b": 1.0, "I1": 1.0, "I2": 1.0,
    "l1": 1.0, "l2": 1.0, "lc2": 1.0, "R": 0.5, "D": 1.0, "g": 9.8,
}


def thesis_5dof(**overrides: float) -> RobotSpec:
    """The 5-DOF mobile manipulator of the thesis's chapter 5 (Table 5.2, read as in ERRATA).

    q = [x, y, theta_b, theta_1, theta_2]. Link 1 is a vertical column of height ``l1``
    turning about the vertical axis through the axle midpoint, its CoM on that axis and
    its inertia ``I1`` times the identity (only the moment about the vertical enters the
    dynamics). Link 2 is pitched by theta_2 from the horizontal (positive lifts), its
    CoM at ``lc2`` along the link with inertia ``I2`` times the identity about the CoM,
    and the end effector at ``l2``. Table 5.2's L1 = L2 = 1 give l1 = 1, l2 = lc2 = 1
    (ERRATA, "Parameters"); D = 1 m is the half track of the MATLAB code (the thesis's
    2D is the distance between the wheels).

    Parameters
    ----------
    **overrides : float
        Any of m_b, m1, m2, I_b, I1, I2, l1, l2, lc2, R, D, g.

    Returns
    -------
    RobotSpec

    Raises
    ------
    ValueError
        On an unknown override name or an invalid value.
    """
    unknown = sorted(set(overrides) - set(_THESIS_DEFAULTS))
    if unknown:
        raise ValueError(f"thesis_5dof: unknown override(s) {', '.join(unknown)} "
                         f"(allowed: {', '.join(_THESIS_DEFAULTS)})")
    p = {**_THESIS_DEFAULTS, **overrides}
    eye = lambda s: ((s, 0.0, 0.0), (0.0, s, 0.0), (0.0, 0.0, s))  # noqa: E731
    base = DiffDriveBase(wheel_radius=p["R"], half_track=p["D"], mass=p["m_b"],
                         yaw_inertia=p["I_b"])
    link1 = Link(name="link1", mass=p["m1"], com=(0.0, 0.0, 0.5 * p["l1"]), inertia=eye(p["I1"]),
                 axis=(0.0, 0.0, 1.0))
    link2 = Link(name="link2", mass=p["m2"], com=(p["lc2"], 0.0, 0.0), inertia=eye(p["I2"]),
                 origin_xyz=(0.0, 0.0, p["l1"]), axis=(0.0, -1.0, 0.0))
    return RobotSpec(name="thesis_5dof", base=base, links=(link1, link2),
                     ee_xyz=(p["l2"], 0.0, 0.0), gravity=p["g"])


def li_ge_ming_2007() -> RobotSpec:
    """The chapter-4 robot (thesis Table 4.1, after Li, Ge and Ming 2007).

    Table 4.1 gives m = m1 = m2 = 1 kg, I_p = 0.5, I1 = I2 = 1 kg m^2, R = 1 m,
    l1 = l2 = 0.5 m, d = 1 m, g = 9.8. What the table leaves open, and how it is read
    here:

    - The arm is mounted d = 1 m ahead of the axle midpoint, on the base's forward axis
      (x), at floor height.
    - Half track D = 1 m (the table gives none; the paper's l).
    - Wheel spin inertia Iw = 1 kg m^2 each (named in Appendix A.4, not valued).
    - The base's CoM is at the axle midpoint.
    - The arm has the same structure as the chapter-5 robot: link 1 a vertical column of
      height l1 = 0.5 m, CoM on its axis, inertia I1 times the identity; link 2 pitched
      by theta_2 from the horizontal, CoM at its tip (distance l2 = 0.5 m, as Appendix
      A.4's gravity term m2 g l2 suggests), inertia I2 times the identity, end effector
      at l2.
    - The table's "m^2" for the wheel radius and "Length of Link 2 (l1)" are typos
      (ERRATA M3).

    Returns
    -------
    RobotSpec
    """
    eye = lambda s: ((s, 0.0, 0.0), (0.0, s, 0.0), (0.0, 0.0, s))  # noqa: E731
    base = DiffDriveBase(wheel_radius=1.0, half_track=1.0, mass=1.0, yaw_inertia=0.5,
                         wheel_inertia=1.0)
    link1 = Link(name="link1", mass=1.0, com=(0.0, 0.0, 0.25), inertia=eye(1.0))
    link2 = Link(name="link2", mass=1.0, com=(0.5, 0.0, 0.0), inertia=eye(1.0),
                 origin_xyz=(0.0, 0.0, 0.5), axis=(0.0, -1.0, 0.0))
    return RobotSpec(name="li_ge_ming_2007", base=base, links=(link1, link2),
                     mount_xyz=(1.0, 0.0, 0.0), ee_xyz=(0.5, 0.0, 0.0), gravity=9.8)


def example_robot_data_file(*parts: str) -> Path:
    """A file of the example-robot-data package (``pip install "mobman[robots]"``).

    Parameters
    ----------
    *parts : str
        The path's last components, e.g. ``("tiago_description", "robots", "tiago_no_hand.urdf")``.

    Returns
    -------
    Path

    Raises
    ------
    ModuleNotFoundError
        If example-robot-data is not installed.
    FileNotFoundError
        If it has no such file.
    """
    from importlib import metadata

    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        raise ModuleNotFoundError("example-robot-data is not installed (pip install 'mobman[robots]')") from None
    for f in dist.files or ():
        if Path(*f.parts[-len(parts):]) == Path(*parts) and "robots" in f.parts:
            return Path(dist.locate_file(f))
    raise FileNotFoundError(f"example-robot-data has no {'/'.join(parts)}")


def tiago(*, head: tuple[float, float] = (0.0, 0.0)) -> RobotSpec:
    """PAL's TIAGo (``tiago_no_hand.urdf`` of example-robot-data): the prismatic torso and the
    7 arm joints on its differential drive, the head locked, the end effector at ``arm_tool_link``.

    Parameters
    ----------
    head : 2 floats
        The locked head joints ``head_1_joint``, ``head_2_joint`` (rad).

    Returns
    -------
    RobotSpec
        q = [x, y, theta, torso_lift_joint, arm_1_joint .. arm_7_joint].

    Raises
    ------
    ModuleNotFoundError
        If example-robot-data is not installed.
    """
    path = example_robot_data_file("tiago_description", "robots", "tiago_no_hand.urdf")
    return from_urdf(path, ee_link="arm_tool_link", lock={"head_1_joint": float(head[0]),
                                                          "head_2_joint": float(head[1])}, name="tiago")


ARM_BASE: dict[str, Any] = {"wheel_radius": 0.12, "half_track": 0.3, "mass": 25.0, "yaw_inertia": 1.2,
                            "com": (-0.05, 0.01, 0.2), "wheel_inertia": 0.015, "wheel_effort_limit": 6.0,
                            "wheel_velocity_limit": 10.15}
"""The differential-drive base the arms of example-robot-data are put on (tests/test_urdf_import.py's, with
TIAGo's wheel motor limits of example-robot-data's tiago_no_hand.urdf: 6 N m, 10.15 rad/s)."""


def panda_base() -> RobotSpec:
    """Franka's Panda (``panda.urdf`` of example-robot-data, with its inertials) on :data:`ARM_BASE`,
    mounted at (0.15, 0, 0.38) m in the base frame, the end effector at ``panda_hand`` (the fingers
    locked at 0): the robot of RTB's holistic example ("Frankie"), on a base that rolls.

    Returns
    -------
    RobotSpec
        q = [x, y, theta, panda_joint1 .. panda_joint7].

    Raises
    ------
    ModuleNotFoundError
        If example-robot-data is not installed.
    """
    path = example_robot_data_file("panda_description", "urdf", "panda.urdf")
    return from_urdf(path, ee_link="panda_hand", base=DiffDriveBase(**ARM_BASE), mount_xyz=(0.15, 0.0, 0.38),
                     name="panda_base")


PRESETS = {"thesis_5dof": thesis_5dof, "li_ge_ming_2007": li_ge_ming_2007, "tiago": tiago, "panda_base": panda_base}
"""The presets by name; ``tiago`` and ``panda_base`` need the example-robot-data package (``mobman[robots]``)."""


def preset_defaults(name: str) -> dict[str, float]:
    """The keyword overrides a preset accepts, with their default values ({} if none).

    Raises
    ------
    ValueError
        If ``name`` is not a preset.
    """
    if name not in PRESETS:
        raise ValueError(f"robot: unknown preset {name!r} (available: {', '.join(PRESETS)})")
    return dict(_THESIS_DEFAULTS) if name == "thesis_5dof" else {}


def get(name: str, **overrides: Any) -> RobotSpec:
    """Return a preset robot by name.

    Raises
    ------
    ValueError
        If ``name`` is not a preset, an override is not the preset's, or the preset needs a
        package that is missing (``tiago``: example-robot-data).
    """
    if not isinstance(name, str) or name not in PRESETS:
        raise ValueError(f"robot.preset: expected one of {', '.join(PRESETS)}, got {name!r:.60}")
    allowed = preset_defaults(name)
    errors = []
    for key in sorted(overrides, key=str):
        value = overrides[key]
        if key not in allowed:
            errors.append(f"robot.overrides.{key}: unknown override for {name} "
                          f"(allowed: {', '.join(allowed) if allowed else 'none, this preset takes no overrides'})")
        elif not isinstance(value, numbers.Real) or isinstance(value, (bool, np.bool_)):
            errors.append(f"robot.overrides.{key}: expected a number, got {value!r:.60}")
        else:
            kind = _THESIS_RANGES.get(key, "real")
            try:
                x = float(value)
            except OverflowError:
                x = math.inf
            ok = (math.isfinite(x) and abs(x) <= _MAX_OVERRIDE
                  and (kind == "real" or (x > 0 if kind == "positive" else x >= 0)))
            if not ok:
                errors.append(f"robot.overrides.{key}: expected a {kind if kind != 'real' else 'finite'} number "
                              f"of magnitude at most {_MAX_OVERRIDE:g}, got {str(value)[:40]}")
    if errors:
        raise ValueError("; ".join(errors))
    try:
        return PRESETS[name](**overrides)
    except ValueError as exc:
        raise ValueError(f"robot.overrides ({name}): {exc}") from None
    except (ModuleNotFoundError, FileNotFoundError) as exc:    # tiago: example-robot-data's URDF
        raise ValueError(f"robot.preset: {name!r} needs {exc}") from None
