"""The compiled integrators: one adaptive core, each method its tableau.

- :mod:`~mobman.sim.integrators.core`: the adaptive-step kernel written once (scipy's
  initial step, error norm and step-size factor, grid sampling from the dense output, the
  budget, divergence restarts, pauses);
- :mod:`~mobman.sim.integrators.tableaus`: the coefficients of RK45 (Dormand-Prince) and
  ROS34PW2 (Rang and Angermann), as data;
- :mod:`~mobman.sim.integrators.runge_kutta`: RK4 (fixed step) and RK45;
- :mod:`~mobman.sim.integrators.rosenbrock`: ROS34PW2, for stiff closed loops;
- :mod:`~mobman.sim.integrators.drive`: pauses, stop messages and the Python path's run of
  the ROS34PW2 kernel.

The compiled path (:mod:`mobman.fast`) runs them on its generated right-hand side; the
Python path of ROS34PW2 runs the same kernel as Python.
"""

from mobman.sim.integrators.rosenbrock import ros34pw2_python as ros34pw2_python, ros34pw2_run as ros34pw2_run
from mobman.sim.integrators.runge_kutta import rk4_run as rk4_run, rk45_run as rk45_run

__all__ = ["rk4_run", "rk45_run", "ros34pw2_run", "ros34pw2_python"]
