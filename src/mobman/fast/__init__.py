"""The compiled fast path of the closed loop: numba code generated from the symbolic model.

:func:`try_simulate` has the semantics and output of :func:`mobman.sim.simulate` (same
SimResult fields, metadata, nfev counting right-hand-side calls, divergence handling)
and returns None where the fast path does not apply: an unknown controller, plant or
reference type, an unsupported option, a method other than RK45, RK4 and ROS34PW2
(:mod:`mobman.sim.integrators`), or arguments
simulate() would reject (so that simulate() reports them). The environment variable
``MOBMAN_FAST=0`` turns the fast path off.

Supported: :class:`~mobman.control.AdaptiveController` (with its robust options sigma,
e_modification, dead_zone and bounds) and :class:`~mobman.control.KnownParameterController`
with a :class:`~mobman.control.BacksteppingKinematic` (any task rows, inverse exact, pinv
or dls) or a :class:`~mobman.control.priority.TaskPriorityKinematic` (objectives "none"
and "joint_limits"; "manipulability" falls back), and
:class:`~mobman.control.ComputedTorqueController`, with any
:class:`~mobman.reference.Reference` and any :class:`~mobman.sim.effects.Effects`
(disturbance torques, sensor noise, actuator saturation).

The generated code is specialised to the structure (robot geometry, which parameters
are zero, task rows, inverse, parameter set, reference expressions, which options and
effects are on, disturbance expressions), not to gains, parameter values, noise tables,
limits, initial state or tolerances, and compiled once: numba caches the machine code
under the mobman cache folder, so later processes start in well under a second.
:class:`FastLoop` gives direct access to the compiled right-hand side.
"""

from mobman.fast.loop import (FastLoop as FastLoop, compile_kernels as compile_kernels, get_loop as get_loop,
                              kernels_cached as kernels_cached)
from mobman.fast.run import WALL_CHUNK as WALL_CHUNK, compiled_loop as compiled_loop, register, try_simulate as try_simulate

__all__ = ["try_simulate", "FastLoop", "get_loop", "compiled_loop", "kernels_cached", "compile_kernels", "WALL_CHUNK"]

register()
