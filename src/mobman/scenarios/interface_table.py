"""The typed [interface] table: the command interface of a sampled run (part of
:mod:`mobman.scenarios.config`, which re-exports it; the servo is :mod:`mobman.sim.interface`'s)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from mobman.scenarios import schema as S
from mobman.scenarios.schema import Table, option as _opt
from mobman.sim import interface as I

__all__ = ["InterfaceConfig"]


@dataclass(frozen=True, kw_only=True)
class InterfaceConfig(Table):
    """[interface]: what the controller sends the robot (:class:`mobman.sim.interface.Interface`).

    Parameters
    ----------
    command : {"torque", "velocity"}
        Actuator torques (default) or velocity setpoints carried out by a modelled servo.
    servo_rate : float
        The servo's rate, Hz (default 1000): at least [sim] control_rate, a whole multiple of it.
    servo_bandwidth : float, optional
        The servo loop's bandwidth, 1/s (default 0.2 servo_rate).
    speed, reverse, turn : float, optional
        The base's forward and backward speed (m/s) and turning rate (rad/s) limits, >= 0
        (default: the robot's, :func:`mobman.sim.interface.base_limits`).
    accel, turn_accel : float, optional
        The base's acceleration limits, m/s^2 and rad/s^2, >= 0 (default: the robot's).
    timeout : float, optional
        s without a command after which the base stops, > 0 (default: the robot's, 0.25).
    """

    PATH: ClassVar[str] = "interface"
    command: str = _opt(S.string(choices=I.COMMANDS), "torque")
    servo_rate: float = _opt(S.number(gt=0), I.SERVO_RATE)
    servo_bandwidth: float | None = _opt(S.number(gt=0))
    speed: float | None = _opt(S.number(lo=0))
    reverse: float | None = _opt(S.number(lo=0))
    turn: float | None = _opt(S.number(lo=0))
    accel: float | None = _opt(S.number(lo=0))
    turn_accel: float | None = _opt(S.number(lo=0))
    timeout: float | None = _opt(S.number(gt=0))

    def interface(self) -> I.Interface:
        """The run-time :class:`~mobman.sim.interface.Interface`."""
        return I.Interface(**{k: v for k, v in self.to_dict().items()})
