"""What every adaptive method shares, written once: the sizes of the solver's ``info`` and state
arrays, scipy's error norm, step-size factor and initial step, the dense output on a grid
and the halting rules. :func:`mobman.sim.integrators.core.adaptive_run` drives them."""

from __future__ import annotations

import math

import numpy as np

from mobman.numerics.jit import jit
from mobman.numerics.status import MAX_NFEV, MIN_STEP, STEP_TOO_SMALL

__all__ = ["error_norm", "step_factor", "initial_step", "initial_step_end", "interpolate", "halt", "N_INFO", "N_S",
           "EPS"]


#: Length of ``info`` = [nfev, status, a, b, c, t_stop].
N_INFO = 6


#: Length of the solver state S: [t, h_abs, max_step, next grid index, number of progress
#: times, initialised, accepted steps since the last (re)start] and, for a Rosenbrock
#: method, [Jacobian valid, its age, accepted steps, rejected steps, Jacobians, df/dt from
#: the last step's secant].
N_S = 13


EPS = float(np.finfo(float).eps)


@jit
def error_norm(v, y, y_new, atol, rtol):
    """scipy's error norm: rms of v / (atol + max(|y|, |y_new|) rtol)."""
    n = v.size
    acc = 0.0
    for i in range(n):
        s = v[i] / (atol[i] + max(abs(y[i]), abs(y_new[i])) * rtol)
        acc += s * s
    return math.sqrt(acc) / math.sqrt(n)


@jit
def step_factor(err, rejected, expo):
    """scipy's step-size factor for an error norm ``err``: (accepted, factor).

    Accepted (err < 1): min(10, 0.9 err^-e), 10 for err = 0, not above 1 after a rejection in
    the same step; rejected: max(0.2, 0.9 err^-e).
    """
    if err < 1:
        if err == 0:
            factor = 10.0
        else:
            factor = min(10.0, 0.9 * err ** (-expo))
        if rejected:
            factor = min(1.0, factor)
        return True, factor
    return False, max(0.2, 0.9 * err ** (-expo))


@jit
def initial_step(y, f, atol, rtol, sc):
    """The first half of scipy's ``select_initial_step``: (d0, d1, h0) with the scales in sc."""
    nx = y.size
    d0 = 0.0
    d1 = 0.0
    for i in range(nx):
        sc[i] = atol[i] + abs(y[i]) * rtol
        d0 += (y[i] / sc[i]) ** 2
        d1 += (f[i] / sc[i]) ** 2
    d0 = math.sqrt(d0) / math.sqrt(nx)
    d1 = math.sqrt(d1) / math.sqrt(nx)
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    return d0, d1, h0


@jit
def initial_step_end(f, f1, sc, d1, h0, interval, cap, expo):
    """The second half of ``select_initial_step``, from f1 = f(t + h0, y + h0 f)."""
    nx = f.size
    d2 = 0.0
    for i in range(nx):
        d2 += ((f1[i] - f[i]) / sc[i]) ** 2
    d2 = math.sqrt(d2) / math.sqrt(nx) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** expo
    return min(100 * h0, h1, interval, cap)


@jit
def interpolate(rosenbrock, th, hh, Q, y_old, f_old, y, f, xk):
    """The dense output at the step fraction th of a step of length hh: the RK interpolant
    hh sum_c Q[:, c] th^(c+1) + y_old, or the cubic Hermite of (y_old, f_old) and (y, f)."""
    nx = xk.size
    if rosenbrock:
        th2 = th * th
        th3 = th2 * th
        h00 = 2 * th3 - 3 * th2 + 1
        h10 = (th3 - 2 * th2 + th) * hh
        h01 = 3 * th2 - 2 * th3
        h11 = (th3 - th2) * hh
        for i in range(nx):
            xk[i] = h00 * y_old[i] + h10 * f_old[i] + h01 * y[i] + h11 * f[i]
    else:
        p1 = th
        p2 = p1 * th
        p3 = p2 * th
        p4 = p3 * th
        for i in range(nx):
            xk[i] = hh * (Q[i, 0] * p1 + Q[i, 1] * p2 + Q[i, 2] * p3 + Q[i, 3] * p4) + y_old[i]


@jit
def halt(st, t, W, info, S, k, npg):
    """Stop with status st. For the integrator's own stops (MAX_NFEV, STEP_TOO_SMALL,
    MIN_STEP) info[5] = t, the solver's time; otherwise info[2:5] = W[0:3] (divergence: t,
    index, value; controller data) and info[5] is the failing call's time, recorded at the
    call."""
    info[1] = st
    if st == MAX_NFEV or st == STEP_TOO_SMALL or st == MIN_STEP:
        info[5] = t
    else:
        info[2] = W[0]
        info[3] = W[1]
        info[4] = W[2]
    S[3] = k
    S[4] = npg
