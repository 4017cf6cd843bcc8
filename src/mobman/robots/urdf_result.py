"""What :func:`mobman.robots.urdf_import.import_urdf` returns: the robot and how it was made."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

from mobman.robots.spec import RobotSpec

__all__ = ["UrdfImport"]


@dataclass(frozen=True, kw_only=True)
class UrdfImport:
    """What :func:`import_urdf` made of a URDF, and how.

    Parameters
    ----------
    spec : RobotSpec
        The robot.
    chain : tuple of str
        The chain's moving joints in order (the arm links' joints), then q[3:].
    locked : dict of str to float
        Every non-fixed joint that was locked, with its value (chain joints made fixed and
        joints off the chain: casters, head, grippers).
    merged : dict of str to tuple of str
        For ``"base"`` and each arm link: the URDF links merged into it.
    wheels : tuple of 2 str or None
        The (right, left) wheel joints, or None for an arm mounted on a given base.
    wheel_signs : tuple of 2 float
        +1 if a positive rate of the URDF wheel joint rolls the base forward, else -1
        (right, left); (1, 1) without wheels.
    wheel_radius_source : str
        Where R came from: ``"collision cylinder"``, ``"collision sphere"``, ``"given"`` or
        ``"base"``.
    base_pose : tuple of (3,) tuple and (3, 3) tuple
        Position and rotation of mobman's base frame in the root link's frame.
    limits : dict of str to dict
        For each chain joint, its URDF ``lower``, ``upper``, ``velocity`` and ``effort``
        (None when absent), as read; the RobotSpec holds them too (``Link.position_limits``,
        ``velocity_limit``, ``effort_limit``; the wheels' in ``DiffDriveBase``), without the
        ones that mean none (a continuous joint's range, values of 1e9 and more).
    """

    spec: RobotSpec
    chain: tuple[str, ...]
    locked: Mapping[str, float]
    merged: Mapping[str, tuple[str, ...]]
    wheels: tuple[str, str] | None
    wheel_signs: tuple[float, float] = (1.0, 1.0)
    wheel_radius_source: str = "base"
    base_pose: tuple[tuple[float, ...], tuple[tuple[float, ...], ...]] = (
        (0.0, 0.0, 0.0), ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)))
    limits: Mapping[str, Mapping[str, float | None]] = field(default_factory=dict)

    def summary(self) -> str:
        """A few lines saying what the import did: chain, wheels, base, locked and merged joints."""
        s, b = self.spec, self.spec.base
        lines = [f"robot {s.name}: {s.n_links} arm link(s), q = [x, y, theta, {', '.join(self.chain)}]"]
        if self.wheels is not None:
            lines.append(f"wheels: {self.wheels[0]} (right), {self.wheels[1]} (left); R = {b.wheel_radius:.6g} m "
                         f"({self.wheel_radius_source}), D = {b.half_track:.6g} m, Iw = {b.wheel_inertia:.6g} kg m^2")
        else:
            lines.append(f"base: given (R = {b.wheel_radius:.6g} m, D = {b.half_track:.6g} m)")
        lines.append(f"base: mass {b.mass:.6g} kg, CoM ({', '.join(f'{c:.6g}' for c in b.com)}) m, "
                     f"yaw inertia {b.yaw_inertia:.6g} kg m^2; merged: {', '.join(self.merged.get('base', ())) or '-'}")
        if self.locked:
            lines.append("locked: " + ", ".join(f"{k} = {v:g}" for k, v in self.locked.items()))
        for link in s.links:
            extra = [n for n in self.merged.get(link.name, ()) if n != link.name]
            if extra:
                lines.append(f"merged into {link.name}: {', '.join(extra)}")
        lines.append(f"end effector: ({', '.join(f'{c:.6g}' for c in s.ee_xyz)}) m in {s.links[-1].name}")
        return "\n".join(lines)
