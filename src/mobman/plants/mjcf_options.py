"""The options of the MJCF export (:class:`MjcfOptions`): contact, friction, solver, wheel and arm
geometry, each checked at construction. The model they describe is in :mod:`mobman.plants.mjcf`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from mobman.robots.parts import _scalar

__all__ = ["MjcfOptions", "CONES", "INTEGRATORS", "WHEEL_SHAPES", "ARM_COLLISIONS"]


CONES = ("pyramidal", "elliptic")


INTEGRATORS = ("Euler", "RK4", "implicit", "implicitfast")


WHEEL_SHAPES = ("cylinder", "ellipsoid")


ARM_COLLISIONS = ("none", "ground", "all")


_SOLIMP_TAIL = (0.5, 2.0)                 # MuJoCo's defaults of solimp's midpoint and power


# ----------------------------------------------------------------- validation
def _number(value: Any, name: str, errors: list[str], *, positive: bool = False,
            nonnegative: bool = False) -> float:
    """A number (not a boolean or a string) as robots/parts.py checks one, with the same messages."""
    return _scalar(value, name, errors, positive=positive, nonnegative=nonnegative)


def _numbers(value: Any, name: str, lengths: tuple[int, ...], errors: list[str]) -> tuple[float, ...]:
    what = " or ".join(str(n) for n in lengths)
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        errors.append(f"{name}: expected {what} numbers, got {value!r}")
        return ()
    if len(value) not in lengths:
        errors.append(f"{name}: expected {what} numbers, got {len(value)}: {list(value)!r}")
        return ()
    n_err = len(errors)
    out = tuple(_number(v, f"{name}[{i}]", errors) for i, v in enumerate(value))
    return out if len(errors) == n_err else ()


def _choice(value: Any, name: str, choices: tuple[str, ...], errors: list[str]) -> None:
    if value not in choices:
        errors.append(f"{name}: expected one of {', '.join(map(repr, choices))}, got {value!r}")


@dataclass(frozen=True, kw_only=True)
class MjcfOptions:
    """How a robot is written as MJCF: contact, solver and the parts mobman has no data for.

    Every field has a default; ``None`` means "derived from the robot" as stated. All
    problems are reported at once, each with its field name.

    Parameters
    ----------
    friction : 3 floats
        Wheel-ground friction (sliding, torsional in m, rolling in m); default (1, 0, 0),
        i.e. Coulomb friction without spin or rolling resistance (mobman's model has
        neither). The contact dimension follows: 3, 4 if torsional > 0, 6 if rolling > 0.
        The floor uses the sliding value for the chassis and arm contacts.
    cone : {"elliptic", "pyramidal"}
        Friction cone (default elliptic, the more faithful one).
    impratio : float
        Ratio of frictional to normal constraint impedance (MuJoCo default 1).
    solref : 2 floats
        Contact reference (time constant s, damping ratio), both positive, the time
        constant at least 2 ``timestep`` (MuJoCo would silently raise it); or (-stiffness,
        -damping), both negative. Default (0.02, 1), MuJoCo's.
    solimp : 3 or 5 floats
        Contact impedance (dmin, dmax, width, midpoint, power); default MuJoCo's
        (0.9, 0.95, 0.001, 0.5, 2). Three numbers get midpoint 0.5 and power 2.
    noslip_iterations : int
        Iterations of MuJoCo's no-slip post-processor (default 0: off).
    timestep : float
        Time step in s (default 0.001).
    integrator : {"implicitfast", "Euler", "RK4", "implicit"}
        MuJoCo's integrator (default implicitfast, MuJoCo's recommendation).
    wheel_shape : {"cylinder", "ellipsoid"}
        Wheel collision geometry of radius R. A cylinder touches the plane at both rims
        (two contacts, which scrub when turning); an ellipsoid (R, width/2, R) touches it
        at one point.
    wheel_width : float or None
        Wheel width in m; None: R / 5.
    wheel_mass : float or None
        Mass of each wheel body in kg, taken out of the base mass; None: min(0.05 m_b,
        0.05 I_b / (D^2 + 2 |c_xy|^2)).
    wheel_armature : float or None
        Part of each wheel's spin inertia written as hinge armature instead of body
        inertia; None: max(0, Iw' - 0.1 I_b) (see the module docstring).
    min_wheel_inertia : float or None
        Smallest wheel spin inertia written, kg m^2 (MuJoCo needs one); None: 1e-3 m_b R^2.
    caster_positions : sequence of (x, y) or None
        Caster positions in the base frame, m; () for none; None: (d, 0) and (-d, 0) with
        d = max(D, 1.5 r), r a bound on the CoM's horizontal distance from the axle
        midpoint over all arm poses (so the CoM stays between the casters).
    caster_radius : float or None
        Caster sphere radius in m; None: R / 4.
    caster_clearance : float or None
        Gap between the casters and the ground with the base level, m; None: R / 50.
    arm_collision : {"none", "ground", "all"}
        Which contacts the arm links' capsules take part in (default none: visual only).
    damping, armature : float
        Joint damping (N m s/rad) and armature (kg m^2) added to every hinge, wheels and
        arm (default 0; not part of mobman's model).
    home : sequence of float or None
        q = [x, y, theta_b, q_1..q_n] of the keyframe ``home`` (None: zeros).
    """

    friction: tuple[float, float, float] = (1.0, 0.0, 0.0)
    cone: str = "elliptic"
    impratio: float = 1.0
    solref: tuple[float, float] = (0.02, 1.0)
    solimp: tuple[float, ...] = (0.9, 0.95, 0.001, 0.5, 2.0)
    noslip_iterations: int = 0
    timestep: float = 0.001
    integrator: str = "implicitfast"
    wheel_shape: str = "cylinder"
    wheel_width: float | None = None
    wheel_mass: float | None = None
    wheel_armature: float | None = None
    min_wheel_inertia: float | None = None
    caster_positions: tuple[tuple[float, float], ...] | None = None
    caster_radius: float | None = None
    caster_clearance: float | None = None
    arm_collision: str = "none"
    damping: float = 0.0
    armature: float = 0.0
    home: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        errors: list[str] = []
        s = object.__setattr__
        fr = _numbers(self.friction, "friction", (3,), errors)
        if fr and min(fr) < 0:
            errors.append(f"friction: expected non-negative numbers, got {list(fr)!r}")
        s(self, "friction", fr)
        _choice(self.cone, "cone", CONES, errors)
        _choice(self.integrator, "integrator", INTEGRATORS, errors)
        _choice(self.wheel_shape, "wheel_shape", WHEEL_SHAPES, errors)
        _choice(self.arm_collision, "arm_collision", ARM_COLLISIONS, errors)
        s(self, "impratio", _number(self.impratio, "impratio", errors, positive=True))
        n_err = len(errors)
        dt = _number(self.timestep, "timestep", errors, positive=True)
        s(self, "timestep", dt)
        ref = _numbers(self.solref, "solref", (2,), errors)
        if ref:
            if ref[0] > 0 and ref[1] > 0:
                if len(errors) == n_err and ref[0] < 2 * dt:
                    errors.append(f"solref: expected a time constant of at least 2 * timestep = "
                                  f"{2 * dt!r}, got {ref[0]!r} (MuJoCo would use 2 * timestep)")
            elif not (ref[0] < 0 and ref[1] < 0):
                errors.append(f"solref: expected (time constant, damping ratio) both positive or "
                              f"(-stiffness, -damping) both negative, got {list(ref)!r}")
        s(self, "solref", ref)
        imp = _numbers(self.solimp, "solimp", (3, 5), errors)
        if imp:
            imp = imp + _SOLIMP_TAIL[len(imp) - 3:]
            d0, d1, width, mid, power = imp
            if not (0 < d0 < 1 and 0 < d1 < 1 and d0 <= d1 and width >= 0 and 0 < mid < 1 and power >= 1):
                errors.append("solimp: expected 0 < dmin <= dmax < 1, width >= 0, 0 < midpoint < 1 and "
                              f"power >= 1, got {list(imp)!r}")
        s(self, "solimp", imp)
        n = self.noslip_iterations
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            errors.append(f"noslip_iterations: expected a non-negative integer, got {n!r}")
        else:
            s(self, "noslip_iterations", int(n))
        for name, positive in (("wheel_width", True), ("wheel_mass", True), ("wheel_armature", False),
                               ("min_wheel_inertia", True), ("caster_radius", True),
                               ("caster_clearance", False)):
            value = getattr(self, name)
            if value is not None:
                s(self, name, _number(value, name, errors, positive=positive, nonnegative=not positive))
        s(self, "damping", _number(self.damping, "damping", errors, nonnegative=True))
        s(self, "armature", _number(self.armature, "armature", errors, nonnegative=True))
        if self.caster_positions is not None:
            cp = self.caster_positions
            if isinstance(cp, (str, bytes)) or not isinstance(cp, Sequence):
                errors.append(f"caster_positions: expected a sequence of (x, y) pairs, got {cp!r}")
            else:
                s(self, "caster_positions",
                  tuple(_numbers(p, f"caster_positions[{i}]", (2,), errors) for i, p in enumerate(cp)))
        if self.home is not None:
            h = self.home
            if isinstance(h, (str, bytes)) or not isinstance(h, (Sequence, np.ndarray)) or len(h) < 4:
                errors.append(f"home: expected q = [x, y, theta_b, q_1..q_n] (at least 4 numbers), got {h!r}")
            else:
                home = tuple(_number(v, f"home[{i}]", errors) for i, v in enumerate(h))
                s(self, "home", home)
        if errors:
            raise ValueError("invalid MJCF options: " + "; ".join(errors))
