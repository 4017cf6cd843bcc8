"""The one closed-loop driver of :func:`mobman.sim.simulate`: every plant, timing and execution
plugs into it.

A run is a :class:`Loop`, made by the timing and execution it needs:

============  ==========================  =========================================  ==================================
timing        execution                   plant                                      the Loop
============  ==========================  =========================================  ==================================
continuous    Python                      the ideal plant (a Model)                  ``sim/python_path.py: PythonLoop``
continuous    compiled                    the ideal plant                            ``fast/run.py: CompiledLoop``
sampled       Python or compiled sampler  the ideal plant (RK4 between samples),     ``sim/sampled.py: SampledLoop``
                                          MuJoCo, the kinematic plant; with the
                                          velocity interface its servo around it
============  ==========================  =========================================  ==================================

A Loop knows how to advance its closed loop over the output grid and what its arrays mean; the
driver (:func:`drive`) owns what every run shares: the pauses about every 1 % of the run for
``progress`` and its ``sample(t, x)`` hook (:mod:`mobman.sim.hooks`), the wall-time budget read
between stretches, the stop that keeps every sample computed before it, the status, the log
line and the result's ``nfev``, ``wall_time`` and metadata.
"""

from __future__ import annotations

import logging
import time
from typing import Any, Callable, Protocol

import numpy as np

from mobman.sim.hooks import sample_hook
from mobman.sim.metadata import run_metadata

__all__ = ["Loop", "drive", "wall_message"]

log = logging.getLogger("mobman.sim.simulate")


class Loop(Protocol):
    """What :func:`drive` needs of a closed loop.

    ``grid`` are the output times; ``message`` is "" until the loop stops ("diverged at ..." or
    "failed at ..."); ``evaluations`` counts right-hand-side calls (or engine steps);
    ``backend`` is "reference" (Python) or "fast" (compiled).
    """

    grid: np.ndarray
    message: str
    evaluations: int
    backend: str

    def start(self) -> int:
        """Put the loop at t = 0; the output samples done (1, or 0 if it stopped at once)."""

    def advance(self, target: int, chunked: bool) -> int:
        """Advance until ``target`` output samples are done or the loop stops; with ``chunked``
        it may return earlier (after a bounded stretch of work, for the wall-time budget).
        Returns the output samples done."""

    def time(self) -> float:
        """The simulated time reached, s."""

    def state(self, k: int) -> np.ndarray:
        """Output sample k's state [q, eta, z] (a view)."""

    def finish(self, n: int) -> tuple[Any, str]:
        """The SimResult of the first n samples and "" or a stop found while assembling it."""

    def describe(self, metadata: dict) -> None:
        """Add what the loop knows of itself to the run's metadata."""


def wall_message(t: float, max_wall_time: float) -> str:
    """The stop message of an exhausted wall-time budget at simulated time t."""
    return f"failed at t = {t:.6g} s: wall time {max_wall_time:g} s (max_wall_time) exceeded"


def drive(loop: Loop, *, controller: Any, effects: Any, metadata: dict | None, options: dict, budget: dict,
          progress: Callable[[float], None] | None = None, max_wall_time: float | None = None) -> Any:
    """Run ``loop`` to the end of its grid or to its stop, and make the run's SimResult.

    Parameters
    ----------
    loop : Loop
    controller, effects : Any
        What the run's metadata describes (:func:`mobman.sim.metadata.run_metadata`).
    metadata : dict or None
        The caller's extra metadata.
    options : dict
        The integrator's settings as the metadata records them (method, rtol, atol, dt,
        substeps, max_step, t_final).
    budget : dict
        ``max_nfev``, ``max_wall_time`` and ``min_step`` (:func:`mobman.sim.arguments.budget_of`).
    progress : callable, optional
        Called with the simulated time about every 1 % of the output grid; its ``sample(t, x)``,
        if it has one, with the latest output sample's time and state at the same points.
    max_wall_time : float, optional
        Wall-clock budget, s, read before every stretch (and, on the Python continuous path,
        by its right-hand side before every call).

    Returns
    -------
    SimResult
        Status "success", "diverged" or "failed" with the message of the stop; the samples
        computed before it are kept.
    """
    clock = time.perf_counter
    t0 = clock()
    with np.errstate(all="ignore"):   # overflow and the like show as a non-finite state
        n_ok, msg = _run(loop, progress, max_wall_time, t0)
        wall = clock() - t0
        res, msg_a = loop.finish(n_ok)
    msg = msg or msg_a
    if msg:
        log.warning("simulation stopped: %s", msg)
    res.status = "success" if not msg else ("diverged" if msg.startswith("diverged") else "failed")
    res.message = msg or f"reached t = {loop.grid[n_ok - 1]:.6g} s"
    res.nfev, res.wall_time = int(loop.evaluations), wall
    res.metadata = run_metadata(controller, effects, metadata, **options, budget=budget)
    loop.describe(res.metadata)
    res.metadata["backend"] = loop.backend
    return res


def _run(loop: Loop, progress: Callable[[float], None] | None, max_wall_time: float | None,
         t0: float) -> tuple[int, str]:
    """Advance ``loop`` with the pauses; (samples done, "" or the stop message)."""
    clock = time.perf_counter
    n = loop.grid.size
    if max_wall_time is not None and clock() - t0 > max_wall_time:
        k = loop.start()
        return k, loop.message or wall_message(0.0, max_wall_time)
    k = loop.start()
    if loop.message or k >= n:
        return k, loop.message
    if progress is None and max_wall_time is None:
        return loop.advance(n, False), loop.message
    hook = sample_hook(progress)
    every = max(1, (n - 1) // 100) if progress is not None else n
    target = min(n, k + every)
    chunked = max_wall_time is not None
    while True:
        if chunked and clock() - t0 > max_wall_time:
            return k, wall_message(loop.time(), max_wall_time)
        k = loop.advance(target, chunked)
        if loop.message:
            return k, loop.message
        if k >= target:
            if progress is not None:
                progress(loop.time())
                if hook is not None:
                    hook(float(loop.grid[k - 1]), loop.state(k - 1))
            if k >= n:
                return k, ""
            target = min(n, k + every)
