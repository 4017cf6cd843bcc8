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
turn rate omega commanded as theta_d_dot + K_theta wrap(theta_d - theta_b) (``w_heading``),
and the arm's world yaw rate theta_b_dot + theta_1_dot commanded to zero (``w_yaw``) so that
turning the base does not swing the end effector. An optional tertiary objective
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

from mobman.control import defaults
from mobman.model import Model
from mobman.reference import Reference, RefSample

__all__ = ["TaskPriorityKinematic", "damped_pinv"]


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
    """
    U, s, Vt = np.linalg.svd(J, full_matrices=True)
    m = J.shape[0]
    smin = float(s[-1]) if s.size else 0.0
    lam2 = 0.0
    if smin < epsilon:
        lam2 = lambda_max ** 2 * (1.0 - (smin / epsilon) ** 2) ** 2
    inv = (Vt[:m].T * (s / (s ** 2 + lam2))) @ U.T
    V = Vt[:m].T
    N = np.eye(J.shape[1]) - V @ V.T
    return inv, N, smin


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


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
    """

    def __init__(self, model: Model, reference: Reference, *, ee_rows=("x", "y", "z"), K: float = defaults.PRIORITY_K,
                 K_theta: float = defaults.K_THETA, w_speed: float = defaults.W_SPEED, w_heading: float = defaults.W_HEADING, w_yaw: float = defaults.W_YAW,
                 epsilon: float = defaults.EPSILON, lambda_max: float = defaults.LAMBDA_MAX, objective: str = defaults.OBJECTIVE,
                 k_objective: float = defaults.K_OBJECTIVE, joint_limits=None, fd_step: float | None = None,
                 fd_order: int = defaults.FD_ORDER, ramp: float = defaults.RAMP) -> None:
        rows = tuple(ee_rows)
        if not rows or any(r not in ("x", "y", "z") for r in rows) or len(set(rows)) != len(rows):
            raise ValueError(f"ee_rows: expected distinct entries of ('x', 'y', 'z'), got {list(rows)}")
        if len(rows) >= model.n_eta:
            raise ValueError(f"ee_rows: {len(rows)} rows leave no null space for the base task "
                             f"(n_eta = {model.n_eta})")
        if objective not in ("none", "manipulability", "joint_limits"):
            raise ValueError(f"objective: expected 'none', 'manipulability' or 'joint_limits', got {objective!r}")
        for name, val in (("K", K), ("K_theta", K_theta), ("w_speed", w_speed), ("w_heading", w_heading),
                          ("w_yaw", w_yaw), ("epsilon", epsilon), ("lambda_max", lambda_max),
                          ("k_objective", k_objective), ("ramp", ramp)):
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
        if fd_order not in (2, 4):
            raise ValueError(f"fd_order: expected 2 or 4, got {fd_order!r}")
        if fd_step is None:
            fd_step = 1e-5 if fd_order == 2 else 1e-3
        if not np.isfinite(fd_step) or fd_step <= 0:
            raise ValueError(f"fd_step: expected a positive number, got {fd_step}")
        self.fd_step, self.fd_order = float(fd_step), int(fd_order)
        self.ramp = float(ramp)
        if objective == "joint_limits":
            lim = np.asarray(joint_limits, dtype=float)
            if lim.shape != (model.nq - 3, 2) or np.any(lim[:, 1] <= lim[:, 0]):
                raise ValueError(f"joint_limits: expected {model.nq - 3} (lo, hi) pairs with lo < hi")
            self.joint_limits = lim
        else:
            self.joint_limits = None
        n = model.n_eta
        to_vw = model._to_vw
        J2 = np.zeros((3, n))
        J2[0, :2] = to_vw[0]
        J2[1, :2] = to_vw[1]
        J2[2, :2] = to_vw[1]
        J2[2, 2] = 1.0
        self._J2 = self.w[:, None] * J2
        self._keep = self.w > 0

    def describe(self) -> dict:
        """Options, JSON-ready."""
        return {"kinematic": "task_priority", "ee_rows": list(self.rows), "K": self.K, "K_theta": self.K_theta,
                "w_speed_heading_yaw": self.w.tolist(), "epsilon": self.epsilon, "lambda_max": self.lambda_max,
                "objective": self.objective, "k_objective": self.k_objective, "fd_step": self.fd_step,
                "fd_order": self.fd_order, "ramp": self.ramp}

    # ------------------------------------------------------------------
    def _objective_grad(self, q: np.ndarray) -> np.ndarray:
        """Gradient in eta-space of the tertiary objective (to be maximized)."""
        m = self.model
        if self.objective == "joint_limits":
            lo, hi = self.joint_limits[:, 0], self.joint_limits[:, 1]
            mid, span = (lo + hi) / 2, hi - lo
            g = np.zeros(m.nq)
            g[3:] = -2 * (q[3:] - mid) / span ** 2
            return m.constraint_basis(q).T @ g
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

    def velocity(self, q: np.ndarray, t: float, ref: RefSample | None = None) -> np.ndarray:
        """eta_c = f(q, t)."""
        if self.ramp > 0 and t < self.ramp:
            u = max(t, 0.0) / self.ramp
            return (u * u * (3.0 - 2.0 * u)) * self._velocity(q, t, ref)
        return self._velocity(q, t, ref)

    def _velocity(self, q: np.ndarray, t: float, ref: RefSample | None) -> np.ndarray:
        m = self.model
        if ref is None:
            ref = self.reference(t)
        J1 = m.task_jacobian(q)[self.idx]
        p = m.ee_position(q)[self.idx]
        nu1 = ref.ee_vel[self.idx] + self.K * (ref.ee[self.idx] - p)
        if not np.all(np.isfinite(nu1)):
            raise ValueError(f"reference: the task rows {list(self.rows)} need ee references")
        J1i, N1, _ = damped_pinv(J1, self.epsilon, self.lambda_max)
        eta1 = J1i @ nu1
        if not np.any(self._keep):
            if self.objective != "none" and self.k_objective > 0:
                eta1 = eta1 + self.k_objective * (N1 @ self._objective_grad(q))
            return eta1
        bv, ba = ref.base_vel, ref.base_acc
        if np.all(np.isfinite(bv)):
            speed2 = float(bv @ bv)
            speed = math.sqrt(speed2)
            if speed > 1e-9:
                th_d = math.atan2(bv[1], bv[0])
                th_d_dot = (bv[0] * ba[1] - bv[1] * ba[0]) / speed2
                omega = th_d_dot + self.K_theta * _wrap(th_d - q[2])
                v_d = speed * math.cos(_wrap(th_d - q[2]))
            else:
                omega, v_d = 0.0, 0.0
        else:
            omega, v_d = 0.0, None
        nu2 = np.array([v_d if v_d is not None else 0.0, omega, 0.0]) * self.w
        keep = self._keep.copy()
        if v_d is None:
            keep[0] = False
        J2 = self._J2[keep]
        nu2 = nu2[keep]
        JN = J2 @ N1
        JNi = np.linalg.pinv(JN, rcond=1e-9)
        eta = eta1 + N1 @ (JNi @ (nu2 - J2 @ eta1))
        if self.objective != "none" and self.k_objective > 0:
            N12 = N1 @ (np.eye(m.n_eta) - JNi @ JN)
            eta = eta + self.k_objective * (N12 @ self._objective_grad(q))
        return eta

    def command(self, q: np.ndarray, eta: np.ndarray, ref: RefSample, t: float) -> tuple[np.ndarray, np.ndarray]:
        """eta_c and eta_c_dot (central difference along (H eta, 1))."""
        eta_c = self.velocity(q, t, ref)
        qd = self.model.constraint_basis(q) @ eta
        h = self.fd_step
        f = lambda s: self.velocity(q + s * qd, t + s)  # noqa: E731
        if self.fd_order == 2:
            return eta_c, (f(h) - f(-h)) / (2 * h)
        return eta_c, (-f(2 * h) + 8 * f(h) - 8 * f(-h) + f(-2 * h)) / (12 * h)
