"""Command interfaces: what the controller sends the robot at each control sample.

``"torque"`` (the default): actuator torques, held over the period (:mod:`mobman.sim.sampled`).

``"velocity"``: velocity setpoints, as a real robot's velocity interface takes them (TIAGo's
whole-body controller sends its base (v, omega) and its arm joint velocities at 100 Hz). The
controller's kinematic level is the command: eta_c, with eta_c_dot as its feed-forward (the
setpoint moves as eta_c + (t - t_k) eta_c_dot between samples); its torque level does not run
and its estimates stay where they started. A modelled low-level servo (:class:`ServoPlant`)
carries the setpoints out on any plant, every 1 / servo_rate s:

1. the base's (v, omega) of the setpoint, limited in speed and acceleration; after
   ``timeout`` s without a command, the setpoint is zero (the diff-drive controller's
   watchdog);
2. the actuators' rates w_s = (H^T B)^T eta_s (wheels and joints), clipped to their rate
   limits;
3. a PI velocity loop per actuator with acceleration feed-forward, decoupled by the
   actuator-space inertia M_a = A^-1 Mbar(q) A^-T (A = H^T B, the model's nominal
   parameters): tau = M_a (a + w e + w^2 / 4 integral(e)), e = w_s - w_a. Every actuator's
   loop is then critically damped, both poles at w / 2 (:func:`servo_step_response` is its
   step response). Inside the effort limits by :func:`limit_effort`: the integral's part kept,
   the acceleration's part scaled as a whole; the integrals stop growing while it is scaled. (Loops on the diagonal of M_a alone are unstable on a differential drive: a wheel's
   torque moves the whole base, and on the thesis robot the loop's largest mode is 22.6 times
   the diagonal's, past what a tick holds at w = 0.2 servo_rate. A real drive's rotor inertia
   behind its gear decouples its joint; the model has none.)

The torques it applies are the run's recorded tau.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["COMMANDS", "SERVO_RATE", "SERVO_SHARE", "TIMEOUT", "TIAGO_BASE", "Interface", "ServoPlant",
           "base_limits", "limit_effort", "servo_step_response"]

COMMANDS = ("torque", "velocity")
"""The command interfaces."""
SERVO_RATE = 1000.0
"""The low-level servo's default rate, Hz (joint drives run their velocity loops at 1 kHz or faster)."""
SERVO_SHARE = 0.2
"""The servo loop's bandwidth w = SERVO_SHARE servo_rate (1/s): a = w / servo_rate = 0.2 per
tick, 10x inside the sampled loop's limit of 2."""
TIMEOUT = 0.25
"""The base's command timeout, s (TIAGo's cmd_vel_timeout)."""
TIAGO_BASE = {"speed": 1.0, "reverse": 0.2, "turn": math.radians(120.0), "accel": 1.0,
              "turn_accel": math.radians(120.0), "timeout": 0.25}
"""TIAGo's base limits, from PAL's own diff-drive controller configuration (pal-robotics/pmb2_robot,
pmb2_controller_configuration/config/mobile_base_controller.yaml): linear max_velocity 1.0 m/s,
min_velocity -0.2 m/s, max_acceleration 1.0 m/s^2; angular max_velocity and max_acceleration
120 degrees (/s, /s^2); cmd_vel_timeout 0.25 s."""


@dataclass(frozen=True, kw_only=True)
class Interface:
    """A command interface and its servo (see the module docstring).

    Parameters
    ----------
    command : {"torque", "velocity"}
    servo_rate : float
        Hz, at least the control rate; its period divides the control period.
    servo_bandwidth : float, optional
        w, 1/s (default SERVO_SHARE servo_rate).
    speed, reverse, turn : float, optional
        The base's largest forward and backward speed (m/s) and turning rate (rad/s); None:
        from the robot (:func:`base_limits`).
    accel, turn_accel : float, optional
        The base's largest linear (m/s^2) and angular (rad/s^2) acceleration; None: from the robot.
    timeout : float, optional
        s without a command after which the base's setpoint is zero (default TIMEOUT; from the robot).
    """

    command: str = "torque"
    servo_rate: float = SERVO_RATE
    servo_bandwidth: float | None = None
    speed: float | None = None
    reverse: float | None = None
    turn: float | None = None
    accel: float | None = None
    turn_accel: float | None = None
    timeout: float | None = None

    def __post_init__(self) -> None:
        errors = []
        if self.command not in COMMANDS:
            errors.append(f"interface.command: expected one of {', '.join(COMMANDS)}, got {self.command!r}")
        for name in ("servo_rate", "servo_bandwidth", "timeout"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                errors.append(f"interface.{name}: expected a positive number, got {v!r}")
        for name in ("speed", "reverse", "turn", "accel", "turn_accel"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and not math.isnan(v) and v >= 0):
                errors.append(f"interface.{name}: expected a non-negative number (a limit), got {v!r}")
        if errors:
            raise ValueError("; ".join(errors))

    def check_rate(self, control_rate: float | None) -> None:
        """Raise ValueError unless the servo can serve ``control_rate`` (Hz; None: continuous).

        Parameters
        ----------
        control_rate : float or None
        """
        if self.command == "torque":
            return
        if control_rate is None:
            raise ValueError("interface.command: 'velocity' needs a sampled controller ([sim] control_rate)")
        if self.servo_rate < control_rate * (1 - 1e-9):
            raise ValueError(f"interface.servo_rate: expected at least the control rate {control_rate:g} Hz, "
                             f"got {self.servo_rate:g} Hz")
        n = self.servo_rate / control_rate
        if abs(n - round(n)) > 1e-6 * n:
            raise ValueError(f"interface.servo_rate: expected a whole multiple of the control rate "
                             f"{control_rate:g} Hz, got {self.servo_rate:g} Hz")

    def describe(self, robot: Any = None) -> dict:
        """The interface as it runs (limits resolved from ``robot``), for the metadata."""
        if self.command == "torque":
            return {"command": "torque"}
        lim = base_limits(robot, self)
        return {"command": self.command, "servo_rate": float(self.servo_rate),
                "servo_bandwidth": float(self.bandwidth), "hold": "first-order (eta_c + (t - t_k) eta_c_dot)",
                "base": {k: (None if not math.isfinite(v) else float(v)) for k, v in lim.items()}}

    @property
    def bandwidth(self) -> float:
        """The servo loop's w, 1/s."""
        return float(self.servo_bandwidth) if self.servo_bandwidth is not None else SERVO_SHARE * self.servo_rate


def base_limits(robot: Any, iface: Interface) -> dict[str, float]:
    """The base's limits: the interface's where given, else the robot's.

    TIAGo (a robot named "tiago"): :data:`TIAGO_BASE`. Other robots: the speed and turning
    rate the wheels' rate limit allows (v = r w_max, omega = r w_max / D), no acceleration
    limit (inf), timeout :data:`TIMEOUT`.

    Parameters
    ----------
    robot : RobotSpec or None
    iface : Interface

    Returns
    -------
    dict
        ``speed``, ``reverse``, ``turn``, ``accel``, ``turn_accel``, ``timeout`` (inf: none).
    """
    inf = math.inf
    own = {"speed": inf, "reverse": inf, "turn": inf, "accel": inf, "turn_accel": inf, "timeout": TIMEOUT}
    if robot is not None and getattr(robot, "name", "") == "tiago":
        own = dict(TIAGO_BASE)
    elif robot is not None and getattr(robot.base, "wheel_velocity_limit", None) is not None:
        w, r, d = robot.base.wheel_velocity_limit, robot.base.wheel_radius, robot.base.half_track
        own.update(speed=r * w, reverse=r * w, turn=r * w / d)
    return {k: float(getattr(iface, k)) if getattr(iface, k) is not None else float(v) for k, v in own.items()}


def servo_step_response(t: np.ndarray, w: float) -> np.ndarray:
    """The servo loop's velocity response to a unit step of its setpoint, continuous time, on a
    pure inertia: 1 - exp(-a t) (1 - a t), a = w / 2 (the closed loop (w s + w^2/4) / (s + w/2)^2).

    Parameters
    ----------
    t : ndarray
        s, >= 0.
    w : float
        The servo's bandwidth, 1/s.

    Returns
    -------
    ndarray
    """
    a = 0.5 * float(w)
    t = np.asarray(t, dtype=float)
    return 1.0 - np.exp(-a * t) * (1.0 - a * t)


def limit_effort(hold: np.ndarray, motion: np.ndarray, effort: np.ndarray) -> tuple[np.ndarray, float]:
    """The servo's torques inside the effort limits: the integral's part ``hold`` (what holds the
    robot up) kept, the acceleration's part ``motion`` scaled by the largest s in [0, 1] that keeps
    every actuator inside its limit, then clipped.

    Scaling the coupled demand as a whole keeps its direction: clipping each actuator alone breaks
    the decoupling M_a makes, and the actuators left unclipped then get another joint's share (on
    TIAGo a light wrist joint reached 20 times its rate limit while the shoulder was clipped).

    Parameters
    ----------
    hold, motion : (n,) ndarray
        N m (N).
    effort : (n,) ndarray
        The limits (inf: none).

    Returns
    -------
    tau : (n,) ndarray
    s : float
    """
    raw = hold + motion
    if np.all(np.abs(raw) <= effort):
        return raw, 1.0
    room = effort - np.sign(motion) * hold
    moving = np.abs(motion) > 0
    s = float(np.clip(np.min(np.where(moving, np.maximum(room, 0.0) / np.where(moving, np.abs(motion), 1.0),
                                      np.inf)), 0.0, 1.0))
    return np.clip(hold + s * motion, -effort, effort), s


class ServoPlant:
    """A plant behind the velocity interface: :class:`~mobman.sim.sampled.SampledPlant`'s
    protocol, with ``command(t, eta_c, eta_c_dot)`` in place of ``hold`` (module docstring).

    Parameters
    ----------
    inner : SampledPlant
        The plant the servo drives (the ideal plant or MuJoCo).
    model : Model
        The robot's model: H, H^T B and the nominal Mbar(q) the servo's gains use.
    iface : Interface
    effort : (n_eta,) ndarray
        The actuators' effort limits (inf: none).
    n_out : int
        Output samples (the recorded torques).
    """

    def __init__(self, inner: Any, model: Any, iface: Interface, *, effort: np.ndarray, n_out: int) -> None:
        self.inner, self.model, self.iface = inner, model, iface
        self.nq, self.ne = inner.nq, inner.ne
        ne = self.ne
        self.period = 1.0 / float(iface.servo_rate)
        self.w = iface.bandwidth
        self.effort = np.broadcast_to(np.asarray(effort, dtype=float), (ne,)).copy()
        robot = getattr(model, "robot", None)
        rates = robot.velocity_limits() if robot is not None else np.full(ne, np.inf)
        self.rates = np.asarray(rates, dtype=float) if np.size(rates) == ne else np.full(ne, np.inf)
        self.lim = base_limits(robot, iface)
        self.taus = np.zeros((n_out, ne))
        self.base_cmd = np.zeros((n_out, 2))
        self._cmd = np.zeros(ne)
        self._cmd_dot = np.zeros(ne)
        self._t_cmd = 0.0
        self._vw = np.zeros(2)          # the base's limited (v, omega) setpoint
        self._integral = np.zeros(ne)
        self._tau = np.zeros(ne)

    # -- the protocol, delegated
    @property
    def evaluations(self) -> int:
        """Right-hand-side calls or engine steps of the plant inside."""
        return int(self.inner.evaluations)

    def reset(self, q0: np.ndarray, eta0: np.ndarray) -> None:
        """Put the plant at (q0, eta0), the servo at rest."""
        self.inner.reset(q0, eta0)
        self._integral[:] = 0.0
        x = self.inner.reading()
        self._vw = self._base_map(x[:self.nq]) @ x[self.nq:self.nq + 2]
        self._cmd = np.array(x[self.nq:], dtype=float)

    def reading(self) -> np.ndarray:
        """What the sensors read now, [q, eta]."""
        return self.inner.reading()

    def state(self) -> np.ndarray:
        """The plant's state now, [q, eta]."""
        return self.inner.state()

    def hold(self, tau: np.ndarray) -> None:
        """Not used: the velocity interface takes :meth:`command`."""
        raise TypeError("the velocity interface takes velocity commands, not torques")

    def command(self, t: float, eta_c: np.ndarray, eta_c_dot: np.ndarray) -> None:
        """The controller's command at t: the setpoint eta_c and its rate eta_c_dot."""
        self._cmd = np.array(eta_c, dtype=float)
        self._cmd_dot = np.array(eta_c_dot, dtype=float)
        self._t_cmd = float(t)

    def record(self, k: int) -> None:
        """Record the torques the servo applies now (tau) and the base's limited setpoint."""
        self.taus[k] = self._tau
        self.base_cmd[k] = self._vw
        self.inner.record(k)

    # -- the servo
    def _base_map(self, q: np.ndarray) -> np.ndarray:
        """(v, omega) = S eta[:2]: the base's velocity in its own frame from its eta components."""
        H = self.model.constraint_basis(q)
        c, s = math.cos(q[2]), math.sin(q[2])
        return np.array([[c, s, 0.0], [0.0, 0.0, 1.0]]) @ H[:3, :2]

    def _setpoint(self, t: float, q: np.ndarray) -> np.ndarray:
        lim, h = self.lim, self.period
        if t - self._t_cmd > lim["timeout"]:
            eta_s = np.zeros(self.ne)
        else:
            eta_s = self._cmd + (t - self._t_cmd) * self._cmd_dot
        S = self._base_map(q)
        v, om = S @ eta_s[:2]
        v = min(max(v, -lim["reverse"]), lim["speed"])
        om = min(max(om, -lim["turn"]), lim["turn"])
        dv, dom = lim["accel"] * h, lim["turn_accel"] * h
        v = min(max(v, self._vw[0] - dv), self._vw[0] + dv)
        om = min(max(om, self._vw[1] - dom), self._vw[1] + dom)
        self._vw = np.array([v, om])
        eta_s[:2] = np.linalg.solve(S, self._vw)
        return eta_s

    def advance(self, t0: float, t1: float) -> None:
        """Advance from t0 to t1 s, the servo acting every servo period; raises what the plant raises."""
        n = max(1, int(math.ceil((t1 - t0) / self.period * (1 - 1e-9))))
        h = (t1 - t0) / n
        nq, ne, w = self.nq, self.ne, self.w
        m = self.model
        for i in range(n):
            t = t0 + i * h
            x = self.inner.reading()
            q, eta = x[:nq], x[nq:nq + ne]
            A = np.asarray(m.reduced_input_map(q), dtype=float)     # H^T B: tau_bar = A tau, rates = A^T eta
            Ainv = np.linalg.inv(A)
            Mb = m.reduced_mass(q)
            mass = Ainv @ Mb @ Ainv.T                                # the actuator-space inertia
            eta_s = self._setpoint(t, q)
            rate_s = np.clip(A.T @ eta_s, -self.rates, self.rates)
            acc = A.T @ (self._cmd_dot if t - self._t_cmd <= self.lim["timeout"] else np.zeros(ne))
            e = rate_s - A.T @ eta
            hold = mass @ (0.25 * w * w * self._integral)
            motion = mass @ (acc + w * e)
            tau, scale = limit_effort(hold, motion, self.effort)
            raw = hold + motion
            free = (scale == 1.0) & ((tau == raw) | (np.sign(e) != np.sign(raw)))   # no wind-up at a limit
            self._integral = self._integral + np.where(free, h * e, 0.0)
            self._tau = tau
            self.inner.hold(tau)
            self.inner.advance(t, t + h)
