"""Running the adaptive kernels (RK45, :mod:`mobman.sim.integrators.runge_kutta`; ROS34PW2,
:mod:`mobman.sim.integrators.rosenbrock`) in stretches (:class:`Adaptive`: the closed-loop driver,
:mod:`mobman.sim.driver`, pauses between them for progress and the wall-time budget), and their
stop messages."""

from __future__ import annotations

import warnings
from typing import Any, Callable

import numpy as np

from mobman.numerics.status import MAX_NFEV as ST_MAX_NFEV, MIN_STEP as ST_MIN_STEP, STEP_TOO_SMALL as ST_STEP_TOO_SMALL
from mobman.sim.integrators.core import EPS as _EPS, N_S
from mobman.sim.integrators.rosenbrock import JAC_MAX_AGE, JAC_REJECT_AGE, METHOD

__all__ = ["WALL_CHUNK", "Adaptive", "drive", "stop_message"]


#: RHS calls between two looks at the clock when a wall-time limit is set (a few ms to tens of ms of
#: compiled work, far more than the cost of returning to Python).
WALL_CHUNK = 10_000


class Adaptive:
    """An adaptive ``kernel`` run over the grid in stretches: each :meth:`advance` continues where
    the last stopped, bit for bit (the kernel's solver state S is kept).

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
        (N_INFO,) zeros on entry; [nfev, status, a, b, c, t_stop] as it runs.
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
    rosenbrock : bool
        The kernel's kind: a Rosenbrock-W kernel takes a Jacobian buffer and the Jacobian's ages
        in its limits; an explicit one neither.
    """

    def __init__(self, kernel: Callable, rhs: Any, grid: np.ndarray, xs: np.ndarray, info: np.ndarray, *,
                 rtol: float, atol: Any, bound: float, P: np.ndarray, W: np.ndarray, max_step: float,
                 max_nfev: int, min_step: float, rosenbrock: bool = True) -> None:
        nx = xs.shape[1]
        if rtol < 100 * _EPS:
            warnings.warn("At least one element of `rtol` is too small. "
                          f"Setting `rtol = np.maximum(rtol, {100 * _EPS})`.", stacklevel=4)
            rtol = max(rtol, 100 * _EPS)
        self._kernel, self._rhs, self.grid, self.xs, self.info = kernel, rhs, grid, xs, info
        self._args = (float(rtol), np.ascontiguousarray(np.broadcast_to(atol, (nx,)), dtype=float), float(bound),
                      P, W)
        self.S = np.zeros(N_S)
        self.S[:4] = [grid[0], 0.0, max_step, 1.0]
        self._lim = np.array([float(max_nfev), min_step, np.inf] + ([float(JAC_MAX_AGE), float(JAC_REJECT_AGE)]
                                                                   if rosenbrock else []))
        y = xs[0].copy()
        self._bufs = (y, np.empty(nx), np.zeros((nx, nx + 1))) if rosenbrock else (y, np.empty(nx))
        self._prog = np.empty(grid.size + 1)

    @property
    def done(self) -> int:
        """Grid points done (xs[:done] filled)."""
        return int(self.S[3])

    @property
    def t(self) -> float:
        """The time the solver reached, s."""
        return float(self.S[0])

    def advance(self, target: int, chunked: bool = False) -> int:
        """Integrate until ``target`` grid points are done or the kernel stops (info[1] != 0);
        with ``chunked``, return after about :data:`WALL_CHUNK` more right-hand-side calls.
        Returns the grid points done."""
        self._lim[2] = self.info[0] + WALL_CHUNK if chunked else np.inf
        rtol, atol, bound, P, W = self._args
        self._kernel(self._rhs, self.grid, rtol, atol, bound, P, W, self.xs, self.info, self.S, *self._bufs,
                     min(self.grid.size, int(target)), self._prog, self._lim)
        self.S[4] = 0.0
        return self.done


def drive(kernel: Callable, rhs: Any, grid: np.ndarray, xs: np.ndarray, info: np.ndarray, **options: Any) -> int:
    """Run an adaptive ``kernel`` over the whole grid at once (:class:`Adaptive`'s arguments);
    the grid points done."""
    return Adaptive(kernel, rhs, grid, xs, info, **options).advance(grid.size)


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
