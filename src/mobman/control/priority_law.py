"""The task-priority kinematic law as compiled code: :func:`priority_velocity` and what it calls.

The law is described in :mod:`mobman.control.priority`, whose :class:`TaskPriorityKinematic`
holds its gains and calls it from Python; the compiled loop calls the same functions.
"""

from __future__ import annotations

import math

import numpy as np

from mobman.control.damping import pinv_work_size, smallest_singular_value_gradient, variable_damping_pinv
from mobman.numerics import status as st
from mobman.numerics.jit import jit
from mobman.numerics.linalg import jacobi_svd, matmul, matrix_view, matvec

__all__ = ["priority_velocity", "velocity_work_size", "joint_limit_gradient", "heading_error_shape", "fd_stencil",
           "fd_combine", "OBJECTIVES"]


OBJECTIVES = ("none", "manipulability", "joint_limits")


# ---------------------------------------------------------------- the law (compiled, called from both paths)
BARRIER_SMOOTH = 0.1
"""The barrier's shortfall is smoothed (C1) over this share of k_sing margin."""


BARRIER_FLOOR = 1e-2
"""BARRIER_FLOOR |g|^2 is added to |N1 g|^2 (g = grad sigma_min), so that where the null space
can hardly raise sigma_min (the arm straight up under an end-effector height row) the push
stays bounded; where it can, at least 99 % of the shortfall is made up."""


LIMIT_MARGIN = 0.05
"""The joint-limit barrier keeps each arm joint this share of its range inside the range, and
steers its rate to this share below its rate limit (the barrier makes up a shortfall only
partly, and the velocity loop lags its command: TIAGo's torso reached 105 % of its 0.07 m/s
on tiago-reach when the barrier steered to the limit itself)."""


LIMIT_SWEEPS = 3
"""Passes of the joint-limit barrier over the joints (each joint's correction moves the others
along N1; three passes make up what one pass leaves)."""


HEADING_LINEAR = 2.0
"""Heading errors up to this (rad) are fed back as they are; beyond it the feedback fades
smoothly to zero at +-pi (see :func:`heading_error_shape`)."""


@jit(inline="always")
def heading_error_shape(d: float) -> float:
    """The heading error fed back, a C1 function of the wrapped error d in [-pi, pi).

    d itself for |d| <= HEADING_LINEAR; beyond, a cubic that falls to 0 at +-pi with a
    continuous slope, so the command does not jump where the wrapped error passes +-pi (a
    heading that the singularity barrier holds off its reference may fall that far behind).

    Parameters
    ----------
    d : float

    Returns
    -------
    float
    """
    a = HEADING_LINEAR
    x = abs(d)
    if x <= a:
        return d
    u = (math.pi - x) / (math.pi - a)
    c = math.pi / a
    h = u + c * u * u - c * u * u * u
    return math.copysign(a * h, d)


@jit(inline="always")
def joint_limit_gradient(q: np.ndarray, limits: np.ndarray, grad: np.ndarray) -> None:
    """Gradient in eta-space of -sum ((q_i - mid_i) / span_i)^2 over the arm joints.

    H^T g has only the arm entries, the arm block of H being the identity.

    Parameters
    ----------
    q : (nq,) ndarray
    limits : (nq - 3, 2) ndarray
        (lo, hi) per arm joint.
    grad : (n_eta,) ndarray
        Output.
    """
    for i in range(grad.shape[0]):
        grad[i] = 0.0
    for i in range(limits.shape[0]):
        lo = limits[i, 0]
        hi = limits[i, 1]
        grad[2 + i] = -2.0 * (q[3 + i] - (lo + hi) / 2) / (hi - lo) ** 2


def velocity_work_size(m: int, n: int) -> int:
    """Length of the scratch array of :func:`priority_velocity` (m end-effector rows, n = n_eta)."""
    return m + 2 * n * m + 3 * n * n + 6 * n + 9 * n + 18 + pinv_work_size(m, n) + pinv_work_size(3, n)


@jit
def priority_velocity(t: float, q: np.ndarray, J1: np.ndarray, pe: np.ndarray, R: np.ndarray,
                      ee_idx: np.ndarray, K: float, K_theta: float, J2: np.ndarray, w: np.ndarray,
                      keep: np.ndarray, epsilon: float, lambda_max: float, grad: np.ndarray, k_objective: float,
                      ramp: float, Jd1: np.ndarray, k_sing: float, margin: float, limits: np.ndarray,
                      k_limit: float, out: np.ndarray, work: np.ndarray) -> int:
    """eta_c = f(q, t) of the task-priority level (see the module docstring).

    eta1 = J1^# nu1, nu1 = p_dot_d + K (p_d - p); with secondary rows J2 (those kept, and the
    speed row only where the base velocity reference exists) and their commands nu2,
    eta = eta1 + N1 (J2 N1)^+ (nu2 - J2 eta1) [+ k_objective N1 (I - (J2 N1)^+ J2 N1) grad]
          [+ lam N1 g],
    scaled by the soft start. The last term keeps the primary task away from its
    singularities, a control barrier on its smallest singular value sigma_min (gradient g,
    :func:`smallest_singular_value_gradient`): where the command so far would let sigma_min
    fall faster than sigma_min_dot = -k_sing (sigma_min - margin), lam is the least that
    makes up the shortfall s (lam = smax(s) / (|N1 g|^2 + BARRIER_FLOOR |g|^2), smax a C1
    max(0, s)).
    The secondary rows keep the rest of the null space; far from the singularity (where the
    barrier holds by itself) the law is the strict priority above, exactly.
    The joint-limit barrier does the same for each arm joint i with a finite range [lo, hi]:
    q_i_dot = eta_(2+i) >= -k_limit (q_i - lo - d) and <= k_limit (hi - d - q_i), d =
    LIMIT_MARGIN (hi - lo), each bound capped by (1 - LIMIT_MARGIN) v_max (v_max the rate limit), made up where short by lam N1 e_(2+i) (lam = smax(s) / (N1_ii +
    BARRIER_FLOOR)), joint after joint, LIMIT_SWEEPS times: the end-effector task is never given up for it.

    Parameters
    ----------
    t : float
    q : (nq,) ndarray
    J1 : (m, n_eta) ndarray
        The end-effector task rows at q.
    pe : (m,) ndarray
        Their end-effector coordinates.
    R : ndarray
        The packed reference sample at t.
    ee_idx : (m,) int ndarray
        Coordinates (0 x, 1 y, 2 z) of the rows.
    K, K_theta : float
        End-effector and heading gains.
    J2 : (3, n_eta) ndarray
        The weighted secondary rows (speed, heading, yaw).
    w : (3,) ndarray
        Their weights.
    keep : (3,) bool ndarray
        Which secondary rows are used (weight > 0).
    epsilon, lambda_max : float
        Variable damping of the primary inverse.
    grad : (n_eta,) ndarray
        Gradient of the tertiary objective (zeros for none).
    k_objective : float
    ramp : float
        Soft start (0: off).
    Jd1 : (n_eta * m, n_eta) ndarray
        d J1 / ds along q_dot = H e_j for each j, stacked (read only if k_sing > 0 and
        margin > 0).
    k_sing : float
        Rate of the singularity barrier, 1/s (0: off).
    margin : float
        The singular value of J1 it keeps the task above.
    limits : (n_eta - 2, 3) ndarray
        [lo, hi, v_max] per arm joint (-inf, inf, inf: none): the range and the rate limit
        |q_i_dot| <= v_max, which caps both bounds.
    k_limit : float
        Rate of the joint-limit barrier, 1/s (0: off).
    out : (n_eta,) ndarray
        Output.
    work : (>= velocity_work_size(m, n_eta),) ndarray
        Scratch space.

    Returns
    -------
    int
        OK, or REF_EE_MISSING.
    """
    m, n = J1.shape
    o = 0
    nu1 = work[o:o + m]
    o += m
    J1i = matrix_view(work[o:], n, m)
    o += n * m
    N1 = matrix_view(work[o:], n, n)
    o += n * n
    proj = matrix_view(work[o:], n, n)      # the projector the objective moves in
    o += n * n
    M2 = matrix_view(work[o:], n, n)
    o += n * n
    eta1 = work[o:o + n]
    o += n
    eta = work[o:o + n]
    o += n
    v1 = work[o:o + n]
    o += n
    v2 = work[o:o + n]
    o += n
    v3 = work[o:o + n]
    o += n
    J2k = matrix_view(work[o:], 3, n)
    o += 3 * n
    JN = matrix_view(work[o:], 3, n)
    o += 3 * n
    JNi = matrix_view(work[o:], n, 3)
    o += 3 * n
    rr = work[o:o + 3]
    o += 3
    nu2 = work[o:o + 3]
    o += 3
    R2 = matrix_view(work[o:], 3, 3)
    o += 9
    s2 = work[o:o + 3]
    o += 3
    gs = work[o:o + n]
    o += n
    scratch = work[o:]
    for a in range(m):
        r = ee_idx[a]
        nu1[a] = R[7 + r] + K * (R[4 + r] - pe[a])
        if not math.isfinite(nu1[a]):
            return st.REF_EE_MISSING
    variable_damping_pinv(J1, epsilon, lambda_max, J1i, N1, scratch)
    sig = 0.0
    if k_sing > 0.0 and margin > 0.0:
        # J1's SVD as variable_damping_pinv left it in scratch: G, U, sv, V
        sig = smallest_singular_value_gradient(Jd1, matrix_view(scratch[n * m:], m, m),
                                               scratch[n * m + m * m:n * m + m * m + m],
                                               matrix_view(scratch[n * m + m * m + m:], n, m), gs)
    else:
        for i in range(n):
            gs[i] = 0.0
    matvec(J1i, nu1, eta1)
    for i in range(n):
        eta[i] = eta1[i]
        for j in range(n):
            proj[i, j] = N1[i, j]
    v_none = not (math.isfinite(R[0]) and math.isfinite(R[1]))
    omega = 0.0
    v_d = 0.0
    if not v_none:
        bv0, bv1, ba0, ba1 = R[0], R[1], R[2], R[3]
        speed2 = bv0 * bv0 + bv1 * bv1
        speed = math.sqrt(speed2)
        if speed > 1e-9:
            th_d = math.atan2(bv1, bv0)
            th_d_dot = (bv0 * ba1 - bv1 * ba0) / speed2
            dth = (th_d - q[2] + math.pi) % (2 * math.pi) - math.pi
            omega = th_d_dot + K_theta * heading_error_shape(dth)
            v_d = speed * math.cos(dth)
    nu2[0] = v_d * w[0]
    nu2[1] = omega * w[1]
    nu2[2] = 0.0
    nk = 0
    for r in range(3):
        if keep[r] and not (r == 0 and v_none):
            for j in range(n):
                J2k[nk, j] = J2[r, j]
            rr[nk] = nu2[r]
            nk += 1
    if nk > 0:
        J2v = matrix_view(J2k[0], nk, n)
        JNv = matrix_view(JN[0], nk, n)
        matmul(J2v, N1, JNv)
        # (J2 N1)^+ with singular values below 1e-9 of the largest dropped: the Jacobi SVD of
        # (J2 N1)^T = V diag(s) R^T gives (J2 N1)^+ = V diag(1/s) R^T
        G2 = matrix_view(scratch, n, nk)
        for a in range(nk):
            for j in range(n):
                G2[j, a] = JNv[a, j]
        R2v = matrix_view(R2[0], nk, nk)
        jacobi_svd(G2, R2v, s2[:nk])
        cut = 1e-9 * s2[:nk].max()
        JNiv = matrix_view(JNi[0], n, nk)
        for i in range(n):
            for a in range(nk):
                acc = 0.0
                for k in range(nk):
                    if s2[k] > cut:
                        acc += G2[i, k] / s2[k] / s2[k] * R2v[a, k]
                JNiv[i, a] = acc
        matvec(J2v, eta1, v1[:nk])
        for a in range(nk):
            rr[a] -= v1[a]
        matvec(JNiv, rr[:nk], v2)
        matvec(N1, v2, v3)
        for i in range(n):
            eta[i] = eta1[i] + v3[i]
        if k_objective > 0.0:
            matmul(JNiv, JNv, M2)                 # (J2 N1)^+ J2 N1
            for i in range(n):
                for j in range(n):
                    acc = 0.0
                    for k in range(n):
                        acc += N1[i, k] * ((1.0 if k == j else 0.0) - M2[k, j])
                    proj[i, j] = acc
    if k_objective > 0.0:
        matvec(proj, grad, v1)
        for i in range(n):
            eta[i] += k_objective * v1[i]
    if k_sing > 0.0 and margin > 0.0:
        # the barrier sigma_min_dot >= -k_sing (sigma_min - margin): where the command so far
        # falls short of it, add the least null-space motion that makes it up
        matvec(N1, gs, v1)
        a2 = 0.0
        g2 = 0.0
        rate = 0.0
        for i in range(n):
            a2 += v1[i] * v1[i]
            g2 += gs[i] * gs[i]
            rate += gs[i] * eta[i]
        short = -k_sing * (sig - margin) - rate
        if short > 0.0:
            delta = BARRIER_SMOOTH * k_sing * margin
            sm = short * short / (2.0 * delta) if short < delta else short - 0.5 * delta
            lam = sm / (a2 + BARRIER_FLOOR * g2 + 1e-300)
            for i in range(n):
                eta[i] += lam * v1[i]
    for _sweep in range(LIMIT_SWEEPS if k_limit > 0.0 else 0):   # a correction moves other joints too
        for j in range(limits.shape[0]):
            lo = limits[j, 0]
            hi = limits[j, 1]
            vmax = (1.0 - LIMIT_MARGIN) * limits[j, 2]     # the rate limit with the ranges' margin
            ranged = math.isfinite(lo) and math.isfinite(hi)
            if not (ranged or math.isfinite(vmax)):
                continue
            d = LIMIT_MARGIN * (hi - lo) if ranged else 0.0
            scale = min(k_limit * d, vmax) if ranged else vmax       # the bounds' rate scale
            e = 2 + j
            for side in (1.0, -1.0):        # lower bound, then upper bound
                if side > 0.0:
                    bound = max(-k_limit * (q[3 + j] - lo - d), -vmax) if ranged else -vmax
                else:
                    bound = min(k_limit * (hi - d - q[3 + j]), vmax) if ranged else vmax
                short = side * (bound - eta[e])
                if short > 0.0:
                    delta = BARRIER_SMOOTH * scale
                    sm = short * short / (2.0 * delta) if short < delta else short - 0.5 * delta
                    lam = side * sm / (N1[e, e] + BARRIER_FLOOR)
                    for i in range(n):
                        eta[i] += lam * N1[i, e]
    sc = 1.0
    if ramp > 0.0 and t < ramp:
        u = max(t, 0.0) / ramp
        sc = u * u * (3.0 - 2.0 * u)
    for i in range(n):
        out[i] = sc * eta[i]
    return st.OK


def fd_stencil(order: int) -> tuple[np.ndarray, np.ndarray]:
    """Shifts s_k (in steps h) and weights w_k of the central difference f'(0) = sum w_k f(s_k h) / h.

    Order 2: (f(h) - f(-h)) / 2h; order 4: (-f(2h) + 8 f(h) - 8 f(-h) + f(-2h)) / 12h.
    """
    if order == 2:
        return np.array([1.0, -1.0]), np.array([0.5, -0.5])
    if order == 4:
        return np.array([2.0, 1.0, -1.0, -2.0]), np.array([-1.0, 8.0, -8.0, 1.0]) / 12.0
    raise ValueError(f"fd_order: expected 2 or 4, got {order!r}")


@jit
def fd_combine(F: np.ndarray, weights: np.ndarray, h: float, out: np.ndarray) -> None:
    """out = sum_k weights[k] F[k] / h (the central difference of :func:`fd_stencil`)."""
    for i in range(out.shape[0]):
        acc = 0.0
        for k in range(weights.shape[0]):
            acc += weights[k] * F[k, i]
        out[i] = acc / h
