"""The explicit Runge-Kutta integrators of the compiled path: RK4 (fixed step) and RK45 (adaptive).

Both take the closed loop's right-hand side as a first-class function ``rhs(t, x, P, W, out)
-> status`` (a numba cfunc of signature ``mobman.fast.kernels.RHS_SIG``), so they are compiled
once for every loop and cached by numba. RK4 follows ``mobman.sim.python_path._Rk4`` step by
step; RK45 is the adaptive kernel of :mod:`mobman.sim.integrators.core` with the
Dormand-Prince tableau (:mod:`mobman.sim.integrators.tableaus`): scipy's RK45, stepped and
sampled as ``python_path._Scipy`` (scipy's error norm, step-size controller, initial step
selection and dense output; grid sampling, state checks, restarts and the budget as
simulate).
"""

from __future__ import annotations

import numpy as np

from mobman.numerics.jit import jit
from mobman.plants.ode import check_state
from mobman.sim.integrators.core import adaptive_run
from mobman.sim.integrators.tableaus import ERROR_EXPONENT, RK_A, RK_B, RK_C, RK_E, RK_P
from mobman.numerics.status import DIVERGED, MAX_NFEV

__all__ = ["rk4_run", "rk45_run", "N_LIM"]

#: Length of rk45_run's limits [max_nfev, min_step (relative), nfev at which to pause].
N_LIM = 3

_NO_G = np.zeros(0)
_RK45_E = ERROR_EXPONENT["RK45"]


@jit
def _stop(st, t, W, info, n_ok):
    info[1] = st
    info[2] = W[0]
    info[3] = W[1]
    info[4] = W[2]
    info[5] = t
    return n_ok


@jit
def _out_of_nfev(t, info, n_ok):
    info[1] = MAX_NFEV
    info[5] = t
    return n_ok


@jit
def rk4_run(rhs, grid, k0, k1, substeps, bound, P, W, xs, info, max_nfev):
    """Intervals k0 <= k < k1 of the grid; xs[k0] is the state at grid[k0].

    info: [nfev, status, t, index, value, t_stop] (see the status table). No call is made
    once info[0] reaches ``max_nfev`` (status ST_MAX_NFEV at the substep's start time).
    Returns the number of grid points done (k + 1 when interval k stops: its end state
    is not stored).
    """
    nx = xs.shape[1]
    x = xs[k0].copy()
    k1_ = np.empty(nx)
    k2_ = np.empty(nx)
    k3_ = np.empty(nx)
    k4_ = np.empty(nx)
    xt = np.empty(nx)
    for k in range(k0, k1):
        h = (grid[k + 1] - grid[k]) / substeps
        t = grid[k]
        for _ in range(substeps):
            if info[0] >= max_nfev:
                return _out_of_nfev(t, info, k + 1)
            info[0] += 1
            st = rhs(t, x, P, W, k1_)
            if st != 0:
                return _stop(st, t, W, info, k + 1)
            for i in range(nx):
                xt[i] = x[i] + h / 2 * k1_[i]
            if info[0] >= max_nfev:
                return _out_of_nfev(t, info, k + 1)
            info[0] += 1
            st = rhs(t + h / 2, xt, P, W, k2_)
            if st != 0:
                return _stop(st, t + h / 2, W, info, k + 1)
            for i in range(nx):
                xt[i] = x[i] + h / 2 * k2_[i]
            if info[0] >= max_nfev:
                return _out_of_nfev(t, info, k + 1)
            info[0] += 1
            st = rhs(t + h / 2, xt, P, W, k3_)
            if st != 0:
                return _stop(st, t + h / 2, W, info, k + 1)
            for i in range(nx):
                xt[i] = x[i] + h * k3_[i]
            if info[0] >= max_nfev:
                return _out_of_nfev(t, info, k + 1)
            info[0] += 1
            st = rhs(t + h, xt, P, W, k4_)
            if st != 0:
                return _stop(st, t + h, W, info, k + 1)
            for i in range(nx):
                x[i] = x[i] + h / 6 * (k1_[i] + 2 * k2_[i] + 2 * k3_[i] + k4_[i])
            t += h
            if not check_state(t, x, bound, W):
                return _stop(DIVERGED, t, W, info, k + 1)
        for i in range(nx):
            xs[k + 1, i] = x[i]
    return k1 + 1


@jit
def rk45_run(rhs, grid, rtol, atol, bound, P, W, xs, info, S, y, f, k_stop, prog, lim):
    """scipy's RK45 from S[0] (grid[0] first) to grid[-1], stepped and sampled as python_path._Scipy.

    After each accepted step the grid points up to t_new (+ 1e-12 relative) are taken
    from the dense output and checked; a divergence (in a stage or at a grid point)
    restarts the solver from the last accepted state with max_step = max(span/4, dt/4)
    while the span to the divergence exceeds dt, else stops.

    Budget (``lim`` = [max_nfev, min_step, nfev_pause]): no right-hand-side call is made
    once info[0] reaches max_nfev (MAX_NFEV at the solver's time); an accepted step
    shorter than min_step * max(1, |t_new|), other than the first after a (re)start and
    one ending at grid[-1], stops with MIN_STEP after its grid points are stored.

    Resumable: the solver state is S (:data:`~mobman.sim.integrators.core.N_S`; its first 7
    entries are used: [t, h_abs, max_step, next grid index, number of progress times,
    initialised, accepted steps since the last (re)start]), y and f; it returns (status OK)
    when the next grid index reaches k_stop or, between steps, when info[0] >= nfev_pause,
    and a call with the same arrays continues bit for bit. info = [nfev, status, t, index,
    value, t_stop] (see the status table of :mod:`mobman.fast.kernels`). prog receives
    t_new of every step that produced grid points.
    """
    adaptive_run(False, rhs, grid, rtol, atol, bound, P, W, xs, info, S, y, f, np.empty((1, 1)), k_stop, prog, lim,
                 (RK_A, RK_B, RK_C, RK_E, RK_P, _NO_G, 0.0, _RK45_E))
