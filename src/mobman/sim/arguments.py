"""The arguments of :func:`mobman.sim.simulate`, checked before anything runs or is allocated,
and the integrators' defaults (the output-sample limit, the evaluation budget, the smallest step).

Both back ends (the Python path and the compiled path) check their arguments here, so they
accept and refuse the same runs with the same messages.
"""

from __future__ import annotations

import math
import numbers
from enum import Enum
from typing import Any

import numpy as np

from mobman.control.base import Controller
from mobman.model import Model
from mobman.sim.effects import Effects

__all__ = ["Integrator", "INTEGRATORS", "MAX_SAMPLES", "MIN_STEP", "NFEV_PER_SECOND", "default_max_nfev", "check_arguments",
           "budget_of"]


class Integrator(str, Enum):
    """simulate()'s integrators, by name (a str: ``Integrator.RK45 == "RK45"``).

    Attributes
    ----------
    description : str
    adaptive : bool
        Error-controlled steps (rtol, atol, max_step, min_step apply).
    compiled : bool
        The compiled path runs it (:mod:`mobman.fast`); the others run on the Python path.
    """

    RK45 = "RK45"
    DOP853 = "DOP853"
    LSODA = "LSODA"
    RK4 = "RK4"
    ROS34PW2 = "ROS34PW2"

    @property
    def description(self) -> str:
        return _DESCRIPTIONS[self.value]

    @property
    def adaptive(self) -> bool:
        return self is not Integrator.RK4

    @property
    def compiled(self) -> bool:
        return self in (Integrator.RK45, Integrator.RK4, Integrator.ROS34PW2)

    def __str__(self) -> str:
        return self.value


_DESCRIPTIONS = {
    "RK45": "Dormand-Prince 5(4) as scipy's RK45 steps it (MATLAB's ode45)",
    "DOP853": "scipy solve_ivp DOP853 (Dormand-Prince 8(5,3))",
    "LSODA": "scipy solve_ivp LSODA (Adams/BDF switching)",
    "RK4": "classical fixed-step Runge-Kutta 4, step = dt / substeps",
    "ROS34PW2": "Rosenbrock-W ROS34PW2 (order 3(2), L-stable; finite-difference Jacobian reused) for stiff loops",
}

#: The integrators' names and what they are (:class:`Integrator`).
INTEGRATORS = {m.value: m.description for m in Integrator}

#: Most output samples (t_final / dt + 1) a run may have; checked before anything is
#: allocated (2,000,000 samples of case 1's 23 states and outputs take about 1 GB).
MAX_SAMPLES = 2_000_000

#: Default smallest accepted step of the adaptive methods, relative to max(1, |t|) (s).
MIN_STEP = 1e-12


NFEV_PER_SECOND = 100_000
"""Default budget of right-hand-side evaluations per simulated second (adaptive methods)."""


def default_max_nfev(n_samples: int, t_final: float, method: str = "RK45", substeps: int = 1) -> int:
    """The default budget of right-hand-side evaluations of a run.

    Adaptive methods: ``max(10,000, 100,000 * t_final)``. The built-in scenarios need at
    most about 9,000 evaluations per simulated second (the improved controller's case1-z1,
    K1 = 500; the seed's case 1: 1,500), so this leaves a margin of 11 or more, while a loop
    made hopelessly stiff by its gains stops in about a second on the compiled path and in
    well under a minute on the Python path (about 0.5 ms an evaluation) of a short run.
    RK4 takes exactly 4 evaluations per substep: its budget is that count (it never stops
    a fixed-step run).

    Parameters
    ----------
    n_samples : int
        Number of output samples of the run.
    t_final : float
        Simulated time (s).
    method : str
        The integrator.
    substeps : int
        RK4 steps per output interval.

    Returns
    -------
    int
    """
    if not Integrator(method).adaptive:
        return 4 * int(substeps) * max(int(n_samples) - 1, 0) + 4
    return max(10_000, int(math.ceil(NFEV_PER_SECOND * float(t_final))))



def _short(x: Any, n: int = 60) -> str:
    """``repr(x)`` on one line, cut to about ``n`` characters."""
    r = " ".join(repr(x).split())
    return r if len(r) <= n else r[:n - 3] + "..."


def _real(name: str, x: Any, what: str = "a number") -> float:
    """``x`` as a float if it is a real number (not a bool, string or array), else ValueError."""
    if isinstance(x, np.ndarray) and x.ndim == 0 and x.dtype.kind in "iuf":
        x = x.item()
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, numbers.Real):
        raise ValueError(f"{name}: expected {what}, got {_short(x)}")
    try:
        return float(x)
    except (OverflowError, ValueError):
        raise ValueError(f"{name}: expected {what} of float range, got {_short(x)}") from None


def _count(name: str, x: Any, low: int = 1) -> int:
    """``x`` as an int >= low if it is a whole number (2 or 2.0; not a bool or string)."""
    what = f"an integer >= {low}"
    v = _real(name, x, what)
    if not (math.isfinite(v) and v.is_integer() and v >= low):
        raise ValueError(f"{name}: expected {what}, got {_short(x)}")
    return int(x) if isinstance(x, numbers.Integral) else int(v)


def _numeric_array(name: str, x: Any) -> np.ndarray:
    """``x`` as a float array if it holds numbers only (no bools, strings or ragged lists)."""
    try:
        arr = np.asarray(x)
    except (ValueError, TypeError):
        raise ValueError(f"{name}: expected numbers, got {_short(x)}") from None
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"{name}: expected numbers, got {_short(x)}")
    try:
        return arr.astype(float)
    except OverflowError:  # pragma: no cover (integers beyond float range)
        raise ValueError(f"{name}: expected numbers of float range, got {_short(x)}") from None


def budget_of(checked: dict[str, Any]) -> dict[str, Any]:
    """The budget entries of the run metadata from :func:`check_arguments`' result."""
    return {"max_nfev": checked["max_nfev"], "max_wall_time": checked["max_wall_time"],
            "min_step": checked["min_step"]}


def check_arguments(plant: Model, controller: Controller, *, q0: Any, eta0: Any, t_final: Any, dt: Any,
                    method: Any, rtol: Any, atol: Any, max_step: Any, substeps: Any, plant_params: Any,
                    bound: Any, max_nfev: Any, max_wall_time: Any, min_step: Any, metadata: Any = None,
                    progress: Any = None, effects: Any = None) -> dict[str, Any]:
    """Check the arguments of :func:`simulate` before anything runs or is allocated.

    Parameters
    ----------
    plant : Model
    controller : Controller
    q0, eta0, t_final, dt, method, rtol, atol, max_step, substeps, plant_params, bound : Any
        As :func:`simulate` takes them.
    max_nfev, max_wall_time, min_step, metadata, progress, effects : Any
        As :func:`simulate` takes them.

    Returns
    -------
    dict
        The checked values: ``q0``, ``eta0``, ``p_plant``, ``z0``, ``x0`` (arrays),
        ``t_final``, ``dt``, ``rtol``, ``max_step``, ``bound``, ``min_step`` (floats),
        ``atol`` (float or (nx,) array), ``substeps``, ``n_samples``, ``max_nfev`` (ints),
        ``max_wall_time`` (float or None), ``method`` (:class:`Integrator`).

    Raises
    ------
    ValueError
        Naming the argument: "name: expected X, got Y".
    """
    if not isinstance(method, str) or method not in INTEGRATORS:
        raise ValueError(f"method: expected one of {', '.join(INTEGRATORS)}, got {_short(method)}")
    method = Integrator(method)
    t_final_ = _real("t_final", t_final)
    if not (math.isfinite(t_final_) and t_final_ > 0):
        raise ValueError(f"t_final: expected a positive number, got {_short(t_final)}")
    dt_ = _real("dt", dt)
    if not (math.isfinite(dt_) and 0 < dt_ <= t_final_):
        raise ValueError(f"dt: expected a number in (0, t_final], got {_short(dt)}")
    ratio = t_final_ / dt_            # inf, not an OverflowError, for t_final = 1e308, dt = 1e-300
    n_samples = int(round(ratio)) + 1 if ratio < 1e15 else None
    if n_samples is None or n_samples > MAX_SAMPLES:
        count = (f"{n_samples:,}" if n_samples is not None else
                 f"about {ratio:.3g}" if math.isfinite(ratio) else "more than 1e308")
        raise ValueError(f"t_final, dt: {count} output samples, at most {MAX_SAMPLES:,} "
                         f"(raise dt or shorten t_final)")
    rtol_ = _real("rtol", rtol)
    if not (math.isfinite(rtol_) and rtol_ >= 0):
        raise ValueError(f"rtol: expected a finite number >= 0, got {_short(rtol)}")
    max_step_ = _real("max_step", max_step)
    if not max_step_ > 0:
        raise ValueError(f"max_step: expected a number > 0, got {_short(max_step)}")
    substeps_ = _count("substeps", substeps)
    bound_ = _real("bound", bound)
    if not bound_ > 0:
        raise ValueError(f"bound: expected a number > 0, got {_short(bound)}")
    max_nfev_ = (default_max_nfev(n_samples, t_final_, method, substeps_) if max_nfev is None
                 else _count("max_nfev", max_nfev))
    wall = None if max_wall_time is None else _real("max_wall_time", max_wall_time)
    if wall is not None and not wall >= 0:
        raise ValueError(f"max_wall_time: expected a number >= 0 or None, got {_short(max_wall_time)}")
    if wall is not None and math.isinf(wall):
        wall = None
    min_step_ = _real("min_step", min_step)
    if not (math.isfinite(min_step_) and min_step_ >= 0):
        raise ValueError(f"min_step: expected a finite number >= 0, got {_short(min_step)}")
    if metadata is not None and not isinstance(metadata, dict):
        raise ValueError(f"metadata: expected a dict or None, got {type(metadata).__name__}")
    if progress is not None and not callable(progress):
        raise ValueError(f"progress: expected a callable or None, got {_short(progress)}")
    from mobman.sim.hooks import sample_hook

    sample_hook(progress)             # a progress.sample that is not callable: fail before the run
    if effects is not None and not isinstance(effects, Effects):
        raise ValueError(f"effects: expected an Effects or None, got {type(effects).__name__}")
    nq, ne = plant.nq, plant.n_eta
    q0_ = plant._vec(_numeric_array("q0", q0), "q0", nq)
    eta0_ = np.zeros(ne) if eta0 is None else plant._vec(_numeric_array("eta0", eta0), "eta0", ne)
    p_plant = (plant.parameter_vector() if plant_params is None
               else plant._vec(_numeric_array("plant_params", plant_params), "plant_params", plant.n_p))
    z0 = np.asarray(controller.initial_state(), float)
    x0 = np.concatenate([q0_, eta0_, z0])
    atol_ = _numeric_array("atol", atol)
    if atol_.ndim == 0:
        atol_ = float(atol_)
        bad = not (math.isfinite(atol_) and atol_ >= 0)
    else:
        bad = atol_.shape != x0.shape or not np.all(np.isfinite(atol_) & (atol_ >= 0))
    if bad:
        raise ValueError(f"atol: expected a finite number >= 0 or {x0.size} of them (the state size), "
                         f"got {_short(atol)}")
    return {"q0": q0_, "eta0": eta0_, "p_plant": p_plant, "z0": z0, "x0": x0, "t_final": t_final_, "dt": dt_,
            "method": method, "rtol": rtol_, "atol": atol_, "max_step": max_step_, "substeps": substeps_,
            "bound": bound_, "n_samples": n_samples, "max_nfev": max_nfev_, "max_wall_time": wall,
            "min_step": min_step_}


