"""simulate(): plant with true parameters + controller with its own model + reference.

The closed-loop state is x = [q, eta, z] (z: controller state such as p_hat). The plant
integrates Mbar(q) eta_dot = tau_bar - Cbar eta - Gbar with its own parameters; the
controller is called with (t, q, eta, z, reference(t)) only. Output is on a uniform
grid. A run that produces a non-finite or out-of-bounds state stops with status
"diverged", the time and the quantity, and keeps what it had computed.

Every run has a budget: at most ``max_nfev`` right-hand-side evaluations (default
:func:`default_max_nfev`), no accepted adaptive step shorter than ``min_step * max(1, |t|)``
and, optionally, at most ``max_wall_time`` seconds. A run that exhausts its budget, or
whose right-hand side meets a singular matrix or an arithmetic error, stops with status
"failed" and a message naming the cause and the time, keeping every output sample
computed before it. The number of output samples is at most :data:`MAX_SAMPLES`.

simulate() checks its arguments, makes the run's loop for its timing, execution and plant
(:class:`mobman.sim.python_path.PythonLoop`, :class:`mobman.fast.run.CompiledLoop`,
:class:`mobman.sim.sampled.SampledLoop`) and hands it to the one closed-loop driver,
:func:`mobman.sim.driver.drive`.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from mobman.control.base import Controller
from mobman.model import Model
from mobman.numerics.status import Diverged as Diverged, numeric_failure as numeric_failure
from mobman.reference import Reference
from mobman.sim import backends
from mobman.sim.arguments import (INTEGRATORS, MAX_SAMPLES, MIN_STEP, Integrator, _short, budget_of,  # noqa: F401
                                  check_arguments, default_max_nfev)
from mobman.sim.driver import drive
from mobman.sim.effects import Effects
from mobman.sim.metadata import run_metadata as run_metadata
from mobman.sim.python_path import PythonLoop, closed_loop_rhs as closed_loop_rhs, state_check as state_check
from mobman.sim.result import SimResult

__all__ = ["simulate", "INTEGRATORS", "closed_loop_rhs", "Diverged", "MAX_SAMPLES", "MIN_STEP",
           "default_max_nfev", "check_arguments", "numeric_failure", "check_sampling"]


def simulate(plant: Model, controller: Controller, reference: Reference, *, q0: Any, eta0: Any = None,
             t_final: float, dt: float = 0.01, method: str = "RK45", rtol: float = 1e-6,
             atol: Any = 1e-9, max_step: float = np.inf, substeps: int = 1,
             plant_params: Any = None, bound: float = 1e6, metadata: dict | None = None,
             effects: Effects | None = None, progress: Callable[[float], None] | None = None,
             backend: str = "auto", max_nfev: int | None = None, max_wall_time: float | None = None,
             min_step: float = MIN_STEP, control_rate: float | None = None, delay: float = 0.0,
             interface: Any = None) -> SimResult:
    """Simulate the closed loop.

    Parameters
    ----------
    plant : Model or engine plant
        The ideal plant: a Model, whose parameter vector (or ``plant_params``) is the
        truth; or a plant that steps itself (:class:`mobman.plants.mujoco.MujocoPlant`),
        always run with a sampled controller (``control_rate`` default: every step of it).
    controller : Controller
        Sees only (t, q, eta, its state z, reference sample).
    reference : Reference
    q0, eta0 : array_like
        Initial coordinates (nq,) and reduced velocities (n_eta,; default zero).
    t_final, dt : float
        Final time and output grid spacing (s); ``t_final / dt + 1`` output samples, at
        most :data:`MAX_SAMPLES` (2,000,000).
    method : {"RK45", "DOP853", "LSODA", "RK4", "ROS34PW2"}
        See :data:`INTEGRATORS`; ROS34PW2 (:mod:`mobman.fast.stiff`) is for stiff loops
        (high velocity-loop gains) and runs the same kernel on both paths.
    rtol : float
        solve_ivp relative tolerance (adaptive methods).
    atol : float or array_like
        solve_ivp absolute tolerance, one number or one per state entry (nq + n_eta + the
        controller's state size).
    max_step : float
        Largest step of the adaptive methods (s).
    substeps : int
        RK4 steps per output interval.
    plant_params : array_like, optional
        Standard parameters of the plant (default: the plant model's robot).
    bound : float
        A state entry beyond this magnitude counts as divergence.
    metadata : dict, optional
        Extra metadata stored in the result.
    effects : Effects, optional
        Disturbance torques, sensor noise and actuator saturation.
    progress : callable, optional
        Called with the simulated time as the run advances (for progress bars), about every
        1 % of the run. A progress object with a ``sample(t, x)`` method also gets the latest
        output sample's time and state [q, eta, z] at those points, on every path
        (:mod:`mobman.sim.hooks`; ``mobman run --view`` streams them).
    backend : {"auto", "fast", "reference"}
        "auto" (default) uses the compiled fast path (:mod:`mobman.fast`) where it
        supports the controller, integrator and options, and this Python path otherwise;
        "fast" requires the fast path; "reference" forces this path. ``MOBMAN_FAST=0``
        in the environment disables the fast path.
    max_nfev : int, optional
        Budget of right-hand-side evaluations; the run stops with status "failed" before
        making evaluation ``max_nfev + 1``. Default :func:`default_max_nfev`:
        ``max(2,000,000, 2000 * output samples)``.
    max_wall_time : float, optional
        Budget of wall-clock seconds for the integration (default None: no limit),
        checked before every right-hand-side evaluation on this path and about every
        10,000 evaluations on the compiled path (RK4: at output samples only).
    min_step : float
        Smallest step of the adaptive methods, relative to ``max(1, |t|)`` (default
        1e-12): an accepted step shorter than ``min_step * max(1, |t|)`` s stops the run
        with status "failed" (not the first step after a start or restart, which is the
        initial-step heuristic's guess, nor a last step ending at the final time). 0
        leaves only the integrator's own limit (10 spacings of t for RK45).
    control_rate : float, optional
        Sampled-data control (:mod:`mobman.sim.sampled`): the controller runs every
        1 / control_rate s and its actuator torques are held in between (zero-order hold);
        its state advances by z += z_dot / control_rate. The ideal plant is then advanced by
        ``substeps`` RK4 steps per control period and ``method``, ``rtol``, ``atol``,
        ``max_step`` and ``min_step`` are not used (the metadata says method "RK4"). None
        (default): the controller acts continuously, as part of the ODE.
    delay : float
        Measurement delay of a sampled controller, s: a whole number of control periods
        (default 0).
    interface : Interface, optional
        The command interface (:class:`mobman.sim.interface.Interface`): None or "torque"
        (default), or "velocity" (a sampled controller's kinematic level, carried out by a
        modelled servo).

    Returns
    -------
    SimResult
        Status "success"; "diverged" (a state entry non-finite or beyond ``bound``,
        also at t = 0, or :class:`Diverged` raised by the controller, reference or
        effects); or "failed" (a budget exhausted, the integrator's own failure, or a
        singular matrix or arithmetic error in the closed loop). The message names the
        time and the cause; the samples computed before the stop are kept.

    Raises
    ------
    ValueError
        For invalid arguments, naming the argument (before anything is allocated or
        run), and for what the controller or the reference reject as input during the
        run (e.g. a task row without a reference).
    """
    if backend not in ("auto", "fast", "reference"):
        raise ValueError(f"backend: expected 'auto', 'fast' or 'reference', got {_short(backend)}")
    engine = getattr(plant, "engine", None)
    if interface is not None:
        from mobman.sim.interface import Interface

        if not isinstance(interface, Interface):
            raise ValueError(f"interface: expected a mobman.sim.interface.Interface, got {_short(interface)}")
    sampled_run = engine is not None or control_rate is not None or delay != 0.0
    if interface is not None and not sampled_run:
        interface.check_rate(None)
    if sampled_run:
        from mobman.sim import sampled

        if engine is not None and plant_params is not None:
            raise ValueError(f"plant_params: the {engine} plant's parameters are its model's; expected None, "
                             f"got {_short(plant_params)}")
        rate, delay_ = check_sampling(control_rate, delay, None if engine is None else plant.timestep)
        if interface is not None and engine != "kinematic":   # the kinematic plant has no servo
            interface.check_rate(rate)
        model = plant.model if engine is not None else plant
        a = check_arguments(model, controller, q0=q0, eta0=eta0, t_final=t_final, dt=dt, method="RK4", rtol=rtol,
                            atol=atol, max_step=max_step, substeps=substeps, plant_params=plant_params,
                            bound=bound, max_nfev=max_nfev, max_wall_time=max_wall_time, min_step=min_step,
                            metadata=metadata, progress=progress, effects=effects)
        if engine is not None and a["t_final"] / plant.timestep > MAX_PERIODS:
            raise ValueError(f"t_final: {a['t_final'] / plant.timestep:.3g} steps of the {engine} plant, at most "
                             f"{MAX_PERIODS:,} (shorten t_final or raise its timestep)")
        periods = a["t_final"] * rate
        if periods > MAX_PERIODS:
            raise ValueError(f"control_rate, t_final: {periods:.3g} control periods, at most {MAX_PERIODS:,} "
                             "(lower the rate or shorten t_final)")
        if delay_ * rate > MAX_DELAY_PERIODS:
            raise ValueError(f"delay: {delay_ * rate:.3g} control periods, at most {MAX_DELAY_PERIODS:,}")
        if max_nfev is None:   # RK4 on the periods (or engine steps), not on the output grid
            steps = (a["substeps"] if engine is None else 1) * int(math.ceil(a["t_final"] * rate))
            if interface is not None and interface.command == "velocity":   # an RK4 step per servo tick
                steps = max(steps, int(math.ceil(a["t_final"] * interface.servo_rate)))
            a["max_nfev"] = (4 * (steps + a["n_samples"]) + 4 if engine is None   # + output samples between
                             else int(math.ceil(a["t_final"] / plant.timestep)) + 1)
        loop = sampled.sampled_loop(plant, controller, reference, a, control_rate=rate, delay=delay_,
                                    effects=effects, backend=backend, interface=interface)
        options = dict(method=method if engine is not None else "RK4", rtol=rtol, atol=atol, dt=dt,
                       substeps=substeps, max_step=max_step, t_final=t_final)
        return drive(loop, controller=controller, effects=effects, metadata=metadata, options=options,
                     budget=budget_of(a), progress=progress, max_wall_time=a["max_wall_time"])
    a = check_arguments(plant, controller, q0=q0, eta0=eta0, t_final=t_final, dt=dt, method=method, rtol=rtol,
                        atol=atol, max_step=max_step, substeps=substeps, plant_params=plant_params, bound=bound,
                        max_nfev=max_nfev, max_wall_time=max_wall_time, min_step=min_step, metadata=metadata,
                        progress=progress, effects=effects)
    options = dict(method=method, rtol=rtol, atol=atol, dt=dt, substeps=substeps, max_step=max_step, t_final=t_final)
    loop = None
    if backend != "reference":
        make = backends.get("fast")
        if make is None and backend == "fast":
            raise ValueError("fast path: no compiled back end is registered")
        loop = None if make is None else make(plant, controller, reference, a, effects=effects,
                                              require=backend == "fast")
    if loop is None:
        loop = PythonLoop(plant, controller, reference, a, effects)
    return drive(loop, controller=controller, effects=effects, metadata=metadata, options=options,
                 budget=budget_of(a), progress=progress, max_wall_time=a["max_wall_time"])


#: Most control periods (or engine steps) a sampled run may take (at about 30 us each, some five
#: minutes), checked before anything runs.
MAX_PERIODS = 10_000_000
#: Longest measurement delay in control periods (the readings it keeps).
MAX_DELAY_PERIODS = 100_000


def check_sampling(control_rate: Any, delay: Any, timestep: float | None = None) -> tuple[float, float]:
    """Check ``control_rate`` and ``delay`` of :func:`simulate`.

    Parameters
    ----------
    control_rate : Any
        None or a positive rate in Hz (at most 1 MHz); None with an engine plant of time
        step ``timestep``: one sample per step.
    delay : Any
        A number >= 0 of seconds.
    timestep : float, optional
        An engine plant's time step, s.

    Returns
    -------
    (float, float)
        The rate and the delay.

    Raises
    ------
    ValueError
        ``control_rate: expected ..., got ...``.
    """
    from mobman.sim.arguments import _real

    if control_rate is None:
        if timestep is None:
            raise ValueError("delay: a measurement delay needs a sampled controller (control_rate); "
                             f"got delay = {_short(delay)} without one")
        rate = 1.0 / timestep
    else:
        rate = _real("control_rate", control_rate, "a rate in Hz")
        if not (math.isfinite(rate) and 0 < rate <= 1e6):
            raise ValueError(f"control_rate: expected a rate in (0, 1e6] Hz, got {_short(control_rate)}")
    d = _real("delay", delay, "a number of seconds")
    if not (math.isfinite(d) and d >= 0):
        raise ValueError(f"delay: expected a number of seconds >= 0, got {_short(delay)}")
    return rate, d
