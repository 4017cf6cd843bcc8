"""Spec-independent compiled kernels: linear algebra, integrators, result assembly.

The integrators take the closed loop's right-hand side as a first-class function
``rhs(t, x, P, W, out) -> status`` (a numba cfunc of signature :data:`RHS_SIG`; a status
code of the table below, with W[0:3] = t, index, value for a divergence), so they are
compiled once for every loop and cached by numba. Semantics follow
:mod:`mobman.sim.simulate` step by step: its RK4, and its hand-stepped scipy RK45
(scipy's error norm, step-size controller, initial step selection and dense output; grid
sampling, state checks, restarts and the budget as simulate).

Status codes (``info[1]`` of the integrators; 0-8 also returned by the generated
right-hand side and controller):

=====================  ====  ==================================================================
name                   code  meaning
=====================  ====  ==================================================================
``ST_OK``              0     running, paused or done
``ST_DIVERGED``        1     a state entry non-finite or beyond the bound (info[2:5] = t, index,
                             value), also while (re)initialising
``ST_ZETA_SINGULAR``   2     computed torque: zeta map singular (info[2] = theta_b)
``ST_SINGULAR``        3     a singular matrix in the controller or plant
``ST_STEP_TOO_SMALL``  4     RK45: step below 10 spacings of t (scipy's own limit)
``ST_REF_MISSING``     5     a task row without a reference
``ST_EXACT_SINGULAR``  7     the 'exact' inverse of a singular task Jacobian
``ST_REF_EE_MISSING``  8     ee rows without ee references
``ST_MAX_NFEV``        9     the budget of right-hand-side evaluations (max_nfev) is used up
``ST_MIN_STEP``        10    RK45: an accepted step below the smallest step (info[2] = step,
                             info[3] = smallest step)
=====================  ====  ==================================================================

(6, "diverged while initialising", is retired: that is ``ST_DIVERGED`` now.) For every
status but ``ST_DIVERGED``, info[5] is the time: of the failing right-hand-side call for
2-8, of the state reached for 4, 9 and 10.
"""

import math

import numpy as np
from numba import types

from mobman import status as _st
from mobman.jit import jit

__all__ = ["RHS_SIG", "lu_factor", "lu_solve", "jacobi_svd", "check_state", "rk4_run", "rk45_run", "assemble",
           "bench_rhs", "ST_OK", "ST_DIVERGED", "ST_ZETA_SINGULAR", "ST_SINGULAR", "ST_STEP_TOO_SMALL",
           "ST_REF_MISSING", "ST_EXACT_SINGULAR", "ST_REF_EE_MISSING", "ST_MAX_NFEV", "ST_MIN_STEP", "N_INFO",
           "N_S", "N_LIM"]

# the named codes of mobman.status (plain ints: numba freezes them as constants)
ST_OK = _st.OK
ST_DIVERGED = _st.DIVERGED
ST_ZETA_SINGULAR = _st.ZETA_SINGULAR
ST_SINGULAR = _st.SINGULAR
ST_STEP_TOO_SMALL = _st.STEP_TOO_SMALL
ST_REF_MISSING = _st.REF_MISSING
ST_EXACT_SINGULAR = _st.EXACT_SINGULAR
ST_REF_EE_MISSING = _st.REF_EE_MISSING
ST_MAX_NFEV = _st.MAX_NFEV
ST_MIN_STEP = _st.MIN_STEP

#: Length of ``info`` = [nfev, status, a, b, c, t_stop].
N_INFO = 6
#: Length of rk45_run's solver state S.
N_S = 7
#: Length of rk45_run's limits [max_nfev, min_step (relative), nfev at which to pause].
N_LIM = 3

_arr = types.float64[::1]
RHS_SIG = types.int64(types.float64, _arr, _arr, _arr, _arr)

# The Dormand-Prince 5(4) pair (J. R. Dormand, P. J. Prince, "A family of embedded Runge-Kutta
# formulae", J. Comput. Appl. Math. 6, 1980) with Shampine's free 4th-order interpolant
# (L. F. Shampine, "Some practical Runge-Kutta formulas", Math. Comp. 46, 1986), written as
# scipy's RK45 uses them (E = b_hat - b with the FSAL stage appended, P the interpolant's
# coefficients by power of the step fraction), so that the kernel steps as scipy does;
# tests/test_fast.py checks them bit for bit against scipy's.
RK_C = np.array([0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1], dtype=np.float64)
RK_A = np.array([
    [0, 0, 0, 0, 0],
    [1 / 5, 0, 0, 0, 0],
    [3 / 40, 9 / 40, 0, 0, 0],
    [44 / 45, -56 / 15, 32 / 9, 0, 0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656]], dtype=np.float64)
RK_B = np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84], dtype=np.float64)
RK_E = np.array([-71 / 57600, 0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40], dtype=np.float64)
RK_P = np.array([
    [1, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
    [0, 0, 0, 0],
    [0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
    [0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
    [0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
    [0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
    [0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423]], dtype=np.float64)

# ---------------------------------------------------------------- linear algebra (one implementation, mobman.linalg)
from mobman.linalg import jacobi_svd, lu_factor, lu_solve  # noqa: E402,F401


# ---------------------------------------------------------------- state check (one implementation, plants.ode)
from mobman.plants.ode import check_state  # noqa: E402,F401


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
    info[1] = ST_MAX_NFEV
    info[5] = t
    return n_ok


# ---------------------------------------------------------------- RK4 (simulate._rk4)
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
                return _stop(1, t, W, info, k + 1)
        for i in range(nx):
            xs[k + 1, i] = x[i]
    return k1 + 1


# ---------------------------------------------------------------- RK45 (scipy's RK45, stepped as simulate._scipy)
@jit
def _rms(v, n):
    acc = 0.0
    for i in range(n):
        acc += v[i] * v[i]
    return math.sqrt(acc) / math.sqrt(n)


@jit
def _rk45_init(rhs, t0, y, tb, rtol, atol, max_step, P, W, f, tmp, f1, info, max_nfev):
    """RK45.__init__: f = rhs(t0, y) and select_initial_step; returns (status, h_abs)
    (info[5] = time of a failing call; ST_MAX_NFEV before a call beyond max_nfev)."""
    nx = y.size
    if info[0] >= max_nfev:
        return ST_MAX_NFEV, 0.0
    info[0] += 1
    info[5] = t0
    st = rhs(t0, y, P, W, f)
    if st != 0:
        return st, 0.0
    interval = abs(tb - t0)
    if interval == 0.0:
        return 0, 0.0
    d0 = 0.0
    d1 = 0.0
    for i in range(nx):
        sc = atol[i] + abs(y[i]) * rtol
        d0 += (y[i] / sc) ** 2
        d1 += (f[i] / sc) ** 2
    d0 = math.sqrt(d0) / math.sqrt(nx)
    d1 = math.sqrt(d1) / math.sqrt(nx)
    if d0 < 1e-5 or d1 < 1e-5:
        h0 = 1e-6
    else:
        h0 = 0.01 * d0 / d1
    h0 = min(h0, interval)
    for i in range(nx):
        tmp[i] = y[i] + h0 * 1.0 * f[i]
    if info[0] >= max_nfev:
        return ST_MAX_NFEV, 0.0
    info[0] += 1
    info[5] = t0 + h0 * 1.0
    st = rhs(t0 + h0 * 1.0, tmp, P, W, f1)
    if st != 0:
        return st, 0.0
    d2 = 0.0
    for i in range(nx):
        sc = atol[i] + abs(y[i]) * rtol
        d2 += ((f1[i] - f[i]) / sc) ** 2
    d2 = math.sqrt(d2) / math.sqrt(nx) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1 / 5)
    return 0, min(100 * h0, h1, interval, max_step)


@jit
def _halt(st, t, W, info, S, k, npg):
    """Stop rk45_run with status st. For the integrator's own stops (ST_MAX_NFEV,
    ST_STEP_TOO_SMALL, ST_MIN_STEP) info[5] = t, the solver's time; otherwise info[2:5] =
    W[0:3] (divergence: t, index, value; controller data) and info[5] is the failing
    call's time, recorded at the call."""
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
def rk45_run(rhs, grid, rtol, atol, bound, P, W, xs, info, S, y, f, k_stop, prog, lim):
    """scipy's RK45 from grid[0] to grid[-1], stepped and sampled as simulate._scipy.

    After each accepted step the grid points up to t_new (+ 1e-12 relative) are taken
    from the dense output and checked; a divergence (in a stage or at a grid point)
    restarts the solver from the last accepted state with max_step = max(span/4, dt/4)
    while the span to the divergence exceeds dt, else stops.

    Budget (``lim`` = [max_nfev, min_step, nfev_pause]): no right-hand-side call is made
    once info[0] reaches max_nfev (ST_MAX_NFEV at the solver's time); an accepted step
    shorter than min_step * max(1, |t_new|), other than the first after a (re)start and
    one ending at grid[-1], stops with ST_MIN_STEP after its grid points are stored.

    Resumable: the solver state is S = [t, h_abs, max_step, next grid index, number of
    progress times, initialised, accepted steps since the last (re)start], y and f; it
    returns (status ST_OK) when the next grid index reaches k_stop or, between steps,
    when info[0] >= nfev_pause, and a call with the same arrays continues bit for bit.
    info = [nfev, status, t, index, value, t_stop] (see the status table). prog
    receives t_new of every step that produced grid points.
    """
    n = grid.size
    nx = y.size
    dt = grid[1] - grid[0] if n > 1 else 1.0
    tb = grid[n - 1]
    max_nfev = lim[0]
    min_step_rel = lim[1]
    pause = lim[2]
    A = RK_A
    B = RK_B
    C = RK_C
    E = RK_E
    PP = RK_P
    K = np.empty((7, nx))
    y_new = np.empty(nx)
    y_old = np.empty(nx)
    yt = np.empty(nx)
    err = np.empty(nx)
    xk = np.empty(nx)
    Q = np.empty((nx, 4))
    t = S[0]
    h_abs = S[1]
    cap = S[2]
    k = int(S[3])
    npg = int(S[4])
    n_acc = S[6]
    if S[5] == 0.0:
        st, h_abs = _rk45_init(rhs, t, y, tb, rtol, atol, cap, P, W, f, yt, K[1], info, max_nfev)
        if st != 0:
            _halt(st, t, W, info, S, k, npg)
            return
        S[5] = 1.0
        n_acc = 0.0
    while k < n and k < k_stop:
        if info[0] >= pause:
            break
        t_old = t
        for i in range(nx):
            y_old[i] = y[i]
        stopped = False
        st = 1
        # ---- RungeKutta._step_impl
        min_step = 10 * abs(np.nextafter(t, np.inf) - t)
        if h_abs > cap:
            ha = cap
        elif h_abs < min_step:
            ha = min_step
        else:
            ha = h_abs
        accepted = False
        rejected = False
        t_new = t
        h = 0.0
        while not accepted:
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
            for i in range(nx):
                K[0, i] = f[i]
            for s in range(1, 6):
                for i in range(nx):
                    acc = 0.0
                    for j in range(s):
                        acc += K[j, i] * A[s, j]
                    yt[i] = y[i] + acc * h
                if info[0] >= max_nfev:
                    st = ST_MAX_NFEV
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
                for j in range(6):
                    acc += K[j, i] * B[j]
                y_new[i] = y[i] + h * acc
            if info[0] >= max_nfev:
                st = ST_MAX_NFEV
                stopped = True
                break
            info[0] += 1
            st = rhs(t + h, y_new, P, W, K[6])
            if st != 0:
                info[5] = t + h
                stopped = True
                break
            for i in range(nx):
                acc = 0.0
                for j in range(7):
                    acc += K[j, i] * E[j]
                err[i] = acc * h / (atol[i] + max(abs(y[i]), abs(y_new[i])) * rtol)
            error_norm = _rms(err, nx)
            if error_norm < 1:
                if error_norm == 0:
                    factor = 10.0
                else:
                    factor = min(10.0, 0.9 * error_norm ** (-1 / 5))
                if rejected:
                    factor = min(1.0, factor)
                ha *= factor
                accepted = True
            else:
                ha *= max(0.2, 0.9 * error_norm ** (-1 / 5))
                rejected = True
        if not stopped:
            t = t_new
            for i in range(nx):
                y[i] = y_new[i]
                f[i] = K[6, i]
            h_abs = ha
            if grid[k] <= t_new:
                hh = t_new - t_old
                for i in range(nx):
                    for c in range(4):
                        acc = 0.0
                        for j in range(7):
                            acc += K[j, i] * PP[j, c]
                        Q[i, c] = acc
                tol = 1e-12 * max(1.0, abs(t_new))
                while k < n and grid[k] <= t_new + tol:
                    xx = (grid[k] - t_old) / hh
                    p1 = xx
                    p2 = p1 * xx
                    p3 = p2 * xx
                    p4 = p3 * xx
                    for i in range(nx):
                        xk[i] = hh * (Q[i, 0] * p1 + Q[i, 1] * p2 + Q[i, 2] * p3 + Q[i, 3] * p4) + y_old[i]
                    if not check_state(grid[k], xk, bound, W):
                        stopped = True
                        st = 1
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
        if stopped and st != 1:     # the budget, or the controller failed
            _halt(st, t_old, W, info, S, k, npg)
            return
        if stopped:
            exc_t = W[0]
            span = exc_t - t_old
            if span > dt and math.isfinite(span):
                cap = min(cap, max(span / 4, dt / 4))
                t = t_old
                for i in range(nx):
                    y[i] = y_old[i]
                st, h_abs = _rk45_init(rhs, t, y, tb, rtol, atol, cap, P, W, f, yt, K[1], info, max_nfev)
                if st != 0:
                    _halt(st, t, W, info, S, k, npg)
                    return
                n_acc = 0.0
                continue
            _halt(ST_DIVERGED, t_old, W, info, S, k, npg)
            return
    S[0] = t
    S[1] = h_abs
    S[2] = cap
    S[3] = k
    S[4] = npg
    S[6] = n_acc


# ---------------------------------------------------------------- result assembly
@jit
def assemble(output, t, xs, n, P, W, o, eta_c, eta_c_dot, tau_bar, tau, ee, ee_d, bv, bv_d, zeta, zeta_d, ok):
    """What simulate._assemble computes, for the first n rows.

    ``output(t, x, P, W, o)`` evaluates the loop's glue at a sample into
    o = [eta_c, eta_c_dot, tau_bar, tau, zeta, ee, base_vel, ref base_vel, ref ee, ref zeta]
    and returns the controller's status; where it is non-zero (the Python path's
    controller raised) the controller's columns are zero (zeta NaN) and the plant's and
    the reference's are still filled.
    """
    ne = eta_c.shape[1]
    nzeta = zeta.shape[1]
    o_ee = 4 * ne + nzeta
    for k in range(n):
        st = output(t[k], xs[k], P, W, o)
        ok[k] = 1.0 if st == 0 else 0.0
        for i in range(ne):
            eta_c[k, i] = o[i] if st == 0 else 0.0
            eta_c_dot[k, i] = o[ne + i] if st == 0 else 0.0
            tau_bar[k, i] = o[2 * ne + i] if st == 0 else 0.0
            tau[k, i] = o[3 * ne + i] if st == 0 else 0.0
        if st == 0:
            for i in range(nzeta):
                zeta[k, i] = o[4 * ne + i]
                zeta_d[k, i] = o[o_ee + 10 + i]
        for i in range(3):
            ee[k, i] = o[o_ee + i]
            ee_d[k, i] = o[o_ee + 7 + i]
        for i in range(2):
            bv[k, i] = o[o_ee + 3 + i]
            bv_d[k, i] = o[o_ee + 5 + i]


# ---------------------------------------------------------------- benchmark
@jit
def bench_rhs(rhs, n, t, x, P, W, out):
    """n RHS calls inside compiled code (t varied so that no call can be hoisted)."""
    acc = 0.0
    for i in range(n):
        rhs(t + i * 1e-9, x, P, W, out)
        acc += out[0]
    return acc
