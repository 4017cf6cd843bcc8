"""Robots: the spec (a differential-drive base and a serial arm), the presets, URDF import.

``mobman.robots.thesis_5dof()``, ``mobman.robots.get(name)`` and
``mobman.robots.from_urdf(path, ee_link=...)`` give a :class:`RobotSpec`; export to URDF
and MJCF is :mod:`mobman.model.urdf` and :mod:`mobman.plants.mjcf`.
"""
from mobman.robots.presets import (PRESETS as PRESETS, example_robot_data_file as example_robot_data_file,
                                   get as get, li_ge_ming_2007 as li_ge_ming_2007, preset_defaults as preset_defaults,
                                   thesis_5dof as thesis_5dof, tiago as tiago)
from mobman.robots.spec import DiffDriveBase as DiffDriveBase, Link as Link, RobotSpec as RobotSpec
from mobman.robots.urdf_import import from_urdf as from_urdf, import_urdf as import_urdf

__all__ = ["thesis_5dof", "li_ge_ming_2007", "tiago", "example_robot_data_file", "PRESETS", "get", "preset_defaults",
           "from_urdf", "import_urdf", "RobotSpec", "DiffDriveBase", "Link"]
