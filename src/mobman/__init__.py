"""mobman: modeling, simulation and control of nonholonomic mobile manipulators."""

from mobman import _moved

_moved.install()       # old module paths (0.1) keep working until 0.3, with a DeprecationWarning

from mobman import robots as robots  # noqa: E402
from mobman.model import Model as Model  # noqa: E402
from mobman.robots.spec import DiffDriveBase as DiffDriveBase, Link as Link, RobotSpec as RobotSpec  # noqa: E402

__version__ = "0.1.0"
__all__ = ["Model", "RobotSpec", "DiffDriveBase", "Link", "robots", "__version__"]
