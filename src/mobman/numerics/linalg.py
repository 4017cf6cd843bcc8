"""Small dense linear algebra for the control laws and the plant, compiled with numba.

The laws in :mod:`mobman.control` and the ODE plant call these from Python and from the
compiled loop alike. Everything works in place on caller-owned arrays, so that a law
evaluated a million times allocates nothing. A failed factorisation returns a non-zero
status; it never raises (compiled code cannot).
"""

from __future__ import annotations

import math

import numpy as np
from numba.core import cgutils
from numba.extending import intrinsic

from mobman.numerics.jit import jit

__all__ = ["unmanaged", "matrix_view", "lu_factor", "lu_solve", "ldl_factor", "ldl_solve", "spd_solve", "solve", "jacobi_svd", "matvec", "rmatvec",
           "matmul"]


@intrinsic
def unmanaged(typingctx, arr):
    """A view of ``arr`` without reference counting (compiled code only).

    Slicing a reference-counted array costs two atomic operations; the compiled loop takes
    a few dozen slices of its parameter and work arrays per right-hand-side call, which
    made it several times slower than the arithmetic. Views of an unmanaged array are not
    counted either. Use only on arrays that outlive every view (the loop's P, W, x and out
    for the duration of one call).
    """
    sig = arr(arr)

    def codegen(context, builder, signature, args):
        src = context.make_array(arr)(context, builder, value=args[0])
        out = context.make_array(arr)(context, builder)
        for name in ("nitems", "itemsize", "data", "shape", "strides"):
            setattr(out, name, getattr(src, name))
        out.meminfo = cgutils.get_null_value(out.meminfo.type)
        out.parent = cgutils.get_null_value(out.parent.type)
        return out._getvalue()

    return sig, codegen


@intrinsic
def matrix_view(typingctx, flat, rows, cols):
    """The first rows * cols entries of a contiguous 1-d array as a (rows, cols) C-ordered
    matrix view, without reference counting (see :func:`unmanaged`; compiled code only).

    ``flat.reshape((rows, cols))`` of a slice does the same through numba's general
    reshape, which costs more than the small matrix products it serves.
    """
    from numba.core import types

    out_t = types.Array(flat.dtype, 2, "C")
    sig = out_t(flat, rows, cols)

    def codegen(context, builder, signature, args):
        src = context.make_array(flat)(context, builder, value=args[0])
        out = context.make_array(out_t)(context, builder)
        intp = context.get_value_type(types.intp)
        r = context.cast(builder, args[1], signature.args[1], types.intp)
        c = context.cast(builder, args[2], signature.args[2], types.intp)
        item = src.itemsize
        context.populate_array(out, data=src.data, shape=cgutils.pack_array(builder, [r, c], ty=intp),
                               strides=cgutils.pack_array(builder, [builder.mul(c, item), item], ty=intp),
                               itemsize=item, meminfo=None)
        return out._getvalue()

    return sig, codegen


@jit
def lu_factor(A: np.ndarray, piv: np.ndarray, n: int, tol: float) -> int:
    """In-place LU with partial pivoting of A[:n, :n].

    Parameters
    ----------
    A : (>= n, >= n) ndarray
        Overwritten by the factors (unit lower triangle below the diagonal).
    piv : (>= n,) ndarray
        Output: the pivot row of each column.
    n : int
    tol : float
        A pivot of magnitude <= tol fails (0: exactly zero, LAPACK's getrf criterion).

    Returns
    -------
    int
        0, or 1 for a failed pivot.
    """
    for k in range(n):
        p = k
        amax = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > amax:
                amax = abs(A[i, k])
                p = i
        piv[k] = p
        if abs(A[p, k]) <= tol:
            return 1
        if p != k:
            for j in range(n):
                tmp = A[k, j]
                A[k, j] = A[p, j]
                A[p, j] = tmp
        for i in range(k + 1, n):
            A[i, k] = A[i, k] / A[k, k]
            f = A[i, k]
            for j in range(k + 1, n):
                A[i, j] -= f * A[k, j]
    return 0


@jit
def lu_solve(A: np.ndarray, piv: np.ndarray, n: int, b: np.ndarray) -> None:
    """Solve with the factors of :func:`lu_factor`, in place on b[:n]."""
    for k in range(n):
        p = int(piv[k])
        if p != k:
            tmp = b[k]
            b[k] = b[p]
            b[p] = tmp
    for i in range(n):
        acc = b[i]
        for j in range(i):
            acc -= A[i, j] * b[j]
        b[i] = acc
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, n):
            acc -= A[i, j] * b[j]
        b[i] = acc / A[i, i]


@jit
def solve(A: np.ndarray, b: np.ndarray, x: np.ndarray, work: np.ndarray, tol: float) -> int:
    """x = A^-1 b by partial-pivoting LU (A and b untouched).

    Parameters
    ----------
    A : (n, n) ndarray
    b, x : (n,) ndarray
    work : (>= n * n + n,) ndarray
        Scratch space.
    tol : float
        Pivot tolerance relative to max |A| (0: only an exact zero pivot fails).

    Returns
    -------
    int
        0, or 1 if A is singular.
    """
    n = b.shape[0]
    F = matrix_view(work, n, n)
    piv = work[n * n:n * n + n]
    amax = 0.0
    for i in range(n):
        for j in range(n):
            F[i, j] = A[i, j]
            amax = max(amax, abs(A[i, j]))
    if lu_factor(F, piv, n, tol * amax) != 0:
        return 1
    for i in range(n):
        x[i] = b[i]
    lu_solve(F, piv, n, x)
    return 0


@jit(inline="always")
def ldl_factor(A: np.ndarray, L: np.ndarray, d: np.ndarray) -> bool:
    """LDL^T of a symmetric A (lower triangle read): True if every pivot is positive.

    Parameters
    ----------
    A : (n, n) ndarray
    L : (n, n) ndarray
        Output: the unit lower factor (strictly lower part written).
    d : (n,) ndarray
        Output: the pivots.

    Returns
    -------
    bool
        False (also for a NaN pivot) if A is not positive definite; L, d are then partial.
    """
    n = d.shape[0]
    for j in range(n):
        acc = A[j, j]
        for k in range(j):
            acc -= L[j, k] * L[j, k] * d[k]
        d[j] = acc
        if not acc > 0.0:   # also NaN
            return False
        inv = 1.0 / acc
        for i in range(j + 1, n):
            acc = A[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k] * d[k]
            L[i, j] = acc * inv
    return True


@jit(inline="always")
def ldl_solve(L: np.ndarray, d: np.ndarray, b: np.ndarray, x: np.ndarray) -> None:
    """x = (L D L^T)^-1 b with the factors of :func:`ldl_factor`."""
    n = d.shape[0]
    for i in range(n):
        acc = b[i]
        for k in range(i):
            acc -= L[i, k] * x[k]
        x[i] = acc
    for i in range(n - 1, -1, -1):
        acc = x[i] / d[i]
        for k in range(i + 1, n):
            acc -= L[k, i] * x[k]
        x[i] = acc


@jit
def spd_solve(A: np.ndarray, b: np.ndarray, x: np.ndarray, work: np.ndarray) -> int:
    """x = A^-1 b for a symmetric A: LDL^T while the pivots are positive, else LU.

    Only the lower triangle of A is read by LDL^T; the LU fallback (a matrix that is not
    positive definite) reads all of it, with numpy's criterion for singularity (an exact
    zero pivot).

    Parameters
    ----------
    A : (n, n) ndarray
    b, x : (n,) ndarray
    work : (>= n * n + n,) ndarray
        Scratch space.

    Returns
    -------
    int
        0, or 1 if A is singular.
    """
    n = b.shape[0]
    L = matrix_view(work, n, n)
    d = work[n * n:n * n + n]
    if not ldl_factor(A, L, d):
        return solve(A, b, x, work, 0.0)
    ldl_solve(L, d, b, x)
    return 0


@jit(inline="always")
def matvec(A: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    """out = A x."""
    for i in range(A.shape[0]):
        acc = 0.0
        for j in range(A.shape[1]):
            acc += A[i, j] * x[j]
        out[i] = acc


@jit(inline="always")
def rmatvec(A: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    """out = A^T x."""
    for j in range(A.shape[1]):
        acc = 0.0
        for i in range(A.shape[0]):
            acc += A[i, j] * x[i]
        out[j] = acc


@jit(inline="always")
def matmul(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:
    """out = A B (small matrices; out must not alias A or B)."""
    for i in range(A.shape[0]):
        for j in range(B.shape[1]):
            acc = 0.0
            for k in range(A.shape[1]):
                acc += A[i, k] * B[k, j]
            out[i, j] = acc


@jit
def jacobi_svd(G: np.ndarray, R: np.ndarray, sv: np.ndarray) -> None:
    """One-sided (Hestenes) Jacobi SVD of a small matrix, in place.

    A pair of columns is rotated until they are orthogonal to 1e-15 relative; a column
    below 1e-15 of its partner's norm (rounding noise: below any rank cutoff) is left
    alone.

    Parameters
    ----------
    G : (n, k) ndarray, k <= n
        The matrix; on return G R, with mutually orthogonal columns, so that
        G_in = V diag(sv) R^T with V = G_out / sv.
    R : (k, k) ndarray
        Output: the accumulated rotation (orthogonal).
    sv : (k,) ndarray
        Output: the column norms of G R, the singular values (unsorted).
    """
    n, k = G.shape
    for i in range(k):
        for j in range(k):
            R[i, j] = 1.0 if i == j else 0.0
    for _ in range(60):
        rotated = False
        for p in range(k - 1):
            for q in range(p + 1, k):
                alpha = 0.0
                beta = 0.0
                gamma = 0.0
                for i in range(n):
                    alpha += G[i, p] * G[i, p]
                    beta += G[i, q] * G[i, q]
                    gamma += G[i, p] * G[i, q]
                if gamma == 0.0 or abs(gamma) <= 1e-15 * math.sqrt(alpha * beta):
                    continue
                if min(alpha, beta) <= 1e-30 * max(alpha, beta):
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                t = (1.0 if zeta >= 0.0 else -1.0) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                c = 1.0 / math.sqrt(1.0 + t * t)
                s = c * t
                for i in range(n):
                    gp = G[i, p]
                    gq = G[i, q]
                    G[i, p] = c * gp - s * gq
                    G[i, q] = s * gp + c * gq
                for i in range(k):
                    rp = R[i, p]
                    rq = R[i, q]
                    R[i, p] = c * rp - s * rq
                    R[i, q] = s * rp + c * rq
        if not rotated:
            break
    for j in range(k):
        acc = 0.0
        for i in range(n):
            acc += G[i, j] * G[i, j]
        sv[j] = math.sqrt(acc)
