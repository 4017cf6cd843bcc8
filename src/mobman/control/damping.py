"""The task-priority law's linear algebra: the pseudo-inverse with variable damping and the
gradient of the task's smallest singular value (the singularity barrier's).

Both are compiled and called from :func:`mobman.control.priority.priority_velocity` on the
Python path and inside the compiled loop alike; :func:`damped_pinv` wraps the first for
Python callers.
"""

from __future__ import annotations


import numpy as np

from mobman.numerics.jit import jit
from mobman.numerics.linalg import jacobi_svd, matrix_view

__all__ = ["damped_pinv", "pinv_work_size", "smallest_singular_value_gradient", "variable_damping_pinv"]


def pinv_work_size(m: int, n: int) -> int:
    """Length of the scratch array of :func:`variable_damping_pinv` for an (m, n) J."""
    return 2 * n * m + m * m + m


@jit
def variable_damping_pinv(J: np.ndarray, epsilon: float, lambda_max: float, inv: np.ndarray,
                          N: np.ndarray, work: np.ndarray) -> float:
    """Pseudo-inverse of J (m <= n, rank m) with variable damping and the null-space projector.

    J = U diag(s) V^T; inv = V diag(s / (s^2 + lambda^2)) U^T with lambda^2 = 0 while
    sigma_min >= epsilon and lambda_max^2 (1 - (sigma_min / epsilon)^2)^2 below;
    N = I - V V^T. The SVD is a one-sided Jacobi SVD (exact to rounding for these small
    matrices), LAPACK's where J is numerically rank-deficient (its singular directions are
    ill-determined there).

    Parameters
    ----------
    J : (m, n) ndarray
    epsilon, lambda_max : float
    inv : (n, m) ndarray
        Output.
    N : (n, n) ndarray
        Output.
    work : (>= pinv_work_size(m, n),) ndarray
        Scratch space.

    Returns
    -------
    float
        sigma_min.
    """
    m, n = J.shape
    G = matrix_view(work, n, m)
    U = matrix_view(work[n * m:], m, m)
    sv = work[n * m + m * m:n * m + m * m + m]
    V = matrix_view(work[n * m + m * m + m:], n, m)
    for a in range(m):
        for j in range(n):
            G[j, a] = J[a, j]
    jacobi_svd(G, U, sv)
    smin = sv.min() if m else 0.0
    if smin > 1e-10 * sv.max():
        for k in range(m):
            for i in range(n):
                V[i, k] = G[i, k] / sv[k]
    else:
        Ul, sl, Vt = np.linalg.svd(np.ascontiguousarray(J))
        for k in range(m):
            sv[k] = sl[k]
            for a in range(m):
                U[a, k] = Ul[a, k]
            for i in range(n):
                V[i, k] = Vt[k, i]
        smin = sl[m - 1]
    lam2 = 0.0
    if smin < epsilon:
        lam2 = lambda_max ** 2 * (1.0 - (smin / epsilon) ** 2) ** 2
    for i in range(n):
        for a in range(m):
            acc = 0.0
            for k in range(m):
                acc += V[i, k] * (sv[k] / (sv[k] ** 2 + lam2)) * U[a, k]
            inv[i, a] = acc
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(m):
                acc += V[i, k] * V[j, k]
            N[i, j] = (1.0 if i == j else 0.0) - acc
    return smin


@jit
def smallest_singular_value_gradient(Jd: np.ndarray, U: np.ndarray, sv: np.ndarray, V: np.ndarray,
                                     grad: np.ndarray) -> float:
    """The end-effector task's smallest singular value and its gradient in eta-space.

    Along q_dot = H e_j, d sigma_min = u^T (dJ/ds_j) v with (u, v) its singular vectors
    (a smooth function of q where sigma_min is simple and positive).

    Parameters
    ----------
    Jd : (n_eta * m, n_eta) ndarray
        Rows j m .. j m + m - 1: d J1 / ds along q_dot = H(q) e_j (the task Jacobian's
        derivative along the j-th reduced velocity), stacked.
    U : (m, m) ndarray
    sv : (m,) ndarray
    V : (n_eta, m) ndarray
        J1 = U diag(sv) V^T (columns unsorted).
    grad : (n_eta,) ndarray
        Output.

    Returns
    -------
    float
        sigma_min.
    """
    n = grad.shape[0]
    m = sv.shape[0]
    k = 0
    for i in range(1, m):
        if sv[i] < sv[k]:
            k = i
    for j in range(n):
        acc = 0.0
        for a in range(m):
            ua = U[a, k]
            for i in range(n):
                acc += ua * Jd[j * m + a, i] * V[i, k]
        grad[j] = acc
    return sv[k]


def damped_pinv(J: np.ndarray, epsilon: float, lambda_max: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Pseudo-inverse with variable damping, the null-space projector and sigma_min.

    Parameters
    ----------
    J : (m, n) ndarray, m <= n
    epsilon : float
        Singular-value threshold below which damping starts.
    lambda_max : float
        Damping at sigma_min = 0.

    Returns
    -------
    Jinv : (n, m) ndarray
    N : (n, n) ndarray
        I - V_m V_m^T, the projector onto the null space of J (rank m assumed).
    sigma_min : float

    See Also
    --------
    variable_damping_pinv : the law itself.
    """
    J = np.ascontiguousarray(J, dtype=float)
    m, n = J.shape
    inv, N = np.zeros((n, m)), np.zeros((n, n))
    smin = variable_damping_pinv(J, float(epsilon), float(lambda_max), inv, N, np.zeros(pinv_work_size(m, n)))
    return inv, N, float(smin)
