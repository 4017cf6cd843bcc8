"""The controllers' default options, each written once.

The constructors in :mod:`mobman.control` and the typed scenario configuration
(:mod:`mobman.scenarios.config`) both take their defaults from here, so a scenario that
leaves an option out runs exactly what the constructor would run without it.
"""

from __future__ import annotations

import math

import itertools

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["ROWS", "INVERSE", "DAMPING", "K", "K1", "GAMMA", "PARAMETER_SET", "SIGMA", "E_MODIFICATION",
           "DEAD_ZONE", "KP", "KZETA", "KI", "PRIORITY_K", "K_THETA", "W_SPEED", "W_HEADING", "W_YAW", "EPSILON",
           "ADAPTATION", "COMPOSITE_GAIN", "WINDUP_BAND", "ANTI_WINDUP", "FILTER_BANDWIDTH", "LAMBDA_MAX", "OBJECTIVE", "K_OBJECTIVE", "FD_ORDER", "RAMP", "K_SING",
           "MARGIN", "K_LIMIT", "VELOCITY_BANDWIDTH", "ADAPTATION_BANDWIDTH", "GAMMA_FLOOR", "SOFT_START", "SAMPLED_SHARE", "sampled_share", "ADAPTATION_RATIO", "HORIZON_SAMPLES", "HORIZON_CONTINUOUS",
           "SOFT_START_LIMITED", "TRACTION_FRICTION", "TRACTION_SHARE", "gamma_floors", "improved_gains", "soft_start",
           "traction_limits", "QP_TASK_SHARE", "QP_TASK_MAX", "QP_TASK_SPEED", "QP_ORIENTATION_WEIGHT", "QP_WEIGHTS",
           "QP_POSTURE", "QP_JOINT_DAMPER", "QP_OBSTACLE_DAMPER", "QP_SOLVER", "QP_RATE_MARGIN", "QP_ACCEL_TIME"]

# -- kinematic backstepping (BacksteppingKinematic, controller.rows/inverse/damping/K)
ROWS: tuple[str, ...] = ("x_dot", "y_dot", "x", "y", "z")
"""Task rows: base velocity (x_dot, y_dot) and end-effector position (x, y, z), all of them."""
INVERSE = "dls"
"""Inverse of the task Jacobian: damped least squares."""
DAMPING = 0.0
"""Damping of the DLS inverse (k)."""
K = 1.0
"""Gain of the end-effector rows."""

# -- torque levels (AdaptiveController, KnownParameterController; controller.K1, Gamma, ...)
K1 = 80.0
"""Velocity-error gain of the torque level (thesis Table 5.4)."""
GAMMA = 10.0
"""Adaptation gain (the SPD Gamma of p_hat_dot = -Gamma^-1 Y^T eta_e)."""
PARAMETER_SET = "minimal"
"""The parameters the adaptive law estimates."""
SIGMA = 0.0
"""sigma-modification (0: off)."""
E_MODIFICATION = False
"""e-modification: sigma scaled by |eta_e|."""
DEAD_ZONE = 0.0
"""No adaptation while |eta_e| <= dead_zone (0: off)."""
ADAPTATION = "gradient"
"""Update law: "gradient" (the tracking error only, Eq. 3.34) or "composite" (with the prediction error)."""
COMPOSITE_GAIN = 1.0
"""Weight kappa of the prediction error of the filtered torque (composite adaptation)."""
FILTER_BANDWIDTH = 5.0
"""Bandwidth lam (1/s) of the first-order filter lam / (s + lam) of composite adaptation."""
WINDUP_BAND = 0.01
"""Anti-windup: the update fades out over the last WINDUP_BAND share of an actuator's limit (a
wider band also slows the adaptation of a robot that works near its limits without reaching
them: 30 random references at 28 N m, the elbow holding up to 96 % of it, meet 2e-3 m on 30
with 0.01, on 27 with 0.2; benchmarks/random_references.py)."""
ANTI_WINDUP = True
"""The improved controller knows the scenario's actuator limits and pauses its adaptation at them."""

# -- the whole-body QP (WholeBodyQP; [controller] kind = "whole_body_qp")
QP_TASK_SHARE = 0.5
"""K T of the end-effector task: the share of the position error the next period removes
(1: dead-beat on the kinematic plant; docs/theory.md section 15), up to K = QP_TASK_MAX."""
QP_TASK_MAX = 50.0
"""The task gain's ceiling K <= QP_TASK_MAX (1/s): a quarter of the default servo's bandwidth
(0.2 x 1 kHz), so the outer loop stays slower than the loop that carries it out. Without it,
K = 0.5 / T = 500/s at 1 kHz drives panda-base-circle's wheels into their 6 N m limit on the
ideal plant and the start's 0.1 m takes 5 s to close (chattering; 50/s: see theory.md section 15)."""
QP_TASK_SPEED = 0.5
"""The task feedback's largest speed, m/s: a goal metres away is approached at 0.5 m/s, not at
K times its distance (which put every joint at its rate limit in the first period)."""
QP_ORIENTATION_WEIGHT = 1e3
"""w_o of the optional orientation task, per (rad/s)^2 (the arm's rates weigh 1, the position
task's slack 1e4 per (m/s)^2: position first, then orientation, then the rest). On
panda-base-circle: the start's orientation held to 1e-4 rad after 5 s (7e-3 rad with w_o = 10),
the EE at 5.9e-5 m."""
QP_WEIGHTS: dict[str, float] = {"base": 0.1, "arm": 1.0, "slack": 1e4}
"""The cost's weights: the base's (v, omega) (per (m/s)^2, (rad/s)^2), the arm joints' rates and
the task's slack (per (m/s)^2): the base moves before the arm stretches, the task holds unless a
limit forbids it."""
QP_POSTURE = 0.5
"""k, 1/s: the arm's rates are drawn to k (q_nominal - q) (its start) in the task's null space."""
QP_JOINT_DAMPER: dict[str, float] = {"influence": 0.3, "safety": 0.03, "gain": 1.0}
"""Joint position limits as velocity dampers (rad or m from a limit, 1/s): inside ``influence``
the rate towards the limit is at most gain (rho - safety) / (influence - safety)."""
QP_OBSTACLE_DAMPER: dict[str, float] = {"influence": 0.3, "safety": 0.03, "gain": 1.0}
"""Obstacles and self-collision pairs as velocity dampers (m, 1/s), as NEO has them."""
QP_ACCEL_TIME = 0.2
"""Without ``accel``, a joint's acceleration limit is its rate limit / QP_ACCEL_TIME (s): from rest
to full rate in 0.2 s (the Panda's 2.175 rad/s -> 10.9 rad/s^2; Franka documents 15). A joint
without a rate limit gets none. Without any, the first period jumps to the rate limits and the
servo's effort limits then clip a coupled demand: on TIAGo its light wrist reached 20 times its
rate limit on the ideal plant."""
QP_RATE_MARGIN = 0.02
"""The share of each rate and speed limit the QP leaves to the servo's overshoot."""
QP_SOLVER = "daqp"
"""The QP solver (:mod:`mobman.control.qp`)."""

# -- computed torque (ComputedTorqueController; controller.Kp, Kzeta, Ki)
KP = 1.0
"""Gain on the composite error r."""
KZETA = 1.0
"""Gain on the zeta error."""
KI = 0.0
"""Integral gain (0: no integral state)."""

# -- task priority (TaskPriorityKinematic; the [improved] table)
PRIORITY_K = 2.0
"""End-effector gain K of the primary task."""
K_THETA = 2.0
"""Heading gain of the secondary task."""
W_SPEED = 0.0
"""Weight of the base-speed row of the secondary task."""
W_HEADING = 1.0
"""Weight of the heading row of the secondary task."""
W_YAW = 1.0
"""Weight of the arm's world-yaw row of the secondary task."""
EPSILON = 0.05
"""Singular value below which the variable damping starts."""
LAMBDA_MAX = 0.05
"""Damping at a zero singular value."""
OBJECTIVE = "none"
"""Null-space objective."""
K_OBJECTIVE = 0.0
"""Gain of the null-space objective."""
FD_ORDER = 2
"""Order of the central difference for eta_c_dot (its step follows from the order)."""
RAMP = 0.0
"""Soft-start time in s (0: none)."""
K_SING = 5.0
"""Rate of the singularity barrier, 1/s (0: off): the end-effector task's smallest singular
value may approach MARGIN no faster than sigma_dot = -K_SING (sigma - MARGIN)."""
MARGIN = 2 * EPSILON
"""The singular value of the end-effector task the barrier keeps it above: twice the default
damping threshold, so that the damping never starts (docs/theory.md)."""

K_LIMIT = 5.0
"""Rate of the joint-limit barrier, 1/s (0: off): an arm joint may approach its range's margin
no faster than q_dot = -K_LIMIT (distance to the margin); it acts only on joints whose
RobotSpec gives a range."""

# -- the improved controller's gains from the robot (improved_gains; an [improved] table overrides)
VELOCITY_BANDWIDTH = 300.0
"""Bandwidth of the velocity loop, 1/s: K1 = VELOCITY_BANDWIDTH Mbar(q0)."""
ADAPTATION_BANDWIDTH = 10.0
"""Rate of the parameter error's decay along the reference, 1/s (sets Gamma); 30 times slower than
the velocity loop. 5/s before TIAGo: on its random circle ref22, where the run excites
directions the reference's average hardly does, 2.3e-3 m after 5 s at 5/s, 1.1e-3 m at 10/s
(7.0e-4 at 20/s); on the thesis robot 10/s is as good or better (ref00 at 28 N m 1.3e-4 m
against 2.5e-4, case2 after 40 s 6.0e-8 m against 7.6e-7)."""
GAMMA_FLOOR = 1e-3
"""Gamma's floor: it keeps Gamma positive definite in the directions the reference does not
excite, and bounds how fast the update may move where the run excites more than the reference
did. It is a share of the largest eigenvalue of the information in relative parameters
p_i / |p_nom,i| (:func:`gamma_floors`): a parameter's floor is GAMMA_FLOOR lam_rel / p_nom,i^2,
and never above GAMMA_FLOOR lam_max, the floor of the absolute information (that alone, the
rule before, floored every direction TIAGo's wrist inertias span, 47 of its 50: 2.5e-2 m left
after 5 s on tiago-reach at 300/s and 5/s; relative, 8.8e-4 m). A parameter error under
the floor decays at about ADAPTATION_BANDWIDTH lam / (lam + floor). A lower share is not the
default because of what it does at the limits: an absolute floor of 1e-6 locks the thesis
robot's random reference ref00 at 28 N m at the limit for 28.5 s (5.7 m; 2.5e-4 m with 1e-3)."""
SAMPLED_SHARE = 0.5
"""Sampled-data design: the velocity loop's a = T w_v is SAMPLED_SHARE of the largest a its
sampled loop holds (:func:`sampled_share`). Held over a period, tau = -K1(q) e with
K1(q) = w_v Mbar(q) moves the velocity error by e_k+1 = (1 - a) e_k (stable for a < 2), and with
d periods of measurement delay by e_k+1 = e_k - a e_k-d (stable for a < 2 sin(pi / (2 (2 d + 1))):
1 for d = 1). Half of it: a = 1 (deadbeat) without delay, 1/2 with one period; a margin of 2 to an
inertia that is off (the true one at least half the model's) and to the delay's bound
(docs/theory.md section 14)."""
ADAPTATION_RATIO = 10.0
"""The adaptation's bandwidth is at most the velocity loop's / ADAPTATION_RATIO (a time-scale
separation: the velocity loop settles before the estimates move; continuous time has 30)."""
HORIZON_SAMPLES = 2.0
"""Sampled-data design: the adaptation's horizon in control periods (adaptation_horizon =
HORIZON_SAMPLES T): the normalised update (:func:`mobman.control.adaptive.normalised_share`)
moves no direction of the estimates by more than 1 / HORIZON_SAMPLES of its error per sample."""
HORIZON_CONTINUOUS = 1.0
"""Continuous time: the adaptation's horizon in units of the velocity loop's time constant
(adaptation_horizon = HORIZON_CONTINUOUS / velocity bandwidth): the estimates never move faster
than the velocity loop settles, so the closed loop is not stiff where a run excites them far
more than the reference did (docs/theory.md)."""
SOFT_START = 0.5
"""Soft start of the improved controller without known actuator limits, s: it bounds the torque
peak (case1-z1: 601 N m against 2586 without it) and still meets the 2 s target."""
SOFT_START_LIMITED = 0.25
"""Soft start when the controller knows the actuator limits (and pauses its adaptation at them),
s: the limits bound the torque, a shorter start reaches the reference sooner (case1-z1 at 100
and 200 N m: EE error max after 2 s 8.8e-3 and 7.5e-3 m, against 1.25e-2 and 1.01e-2 with 0.5 s;
docs/theory.md section 13)."""

TRACTION_FRICTION = 0.5
"""Sampled-data design: the design friction mu_d between the driving wheels and the floor, for
the wheels' traction limit (:func:`traction_limits`). Rubber on a dry floor has 0.6-1.0 (MuJoCo's
default contact 1.0), less on a dusty, wet or polished one: 0.5 stays below what most floors carry."""
TRACTION_SHARE = 0.5
"""Sampled-data design: the share of the robot's weight the driving wheels carry, assumed (a
RobotSpec has no casters, and the share moves with the arm and under acceleration). Statically
it is 1 - |c_x| / d for a CoM c_x ahead of the axle and a caster at d (all of it with the CoM over
the axle), but the wheels' load drops while the base and the arm accelerate: on case1-z1 on
MuJoCo at 200 Hz (static 186 N a wheel) to 109 N in the run that tracks, and to 0 where the
wheels pushed at 47 N m (docs/theory.md section 14). Half of the weight."""


def sampled_share(delay_steps: int = 0) -> float:
    """a = T w_v of the sampled velocity loop: SAMPLED_SHARE of its stability bound with
    ``delay_steps`` periods of measurement delay, 2 sin(pi / (2 (2 d + 1))).

    Parameters
    ----------
    delay_steps : int
        d >= 0.

    Returns
    -------
    float
        1 for d = 0, 0.5 for d = 1, 0.309 for d = 2.
    """
    d = int(delay_steps)
    if d < 0:
        raise ValueError(f"delay_steps: expected a non-negative integer, got {delay_steps!r}")
    return SAMPLED_SHARE * 2.0 * math.sin(math.pi / (2 * (2 * d + 1)))


def traction_limits(robot, friction: float = TRACTION_FRICTION, share: float = TRACTION_SHARE) -> np.ndarray:
    """The sampled design's limit on the actuator torques: the driving wheels' traction.

    tau_w_max = mu_d s m g R / 2 on each of the two wheels (m the robot's whole mass, base and
    arm, g its gravity, R the wheel radius, s the share of the weight on the driving wheels,
    shared by the two), none on the arm's joints. A sampled controller asks a wheel for more
    than traction carries, the wheel slips, and a slipping wheel meets only its own spin
    inertia: the wheels' sampled loop gain T lambda_max(K1_w) / I_w then passes its bound 2
    (docs/theory.md section 14). Inside traction the wheel rolls and moves the whole robot.

    Parameters
    ----------
    robot : RobotSpec
        The controller's robot.
    friction : float
        mu_d > 0 (default TRACTION_FRICTION).
    share : float
        s in (0, 1] (default TRACTION_SHARE).

    Returns
    -------
    (2 + n,) ndarray
        [tau_w_max, tau_w_max, inf, ...] in mobman's actuator order (N m).

    Raises
    ------
    ValueError
        A friction or share out of range, or a robot without gravity (no traction to derive).
    """
    if not (np.isfinite(friction) and friction > 0):
        raise ValueError(f"traction_friction: expected a positive number, got {friction}")
    if not (np.isfinite(share) and 0 < share <= 1):
        raise ValueError(f"traction_share: expected a number in (0, 1], got {share}")
    mass = robot.base.mass + sum(link.mass for link in robot.links)
    tau = float(friction) * float(share) * mass * robot.gravity * robot.base.wheel_radius / 2.0
    if not tau > 0:
        raise ValueError(f"traction: robot {robot.name!r} has gravity {robot.gravity}: no traction to derive "
                         "(give improved.traction a number of N m, or 'off')")
    return np.array([tau, tau] + [np.inf] * len(robot.links))

def soft_start(saturation=None) -> float:
    """The improved controller's soft start: SOFT_START, or SOFT_START_LIMITED when it knows
    actuator limits.

    Parameters
    ----------
    saturation : float or array_like, optional
        The limits the controller knows (None: none).

    Returns
    -------
    float
        The ramp time in s.
    """
    return SOFT_START if saturation is None else SOFT_START_LIMITED


def improved_gains(model, kinematic, q0, t_final: float, *, parameter_set: str = PARAMETER_SET,
                   saturation=None, n_samples: int = 121, velocity_bandwidth: float = VELOCITY_BANDWIDTH,
                   adaptation_bandwidth: float = ADAPTATION_BANDWIDTH, control_rate: float | None = None,
                   schedule: bool = True, delay_steps: int = 0) -> dict:
    """K1, Gamma, the adaptation's horizon and the soft start of the improved controller, from the
    robot, the reference and the control period.

    The rule (docs/theory.md, "Default gains"):

    - The velocity bandwidth w_v = VELOCITY_BANDWIDTH, and sampled every T = 1 / control_rate at
      most :func:`sampled_share` / T (1 / T, or 0.5 / T with a period of delay); the adaptation's w_a = ADAPTATION_BANDWIDTH, at most
      w_v / ADAPTATION_RATIO (the adaptation stays slower than the velocity loop).
    - K1(q) = w_v Mbar(q) (``schedule``; else the constant w_v Mbar(q0)): every mode of the
      velocity loop gets the same bandwidth, whatever its inertia (a turning wheel pair and an
      arm joint differ by 50x) and wherever the robot is (TIAGo's wrist inertia drops 31x along
      tiago-reach: with a constant K1 its mode's bandwidth rises 31x, past what a period holds).
    - Gamma = ADAPTATION_BANDWIDTH^-1 (mean_k Y_k^T K1^-1 Y_k + diag(floors)): with
      eta_e ~ K1^-1 Y p_tilde, p_tilde_dot = -Gamma^-1 Y^T eta_e decays at about
      ADAPTATION_BANDWIDTH along the reference; the floors (:func:`gamma_floors`) are
      GAMMA_FLOOR of the largest eigenvalue in parameters relative to the model's own. Y_k is
      the regressor at the states of the kinematic level run on the reference (q_dot = H
      eta_c, fixed-step RK4 over the span), with eta_r = eta_c and eta_r_dot its difference
      quotient.
    - adaptation_horizon = HORIZON_SAMPLES T sampled, HORIZON_CONTINUOUS / w_v in continuous
      time: the normalised update (:func:`mobman.control.adaptive.normalised_share`) keeps the
      estimates' fastest rate under 1 / horizon.
    - ramp = SOFT_START without actuator limits, SOFT_START_LIMITED with them (the controller
      knows them and pauses its adaptation at them, :func:`mobman.control.adaptive.saturation_share`;
      the limits, not the ramp, then bound the torque).

    Parameters
    ----------
    model : Model
        The controller's model (its nominal parameters: a design model, not estimates).
    kinematic : TaskPriorityKinematic
        The kinematic level (its ramp is ignored here).
    q0 : (nq,) array_like
    t_final : float
    parameter_set : str
    saturation : float or (n_eta,) array_like, optional
        Actuator limits (None: unlimited); only whether there are any sets the soft start.
    n_samples : int
        Regressor samples along the reference.
    velocity_bandwidth, adaptation_bandwidth : float
        The rule's two rates in continuous time, 1/s (positive; defaults VELOCITY_BANDWIDTH,
        ADAPTATION_BANDWIDTH).
    control_rate : float, optional
        Hz: the controller runs sampled every 1 / control_rate s (None: continuous time).
    schedule : bool
        K1 scheduled on Mbar(q) (the controller's ``gain_bandwidth``), else constant.
    delay_steps : int
        The measurement delay of the sampled controller, in periods.

    Returns
    -------
    dict
        ``K1`` ((n_eta, n_eta) ndarray), ``Gamma`` ((n_p, n_p) ndarray), ``adaptation_horizon``
        (float, s), ``ramp`` (float), ``velocity_bandwidth`` and ``adaptation_bandwidth`` (the
        rates used, 1/s), ``gain_bandwidth`` (w_v if scheduled, else 0).
    """
    q0 = np.asarray(q0, dtype=float)
    if q0.shape != (model.nq,):
        raise ValueError(f"q0: expected {model.nq} numbers, got {q0.size}")
    if not (np.isfinite(t_final) and t_final >= 0):
        raise ValueError(f"t_final: expected a non-negative number, got {t_final}")
    for name, val in (("velocity_bandwidth", velocity_bandwidth), ("adaptation_bandwidth", adaptation_bandwidth),
                      ("control_rate", 1.0 if control_rate is None else control_rate)):
        if not (np.isfinite(val) and val > 0):
            raise ValueError(f"{name}: expected a positive number, got {val}")
    if control_rate is not None:
        period = 1.0 / float(control_rate)
        w_v = min(float(velocity_bandwidth), sampled_share(delay_steps) / period)
        horizon = HORIZON_SAMPLES * period
    else:
        w_v = float(velocity_bandwidth)
        horizon = HORIZON_CONTINUOUS / w_v
    adaptation_bandwidth = min(float(adaptation_bandwidth), w_v / ADAPTATION_RATIO)
    velocity_bandwidth = w_v
    n = model.n_eta
    Mb0 = model.reduced_dynamics(q0, np.zeros(n))[0]
    K1 = velocity_bandwidth * 0.5 * (Mb0 + Mb0.T)
    K1_inv = np.linalg.inv(K1)
    # the kinematic level on the reference (no soft start): states, eta_c, its difference quotient
    span = max(float(t_final), 1e-3)
    ts = np.linspace(0.0, span, n_samples)
    f = kinematic.velocity_unramped
    qs, es = [q0.copy()], [f(q0, 0.0)]
    for a, b in itertools.pairwise(ts):
        q, h = qs[-1], b - a
        m = max(1, int(np.ceil(h / 0.1)))
        dt = h / m
        for k in range(m):
            t = a + k * dt
            k1 = model.constraint_basis(q) @ f(q, t)
            k2 = model.constraint_basis(q + dt / 2 * k1) @ f(q + dt / 2 * k1, t + dt / 2)
            k3 = model.constraint_basis(q + dt / 2 * k2) @ f(q + dt / 2 * k2, t + dt / 2)
            k4 = model.constraint_basis(q + dt * k3) @ f(q + dt * k3, t + dt)
            q = q + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        qs.append(q)
        es.append(f(q, b))
    # a kinematic level that leaves the finite numbers along the reference (an extreme gain) is
    # sampled up to there: the run itself then says what it does
    n_ok = next((i for i, (q, e) in enumerate(zip(qs, es)) if not (np.all(np.isfinite(q)) and np.all(np.isfinite(e)))),
                len(qs))
    qs, es, ts = qs[:max(n_ok, 1)], es[:max(n_ok, 1)], ts[:max(n_ok, 1)]
    if not (np.all(np.isfinite(qs[0])) and np.all(np.isfinite(es[0]))):
        raise ValueError("improved: the kinematic level's command at the initial state is not finite "
                         "(check the [improved] gains)")
    es = np.array(es)
    ed = np.gradient(es, ts, axis=0) if len(ts) > 1 else np.zeros_like(es)
    info = 0.0
    for q, e, d in zip(qs, es, ed):
        Y = model.regressor(q, e, e, d, parameter_set)
        if schedule:
            Mb = model.reduced_mass(q)
            K1_inv = np.linalg.inv(velocity_bandwidth * 0.5 * (Mb + Mb.T))
        info = info + Y.T @ K1_inv @ Y
    info = 0.5 * (info + np.transpose(info)) / len(qs)
    floors = gamma_floors(info, model.parameter_vector(parameter_set), GAMMA_FLOOR)
    Gamma = (info + np.diag(floors)) / adaptation_bandwidth
    return {"K1": K1, "Gamma": Gamma, "adaptation_horizon": horizon, "ramp": soft_start(saturation),
            "velocity_bandwidth": velocity_bandwidth, "adaptation_bandwidth": adaptation_bandwidth,
            "gain_bandwidth": velocity_bandwidth if schedule else 0.0}


def gamma_floors(info: ArrayLike, p_nominal: ArrayLike, share: float = GAMMA_FLOOR) -> np.ndarray:
    """The floor Gamma adds to each parameter's diagonal, in relative parameters.

    With r_i = p_i / |p_nominal,i| the information is P info P (P = diag |p_nominal|), and an
    error of every parameter by its own size weighs as much as any other. The floor is ``share``
    of that matrix's largest eigenvalue lam_rel, in r: ``share lam_rel / p_nominal,i^2`` in p.
    It is never more than the floor of the absolute information, ``share lam_max(info)``, which
    is also the floor of a parameter whose nominal value is 0 (its relative error is undefined),
    and never less than 1e-12 of that (Gamma stays invertible in double precision; 1e-9 when
    nothing is excited).

    Parameters
    ----------
    info : (n_p, n_p) array_like
        The symmetric positive semi-definite information, mean_k Y_k^T K1^-1 Y_k.
    p_nominal : (n_p,) array_like
        The model's parameters in the same set (the scale of each parameter's error).
    share : float
        The floor's share of the largest eigenvalue (default GAMMA_FLOOR).

    Returns
    -------
    (n_p,) ndarray
        The floors, positive.

    Raises
    ------
    ValueError
        Shapes that do not match, or a share that is not positive.
    """
    info = np.asarray(info, dtype=float)
    p = np.abs(np.asarray(p_nominal, dtype=float)).ravel()
    if info.ndim != 2 or info.shape != (p.size, p.size):
        raise ValueError(f"info: expected a ({p.size}, {p.size}) matrix, got shape {info.shape}")
    if not (np.isfinite(share) and share > 0):
        raise ValueError(f"share: expected a positive number, got {share}")
    ceiling = max(share * float(np.linalg.eigvalsh(info)[-1]), 1e-9)
    floors = np.full(p.size, ceiling)
    nz = p > 0
    lam_rel = float(np.linalg.eigvalsh(info[np.ix_(nz, nz)] * np.outer(p[nz], p[nz]))[-1]) if nz.any() else 0.0
    if lam_rel > 0:
        floors[nz] = np.clip(share * lam_rel / p[nz] ** 2, 1e-12 * ceiling, ceiling)
    return floors
