"""Plants: what a controller drives. For now the MJCF export that a MuJoCo plant will load.

:mod:`mobman.plants.mjcf` writes a :class:`~mobman.robots.spec.RobotSpec` as MJCF (free base on a
ground plane, wheels as hinged bodies, frictionless casters, torque actuators) whose reduced
dynamics equal mobman's. It builds XML text only and does not import MuJoCo.
"""

from mobman.plants.mjcf import MassSplit, MjcfOptions, equivalent_robot, mass_split, robot_to_mjcf

__all__ = ["MassSplit", "MjcfOptions", "equivalent_robot", "mass_split", "robot_to_mjcf"]
