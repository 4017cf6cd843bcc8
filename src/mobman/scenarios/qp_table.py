"""The typed [controller] table of kind ``whole_body_qp`` (part of :mod:`mobman.scenarios.config`,
which registers it; the controller is :class:`mobman.control.wholebody.WholeBodyQP`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Mapping

from mobman.control import defaults as D
from mobman.control.qp import SOLVERS
from mobman.scenarios import schema as S
from mobman.scenarios.schema import Table, option as _opt

__all__ = ["WholeBodyQpConfig"]

_POS = S.number(gt=0)


@dataclass(frozen=True, kw_only=True)
class WholeBodyQpConfig(Table):
    """[controller] of kind ``whole_body_qp``: one QP per control step (needs [sim] control_rate).

    Parameters
    ----------
    kind : "whole_body_qp"
    task_share : float
        K T of the end-effector task, in (0, 1] (default 0.5).
    task_max : float
        The task gain's ceiling, 1/s (default 50): K = min(task_share / T, task_max).
    task_speed : float
        The task feedback's largest speed, m/s (default 0.5).
    orientation : "hold", optional
        Keep the end effector's orientation at the start's, weighted by ``orientation_weight``
        (default 1000; the position task comes first).
    weights : table, optional
        ``base``, ``arm``, ``slack`` (default :data:`mobman.control.defaults.QP_WEIGHTS`).
    posture : float
        The arm's pull to its start, 1/s (default 0.5; 0: none).
    q_nominal : array, optional
        The arm's nominal configuration (default: the start).
    accel : float or array, optional
        The arm joints' acceleration limits (rad/s^2 or m/s^2; default: each joint's rate limit /
        0.2 s).
    joint_damper, obstacle_damper : table, optional
        ``influence``, ``safety``, ``gain`` of the velocity dampers.
    solver : {"daqp", "proxqp", "quadprog", "osqp"}
    self_collision : bool
        Keep the robot's own links apart too, where its geometry allows (default true; the
        obstacles of ``[[scene.obstacles]]`` are always avoided).
    rate_margin : float
        The share of each rate limit the QP leaves unused, in [0, 0.5) (default 0.02): the servo of
        a dynamic plant overshoots a setpoint at the limit by about that much.
    """

    PATH: ClassVar[str] = "controller"
    kind: str = _opt(S.string(choices=("whole_body_qp",)), "whole_body_qp")
    task_share: float = _opt(S.number(gt=0, hi=1), D.QP_TASK_SHARE)
    task_max: float = _opt(S.number(gt=0), D.QP_TASK_MAX)
    task_speed: float = _opt(S.number(gt=0), D.QP_TASK_SPEED)
    orientation: str | None = _opt(S.string(choices=("hold",)))
    orientation_weight: float = _opt(S.number(gt=0), D.QP_ORIENTATION_WEIGHT)
    weights: Mapping[str, float] | None = _opt(S.numbers_table("a table of numbers (base, arm, slack)"))
    posture: float = _opt(S.number(lo=0), D.QP_POSTURE)
    q_nominal: tuple[float, ...] | None = _opt(S.array(S.number(), min_len=1))
    accel: float | tuple[float, ...] | None = _opt(S.either(_POS, S.array(_POS, min_len=1),
                                                            what="a positive number or an array of them"))
    joint_damper: Mapping[str, float] | None = _opt(S.numbers_table("a table of numbers (influence, safety, gain)"))
    obstacle_damper: Mapping[str, float] | None = _opt(
        S.numbers_table("a table of numbers (influence, safety, gain)"))
    solver: str = _opt(S.string(choices=SOLVERS), D.QP_SOLVER)
    self_collision: bool = _opt(S.boolean(), True)
    rate_margin: float = _opt(S.number(lo=0, hi=0.49), D.QP_RATE_MARGIN)
