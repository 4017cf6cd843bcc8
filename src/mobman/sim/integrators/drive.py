"""Driving the adaptive kernels (RK45, :mod:`mobman.sim.integrators.runge_kutta`; ROS34PW2,
:mod:`mobman.sim.integrators.rosenbrock`): pauses for progress and the wall-time limit, the Python
path's run of the ROS34PW2 kernel (as Python) and the stop messages."""

from __future__ import annotations

import math
import time
import warnings
from typing import Any, Callable

import numpy as np

from mobman.sim.integrators.core import EPS as _EPS, N_INFO, N_S
from mobman.sim.integrators.rosenbrock import JAC_MAX_AGE, JAC_REJECT_AGE, METHOD, ros34pw2_python
from mobman.numerics.status import (DIVERGED as ST_DIVERGED, MAX_NFEV as ST_MAX_NFEV, MIN_STEP as ST_MIN_STEP,
                           SINGULAR as ST_SINGULAR, STEP_TOO_SMALL as ST_STEP_TOO_SMALL)

__all__ = ["WALL_CHUNK", "drive", "run_python", "stop_message"]


#: RHS calls between two looks at the clock when a wall-time limit is set (a few ms to tens of ms of
#: compiled work, far more than the cost of returning to Python).
WALL_CHUNK = 10_000


def drive(kernel: Callable, rhs: Any, grid: np.ndarray, xs: np.ndarray, info: np.ndarray, *, rtol: float,
          atol: Any, bound: float, P: np.ndarray, W: np.ndarray, max_step: float, max_nfev: int,
          min_step: float, progress: Callable[[float], None] | None = None, max_wall_time: float | None = None,
          t_start: float | None = None, rosenbrock: bool = True) -> tuple[int, bool, float]:
    """Run an adaptive ``kernel`` over the grid, pausing for progress reports and the wall-time
    limit.

    Parameters
    ----------
    kernel : callable
        :func:`~mobman.sim.integrators.rosenbrock.ros34pw2_run` (compiled),
        :func:`~mobman.sim.integrators.rosenbrock.ros34pw2_python` (Python) or, with
        ``rosenbrock=False``, :func:`~mobman.sim.integrators.runge_kutta.rk45_run`.
    rhs : cfunc or callable
        The right-hand side ``rhs(t, x, P, W, out) -> status``.
    grid : ndarray
        Output times.
    xs : ndarray
        (n, nx) output; xs[0] is the initial state.
    info : ndarray
        (N_INFO,) zeros on entry; on return [nfev, status, a, b, c, t_stop].
    rtol : float
        Relative tolerance (raised to 100 eps with scipy's warning).
    atol : float or ndarray
        Absolute tolerance, one or nx numbers.
    bound : float
        Divergence bound.
    P, W : ndarray
        The right-hand side's inputs and work array.
    max_step, max_nfev, min_step : float, int, float
        Largest step, evaluation budget, smallest relative step.
    progress : callable, optional
        Called with the time of each step that reached a grid point (at most about 100
        times); its ``sample(t, x)``, if it has one, with the latest grid sample after them
        (:mod:`mobman.sim.hooks`).
    max_wall_time : float, optional
        Wall-clock limit (s), read about every :data:`WALL_CHUNK` calls.
    t_start : float, optional
        ``time.perf_counter()`` at the run's start (default: now).
    rosenbrock : bool
        The kernel's kind: a Rosenbrock-W kernel takes a Jacobian buffer and the Jacobian's ages
        in its limits; an explicit one neither.

    Returns
    -------
    tuple
        (grid points done, out of wall time, time reached when out of wall time).
    """
    n = grid.size
    nx = xs.shape[1]
    if rtol < 100 * _EPS:
        warnings.warn("At least one element of `rtol` is too small. "
                      f"Setting `rtol = np.maximum(rtol, {100 * _EPS})`.", stacklevel=3)
        rtol = max(rtol, 100 * _EPS)
    atol_v = np.ascontiguousarray(np.broadcast_to(atol, (nx,)), dtype=float)
    S = np.zeros(N_S)
    S[:4] = [grid[0], 0.0, max_step, 1.0]
    lim = np.array([float(max_nfev), min_step, np.inf] + ([float(JAC_MAX_AGE), float(JAC_REJECT_AGE)]
                                                          if rosenbrock else []))
    y = xs[0].copy()
    f = np.empty(nx)
    bufs = (y, f, np.zeros((nx, nx + 1))) if rosenbrock else (y, f)
    prog = np.empty(n + 1)
    clock = time.perf_counter
    t0 = clock() if t_start is None else t_start
    if progress is None and max_wall_time is None:
        kernel(rhs, grid, rtol, atol_v, bound, P, W, xs, info, S, *bufs, n, prog, lim)
        return int(S[3]), False, 0.0
    step = max(1, n // 100) if progress is not None else n
    from mobman.sim.hooks import sample_hook

    sample = sample_hook(progress)
    while True:
        if max_wall_time is not None:
            if clock() - t0 > max_wall_time:
                return int(S[3]), True, float(S[0])
            lim[2] = info[0] + WALL_CHUNK
        kernel(rhs, grid, rtol, atol_v, bound, P, W, xs, info, S, *bufs, min(n, int(S[3]) + step), prog, lim)
        if progress is not None:
            for i in range(int(S[4])):
                progress(float(prog[i]))
            if sample is not None and S[4] > 0:
                sample(float(grid[int(S[3]) - 1]), xs[int(S[3]) - 1])
        S[4] = 0.0
        if info[1] != 0 or int(S[3]) >= n:
            return int(S[3]), False, 0.0


def run_python(rhs: Callable[[float, np.ndarray], np.ndarray], x0: np.ndarray, grid: np.ndarray, *,
               rtol: float, atol: Any, bound: float, max_step: float, max_nfev: int, min_step: float,
               names: Callable[[int], str], progress: Callable[[float], None] | None = None
               ) -> tuple[np.ndarray, int, str, int]:
    """The Python path of ROS34PW2: the kernel run as Python with a Python right-hand side.

    Parameters
    ----------
    rhs : callable
        ``rhs(t, x) -> dx/dt``, raising ``Diverged`` for a bad state and the Python path's
        stop exception (``_Stop``: a budget or a numeric failure; anything with a
        ``message(t)`` method) otherwise.
    x0 : ndarray
        Initial state.
    grid : ndarray
        Output times.
    rtol, atol, bound, max_step, max_nfev, min_step : Any
        As :func:`drive` takes them.
    names : callable
        Index of a state entry -> its name (``q[0]``, ...).
    progress : callable, optional
        As :func:`drive`.

    Returns
    -------
    tuple
        (xs, grid points done, "" or the stop message, right-hand-side calls of the kernel).
    """
    from mobman.numerics.status import Diverged

    last: list[BaseException | None] = [None]

    def prhs(t: float, x: np.ndarray, P: np.ndarray, W: np.ndarray, out: np.ndarray) -> int:
        try:
            out[:] = rhs(t, x)
        except Diverged as exc:
            last[0] = exc
            W[0], W[1], W[2] = exc.t, -1.0, math.nan
            return ST_DIVERGED
        except Exception as exc:   # the path's budget or numeric stop (_Stop): a failed run
            if not hasattr(exc, "message"):
                raise
            last[0] = exc
            return ST_SINGULAR
        last[0] = None
        return 0

    xs = np.empty((grid.size, x0.size))
    xs[0] = x0
    info = np.zeros(N_INFO)
    W = np.zeros(3)
    n_ok, _, _ = drive(ros34pw2_python, prhs, grid, xs, info, rtol=rtol, atol=atol, bound=bound,
                       P=np.zeros(1), W=W, max_step=max_step, max_nfev=max_nfev, min_step=min_step,
                       progress=progress)
    st = int(info[1])
    exc = last[0]
    if st == 0:
        msg = ""
    elif st == ST_DIVERGED and info[3] >= 0:
        msg = f"diverged at t = {info[2]:.6g} s: {names(int(info[3]))} = {info[4]:.6g}"
    elif st == ST_DIVERGED:
        msg = str(exc)
    elif st == ST_SINGULAR and exc is not None:
        msg = exc.message(float(info[5]))
    else:
        msg = stop_message(info, max_nfev)
    return xs[:n_ok], n_ok, msg, int(info[0])


def stop_message(info: np.ndarray, max_nfev: int) -> str:
    """The message of the integrator's own stops (budget, step size), as simulate() words them.

    Parameters
    ----------
    info : ndarray
        The kernel's info array (status ST_MAX_NFEV, ST_MIN_STEP or ST_STEP_TOO_SMALL).
    max_nfev : int
        The run's evaluation budget.

    Returns
    -------
    str
    """
    st, t = int(info[1]), float(info[5])
    if st == ST_MAX_NFEV:
        return f"failed at t = {t:.6g} s: {max_nfev:,} right-hand-side evaluations (max_nfev) reached"
    if st == ST_MIN_STEP:
        return (f"failed at t = {t:.6g} s: step size {info[2]:.3g} s below the smallest step "
                f"{info[3]:.3g} s (min_step)")
    if st == ST_STEP_TOO_SMALL:
        return f"failed at t = {t:.6g} s: {METHOD}: Required step size is less than spacing between numbers."
    return f"failed at t = {t:.6g} s: status {st}"
