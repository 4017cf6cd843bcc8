"""The whole-body QP controller: one quadratic program per control step, hard limits, obstacles.

At each sample t_k (period T) it solves, for y = [v, omega, q_dot_arm, s] (the base's forward
speed and turning rate, so the base stays nonholonomic: no virtual joints; the arm's joint
rates; a slack s on the task):

    minimize   1/2 (w_b |(v, omega)|^2 + w_a |q_dot_arm - k (q_nom - q_arm)|^2 + w_s |s|^2
                    [+ w_o |J_w eta - K e_R|^2 with orientation = "hold"])
    subject to J_t(q) eta - s = p_dot_d + (T/2) p_ddot_d + K (p_d - p)        (the task)
               (the feedback K (p_d - p) at most task_speed long)
               base: -reverse <= v <= speed, |omega| <= turn, |dv| <= accel T, |domega| <= turn_accel T
               wheels: |w_R|, |w_L| <= their rate limit
               arm: |q_dot_i| <= rate_i, |q_dot_i - q_dot_i(k-1)| <= accel_i T,
                    the joint-limit velocity dampers
               obstacles: d_dot >= -xi (d - d_s) / (d_i - d_s) for each pair nearer than d_i

where eta = E [v, omega, q_dot_arm] (E maps (v, omega) to the model's base velocities), J_t =
(d p_EE / dq) H(q) is the task Jacobian on the rolling manifold, p_dot_d + (T/2) p_ddot_d is
the reference's mean velocity over the period to second order, and K = min(task_share / T,
task_max): the next period removes task_share of the position error (1 is dead-beat on the
kinematic plant), the loop no faster than task_max (a quarter of the default servo's bandwidth).
The solution x = [v, omega, q_dot_arm] is the command's mean over the period. It is sent as a
ramp from the last one: eta_c = E (x - d/2), eta_c_dot = E d / T with d = x - x(k-1), so the
setpoint moves continuously (for a constant acceleration) with its rate as the servo's
acceleration feed-forward, its mean over the period is x, and its end 1.5 x - 0.5 x(k-1) is kept
inside every speed and rate limit. The kinematic plant integrates that ramp exactly; the
dynamic plants carry it out through the velocity interface's servo, which tracks a ramp with
feed-forward without lag (a held step instead makes its PI loop overshoot by 13 %: a command at a
rate limit then crosses it).

A joint's velocity damper: within ``influence`` of a limit (rho the distance to it) its rate
towards the limit is at most gain (rho - safety) / (influence - safety), with the gain capped at
(influence - safety) / T so that one held period cannot cross the safety distance. Where the
acceleration bound and a damper cannot both hold, the damper wins (the joint stays in range);
where the acceleration bounds and an obstacle's damper leave no solution, the step is solved
again without the arm's acceleration bounds, and if that fails without the base's too (a pair
approached faster than it can stop: the base at 1 m/s into a 0.3 m influence distance needs
3.7 m/s^2); counted in ``relaxed``: clearance before smoothness. The speed and rate limits
always hold.

:class:`WholeBodyQP` is a controller (velocity interface, kinematic plant) and a kinematic level
(``command``) for a torque controller.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from mobman.control import defaults as D
from mobman.control import qp
from mobman.control.base import ControlOutput
from mobman.numerics.jit import jit
from mobman.reference import RefSample

__all__ = ["WholeBodyQP", "qp_bounds", "rotation_vector"]


class WholeBodyQP:
    """The whole-body QP controller (module docstring).

    Parameters
    ----------
    model : Model
        The robot's model (its kinematics; the controller uses no inertial parameter).
    control_rate : float
        Hz; T = 1 / control_rate.
    base : mapping
        The base's limits: ``speed``, ``reverse`` (m/s), ``turn`` (rad/s), ``accel`` (m/s^2),
        ``turn_accel`` (rad/s^2); inf: none (:func:`mobman.sim.interface.base_limits`).
    task_share : float
        K T, in (0, 1].
    task_max : float
        The largest K, 1/s: K = min(task_share / T, task_max).
    task_speed : float
        The feedback's largest speed, m/s: a far goal is approached at it (the reference's own
        velocity is fed forward in full).
    orientation : {None, "hold"}
        "hold": keep the end effector's orientation at the start's, a weighted task (the cost
        w_o |J_w x - K e_R|^2, e_R the rotation vector of R_start R(q)^T, J_w the last link's
        angular Jacobian on the rolling manifold).
    orientation_weight : float
        w_o, per (rad/s)^2 (the arm's rates weigh 1).
    weights : mapping, optional
        ``base``, ``arm``, ``slack`` (default :data:`~mobman.control.defaults.QP_WEIGHTS`).
    posture : float
        k, 1/s (0: none).
    q_nominal : (n_arm,) ndarray, optional
        The arm's nominal configuration (default: where the run starts).
    accel : float or (n_arm,) ndarray, optional
        The arm joints' acceleration limits (rad/s^2, m/s^2; None: each joint's rate limit /
        :data:`~mobman.control.defaults.QP_ACCEL_TIME`, none without a rate limit).
    joint_damper, obstacle_damper : mapping, optional
        ``influence``, ``safety``, ``gain`` (defaults in :mod:`mobman.control.defaults`).
    collision : CollisionModel, optional
        Obstacles and self-collision pairs (:mod:`mobman.model.collision`).
    solver : str
        One of :data:`mobman.control.qp.SOLVERS`.
    rate_margin : float
        The share of every speed and rate limit left unused, in [0, 0.5).

    Raises
    ------
    ValueError
        For an option out of range, naming it.
    """

    n_state = 0

    def __init__(self, model: Any, *, control_rate: float, base: dict, task_share: float = D.QP_TASK_SHARE,
                 weights: dict | None = None, posture: float = D.QP_POSTURE, q_nominal: Any = None,
                 accel: Any = None, joint_damper: dict | None = None, obstacle_damper: dict | None = None,
                 collision: Any = None, solver: str = D.QP_SOLVER, rate_margin: float = D.QP_RATE_MARGIN,
                 task_max: float = D.QP_TASK_MAX, task_speed: float = D.QP_TASK_SPEED,
                 orientation: str | None = None, orientation_weight: float = D.QP_ORIENTATION_WEIGHT) -> None:
        errors = []
        if not (isinstance(control_rate, (int, float)) and math.isfinite(control_rate) and control_rate > 0):
            errors.append(f"controller.control_rate: expected a positive rate (Hz), got {control_rate!r}")
        if not (isinstance(task_share, (int, float)) and 0 < task_share <= 1):
            errors.append(f"controller.task_share: expected a number in (0, 1], got {task_share!r}")
        if orientation not in (None, "hold"):
            errors.append(f"controller.orientation: expected 'hold' or none, got {orientation!r:.40}")
        if not (isinstance(orientation_weight, (int, float)) and math.isfinite(orientation_weight)
                and orientation_weight > 0):
            errors.append(f"controller.orientation_weight: expected a positive number, got {orientation_weight!r}")
        if not (isinstance(task_speed, (int, float)) and task_speed > 0):
            errors.append(f"controller.task_speed: expected a positive number (m/s), got {task_speed!r}")
        if not (isinstance(task_max, (int, float)) and task_max > 0):
            errors.append(f"controller.task_max: expected a positive number (1/s), got {task_max!r}")
        if not (isinstance(rate_margin, (int, float)) and 0 <= rate_margin < 0.5):
            errors.append(f"controller.rate_margin: expected a number in [0, 0.5), got {rate_margin!r}")
        if not (isinstance(posture, (int, float)) and math.isfinite(posture) and posture >= 0):
            errors.append(f"controller.posture: expected a non-negative number (1/s), got {posture!r}")
        w = {**D.QP_WEIGHTS, **(weights or {})}
        for k, v in w.items():
            if k not in D.QP_WEIGHTS:
                errors.append(f"controller.weights.{k}: unknown weight (expected {', '.join(D.QP_WEIGHTS)})")
            elif not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                errors.append(f"controller.weights.{k}: expected a positive number, got {v!r}")
        dampers = {}
        for name, given, default in (("joint_damper", joint_damper, D.QP_JOINT_DAMPER),
                                     ("obstacle_damper", obstacle_damper, D.QP_OBSTACLE_DAMPER)):
            d = {**default, **(given or {})}
            bad = [k for k in d if k not in default]
            if bad:
                errors.append(f"controller.{name}.{bad[0]}: unknown key (expected {', '.join(default)})")
            elif not all(isinstance(d[k], (int, float)) and math.isfinite(d[k]) for k in d) or not (
                    0 <= d["safety"] < d["influence"] and d["gain"] > 0):
                errors.append(f"controller.{name}: expected 0 <= safety < influence and gain > 0, got {d}")
            dampers[name] = d
        n_arm = model.n_eta - 2
        if accel is None:                   # from rest to the rate limit in QP_ACCEL_TIME
            acc = np.asarray(model.robot.velocity_limits(), dtype=float)[2:] / D.QP_ACCEL_TIME
        else:
            acc = (np.broadcast_to(np.asarray(accel, dtype=float), (n_arm,)).copy()
                   if np.size(accel) in (1, n_arm) else None)
        if acc is None or np.any(np.isnan(acc)) or np.any(acc <= 0):
            errors.append(f"controller.accel: expected a positive number or {n_arm} of them (the arm joints), "
                          f"got {np.asarray(accel).tolist()!r:.80}")
        try:
            qp.require(solver)
        except ValueError as exc:
            errors.append(str(exc))
        if errors:
            raise ValueError("; ".join(errors))
        self.model, self.solver, self.collision = model, solver, collision
        self.T = 1.0 / float(control_rate)
        self.task_share = float(task_share)
        self.K = min(self.task_share / self.T, float(task_max))
        self.task_speed = float(task_speed)
        self.orientation, self.orientation_weight = orientation, float(orientation_weight)
        self._chain = None
        if orientation is not None:
            from mobman.robots.kinematics import Chain

            self._chain = Chain(model.robot)
        self.weights, self.posture = w, float(posture)
        self.q_nominal = None if q_nominal is None else np.asarray(q_nominal, dtype=float)
        self.joint_damper, self.obstacle_damper = dampers["joint_damper"], dampers["obstacle_damper"]
        keep = 1.0 - float(rate_margin)
        self.rate_margin = float(rate_margin)
        self.base = {k: float(base[k]) * (keep if k in ("speed", "reverse", "turn") else 1.0)
                     for k in ("speed", "reverse", "turn", "accel", "turn_accel")}
        self.n_arm = n_arm
        ne = model.n_eta
        robot = model.robot
        self.accel = acc
        self.rates = keep * np.asarray(robot.velocity_limits(), dtype=float)[2:]
        self.wheel_rate = keep * float(np.asarray(robot.velocity_limits(), dtype=float)[0])
        self.range = np.ascontiguousarray(robot.position_limits(), dtype=float)
        b = self.base
        self._speed = np.vstack(([-b["reverse"], b["speed"]], [-b["turn"], b["turn"]],
                                 np.column_stack((-self.rates, self.rates))))
        self._acc = np.concatenate(([b["accel"], b["turn_accel"]], acc)) / float(control_rate)
        self._kin = (model._f("constraint_basis"), model._f("ee_jacobian"), model._f("ee_position"))
        # eta = E x with x = [v, omega, q_dot_arm]
        self.E = np.eye(ne)
        self.E[:2, :2] = np.linalg.inv(model.to_vw)
        self.wheels = model.wheel_map @ self.E                    # wheel rates = wheels @ x, (2, ne)
        n = ne + 3
        self.P = np.diag(np.concatenate(([w["base"]] * 2, [w["arm"]] * n_arm, [w["slack"]] * 3)))
        self._A_task = np.zeros((3, n))
        self._A_task[:, ne:] = -np.eye(3)
        self._prev: np.ndarray | None = None
        self._t_prev = -math.inf
        self.solve_times: list[float] = []
        self.relaxed = 0
        """Steps solved without the acceleration limits (a damper needed more than they allow)."""

    # ------------------------------------------------------------------ the controller
    def initial_state(self) -> np.ndarray:
        """No internal state integrated by the driver (the last command is kept here)."""
        return np.zeros(0)

    def describe(self) -> dict:
        """The options, JSON-ready."""
        return {"type": "WholeBodyQP", "control_rate": 1.0 / self.T, "task_share": self.task_share,
                "K": self.K, "task_speed": self.task_speed, "orientation": self.orientation,
                "orientation_weight": self.orientation_weight if self.orientation else None, "weights": dict(self.weights), "posture": self.posture,
                "accel": [None if not math.isfinite(a) else float(a) for a in self.accel],
                "joint_damper": dict(self.joint_damper), "obstacle_damper": dict(self.obstacle_damper),
                "base": {k: (None if not math.isfinite(v) else v) for k, v in self.base.items()},
                "solver": self.solver, "rate_margin": self.rate_margin,
                "obstacles": 0 if self.collision is None else len(self.collision.obstacles),
                "collision_pairs": 0 if self.collision is None else len(self.collision.pairs),
                "relaxed_steps": self.relaxed}

    def __call__(self, t: float, q: np.ndarray, eta: np.ndarray, z: np.ndarray, ref: RefSample) -> ControlOutput:
        """The command at t: the ramp eta_c, eta_c_dot over the period (no torque level: tau_bar = 0)."""
        eta_c, eta_c_dot = self.command(q, eta, ref, t)
        e = np.zeros(0)
        return ControlOutput(tau_bar=np.zeros(self.model.n_eta), z_dot=e, eta_c=eta_c, eta_c_dot=eta_c_dot,
                             zeta=e, zeta_d=e)

    def command(self, q: np.ndarray, eta: np.ndarray, ref: RefSample, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Solve the step's QP: the commanded velocity eta_c and its rate eta_c_dot (the ramp whose
        mean over the period is the QP's solution; module docstring).

        Parameters
        ----------
        q, eta : ndarray
            The measured state.
        ref : RefSample
            The reference at t.
        t : float
            s; a time at or before the last call's starts a new run (the last command forgotten).

        Returns
        -------
        eta_c, eta_c_dot : (n_eta,) ndarray

        Raises
        ------
        mobman.control.qp.QpFailed
            If the QP has no solution.
        """
        m, T = self.model, self.T
        ne = m.n_eta
        q = np.asarray(q, dtype=float)
        if t <= self._t_prev or self._prev is None:       # a new run: start from the measured velocity
            self._prev = np.linalg.solve(self.E, np.asarray(eta, dtype=float))
            self.relaxed = 0
            self._q_nom = q[3:].copy() if self.q_nominal is None else self.q_nominal
            if self._chain is not None:
                self._R_hold = self._chain.frames(q)[-1, :3, :3].copy()
        self._t_prev = t
        basis, jacobian, position = self._kin                # the generated functions (q checked here)
        if q.shape != (m.nq,) or not np.all(np.isfinite(q)):
            raise ValueError(f"q: expected {m.nq} finite numbers, got {q!r:.80}")
        H = basis(q)
        JE = jacobian(q) @ H @ self.E
        fb = self.K * (ref.ee - position(q))                 # the feedback, at most task_speed
        size = math.sqrt(float(fb @ fb))
        if size > self.task_speed:
            fb *= self.task_speed / size
        v_task = ref.ee_vel + 0.5 * T * ref.ee_acc + fb
        n = ne + 3
        w = self.weights
        c = np.zeros(n)
        c[2:ne] = -w["arm"] * self.posture * (self._q_nom - q[3:])
        P = self.P
        if self._chain is not None:                         # the weighted orientation task
            frames = self._chain.frames(q)
            Jw = self._chain.angular_jacobian(frames) @ H @ self.E
            w_cmd = self.K * rotation_vector(self._R_hold @ frames[-1, :3, :3].T)
            wo = self.orientation_weight
            P = P.copy()
            P[:ne, :ne] += wo * Jw.T @ Jw
            c[:ne] -= wo * Jw.T @ w_cmd
        lb, ub, lb0, ub0 = self._bounds(q)
        A = self._A_task
        A[:, :ne] = JE
        rows, lo, hi = [A], [v_task], [v_task]
        if math.isfinite(self.wheel_rate):                  # the ramp's end inside the wheels' limit too
            W = np.zeros((2, n))
            W[:, :ne] = self.wheels
            rows.append(W)
            half = 0.5 * (self.wheels @ self._prev)
            lo.append((half - self.wheel_rate) / 1.5)
            hi.append((half + self.wheel_rate) / 1.5)
        if self.collision is not None:
            od = self.obstacle_damper
            dist = self.collision.evaluate(q, influence=od["influence"])
            if dist.d.size:
                G = np.zeros((dist.d.size, n))
                G[:, :ne] = dist.J @ H @ self.E
                gain = min(od["gain"], (od["influence"] - od["safety"]) / T)
                rows.append(G)
                lo.append(-gain * (dist.d - od["safety"]) / (od["influence"] - od["safety"]))
                hi.append(np.full(dist.d.size, np.inf))
        Aall = np.vstack(rows) if len(rows) > 1 else A
        c0 = time.perf_counter()
        lo_, hi_ = np.concatenate(lo), np.concatenate(hi)
        try:
            y = qp.solve(P, c, Aall, lo_, hi_, lb, ub, solver=self.solver)
        except qp.QpFailed:       # a damper the acceleration limits cannot obey in time: safety first
            self.relaxed += 1
            lba, uba = np.r_[lb[:2], lb0[2:]], np.r_[ub[:2], ub0[2:]]    # the base's stay (its servo's)
            try:
                y = qp.solve(P, c, Aall, lo_, hi_, lba, uba, solver=self.solver)
            except qp.QpFailed:   # the base too: it moves towards a pair faster than it can stop
                y = qp.solve(P, c, Aall, lo_, hi_, lb0, ub0, solver=self.solver)
        self.solve_times.append(time.perf_counter() - c0)
        x = y[:ne]
        step = x - self._prev
        self._prev = x.copy()
        return self.E @ (x - 0.5 * step), self.E @ (step / T)

    def _bounds(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The bounds on y with and without the acceleration limits (:func:`qp_bounds`)."""
        n = self.n_arm + 5
        lb, ub, lb0, ub0 = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
        jd = self.joint_damper
        qp_bounds(q, self._prev, self._speed, self._acc, self.range, jd["influence"], jd["safety"],
                  min(jd["gain"], (jd["influence"] - jd["safety"]) / self.T), lb, ub, lb0, ub0)
        return lb, ub, lb0, ub0


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """The rotation vector (axis times angle, rad) of a rotation matrix: the log map.

    Parameters
    ----------
    R : (3, 3) ndarray

    Returns
    -------
    (3,) ndarray
    """
    v = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = math.sqrt(float(v @ v))
    c = 0.5 * (float(np.trace(R)) - 1.0)
    angle = math.atan2(s, c)
    if s < 1e-12:
        return v if c > 0 else _half_turn(R)
    return v * (angle / s)


def _half_turn(R: np.ndarray) -> np.ndarray:
    """The rotation vector of a rotation by pi (its axis from R + I)."""
    B = 0.5 * (R + np.eye(3))
    k = int(np.argmax(np.diag(B)))
    axis = B[:, k] / math.sqrt(max(B[k, k], 1e-300))
    return math.pi * axis


@jit
def qp_bounds(q: np.ndarray, prev: np.ndarray, speed: np.ndarray, acc: np.ndarray, rng: np.ndarray,
              influence: float, safety: float, gain: float, lb: np.ndarray, ub: np.ndarray, lb0: np.ndarray,
              ub0: np.ndarray) -> None:
    """The bounds on y = [v, omega, q_dot_arm, s] (the module docstring's limits).

    Parameters
    ----------
    q : (nq,) ndarray
    prev : (n_x,) ndarray
        The last solution x(k-1) = [v, omega, q_dot_arm].
    speed : (n_x, 2) ndarray
        Each variable's speed range [lower, upper] (the base's reverse and forward speed, its
        turning rate, the joints' rate limits).
    acc : (n_x,) ndarray
        Each variable's largest change over the period (acceleration limit times T; inf: none).
    rng : (n_arm, 2) ndarray
        The joints' position ranges.
    influence, safety, gain : float
        The joint dampers' (gain capped at (influence - safety) / T).
    lb, ub : (n_x + 3,) ndarray
        Output; the slack is free.
    lb0, ub0 : (n_x + 3,) ndarray
        Output: the same without the acceleration limits (the QP's fallback).
    """
    nx = prev.size
    scale = gain / (influence - safety)
    for i in range(nx):
        lo, hi = speed[i, 0], speed[i, 1]
        lo = max(lo, (lo + 0.5 * prev[i]) / 1.5)                 # the ramp's end 1.5 x - 0.5 x_prev inside
        hi = min(hi, (hi + 0.5 * prev[i]) / 1.5)
        if i >= 2:                                                # the joint-limit velocity dampers
            j = i - 2
            rho = q[3 + j] - rng[j, 0]
            if rho < influence:
                lo = max(lo, min(-scale * (rho - safety), speed[i, 1]))
            rho = rng[j, 1] - q[3 + j]
            if rho < influence:
                hi = min(hi, max(scale * (rho - safety), speed[i, 0]))
        lb0[i], ub0[i] = lo, hi
        al, au = max(lo, prev[i] - acc[i]), min(hi, prev[i] + acc[i])
        if al <= au:                                              # else the range (damper) wins
            lo, hi = al, au
        lb[i], ub[i] = lo, hi
    for i in range(nx, lb.size):
        lb[i], ub[i] = -np.inf, np.inf
        lb0[i], ub0[i] = -np.inf, np.inf
