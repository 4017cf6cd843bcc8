"""Spec-independent compiled kernels of the fast path: the right-hand side's signature, the
status codes, the result assembly and the benchmark loop.

The integrators (:mod:`mobman.sim.integrators`: RK4, RK45 and ROS34PW2, re-exported here
for the compiled path) take the closed loop's right-hand side as a first-class function
``rhs(t, x, P, W, out) -> status`` (a numba cfunc of signature :data:`RHS_SIG`; a status
code of the table below, with W[0:3] = t, index, value for a divergence), so they are
compiled once for every loop and cached by numba.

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


from numba import types

from mobman.numerics import status as _st
from mobman.numerics.jit import jit

__all__ = ["RHS_SIG", "lu_factor", "lu_solve", "jacobi_svd", "check_state", "rk4_run", "rk45_run", "assemble",
           "bench_rhs", "ST_OK", "ST_DIVERGED", "ST_ZETA_SINGULAR", "ST_SINGULAR", "ST_STEP_TOO_SMALL",
           "ST_REF_MISSING", "ST_EXACT_SINGULAR", "ST_REF_EE_MISSING", "ST_MAX_NFEV", "ST_MIN_STEP", "N_INFO",
           "N_S", "N_LIM"]

# the named codes of mobman.numerics.status (plain ints: numba freezes them as constants)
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

_arr = types.float64[::1]
RHS_SIG = types.int64(types.float64, _arr, _arr, _arr, _arr)

# ---------------------------------------------------------------- linear algebra (one implementation, mobman.numerics.linalg)
from mobman.numerics.linalg import jacobi_svd, lu_factor, lu_solve  # noqa: E402,F401


# ---------------------------------------------------------------- state check (one implementation, plants.ode)
from mobman.plants.ode import check_state  # noqa: E402,F401


# ---------------------------------------------------------------- integrators (mobman.sim.integrators)
from mobman.sim.integrators.core import N_INFO, N_S  # noqa: E402,F401
from mobman.sim.integrators.runge_kutta import N_LIM, rk4_run, rk45_run  # noqa: E402,F401
from mobman.sim.integrators.tableaus import RK_A, RK_B, RK_C, RK_E, RK_P  # noqa: E402,F401


# ---------------------------------------------------------------- result assembly
@jit
def assemble(output, t, xs, n, P, W, o, eta_c, eta_c_dot, tau_bar, tau, ee, ee_d, bv, bv_d, zeta, zeta_d, ok):
    """What python_path._assemble computes, for the first n rows.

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
