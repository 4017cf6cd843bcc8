"""The integrator for stiff closed loops: the Rosenbrock-W method ROS34PW2.

ROS34PW2 (Rang and Angermann, BIT 45, 2005) is a linearly implicit Runge-Kutta
(Rosenbrock-W) method of order 3 with an embedded method of order 2 for the error
estimate: 4 stages, L-stable, stiffly accurate. Each stage solves one linear system with
the matrix ``I / (h gamma) - J``; as a *W*-method it keeps order 3 for any matrix J, so
the forward-difference Jacobian of the right-hand side (nx calls) is reused across steps
and evaluated again only after :data:`JAC_MAX_AGE` accepted steps, after a step rejected
with a Jacobian at least :data:`JAC_REJECT_AGE` steps old, or after a (re)start. The
time derivative df/dt (the closed loops are driven by their reference through stiff
gains) is taken from the secant of the last step, ``(f1 - f0 - J (y1 - y0)) / h``: no
call, and with it the matrix [J, df/dt] of the autonomous form maps the last step's
increment onto the change of f exactly, which keeps a stale J accurate along the
solution (on the improved case1-z1: 10,300 evaluations, against 13,400 with df/dt
differenced at each step and 21,400 with it kept with J). A step costs 4 calls: 3 stages
and f at the new point (the next step's first stage). The output grid is sampled from the
cubic Hermite interpolant of (y, f) at both ends of each step (no call).

:func:`ros34pw2_run` is the adaptive kernel of :mod:`mobman.sim.integrators.core` with
this method's tableau (:func:`mobman.sim.integrators.tableaus.ros34pw2`): it takes the
closed loop's right-hand side as rk45_run does (``rhs(t, x, P, W, out) -> status``, a cfunc
of signature :data:`~mobman.fast.kernels.RHS_SIG`) and shares its conventions, step-size
control, budget (``max_nfev`` counts every call, Jacobian columns included; ``min_step``;
a pause for the wall-time limit), divergence restarts and grid sampling. The Python path
runs the same kernel as Python (:func:`ros34pw2_python`, the core's ``py_func``) with a
Python right-hand side of the same signature (:class:`mobman.sim.python_path._Ros34pw2`, with
the stop messages; the pauses are :class:`mobman.sim.integrators.drive.Adaptive`'s).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mobman.numerics.jit import jit
from mobman.sim.integrators.core import N_INFO, N_S, adaptive_run
from mobman.sim.integrators.tableaus import (ERROR_EXPONENT, RW_A, RW_AI, RW_C, RW_E, RW_G, RW_GI, RW_M,
                                             ros34pw2 as tableau)

__all__ = ["METHOD", "ros34pw2_run", "ros34pw2_python", "compile_for", "tableau", "N_S", "N_LIM", "JAC_MAX_AGE",
           "JAC_REJECT_AGE"]

#: The method's name in :data:`mobman.sim.arguments.INTEGRATORS`.
METHOD = "ROS34PW2"

#: Length of its limits [max_nfev, min_step (relative), nfev at which to pause, the Jacobian's
#: largest age, its age from which a rejected step refreshes it].
N_LIM = 5
#: Accepted steps after which the Jacobian is evaluated again (default of lim[3]).
JAC_MAX_AGE = 50
#: A rejected step evaluates the Jacobian again if it is at least this many steps old (lim[4]).
JAC_REJECT_AGE = 5

_ROS_E = ERROR_EXPONENT[METHOD]


@jit
def ros34pw2_run(rhs, grid, rtol, atol, bound, P, W, xs, info, S, y, f, J, k_stop, prog, lim):
    """ROS34PW2 from S[0] (grid[0] first) to grid[-1], stepped and sampled as rk45_run.

    Parameters
    ----------
    rhs : cfunc or function
        ``rhs(t, x, P, W, out) -> status`` (:data:`~mobman.fast.kernels.RHS_SIG`).
    grid : (n,) ndarray
        Output times; xs[0] holds the initial state.
    rtol : float
    atol : (nx,) ndarray
    bound : float
        Divergence bound of the grid samples.
    P, W : ndarray
        The right-hand side's inputs and work array.
    xs : (n, nx) ndarray
        Output: the state on the grid.
    info : (6,) ndarray
        [nfev, status, a, b, c, t_stop] (see :mod:`mobman.fast.kernels`).
    S : (N_S,) ndarray
        Solver state [t, h_abs, max_step, next grid index, number of progress times,
        initialised, accepted steps since the last (re)start, Jacobian valid, its age,
        the counts of accepted steps, rejected steps and Jacobians, df/dt from the last
        step's secant]; set S[:4] =
        [grid[0], 0, max_step, 1] and the rest 0 before the first call.
    y, f : (nx,) ndarray
        The state at S[0] (set to xs[0] first) and, once initialised, f(S[0], y).
    J : (nx, nx + 1) ndarray
        The Jacobian df/dx and, in its last column, df/dt (kept across calls).
    k_stop : int
        Return when the next grid index reaches k_stop.
    prog : (n + 1,) ndarray
        Receives t_new of every step that produced grid points.
    lim : (N_LIM,) ndarray
        [max_nfev, min_step (relative to max(1, |t|)), nfev at which to pause, accepted
        steps a Jacobian is kept, the age from which a rejection evaluates it again]
        (:data:`JAC_MAX_AGE`, :data:`JAC_REJECT_AGE`).

    Notes
    -----
    A step: M = I / (h g) - J is factored (partial pivoting), the 4 stages are solved,
    the error y1 - y1hat (order 2) is measured in scipy's norm and the step is accepted
    when it is below 1, the next step h * min(10, max(0.2, 0.9 err^(-1/3))) (not above h
    after a rejection). A rejection with a Jacobian lim[4] or more steps old evaluates it
    again; a singular M does too (with a fresh Jacobian it quarters the step).
    f(t_new, y_new) is evaluated after each accepted step (the next first stage); df/dt
    is the secant (f_new - f - J_x (y_new - y)) / h of the last step, differenced only with
    the Jacobian of a (re)start. Divergence (a non-zero ST_DIVERGED
    status of a call, or a grid sample non-finite or beyond ``bound``) restarts from the
    last accepted state with max_step = max(span/4, dt/4) while the span to the
    divergence exceeds dt, else stops; the budget and resumability are rk45_run's.
    """
    adaptive_run(True, rhs, grid, rtol, atol, bound, P, W, xs, info, S, y, f, J, k_stop, prog, lim,
                 (RW_A, RW_M, RW_AI, RW_E, RW_C, RW_GI, RW_G, _ROS_E))


def ros34pw2_python(rhs, grid, rtol, atol, bound, P, W, xs, info, S, y, f, J, k_stop, prog, lim) -> None:
    """:func:`ros34pw2_run` run as Python (the core's ``py_func``), for a Python right-hand side
    of the same signature; the same arithmetic, so the same numbers for the same rhs."""
    adaptive_run.py_func(True, rhs, grid, rtol, atol, bound, P, W, xs, info, S, y, f, J, k_stop, prog, lim,
                         (RW_A, RW_M, RW_AI, RW_E, RW_C, RW_GI, RW_G, _ROS_E))


def compile_for(rhs: Any, P: np.ndarray, W: np.ndarray, nx: int) -> None:
    """Compile (or load from numba's cache) :func:`ros34pw2_run` for ``rhs``'s type, on a
    two-point grid from the zero state (its result is discarded).

    Parameters
    ----------
    rhs : cfunc
        A right-hand side of signature :data:`~mobman.fast.kernels.RHS_SIG`.
    P, W : ndarray
        Its inputs and a work array.
    nx : int
        The state size.
    """
    grid = np.array([0.0, 1e-3])
    xs = np.zeros((2, nx))
    S = np.zeros(N_S)
    S[:4] = [0.0, 0.0, np.inf, 1.0]
    lim = np.array([1e3, 0.0, np.inf, float(JAC_MAX_AGE), float(JAC_REJECT_AGE)])
    ros34pw2_run(rhs, grid, 1e-3, np.ones(nx), 1e6, P, W, xs, np.zeros(N_INFO), S, np.zeros(nx), np.zeros(nx),
                 np.zeros((nx, nx + 1)), 2, np.zeros(3), lim)
