"""mobman: modeling, simulation and control of nonholonomic mobile manipulators."""

from mobman import robots as robots
from mobman.model import Model as Model
from mobman.robot import DiffDriveBase as DiffDriveBase, Link as Link, RobotSpec as RobotSpec

__version__ = "0.1.0"
__all__ = ["Model", "RobotSpec", "DiffDriveBase", "Link", "robots", "__version__"]
