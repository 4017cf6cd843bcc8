"""Kinematic backstepping velocity controller (thesis Eq. 3.20) with DLS inverse (Eq. 3.22).

eta_c = Delta^+(q) nu, where the task stacks any selection of rows: the base velocity
(x_dot, y_dot) = H[0:2] eta and end-effector coordinates p_EE = (x, y, z) with
Jacobian (d p_EE/dq) H. Following the consistent reading of ERRATA C3, base rows command
the desired base velocity (feedforward), end-effector rows command
p_dot_d + K (p_d - p). The exact derivative eta_c_dot = d(Delta^+)/dt nu + Delta^+ nu_dot
uses the closed-form derivative of the chosen inverse (not the square-matrix identity of
the thesis's MATLAB code, ERRATA C5).
"""

from __future__ import annotations

import numpy as np

from mobman.numerics import status as st
from mobman.numerics.jit import jit
from mobman.numerics.linalg import ldl_factor, ldl_solve, matrix_view, rmatvec, solve
from mobman.control import defaults
from mobman.model import Model
from mobman.reference import RefSample

__all__ = ["BacksteppingKinematic", "TASK_ROWS", "INVERSES", "inverse_and_derivative", "task_velocity",
           "dls_command", "exact_command", "pinv_command"]

TASK_ROWS = ("x_dot", "y_dot", "x", "y", "z")
INVERSES = ("exact", "pinv", "dls")
#: Code of each inverse in compiled code (``inverse_code`` of the kinematic level).
INVERSE_CODES = {"exact": 0, "pinv": 1, "dls": 2}


# ---------------------------------------------------------------- the law (compiled, called from both paths)
@jit(inline="always")
def task_velocity(R: np.ndarray, J: np.ndarray, pe: np.ndarray, eta: np.ndarray, gain: np.ndarray,
                  base_rows: bool, ee_idx: np.ndarray, nu: np.ndarray, nu_dot: np.ndarray) -> int:
    """The task velocity nu and its derivative (the backstepping rows, ERRATA C3).

    Base rows command the desired base velocity (feed-forward); end-effector rows command
    p_dot_d + K (p_d - p), whose derivative is p_ddot_d + K (p_dot_d - p_dot) with
    p_dot = J_ee eta.

    Parameters
    ----------
    R : ndarray
        The reference sample packed as :meth:`mobman.reference.RefSample.packed`.
    J : (m, n_eta) ndarray
        The task Jacobian, base rows first.
    pe : (n_ee,) ndarray
        The end-effector coordinates of the end-effector rows.
    eta : (n_eta,) ndarray
    gain : (n_ee,) ndarray
        K per end-effector row.
    base_rows : bool
        Whether the first two rows are the base velocity rows.
    ee_idx : (n_ee,) int ndarray
        Coordinates (0 x, 1 y, 2 z) of the end-effector rows.
    nu, nu_dot : (m,) ndarray
        Output.

    Returns
    -------
    int
        OK, or REF_MISSING if a row has no reference.
    """
    row = 0
    if base_rows:
        for i in range(2):
            nu[i] = R[i]
            nu_dot[i] = R[2 + i]
        row = 2
    for a in range(ee_idx.shape[0]):
        r = ee_idx[a]
        j = row + a
        p_dot = 0.0
        for k in range(eta.shape[0]):
            p_dot += J[j, k] * eta[k]
        nu[j] = R[7 + r] + gain[a] * (R[4 + r] - pe[a])
        nu_dot[j] = R[10 + r] + gain[a] * (R[7 + r] - p_dot)
    for j in range(nu.shape[0]):
        if not np.isfinite(nu[j]):
            return st.REF_MISSING
    return st.OK


@jit(inline="always")
def _dls_tall(J: np.ndarray, J_dot: np.ndarray, nu: np.ndarray, nu_dot: np.ndarray, damping: float,
              eta_c: np.ndarray, eta_c_dot: np.ndarray, work: np.ndarray) -> int:
    """:func:`dls_command` for more task rows than columns (m > n) and k > 0, in n x n systems.

    A = J^T (J J^T + k^2 I)^-1 = (J^T J + k^2 I)^-1 J^T (push-through identity, k > 0), so
    with G = J^T J + k^2 I: G eta_c = J^T nu, and differentiating G eta_c = J^T nu,
    G eta_c_dot = J_dot^T (nu - J eta_c) + J^T (nu_dot - J_dot eta_c). G is positive
    definite for k > 0 (LDL^T; LU if rounding says otherwise). Same law, smaller systems
    (case 1: 4 x 4 instead of 5 x 5).

    Parameters
    ----------
    J, J_dot : (m, n) ndarray
    nu, nu_dot : (m,) ndarray
    damping : float
        k > 0.
    eta_c, eta_c_dot : (n,) ndarray
        Output.
    work : (>= 2 n * n + 3 n + 2 m,) ndarray
        Scratch space (within :func:`dls_command`'s m * m + 5 m + n for m > n).

    Returns
    -------
    int
        OK, or SINGULAR.
    """
    m, n = J.shape
    G = matrix_view(work, n, n)
    c = work[n * n:n * n + n]
    r = work[n * n + n:n * n + n + m]
    r2 = work[n * n + n + m:n * n + n + 2 * m]
    scratch = work[n * n + n + 2 * m:]
    d2 = damping * damping
    for a in range(n):           # the lower triangle, mirrored (the LU fallback reads all of G)
        for b in range(a + 1):
            acc = d2 if a == b else 0.0
            for k in range(m):
                acc += J[k, a] * J[k, b]
            G[a, b] = acc
            G[b, a] = acc
    L = matrix_view(scratch, n, n)
    dd = scratch[n * n:n * n + n]
    spd = ldl_factor(G, L, dd)
    rmatvec(J, nu, c)
    if spd:
        ldl_solve(L, dd, c, eta_c)
    elif solve(G, c, eta_c, scratch, 0.0) != 0:
        return st.SINGULAR
    for a in range(m):
        acc = nu[a]
        acc2 = nu_dot[a]
        for k in range(n):
            acc -= J[a, k] * eta_c[k]
            acc2 -= J_dot[a, k] * eta_c[k]
        r[a] = acc
        r2[a] = acc2
    for k in range(n):
        acc = 0.0
        for a in range(m):
            acc += J_dot[a, k] * r[a] + J[a, k] * r2[a]
        c[k] = acc
    if spd:
        ldl_solve(L, dd, c, eta_c_dot)
    elif solve(G, c, eta_c_dot, scratch, 0.0) != 0:
        return st.SINGULAR
    return st.OK


@jit(inline="always")
def dls_command(J: np.ndarray, J_dot: np.ndarray, nu: np.ndarray, nu_dot: np.ndarray, damping: float,
                eta_c: np.ndarray, eta_c_dot: np.ndarray, work: np.ndarray) -> int:
    """eta_c = A nu and eta_c_dot = A_dot nu + A nu_dot, A = J^T (J J^T + k^2 I)^-1 (Eq. 3.22).

    With S = J J^T + k^2 I and w = S^-1 nu: A_dot nu = J_dot^T w - J^T S^-1 S_dot w,
    S_dot = J_dot J^T + J J_dot^T, so that
    eta_c_dot = J_dot^T w + J^T S^-1 (nu_dot - J_dot J^T w - J J_dot^T w).

    Parameters
    ----------
    J, J_dot : (m, n) ndarray
    nu, nu_dot : (m,) ndarray
    damping : float
        k.
    eta_c, eta_c_dot : (n,) ndarray
        Output.
    work : (>= m * m + 5 m + n, and >= 2 n * n + 3 n + 2 m when m > n,) ndarray
        Scratch space (:func:`work_size` covers both).

    Returns
    -------
    int
        OK, or SINGULAR (k = 0 and J rank-deficient).

    Notes
    -----
    With more rows than columns (m > n) and k > 0, the same A is applied through the n x n
    system of :func:`_dls_tall` (A = (J^T J + k^2 I)^-1 J^T): the smaller factorisation.
    """
    m, n = J.shape
    if m > n and damping > 0.0:
        return _dls_tall(J, J_dot, nu, nu_dot, damping, eta_c, eta_c_dot, work)
    S = matrix_view(work, m, m)
    w = work[m * m:m * m + m]
    w2 = work[m * m + m:m * m + 2 * m]
    r = work[m * m + 2 * m:m * m + 3 * m]
    u = work[m * m + 3 * m:m * m + 3 * m + n]
    scratch = work[m * m + 3 * m + n:]
    d2 = damping * damping
    for a in range(m):           # the lower triangle, mirrored: the same bits (a product commutes), 40 % fewer
        for b in range(a + 1):
            acc = d2 if a == b else 0.0
            for k in range(n):
                acc += J[a, k] * J[b, k]
            S[a, b] = acc
            S[b, a] = acc
    # S is factored once for both solves (LU where it is not positive definite: k = 0, J singular)
    L = matrix_view(scratch, m, m)
    dd = scratch[m * m:m * m + m]
    spd = ldl_factor(S, L, dd)
    if spd:
        ldl_solve(L, dd, nu, w)
    elif solve(S, nu, w, scratch, 0.0) != 0:
        return st.SINGULAR
    rmatvec(J, w, eta_c)
    rmatvec(J_dot, w, u)
    for a in range(m):
        acc = nu_dot[a]
        for k in range(n):
            acc -= J_dot[a, k] * eta_c[k] + J[a, k] * u[k]
        r[a] = acc
    if spd:
        ldl_solve(L, dd, r, w2)
    elif solve(S, r, w2, scratch, 0.0) != 0:
        return st.SINGULAR
    rmatvec(J, w2, eta_c_dot)
    for k in range(n):
        eta_c_dot[k] += u[k]
    return st.OK


@jit
def exact_command(J: np.ndarray, J_dot: np.ndarray, nu: np.ndarray, nu_dot: np.ndarray,
                  eta_c: np.ndarray, eta_c_dot: np.ndarray, work: np.ndarray) -> int:
    """eta_c = J^-1 nu and eta_c_dot = J^-1 (nu_dot - J_dot eta_c) for a square J.

    Parameters
    ----------
    J, J_dot : (n, n) ndarray
    nu, nu_dot, eta_c, eta_c_dot : (n,) ndarray
    work : (>= n * n + 2 n,) ndarray

    Returns
    -------
    int
        OK, or EXACT_SINGULAR (a pivot below n eps max |J|).
    """
    n = J.shape[0]
    r = work[:n]
    scratch = work[n:]
    tol = n * 2.220446049250313e-16
    if solve(J, nu, eta_c, scratch, tol) != 0:
        return st.EXACT_SINGULAR
    for a in range(n):
        acc = nu_dot[a]
        for k in range(n):
            acc -= J_dot[a, k] * eta_c[k]
        r[a] = acc
    solve(J, r, eta_c_dot, scratch, tol)
    return st.OK


@jit
def pinv_command(J: np.ndarray, J_dot: np.ndarray, nu: np.ndarray, nu_dot: np.ndarray,
                 eta_c: np.ndarray, eta_c_dot: np.ndarray) -> int:
    """eta_c = J^+ nu and eta_c_dot = d(J^+)/dt nu + J^+ nu_dot (Moore-Penrose, rcond 1e-10).

    d(J^+)/dt = -P J_dot P + P P^T J_dot^T (I - J P) + (I - P J) J_dot^T P^T P (Golub and
    Pereyra), valid where the rank is locally constant.

    Returns
    -------
    int
        OK.
    """
    m, n = J.shape
    P = np.linalg.pinv(J, rcond=1e-10)
    Pd = (-P @ J_dot @ P + P @ P.T @ J_dot.T @ (np.eye(m) - J @ P)
          + (np.eye(n) - P @ J) @ J_dot.T @ P.T @ P)
    eta_c[:] = P @ nu
    eta_c_dot[:] = Pd @ nu + P @ nu_dot
    return st.OK


@jit
def inverse_command(code: int, J: np.ndarray, J_dot: np.ndarray, nu: np.ndarray, nu_dot: np.ndarray,
                    damping: float, eta_c: np.ndarray, eta_c_dot: np.ndarray, work: np.ndarray) -> int:
    """The inverse of :data:`INVERSE_CODES` ``code`` applied to (nu, nu_dot); a status."""
    if code == 0:
        return exact_command(J, J_dot, nu, nu_dot, eta_c, eta_c_dot, work)
    if code == 1:
        return pinv_command(J, J_dot, nu, nu_dot, eta_c, eta_c_dot)
    return dls_command(J, J_dot, nu, nu_dot, damping, eta_c, eta_c_dot, work)


def work_size(m: int, n: int) -> int:
    """Length of the scratch array the inverses need for an (m, n) task Jacobian."""
    return m * m + 5 * m + 2 * n + max(m, n) ** 2 + 2 * max(m, n)


def inverse_and_derivative(J: np.ndarray, J_dot: np.ndarray, method: str, damping: float = 0.0
                           ) -> tuple[np.ndarray, np.ndarray]:
    """A generalized inverse of J and its exact time derivative, as matrices.

    The columns are the law (:func:`dls_command`, :func:`exact_command`,
    :func:`pinv_command`) applied to the unit vectors: column k of Jinv is the command for
    nu = e_k, nu_dot = 0, and column k of Jinv_dot the derivative part of it.

    Parameters
    ----------
    J, J_dot : (m, n) ndarray
        Matrix and its time derivative.
    method : {"exact", "pinv", "dls"}
        Exact inverse (square J), Moore-Penrose pseudo-inverse (derivative valid where
        the rank is locally constant), or damped least squares J^T (J J^T + k^2 I)^-1.
    damping : float
        k of the DLS inverse.

    Returns
    -------
    Jinv, Jinv_dot : (n, m) ndarray
    """
    J = np.ascontiguousarray(J, dtype=float)
    J_dot = np.ascontiguousarray(J_dot, dtype=float)
    m, n = J.shape
    if method not in INVERSES:
        raise ValueError(f"inverse: expected one of {', '.join(INVERSES)}, got {method!r}")
    if method == "exact" and m != n:
        raise ValueError(f"inverse: 'exact' needs a square task Jacobian, got {m}x{n}")
    inv, inv_dot = np.zeros((n, m)), np.zeros((n, m))
    work = np.zeros(work_size(m, n))
    zero = np.zeros(m)
    for k in range(m):
        e = np.zeros(m)
        e[k] = 1.0
        ec, ecd = np.zeros(n), np.zeros(n)
        code = inverse_command(INVERSE_CODES[method], J, J_dot, e, zero, float(damping), ec, ecd, work)
        if code != st.OK:
            raise st.error_of(code, J=J)
        inv[:, k], inv_dot[:, k] = ec, ecd
    return inv, inv_dot


class BacksteppingKinematic:
    """Velocity-level controller eta_c = Delta^+ (xi_d + K e).

    Parameters
    ----------
    model : Model
        The controller's model (geometry only is used).
    rows : sequence of str
        Task rows, a selection of ``TASK_ROWS`` in that order.
    inverse : {"exact", "pinv", "dls"}
    damping : float
        DLS damping k (Eq. 3.22).
    gain : float or (n_ee_rows,) array
        K of the end-effector rows.
    """

    def __init__(self, model: Model, *, rows=defaults.ROWS, inverse: str = defaults.INVERSE, damping: float = defaults.DAMPING,
                 gain=defaults.K) -> None:
        rows = tuple(rows)
        bad = [r for r in rows if r not in TASK_ROWS]
        if bad or len(set(rows)) != len(rows) or not rows:
            raise ValueError(f"rows: expected distinct entries of {TASK_ROWS}, got {list(rows)}")
        if ("x_dot" in rows) != ("y_dot" in rows):
            raise ValueError("rows: x_dot and y_dot must be used together")
        if inverse not in INVERSES:
            raise ValueError(f"inverse: expected one of {', '.join(INVERSES)}, got {inverse!r}")
        if not np.isfinite(damping) or damping < 0:
            raise ValueError(f"damping: expected a non-negative number, got {damping}")
        self.model = model
        self.rows = tuple(r for r in TASK_ROWS if r in rows)
        self.inverse = inverse
        self.damping = float(damping)
        self.base_rows = [i for i, r in enumerate(("x_dot", "y_dot")) if r in self.rows]
        self.ee_rows = [i for i, r in enumerate(("x", "y", "z")) if r in self.rows]
        g = np.asarray(gain, dtype=float)
        if g.ndim == 0:
            g = np.full(len(self.ee_rows), float(g))
        if g.shape != (len(self.ee_rows),) or not np.all(np.isfinite(g)) or np.any(g < 0):
            raise ValueError(f"gain: expected a non-negative scalar or {len(self.ee_rows)} of them (one per "
                             f"end-effector row), got {np.asarray(gain).tolist()}")
        self.gain = np.ascontiguousarray(g, dtype=float)
        self.ee_idx = np.array(self.ee_rows, dtype=np.int64)
        self.inverse_code = INVERSE_CODES[inverse]

    def describe(self) -> dict:
        """Options, JSON-ready."""
        return {"rows": list(self.rows), "inverse": self.inverse, "damping": self.damping,
                "K": self.gain.tolist()}

    def task(self, q: np.ndarray, eta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Task Jacobian Delta (rows x n_eta) and its time derivative along eta."""
        m = self.model
        h = m.constraint_basis(q)
        hd = m.constraint_basis_dot(q, eta)
        blocks, dblocks = [], []
        if self.base_rows:
            blocks.append(h[:2])
            dblocks.append(hd[:2])
        if self.ee_rows:
            blocks.append(m.task_jacobian(q)[self.ee_rows])
            dblocks.append(m.task_jacobian_dot(q, eta)[self.ee_rows])
        return np.ascontiguousarray(np.vstack(blocks), dtype=float), np.ascontiguousarray(np.vstack(dblocks), dtype=float)

    def command(self, q: np.ndarray, eta: np.ndarray, ref: RefSample, t: float | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
        """Commanded velocity eta_c and its exact time derivative eta_c_dot (``t`` unused)."""
        J, J_dot = self.task(q, eta)
        m, n = J.shape
        pe = np.ascontiguousarray(self.model.ee_position(q)[self.ee_rows], dtype=float)
        nu, nu_dot = np.zeros(m), np.zeros(m)
        eta = np.ascontiguousarray(eta, dtype=float)
        code = task_velocity(ref.packed(), J, pe, eta, self.gain, bool(self.base_rows), self.ee_idx, nu, nu_dot)
        if code == st.OK:
            eta_c, eta_c_dot = np.zeros(n), np.zeros(n)
            code = inverse_command(self.inverse_code, J, J_dot, nu, nu_dot, self.damping, eta_c, eta_c_dot,
                                   np.zeros(work_size(m, n)))
        if code != st.OK:
            raise st.error_of(code, rows=self.rows, J=J)
        return eta_c, eta_c_dot

    def law_inputs(self) -> dict[str, np.ndarray]:
        """The run-time inputs of the compiled law (gains), by name."""
        return {"gain": self.gain.reshape(-1) if self.gain.size else np.zeros(1), "damp": np.array([self.damping])}
