"""The one adaptive-step integrator kernel: step-size control, dense output, restarts, budget.

:func:`adaptive_run` steps a closed loop's right-hand side ``rhs(t, x, P, W, out) -> status``
(a numba cfunc of signature ``mobman.fast.kernels.RHS_SIG``, a jitted function, or a
Python function when run as ``adaptive_run.py_func``) from grid[0] to grid[-1] with one of
two kinds of method, each given by its tableau (:mod:`mobman.sim.integrators.tableaus`):

- an explicit Runge-Kutta pair with FSAL and a polynomial interpolant (RK45: scipy's
  ``RungeKutta._step_impl`` and ``RkDenseOutput``);
- a Rosenbrock-W method (ROS34PW2): each stage solves ``(I / (h g) - J) u = ...`` with a
  forward-difference Jacobian kept across steps, df/dt from the last step's secant, and the
  cubic Hermite interpolant of (y, f) at both ends of a step.

Written once for both (the pieces in :mod:`mobman.sim.integrators.steps`): scipy's initial
step (:func:`initial_step`), scipy's error norm (:func:`error_norm`) and step-size factor
(:func:`step_factor`), the grid sampling from the
dense output with the state check, the smallest accepted step (``min_step``), the budget
of right-hand-side calls (``max_nfev``, every call counted, Jacobian columns included), the
pause for progress and the wall-time limit, and the divergence restarts (from the last
accepted state with max_step = max(span/4, dt/4) while the span to the divergence exceeds
dt). Stops and the ``info`` array follow the status table of :mod:`mobman.fast.kernels`.

The tableau ``tab`` = (A, B, C, E, D, G, g, e):

=====  ===============================  ==========================================
       explicit RK (RK45)               Rosenbrock-W (ROS34PW2)
=====  ===============================  ==========================================
A      stage coefficients a_ij          a = alpha Gamma^-1
B      weights b_i                      m = b Gamma^-1
C      nodes c_i                        alpha_i
E      error weights (FSAL appended)    e = m - mhat
D      interpolant P (stage x power)    c = diag(1/g) - Gamma^-1
G      (unused, empty)                  gamma_i
g      (unused, 0)                      the diagonal gamma
e      1 / (error order + 1): the exponent of the step factor and the initial step
=====  ===============================  ==========================================
"""

from __future__ import annotations

import math

import numpy as np

from mobman.numerics.jit import jit
from mobman.numerics.linalg import lu_factor, lu_solve
from mobman.numerics.status import DIVERGED, MAX_NFEV, MIN_STEP, STEP_TOO_SMALL
from mobman.plants.ode import check_state
# the shared pieces, still importable from here
from mobman.sim.integrators.steps import (EPS, N_INFO, N_S, error_norm, halt, initial_step,  # noqa: F401
                                          initial_step_end, interpolate, step_factor)

__all__ = ["adaptive_run", "error_norm", "step_factor", "initial_step", "interpolate", "halt", "N_INFO", "N_S",
           "EPS"]


@jit
def adaptive_run(rosenbrock, rhs, grid, rtol, atol, bound, P, W, xs, info, S, y, f, J, k_stop, prog, lim, tab):
    """Integrate from S[0] (grid[0] on the first call) towards grid[-1] (see the module docstring).

    Parameters
    ----------
    rosenbrock : bool
        The kind of method of ``tab``: Rosenbrock-W (True) or explicit Runge-Kutta.
    rhs : cfunc or function
        ``rhs(t, x, P, W, out) -> status``.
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
    info : (N_INFO,) ndarray
        [nfev, status, a, b, c, t_stop].
    S : (N_S,) ndarray
        The solver state (:data:`N_S`); S[:4] = [grid[0], 0, max_step, 1] and the rest 0
        before the first call. A call with the same arrays continues bit for bit.
    y, f : (nx,) ndarray
        The state at S[0] (xs[0] first) and, once initialised, f(S[0], y).
    J : (nx, nx + 1) ndarray
        Rosenbrock: the Jacobian df/dx and, in its last column, df/dt (kept across calls);
        unused by an explicit method.
    k_stop : int
        Return when the next grid index reaches k_stop.
    prog : (n + 1,) ndarray
        Receives t_new of every step that produced grid points.
    lim : ndarray
        [max_nfev, min_step (relative to max(1, |t|)), nfev at which to pause] and, for a
        Rosenbrock method, [accepted steps a Jacobian is kept, the age from which a
        rejection evaluates it again].
    tab : tuple
        The method's tableau (A, B, C, E, D, G, g, e) (see the module docstring).
    """
    A, B, C, E, D, G, g, expo = tab
    n = grid.size
    nx = y.size
    dt = grid[1] - grid[0] if n > 1 else 1.0
    tb = grid[n - 1]
    max_nfev = lim[0]
    min_step_rel = lim[1]
    pause = lim[2]
    max_age = lim[3] if rosenbrock else 0.0
    rej_age = lim[4] if rosenbrock else 0.0
    ns = E.size                       # stages with stored slopes (RK: the FSAL stage too)
    K = np.empty((ns, nx))            # RK: the stage slopes k_i; Rosenbrock: u_i
    m = nx if rosenbrock else 0
    M = np.empty((m, m))
    piv = np.empty(m)
    yt = np.empty(nx)
    ft = np.empty(nx)
    fn = np.empty(nx)
    y_new = np.empty(nx)
    y_old = np.empty(nx)
    f_old = np.empty(nx)
    err = np.empty(nx)
    xk = np.empty(nx)
    sc = np.empty(nx)
    Q = np.empty((nx, 4))
    t = S[0]
    h_abs = S[1]
    cap = S[2]
    k = int(S[3])
    npg = int(S[4])
    n_acc = S[6]
    jac_ok = S[7] if rosenbrock else 0.0
    age = S[8] if rosenbrock else 0.0
    ft_carry = rosenbrock and S[12] != 0.0
    restart = S[5] == 0.0
    while True:
        if restart:
            # ---- (re)start: f = rhs(t, y) and scipy's initial step
            jac_ok = 0.0
            ft_carry = False
            if info[0] >= max_nfev:
                halt(MAX_NFEV, t, W, info, S, k, npg)
                return
            info[0] += 1
            info[5] = t
            st = rhs(t, y, P, W, f)
            if st != 0:
                halt(st, t, W, info, S, k, npg)
                return
            h_abs = 0.0
            interval = abs(tb - t)
            if interval > 0.0:
                d0, d1, h0 = initial_step(y, f, atol, rtol, sc)
                h0 = min(h0, interval)
                for i in range(nx):
                    yt[i] = y[i] + h0 * f[i]
                if info[0] >= max_nfev:
                    halt(MAX_NFEV, t, W, info, S, k, npg)
                    return
                info[0] += 1
                info[5] = t + h0
                st = rhs(t + h0, yt, P, W, ft)
                if st != 0:
                    halt(st, t, W, info, S, k, npg)
                    return
                h_abs = initial_step_end(f, ft, sc, d1, h0, interval, cap, expo)
            S[5] = 1.0
            n_acc = 0.0
            restart = False
        if k >= n or k >= k_stop or info[0] >= pause:
            break
        t_old = t
        for i in range(nx):
            y_old[i] = y[i]
            f_old[i] = f[i]
        stopped = False
        st = 0
        min_step = 10 * abs(np.nextafter(t, np.inf) - t)
        if h_abs > cap:
            ha = cap
        elif h_abs < min_step:
            ha = min_step
        else:
            ha = h_abs
        rejected = False
        fresh = False               # Rosenbrock: the Jacobian was evaluated at this step's start
        ft_fresh = ft_carry         # Rosenbrock: df/dt from the secant of the last step
        ft_carry = False
        t_new = t
        h = 0.0
        while True:
            if rosenbrock:
                j0 = nx + 1
                if jac_ok == 0.0:
                    j0 = 0
                elif not ft_fresh:
                    j0 = nx
                if j0 <= nx:
                    # ---- forward differences (about sqrt(eps) relative): the nx columns from j0
                    # and df/dt unless the last step's secant gave it
                    for j in range(j0, nx if ft_fresh else nx + 1):
                        if info[0] >= max_nfev:
                            st = MAX_NFEV
                            stopped = True
                            break
                        for i in range(nx):
                            yt[i] = y[i]
                        tj = t
                        if j < nx:
                            yt[j] = y[j] + math.sqrt(EPS * max(1e-5, y[j] * y[j]))
                            dj = yt[j] - y[j]
                        else:
                            tj = t + math.sqrt(EPS * max(1e-5, t * t))
                            dj = tj - t
                        info[0] += 1
                        st = rhs(tj, yt, P, W, ft)
                        if st != 0:
                            info[5] = tj
                            stopped = True
                            break
                        for i in range(nx):
                            J[i, j] = (ft[i] - f[i]) / dj
                    if stopped:
                        break
                    ft_fresh = True
                    if j0 == 0:
                        jac_ok = 1.0
                        age = 0.0
                        fresh = True
                        S[11] += 1.0
            if ha < min_step:
                S[0] = t
                halt(STEP_TOO_SMALL, t, W, info, S, k, npg)
                return
            h = ha
            t_new = t + h
            if t_new - tb > 0:
                t_new = tb
            h = t_new - t
            ha = abs(h)
            if rosenbrock:
                # ---- M = I / (h g) - J, factored; the stages
                d = 1.0 / (h * g)
                for i in range(nx):
                    for j in range(nx):
                        M[i, j] = -J[i, j]
                    M[i, i] += d
                if lu_factor(M, piv, nx, 0.0) != 0:
                    if fresh:
                        ha *= 0.25
                    else:
                        jac_ok = 0.0
                    rejected = True
                    continue
                for s in range(ns):
                    if s == 0:
                        for i in range(nx):
                            ft[i] = f[i]
                    else:
                        for i in range(nx):
                            acc = y[i]
                            for j in range(s):
                                acc += A[s, j] * K[j, i]
                            yt[i] = acc
                        if info[0] >= max_nfev:
                            st = MAX_NFEV
                            stopped = True
                            break
                        info[0] += 1
                        tc = t + C[s] * h
                        st = rhs(tc, yt, P, W, ft)
                        if st != 0:
                            info[5] = tc
                            stopped = True
                            break
                    hg = h * G[s]
                    for i in range(nx):
                        acc = ft[i] + hg * J[i, nx]
                        for j in range(s):
                            acc += D[s, j] / h * K[j, i]
                        K[s, i] = acc
                    lu_solve(M, piv, nx, K[s])
                if stopped:
                    break
                for i in range(nx):
                    acc = 0.0
                    ace = 0.0
                    for s in range(ns):
                        acc += B[s] * K[s, i]
                        ace += E[s] * K[s, i]
                    y_new[i] = y[i] + acc
                    err[i] = ace
            else:
                # ---- the explicit stages and the FSAL slope f(t + h, y_new)
                for i in range(nx):
                    K[0, i] = f[i]
                for s in range(1, ns - 1):
                    for i in range(nx):
                        acc = 0.0
                        for j in range(s):
                            acc += K[j, i] * A[s, j]
                        yt[i] = y[i] + acc * h
                    if info[0] >= max_nfev:
                        st = MAX_NFEV
                        stopped = True
                        break
                    info[0] += 1
                    tc = t + C[s] * h
                    st = rhs(tc, yt, P, W, K[s])
                    if st != 0:
                        info[5] = tc
                        stopped = True
                        break
                if stopped:
                    break
                for i in range(nx):
                    acc = 0.0
                    for j in range(ns - 1):
                        acc += K[j, i] * B[j]
                    y_new[i] = y[i] + h * acc
                if info[0] >= max_nfev:
                    st = MAX_NFEV
                    stopped = True
                    break
                info[0] += 1
                st = rhs(t + h, y_new, P, W, K[ns - 1])
                if st != 0:
                    info[5] = t + h
                    stopped = True
                    break
                for i in range(nx):
                    acc = 0.0
                    for j in range(ns):
                        acc += K[j, i] * E[j]
                    err[i] = acc * h
            accepted, factor = step_factor(error_norm(err, y, y_new, atol, rtol), rejected, expo)
            ha *= factor
            if accepted:
                break
            rejected = True
            if rosenbrock:
                S[10] += 1.0
                if not fresh and age >= rej_age:
                    jac_ok = 0.0
        if not stopped:
            if rosenbrock:
                # ---- f at the new point: the next first stage and the interpolant's end slope
                if info[0] >= max_nfev:
                    st = MAX_NFEV
                    stopped = True
                else:
                    info[0] += 1
                    st = rhs(t_new, y_new, P, W, fn)
                    if st != 0:
                        info[5] = t_new
                        stopped = True
            else:
                for i in range(nx):
                    fn[i] = K[ns - 1, i]
        if not stopped:
            t = t_new
            for i in range(nx):
                y[i] = y_new[i]
                f[i] = fn[i]
            h_abs = ha
            hh = t_new - t_old
            if rosenbrock:
                # df/dt for the next step from this one's secant: J dy + (df/dt) dt = df
                for i in range(nx):
                    acc = f[i] - f_old[i]
                    for j in range(nx):
                        acc -= J[i, j] * (y[j] - y_old[j])
                    J[i, nx] = acc / hh
                ft_carry = True
                age += 1.0
                S[9] += 1.0
                if age >= max_age:
                    jac_ok = 0.0
            if grid[k] <= t_new:
                # ---- the grid points of this step, from the dense output
                if not rosenbrock:
                    for i in range(nx):
                        for c in range(4):
                            acc = 0.0
                            for j in range(ns):
                                acc += K[j, i] * D[j, c]
                            Q[i, c] = acc
                tol = 1e-12 * max(1.0, abs(t_new))
                while k < n and grid[k] <= t_new + tol:
                    interpolate(rosenbrock, (grid[k] - t_old) / hh, hh, Q, y_old, f_old, y, f, xk)
                    if not check_state(grid[k], xk, bound, W):
                        stopped = True
                        st = DIVERGED
                        break
                    for i in range(nx):
                        xs[k, i] = xk[i]
                    k += 1
                if not stopped:
                    prog[npg] = t_new
                    npg += 1
            if not stopped:
                smallest = min_step_rel * max(1.0, abs(t_new))
                if n_acc > 0 and t_new != tb and t_new - t_old < smallest:
                    info[2] = t_new - t_old
                    info[3] = smallest
                    S[0] = t
                    halt(MIN_STEP, t_new, W, info, S, k, npg)
                    return
                n_acc += 1.0
        if stopped and st != DIVERGED:     # the budget, or the controller failed
            halt(st, t_old, W, info, S, k, npg)
            return
        if stopped:
            span = W[0] - t_old
            if span > dt and math.isfinite(span):
                cap = min(cap, max(span / 4, dt / 4))
                t = t_old
                for i in range(nx):
                    y[i] = y_old[i]
                restart = True
                continue
            halt(DIVERGED, t_old, W, info, S, k, npg)
            return
    S[0] = t
    S[1] = h_abs
    S[2] = cap
    S[3] = k
    S[4] = npg
    S[6] = n_acc
    if rosenbrock:
        S[7] = jac_ok
        S[8] = age
        S[12] = 1.0 if ft_carry else 0.0
