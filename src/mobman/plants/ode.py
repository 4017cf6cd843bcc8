"""The ideal plant: the reduced dynamics as an ODE (the law, compiled, called from both paths).

x = [q, eta, z]: q_dot = H(q) eta and Mbar(q) eta_dot + Cbar(q, eta) eta + Gbar(q) = tau_bar,
the controller's internal state z carried along with its derivative.
"""

from __future__ import annotations

import numpy as np

from mobman.numerics import status as st
from mobman.numerics.jit import jit
from mobman.numerics.linalg import matvec, spd_solve

__all__ = ["ode_rhs", "check_state"]


@jit
def check_state(t: float, x: np.ndarray, bound: float, W: np.ndarray) -> bool:
    """False (and W[0:3] = t, index, value of the first bad entry) for a non-finite or
    out-of-bounds state: the divergence test of both paths.

    Parameters
    ----------
    t : float
    x : ndarray
        The closed-loop state [q, eta, z].
    bound : float
        Largest magnitude of an entry.
    W : (>= 3,) ndarray
        Output on failure.

    Returns
    -------
    bool
    """
    for i in range(x.size):
        v = x[i]
        if not np.isfinite(v) or abs(v) > bound:
            W[0] = t
            W[1] = i
            W[2] = v
            return False
    return True


@jit(inline="always")
def ode_rhs(H: np.ndarray, eta: np.ndarray, Mb: np.ndarray, bias: np.ndarray, tau_bar: np.ndarray,
            z_dot: np.ndarray, out: np.ndarray, work: np.ndarray) -> int:
    """x_dot = [H eta, Mbar^-1 (tau_bar - bias), z_dot].

    Parameters
    ----------
    H : (nq, n_eta) ndarray
    eta : (n_eta,) ndarray
    Mb : (n_eta, n_eta) ndarray
        Mbar(q), symmetric positive definite (LDL^T; LU if it is not).
    bias : (n_eta,) ndarray
        Cbar(q, eta) eta + Gbar(q).
    tau_bar : (n_eta,) ndarray
        The reduced input H^T B tau reaching the plant.
    z_dot : (n_z,) ndarray
    out : (nq + n_eta + n_z,) ndarray
        Output.
    work : (>= n_eta * (n_eta + 2),) ndarray

    Returns
    -------
    int
        OK, or SINGULAR.
    """
    nq, ne = H.shape
    matvec(H, eta, out[0:nq])
    r = work[0:ne]
    for i in range(ne):
        r[i] = tau_bar[i] - bias[i]
    if spd_solve(Mb, r, out[nq:nq + ne], work[ne:]) != 0:
        return st.SINGULAR
    for j in range(z_dot.shape[0]):
        out[nq + ne + j] = z_dot[j]
    return st.OK
