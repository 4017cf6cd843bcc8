"""mobman: modeling, simulation and control of nonholonomic mobile manipulators."""
__version__ = "0.1.0"
