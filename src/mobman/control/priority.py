"""Task-priority kinematic control: end effector first, base motion in its null space.

The thesis's law stacks base-velocity rows with end-effector rows in one damped least
squares solve; the base rows are rank-deficient on a nonholonomic base (ERRATA C4), so
neither task is met. Here the end-effector task is primary and solved exactly away from
singularities:

    eta_c = J1^# nu1 + N1 (J2 N1)^+ (nu2 - J2 J1^# nu1) [+ N12 eta_0],

with J1 the end-effector task Jacobian (d p_EE/dq) H, nu1 = p_dot_d + K (p_d - p), J1^# its
pseudo-inverse with *variable* damping (zero while the smallest singular value sigma_min
exceeds ``epsilon``, rising smoothly as lambda^2 = lambda_max^2 (1 - (sigma_min/epsilon)^2)^2
below it; Nakamura-Hanafusa, Chiaverini), N1 = I - V1 V1^T the exact null-space projector.

The secondary task respects the rolling constraint: the desired base velocity
(x_dot_d, y_dot_d) becomes a heading theta_d = atan2(y_dot_d, x_dot_d) and a speed
|(x_dot_d, y_dot_d)|; its rows are the base's forward speed v (weight ``w_speed``), its
turn rate omega commanded as theta_d_dot + K_theta f(wrap(theta_d - theta_b)) (``w_heading``; f the
identity up to 2 rad, fading to 0 at +-pi),
and the arm's world yaw rate theta_b_dot + theta_1_dot commanded to zero (``w_yaw``) so that
turning the base does not swing the end effector (theta_1: the first revolute arm joint, when
its axis is vertical whatever q and is the base's turning axis, as on the thesis robot;
without such a joint the row is not used: :func:`yaw_joint`). An optional tertiary objective
(manipulability or joint-limit distance, gradient projection) uses what freedom is left.

eta_c_dot: eta_c is a smooth function f(q, t) of the configuration and time, so
eta_c_dot = d/ds f(q + s H(q) eta, t + s) at s = 0, evaluated by a central difference:
second order with h = 1e-5 by default (truncation and round-off both about 1e-10 relative),
or fourth order with h = 1e-3 (about 1e-12). Tests apply the same differences to the seed
law, whose derivative is in closed form, and find agreement to 1e-9 relative.
"""

from __future__ import annotations

import math

import numpy as np

from mobman.numerics import status as st
from mobman.numerics.jit import jit
from mobman.numerics.linalg import jacobi_svd, matmul, matrix_view, matvec
from mobman.control import defaults
from mobman.control.damping import pinv_work_size, smallest_singular_value_gradient, variable_damping_pinv
from mobman.model import Model
from mobman.reference import Reference, RefSample

__all__ = ["TaskPriorityKinematic", "priority_velocity", "joint_limit_gradient", "yaw_joint", "fd_stencil",
           "fd_combine"]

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


COAXIAL_TOL = 1e-6
"""How far (m) the yaw joint's axis may stand off the base's turning axis."""


def yaw_joint(robot) -> tuple[int, float] | None:
    """The arm joint that turns the arm about the base's own vertical axis, for the yaw row.

    The first revolute arm joint, if only prismatic joints come before it (so that its axis
    keeps its direction in the base frame for every q), that axis is vertical and it is the
    base's turning axis: the vertical through the axle midpoint, within :data:`COAXIAL_TOL`
    (prismatic joints before it must move along the vertical, so that it stays there). That
    is the thesis robot's case, where the arm's yaw and the base's heading turn about one axis
    and the end-effector task loses rank whenever the arm points across the heading. An arm
    whose first joint stands off that axis (TIAGo's arm_1, 9.4 cm ahead of the axle) gets no
    yaw row: holding its world yaw against a base that keeps turning (a circle with the end
    effector fixed in the base's frame) drove TIAGo's joints to their ranges' margins, where
    the row and the joint-limit barrier fought until the integrator stalled (2 of 30 random
    references; without the row they track to 6.7e-4 m, docs/reproduction.md).

    Parameters
    ----------
    robot : RobotSpec

    Returns
    -------
    (int, float) or None
        Its index among the arm joints and the sign of its axis' z component; None if the
        first revolute joint is not vertical, not on the base's turning axis, or there is none.
    """
    from mobman.model.derive import rpy_matrix

    r = rpy_matrix(*robot.mount_rpy)
    p = np.asarray(robot.mount_xyz, dtype=float)
    for i, link in enumerate(robot.links):
        p = p + r @ np.asarray(link.origin_xyz, dtype=float)
        r = r @ rpy_matrix(*link.origin_rpy)
        a = r @ np.asarray(link.axis, dtype=float)
        if link.joint == "revolute":
            if abs(abs(a[2]) - 1.0) >= 1e-9 or math.hypot(p[0], p[1]) > COAXIAL_TOL:
                return None
            return i, float(np.sign(a[2]))
        if abs(abs(a[2]) - 1.0) >= 1e-9:     # a prismatic joint off the vertical moves the axis
            return None
    return None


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


class TaskPriorityKinematic:
    """Prioritized velocity controller (see module docstring).

    Parameters
    ----------
    model : Model
        Controller's model (geometry only).
    reference : Reference
        Needed to evaluate f(q, t) at shifted times for eta_c_dot.
    ee_rows : sequence of {"x", "y", "z"}
    K : float
        End-effector error gain.
    K_theta : float
        Heading error gain.
    w_speed, w_heading, w_yaw : float
        Weights of the secondary rows (0 drops a row).
    epsilon, lambda_max : float
        Variable damping of the primary inverse.
    objective : {"none", "manipulability", "joint_limits"}
        Tertiary objective; ``k_objective`` its gain, ``joint_limits`` ((lo, hi) per arm
        joint) for "joint_limits".
    fd_step : float, optional
        Step of the central difference giving eta_c_dot (default 1e-5 for order 2,
        1e-3 for order 4).
    ramp : float
        Soft start: eta_c is scaled by the smoothstep s(t) = 3 u^2 - 2 u^3, u = t / ramp,
        over the first ``ramp`` seconds (0: off), so the command starts from rest
        instead of jumping.
    fd_order : {2, 4}
        Order of that difference (2: two extra evaluations, error about 1e-10
        relative; 4: four, about 1e-12).
    k_sing, margin : float
        Singularity barrier: the end-effector task's smallest singular value may approach
        ``margin`` no faster than at the rate ``k_sing`` (1/s, 0: off), the null space making
        up what the command lacks (see :func:`priority_velocity`).
    """

    def __init__(self, model: Model, reference: Reference, *, ee_rows=("x", "y", "z"), K: float = defaults.PRIORITY_K,
                 K_theta: float = defaults.K_THETA, w_speed: float = defaults.W_SPEED, w_heading: float = defaults.W_HEADING, w_yaw: float = defaults.W_YAW,
                 epsilon: float = defaults.EPSILON, lambda_max: float = defaults.LAMBDA_MAX, objective: str = defaults.OBJECTIVE,
                 k_objective: float = defaults.K_OBJECTIVE, joint_limits=None, fd_step: float | None = None,
                 fd_order: int = defaults.FD_ORDER, ramp: float = defaults.RAMP,
                 k_sing: float = defaults.K_SING, margin: float = defaults.MARGIN,
                 k_limit: float = defaults.K_LIMIT, position_limits=None) -> None:
        rows = tuple(ee_rows)
        if not rows or any(r not in ("x", "y", "z") for r in rows) or len(set(rows)) != len(rows):
            raise ValueError(f"ee_rows: expected distinct entries of ('x', 'y', 'z'), got {list(rows)}")
        if len(rows) >= model.n_eta:
            raise ValueError(f"ee_rows: {len(rows)} rows leave no null space for the base task "
                             f"(n_eta = {model.n_eta})")
        if objective not in OBJECTIVES:
            raise ValueError(f"objective: expected 'none', 'manipulability' or 'joint_limits', got {objective!r}")
        for name, val in (("K", K), ("K_theta", K_theta), ("w_speed", w_speed), ("w_heading", w_heading),
                          ("w_yaw", w_yaw), ("epsilon", epsilon), ("lambda_max", lambda_max),
                          ("k_objective", k_objective), ("ramp", ramp), ("k_sing", k_sing), ("margin", margin),
                          ("k_limit", k_limit)):
            if not np.isfinite(val) or val < 0:
                raise ValueError(f"{name}: expected a non-negative number, got {val}")
        self.model = model
        self.reference = reference
        self.rows = tuple(r for r in ("x", "y", "z") if r in rows)
        self.idx = [("x", "y", "z").index(r) for r in self.rows]
        self.K, self.K_theta = float(K), float(K_theta)
        self.w = np.array([w_speed, w_heading, w_yaw], dtype=float)
        self.epsilon, self.lambda_max = float(epsilon), float(lambda_max)
        self.objective, self.k_objective = objective, float(k_objective)
        self._shifts, self._weights = fd_stencil(fd_order)
        if fd_step is None:
            fd_step = 1e-5 if fd_order == 2 else 1e-3
        if not np.isfinite(fd_step) or fd_step <= 0:
            raise ValueError(f"fd_step: expected a positive number, got {fd_step}")
        self.fd_step, self.fd_order = float(fd_step), int(fd_order)
        self.ramp = float(ramp)
        self.k_sing, self.margin = float(k_sing), float(margin)
        self.k_limit = float(k_limit)
        lim = model.robot.position_limits() if position_limits is None else np.asarray(position_limits, dtype=float)
        if lim.shape != (model.nq - 3, 2) or np.any(np.isnan(lim)) or np.any(lim[:, 1] <= lim[:, 0]):
            raise ValueError(f"position_limits: expected {model.nq - 3} (lo, hi) pairs with lo < hi "
                             f"(-inf, inf for none)")
        self.position_limits = np.ascontiguousarray(lim)
        self.rate_limits = np.ascontiguousarray(model.robot.velocity_limits()[2:])
        self._limits = np.ascontiguousarray(np.column_stack([lim, self.rate_limits]))
        if objective == "joint_limits" and joint_limits is None:    # the robot's own, if it has them all
            lim = model.robot.position_limits()
            if not np.all(np.isfinite(lim)):
                missing = [lk.name for lk, row in zip(model.robot.links, lim) if not np.all(np.isfinite(row))]
                raise ValueError(f"joint_limits: expected (lo, hi) for every arm joint (objective 'joint_limits'; "
                                 f"the robot gives none for {', '.join(missing)})")
            joint_limits = lim
        if objective == "joint_limits":
            lim = np.asarray(joint_limits, dtype=float)
            if lim.shape != (model.nq - 3, 2) or np.any(lim[:, 1] <= lim[:, 0]):
                raise ValueError(f"joint_limits: expected {model.nq - 3} (lo, hi) pairs with lo < hi")
            self.joint_limits = lim
        else:
            self.joint_limits = None
        n = model.n_eta
        to_vw = model.to_vw
        J2 = np.zeros((3, n))
        J2[0, :2] = to_vw[0]
        J2[1, :2] = to_vw[1]
        self.yaw_joint = yaw_joint(model.robot)
        if self.yaw_joint is None:          # no arm joint turns about the vertical: no yaw row
            self.w[2] = 0.0
        else:
            J2[2, :2] = to_vw[1]
            J2[2, 2 + self.yaw_joint[0]] = self.yaw_joint[1]
        self._J2 = np.ascontiguousarray(self.w[:, None] * J2)
        self._keep = self.w > 0
        self.ee_idx = np.array(self.idx, dtype=np.int64)

    @property
    def secondary_jacobian(self) -> np.ndarray:
        """The weighted secondary rows (forward speed, turn rate, arm world yaw rate) in eta."""
        return self._J2.copy()

    def law_inputs(self) -> dict[str, np.ndarray]:
        """The run-time inputs of the compiled law (gains and options), by name."""
        jl = np.zeros((max(self.model.nq - 3, 1), 2)) if self.joint_limits is None else self.joint_limits
        return {"K": np.array([self.K]), "Kth": np.array([self.K_theta]), "w": self.w, "J2": self._J2,
                "keep": self._keep.astype(float), "eps": np.array([self.epsilon]),
                "lmax": np.array([self.lambda_max]), "kobj": np.array([self.k_objective]),
                "ramp": np.array([self.ramp]), "fdh": np.array([self.fd_step]), "jl": jl,
                "ksing": np.array([self.k_sing]), "margin": np.array([self.margin]),
                "plim": self._limits, "klim": np.array([self.k_limit])}

    def describe(self) -> dict:
        """Options, JSON-ready."""
        return {"kinematic": "task_priority", "ee_rows": list(self.rows), "K": self.K, "K_theta": self.K_theta,
                "w_speed_heading_yaw": self.w.tolist(), "epsilon": self.epsilon, "lambda_max": self.lambda_max,
                "objective": self.objective, "k_objective": self.k_objective, "fd_step": self.fd_step,
                "fd_order": self.fd_order, "ramp": self.ramp, "k_sing": self.k_sing, "margin": self.margin,
                "yaw_joint": None if self.yaw_joint is None else self.yaw_joint[0], "k_limit": self.k_limit,
                "position_limits": [[float(a), float(b)] if np.isfinite(a) and np.isfinite(b) else None
                                    for a, b in self.position_limits]}

    # ------------------------------------------------------------------
    def _objective_grad(self, q: np.ndarray) -> np.ndarray:
        """Gradient in eta-space of the tertiary objective (to be maximized)."""
        m = self.model
        if self.objective == "joint_limits":
            g = np.zeros(m.n_eta)
            joint_limit_gradient(q, self.joint_limits, g)
            return g
        # manipulability of the end-effector task, central differences in q
        def w(qq):
            J = m.task_jacobian(qq)[self.idx]
            return math.sqrt(max(np.linalg.det(J @ J.T), 0.0))
        g = np.zeros(m.nq)
        h = 1e-6
        for i in range(2, m.nq):
            e = np.zeros(m.nq)
            e[i] = h
            g[i] = (w(q + e) - w(q - e)) / (2 * h)
        return m.constraint_basis(q).T @ g

    def velocity_unramped(self, q: np.ndarray, t: float) -> np.ndarray:
        """eta_c = f(q, t) without the soft start (what the command ramps up to)."""
        return self.velocity(q, t, ramp=0.0)

    def velocity(self, q: np.ndarray, t: float, ref: RefSample | None = None, *, ramp: float | None = None) -> np.ndarray:
        """eta_c = f(q, t) (``ramp``: the soft start's length instead of the level's own)."""
        m = self.model
        q = np.ascontiguousarray(q, dtype=float)
        if ref is None:
            ref = self.reference(t)
        J1 = np.ascontiguousarray(m.task_jacobian(q)[self.idx], dtype=float)
        pe = np.ascontiguousarray(m.ee_position(q)[self.idx], dtype=float)
        grad = np.zeros(m.n_eta)
        if self.objective != "none" and self.k_objective > 0:
            grad = np.ascontiguousarray(self._objective_grad(q), dtype=float)
        n = m.n_eta
        Jd1 = np.zeros((n * len(self.idx), n))
        if self.k_sing > 0 and self.margin > 0:
            Jd1 = np.ascontiguousarray(np.vstack([m.task_jacobian_dot(q, e)[self.idx] for e in np.eye(n)]))
        out = np.zeros(n)
        code = priority_velocity(float(t), q, J1, pe, ref.packed(), self.ee_idx, self.K, self.K_theta, self._J2,
                                 self.w, self._keep, self.epsilon, self.lambda_max, grad, self.k_objective,
                                 self.ramp if ramp is None else float(ramp), Jd1, self.k_sing, self.margin,
                                 self._limits, self.k_limit, out, np.zeros(velocity_work_size(len(self.idx), n)))
        if code != st.OK:
            raise st.error_of(code, rows=self.rows)
        return out

    def command(self, q: np.ndarray, eta: np.ndarray, ref: RefSample, t: float) -> tuple[np.ndarray, np.ndarray]:
        """eta_c and eta_c_dot (the central difference of :func:`fd_stencil` along (H eta, 1))."""
        eta_c = self.velocity(q, t, ref)
        qd = self.model.constraint_basis(q) @ eta
        h = self.fd_step
        F = np.array([self.velocity(q + s * h * qd, t + s * h) for s in self._shifts])
        eta_c_dot = np.zeros(eta_c.size)
        fd_combine(F, self._weights, h, eta_c_dot)
        return eta_c, eta_c_dot
