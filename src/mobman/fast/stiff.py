"""A compiled integrator for stiff closed loops: the Rosenbrock-W method ROS34PW2.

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

:func:`ros34pw2_run` takes the closed loop's right-hand side as
:mod:`mobman.fast.kernels` does (``rhs(t, x, P, W, out) -> status``, a cfunc of signature
:data:`~mobman.fast.kernels.RHS_SIG`) and follows rk45_run's conventions: the ``info``
array and status codes, the budget (``max_nfev`` counts every call, Jacobian columns
included; ``min_step``; a pause for the wall-time limit), the divergence restarts and the
grid sampling. The Python path runs the same kernel, its ``py_func``, with a Python
right-hand side of the same signature (:func:`mobman.fast.stiff_drive.run_python`; the
pauses and stop messages are there too).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mobman.fast.kernels import (
    ST_DIVERGED,
    ST_MAX_NFEV,
    ST_MIN_STEP,
    ST_STEP_TOO_SMALL,
    check_state,
    lu_factor,
    lu_solve,
)
from mobman.jit import jit

__all__ = ["METHOD", "ros34pw2_run", "compile_for", "tableau", "N_S", "N_LIM", "JAC_MAX_AGE", "JAC_REJECT_AGE"]

#: The method's name in :data:`mobman.sim.arguments.INTEGRATORS`.
METHOD = "ROS34PW2"

#: Length of the solver state S of :func:`ros34pw2_run`.
N_S = 13
#: Length of its limits [max_nfev, min_step (relative), nfev at which to pause, the Jacobian's
#: largest age, its age from which a rejected step refreshes it].
N_LIM = 5
#: Accepted steps after which the Jacobian is evaluated again (default of lim[3]).
JAC_MAX_AGE = 50
#: A rejected step evaluates the Jacobian again if it is at least this many steps old (lim[4]).
JAC_REJECT_AGE = 5

_EPS = float(np.finfo(float).eps)


def tableau() -> dict[str, np.ndarray]:
    """ROS34PW2's coefficients, as published and in the transformed form the kernel uses.

    Published form (Rang and Angermann 2005, Table 4.3), stage i:
    ``(I - h g J) k_i = h f(t + alpha_i h, y + sum_j alpha_ij k_j) + h J sum_j gamma_ij k_j
    + h^2 gamma_i f_t``, ``y1 = y + sum_i b_i k_i``; with ``u = Gamma k`` (Gamma = gamma_ij,
    diagonal g) it reads ``(I / (h g) - J) u_i = f(t + alpha_i h, y + sum_j a_ij u_j)
    + sum_j c_ij u_j / h + h gamma_i f_t`` with ``a = alpha Gamma^-1``, ``c = diag(1/g) -
    Gamma^-1``, ``y1 = y + sum_i m_i u_i``, ``m = b Gamma^-1``.

    Returns
    -------
    dict
        ``alpha``, ``Gamma`` (4, 4), ``b``, ``bhat`` (4,) (published); ``a``, ``c`` (4, 4),
        ``m``, ``e`` (= m - mhat), ``alpha_i``, ``gamma_i`` (4,) and ``g`` (transformed).
    """
    g = 0.43586652150845900
    alpha = np.array([[0.0, 0.0, 0.0, 0.0],
                      [0.87173304301691801, 0.0, 0.0, 0.0],
                      [0.84457060015369423, -0.11299064236484185, 0.0, 0.0],
                      [0.0, 0.0, 1.0, 0.0]])
    gam = np.array([[g, 0.0, 0.0, 0.0],
                    [-0.87173304301691801, g, 0.0, 0.0],
                    [-0.90338057013044082, 0.054180672388095326, g, 0.0],
                    [0.24212380706095346, -1.2232505839045147, 0.54526025533510214, g]])
    b = np.array([0.24212380706095346, -1.2232505839045147, 1.54526025533510214, g])
    bhat = np.array([0.37810903145819369, -0.096042292212423178, 0.5, 0.21793326075422950])
    gi = np.linalg.inv(gam)
    m = b @ gi
    mhat = bhat @ gi
    return {"alpha": alpha, "Gamma": gam, "b": b, "bhat": bhat, "a": alpha @ gi, "c": np.diag(1.0 / np.diag(gam)) - gi,
            "m": m, "e": m - mhat, "alpha_i": alpha.sum(axis=1), "gamma_i": gam.sum(axis=1), "g": np.array([g])}


_T = tableau()
RW_A = np.ascontiguousarray(_T["a"])
RW_C = np.ascontiguousarray(_T["c"])
RW_M = np.ascontiguousarray(_T["m"])
RW_E = np.ascontiguousarray(_T["e"])
RW_AI = np.ascontiguousarray(_T["alpha_i"])
RW_GI = np.ascontiguousarray(_T["gamma_i"])
RW_G = float(_T["g"][0])


@jit
def _wnorm(v, y, y_new, atol, rtol):
    """scipy's error norm: rms of v / (atol + max(|y|, |y_new|) rtol)."""
    n = v.size
    acc = 0.0
    for i in range(n):
        s = v[i] / (atol[i] + max(abs(y[i]), abs(y_new[i])) * rtol)
        acc += s * s
    return math.sqrt(acc) / math.sqrt(n)


@jit
def _halt(st, t, W, info, S, k, npg):
    """Stop with status st (as kernels._halt: the integrator's own stops record the solver's
    time in info[5]; the right-hand side's stops copy W[0:3] to info[2:5])."""
    info[1] = st
    if st == ST_MAX_NFEV or st == ST_STEP_TOO_SMALL or st == ST_MIN_STEP:
        info[5] = t
    else:
        info[2] = W[0]
        info[3] = W[1]
        info[4] = W[2]
    S[3] = k
    S[4] = npg


@jit
def ros34pw2_run(rhs, grid, rtol, atol, bound, P, W, xs, info, S, y, f, J, k_stop, prog, lim):
    """ROS34PW2 from grid[0] to grid[-1], stepped and sampled as rk45_run.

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
    n = grid.size
    nx = y.size
    dt = grid[1] - grid[0] if n > 1 else 1.0
    tb = grid[n - 1]
    max_nfev = lim[0]
    min_step_rel = lim[1]
    pause = lim[2]
    max_age = lim[3]
    rej_age = lim[4]
    A = RW_A
    C = RW_C
    Mw = RW_M
    E = RW_E
    AI = RW_AI
    GI = RW_GI
    g = RW_G
    U = np.empty((4, nx))
    M = np.empty((nx, nx))
    piv = np.empty(nx)
    yt = np.empty(nx)
    ft = np.empty(nx)
    fn = np.empty(nx)
    y_new = np.empty(nx)
    y_old = np.empty(nx)
    f_old = np.empty(nx)
    err = np.empty(nx)
    xk = np.empty(nx)
    sc = np.empty(nx)
    t = S[0]
    h_abs = S[1]
    cap = S[2]
    k = int(S[3])
    npg = int(S[4])
    n_acc = S[6]
    jac_ok = S[7]
    age = S[8]
    restart = S[5] == 0.0
    ft_carry = S[12] != 0.0
    while True:
        if restart:
            # ---- (re)start: f = rhs(t, y) and scipy's initial step for an error estimate of order 2
            jac_ok = 0.0
            ft_carry = False
            if info[0] >= max_nfev:
                _halt(ST_MAX_NFEV, t, W, info, S, k, npg)
                return
            info[0] += 1
            info[5] = t
            st = rhs(t, y, P, W, f)
            if st != 0:
                _halt(st, t, W, info, S, k, npg)
                return
            h_abs = 0.0
            interval = abs(tb - t)
            if interval > 0.0:
                d0 = 0.0
                d1 = 0.0
                for i in range(nx):
                    sc[i] = atol[i] + abs(y[i]) * rtol
                    d0 += (y[i] / sc[i]) ** 2
                    d1 += (f[i] / sc[i]) ** 2
                d0 = math.sqrt(d0) / math.sqrt(nx)
                d1 = math.sqrt(d1) / math.sqrt(nx)
                h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
                h0 = min(h0, interval)
                for i in range(nx):
                    yt[i] = y[i] + h0 * f[i]
                if info[0] >= max_nfev:
                    _halt(ST_MAX_NFEV, t, W, info, S, k, npg)
                    return
                info[0] += 1
                info[5] = t + h0
                st = rhs(t + h0, yt, P, W, ft)
                if st != 0:
                    _halt(st, t, W, info, S, k, npg)
                    return
                d2 = 0.0
                for i in range(nx):
                    d2 += ((ft[i] - f[i]) / sc[i]) ** 2
                d2 = math.sqrt(d2) / math.sqrt(nx) / h0
                if d1 <= 1e-15 and d2 <= 1e-15:
                    h1 = max(1e-6, h0 * 1e-3)
                else:
                    h1 = (0.01 / max(d1, d2)) ** (1 / 3)
                h_abs = min(100 * h0, h1, interval, cap)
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
        fresh = False               # the Jacobian was evaluated at this step's start
        ft_fresh = ft_carry         # df/dt from the secant of the last step
        ft_carry = False
        t_new = t
        h = 0.0
        while True:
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
                        st = ST_MAX_NFEV
                        stopped = True
                        break
                    for i in range(nx):
                        yt[i] = y[i]
                    tj = t
                    if j < nx:
                        yt[j] = y[j] + math.sqrt(_EPS * max(1e-5, y[j] * y[j]))
                        dj = yt[j] - y[j]
                    else:
                        tj = t + math.sqrt(_EPS * max(1e-5, t * t))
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
                _halt(ST_STEP_TOO_SMALL, t, W, info, S, k, npg)
                return
            h = ha
            t_new = t + h
            if t_new - tb > 0:
                t_new = tb
            h = t_new - t
            ha = abs(h)
            # ---- M = I / (h g) - J, factored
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
            # ---- the stages
            for s in range(4):
                if s == 0:
                    for i in range(nx):
                        ft[i] = f[i]
                else:
                    for i in range(nx):
                        acc = y[i]
                        for j in range(s):
                            acc += A[s, j] * U[j, i]
                        yt[i] = acc
                    if info[0] >= max_nfev:
                        st = ST_MAX_NFEV
                        stopped = True
                        break
                    info[0] += 1
                    tc = t + AI[s] * h
                    st = rhs(tc, yt, P, W, ft)
                    if st != 0:
                        info[5] = tc
                        stopped = True
                        break
                hg = h * GI[s]
                for i in range(nx):
                    acc = ft[i] + hg * J[i, nx]
                    for j in range(s):
                        acc += C[s, j] / h * U[j, i]
                    U[s, i] = acc
                lu_solve(M, piv, nx, U[s])
            if stopped:
                break
            for i in range(nx):
                acc = 0.0
                ace = 0.0
                for s in range(4):
                    acc += Mw[s] * U[s, i]
                    ace += E[s] * U[s, i]
                y_new[i] = y[i] + acc
                err[i] = ace
            error_norm = _wnorm(err, y, y_new, atol, rtol)
            if error_norm < 1:
                if error_norm == 0:
                    factor = 10.0
                else:
                    factor = min(10.0, 0.9 * error_norm ** (-1 / 3))
                if rejected:
                    factor = min(1.0, factor)
                ha *= factor
                break
            ha *= max(0.2, 0.9 * error_norm ** (-1 / 3))
            rejected = True
            S[10] += 1.0
            if not fresh and age >= rej_age:
                jac_ok = 0.0
        if not stopped:
            # ---- f at the new point: the next first stage and the interpolant's end slope
            if info[0] >= max_nfev:
                st = ST_MAX_NFEV
                stopped = True
            else:
                info[0] += 1
                st = rhs(t_new, y_new, P, W, fn)
                if st != 0:
                    info[5] = t_new
                    stopped = True
        if not stopped:
            t = t_new
            for i in range(nx):
                y[i] = y_new[i]
                f[i] = fn[i]
            # df/dt for the next step from this one's secant: J dy + (df/dt) dt = df
            hh = t_new - t_old
            for i in range(nx):
                acc = f[i] - f_old[i]
                for j in range(nx):
                    acc -= J[i, j] * (y[j] - y_old[j])
                J[i, nx] = acc / hh
            ft_carry = True
            h_abs = ha
            age += 1.0
            S[9] += 1.0
            if age >= max_age:
                jac_ok = 0.0
            if grid[k] <= t_new:
                hh = t_new - t_old
                tol = 1e-12 * max(1.0, abs(t_new))
                while k < n and grid[k] <= t_new + tol:
                    th = (grid[k] - t_old) / hh
                    th2 = th * th
                    th3 = th2 * th
                    h00 = 2 * th3 - 3 * th2 + 1
                    h10 = (th3 - 2 * th2 + th) * hh
                    h01 = 3 * th2 - 2 * th3
                    h11 = (th3 - th2) * hh
                    for i in range(nx):
                        xk[i] = h00 * y_old[i] + h10 * f_old[i] + h01 * y[i] + h11 * f[i]
                    if not check_state(grid[k], xk, bound, W):
                        stopped = True
                        st = ST_DIVERGED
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
                    _halt(ST_MIN_STEP, t_new, W, info, S, k, npg)
                    return
                n_acc += 1.0
        if stopped and st != ST_DIVERGED:     # the budget, or the controller failed
            _halt(st, t_old, W, info, S, k, npg)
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
            _halt(ST_DIVERGED, t_old, W, info, S, k, npg)
            return
    S[0] = t
    S[1] = h_abs
    S[2] = cap
    S[3] = k
    S[4] = npg
    S[6] = n_acc
    S[7] = jac_ok
    S[8] = age
    S[12] = 1.0 if ft_carry else 0.0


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
    ros34pw2_run(rhs, grid, 1e-3, np.ones(nx), 1e6, P, W, xs, np.zeros(6), S, np.zeros(nx), np.zeros(nx),
                 np.zeros((nx, nx + 1)), 2, np.zeros(3), lim)

