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

from mobman.control import defaults
# the compiled law; its names stay importable from here (the compiled loop's glue imports them)
from mobman.control.priority_law import (HEADING_LINEAR, OBJECTIVES, fd_combine, fd_stencil,  # noqa: F401
                                         heading_error_shape, joint_limit_gradient, priority_velocity,
                                         velocity_work_size)
from mobman.model import Model
from mobman.numerics import status as st
from mobman.reference import Reference, RefSample

__all__ = ["TaskPriorityKinematic", "priority_velocity", "joint_limit_gradient", "yaw_joint", "fd_stencil",
           "fd_combine"]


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
