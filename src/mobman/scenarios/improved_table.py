"""The typed [improved] table: the improved controller's options (part of
:mod:`mobman.scenarios.config`, which re-exports it)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

from mobman.control import defaults as D
from mobman.scenarios import schema as S
from mobman.scenarios.schema import Table, option as _opt
from mobman.scenarios.values import _ADAPTATION, _GAIN, _NONNEG, _POS, _PSET, _REAL, Gain
from mobman.scenarios.sim_table import SimOptions

__all__ = ["ImprovedConfig"]


# ------------------------------------------------------------------------ the improved controller
def _rule_gain(value: Any, path: str, errors: list[str]) -> Any:
    """A gain, or the word "rule" (the derived value)."""
    if isinstance(value, str) and value == "rule":
        return value
    return _GAIN.check(value, path, errors)


_RULE_GAIN = S.Spec(_rule_gain, "a gain (a number, an array of numbers or a matrix of numbers) or 'rule'")


@dataclass(frozen=True, kw_only=True)
class ImprovedConfig(Table):
    """[improved]: ``--controller improved``, the task-priority kinematic level with the (robust)
    adaptive or known-parameter torque level.

    Parameters
    ----------
    ee_rows : tuple of str, optional
        End-effector rows of the primary task; None: those the reference has.
    K, K_theta, w_speed, w_heading, w_yaw, epsilon, lambda_max, objective, k_objective, joint_limits,
    fd_step, fd_order, ramp, k_sing, margin, k_limit
        :class:`~mobman.control.priority.TaskPriorityKinematic`'s options (``fd_step`` None:
        set by ``fd_order``; ``ramp`` None: from the actuator limits, see
        :func:`mobman.control.defaults.improved_gains`).
    torque : {"adaptive", "known"}
    K1, Gamma, parameter_set, sigma, e_modification, dead_zone, bounds, adaptation, composite_gain, filter_bandwidth
        :class:`~mobman.control.AdaptiveController`'s options (``known`` takes K1 only; ``K1``,
        ``Gamma`` None or "rule": from the robot, the reference and the control period,
        :func:`mobman.control.defaults.improved_gains`; "rule" lets ``--set improved.K1=rule``
        undo a scenario's own value).
    anti_windup : bool
        The adaptive torque level knows [actuators].saturation and pauses its adaptation at
        the limits (``windup_band``: over which share of a limit the update fades out).
    velocity_bandwidth, adaptation_bandwidth : float
        The rates (1/s) of the rule that derives K1 and Gamma when the table leaves them out
        (in continuous time; sampled, the rule caps them by the control period).
    adaptation_horizon : float, optional
        s: the normalised update keeps the estimates' fastest rate under 1 / horizon (0: off);
        None: the rule's (a few control periods sampled, the velocity loop's time constant in
        continuous time) with the rule's K1 and Gamma, off with a table's own.
    traction : "rule", "off" or float, optional
        The controller's limit on each driving wheel's torque (N m): None or "rule" the
        traction mu_d s m g R / 2 of the controller's robot when the controller runs sampled
        through the torque interface (:func:`mobman.control.defaults.traction_limits`), none
        in continuous time; a number: that limit in every run through the torque interface;
        "off": none. The controller clips the wheel torques it commands and pauses its
        adaptation there; the plant's actuators are not changed.
    traction_friction, traction_share : float
        The rule's design friction mu_d > 0 and the share s in (0, 1] of the robot's weight on
        the driving wheels (defaults TRACTION_FRICTION, TRACTION_SHARE: 0.5 and 0.5).
    p_hat0 : "zero", "nominal" or tuple of float
        Initial estimates ("nominal": the controller's model's parameters).
    nominal : mapping of str to float, optional
        The controller's own robot: the plant's preset with these overrides; None: the plant.
    sim : SimOptions, optional
        Integrator options that replace [sim]'s for this controller.
    """

    PATH: ClassVar[str] = "improved"
    ee_rows: tuple[str, ...] | None = _opt(S.array(S.string(choices=("x", "y", "z")), min_len=1, max_len=3))
    K: float = _opt(_NONNEG, D.PRIORITY_K)
    K_theta: float = _opt(_NONNEG, D.K_THETA)
    w_speed: float = _opt(_NONNEG, D.W_SPEED)
    w_heading: float = _opt(_NONNEG, D.W_HEADING)
    w_yaw: float = _opt(_NONNEG, D.W_YAW)
    epsilon: float = _opt(_NONNEG, D.EPSILON)
    lambda_max: float = _opt(_NONNEG, D.LAMBDA_MAX)
    objective: str = _opt(S.string(choices=("none", "manipulability", "joint_limits")), D.OBJECTIVE)
    k_objective: float = _opt(_NONNEG, D.K_OBJECTIVE)
    joint_limits: tuple[tuple[float, float], ...] | None = _opt(S.array(S.array(_REAL, length=2)))
    fd_step: float | None = _opt(S.number(gt=0))
    fd_order: int = _opt(S.number(integer=True, lo=2, hi=4), D.FD_ORDER)
    ramp: float | None = _opt(_NONNEG)
    k_sing: float = _opt(_NONNEG, D.K_SING)
    k_limit: float = _opt(_NONNEG, D.K_LIMIT)
    margin: float = _opt(_NONNEG, D.MARGIN)
    torque: str = _opt(S.string(choices=("adaptive", "known")), "adaptive")
    K1: Gain | str | None = _opt(_RULE_GAIN)
    Gamma: Gain | str | None = _opt(_RULE_GAIN)
    parameter_set: str = _opt(_PSET, D.PARAMETER_SET)
    p_hat0: str | tuple[float, ...] = _opt(S.either(S.string(choices=("zero", "nominal")), S.array(_REAL),
                                                    what="'zero', 'nominal' or an array of numbers"), "zero")
    sigma: float = _opt(_NONNEG, D.SIGMA)
    e_modification: bool = _opt(S.boolean(), D.E_MODIFICATION)
    dead_zone: float = _opt(_NONNEG, D.DEAD_ZONE)
    bounds: tuple[tuple[float, ...], tuple[float, ...]] | None = _opt(S.matrix(_REAL, n_rows=2))
    adaptation: str = _opt(_ADAPTATION, D.ADAPTATION)
    composite_gain: float = _opt(_POS, D.COMPOSITE_GAIN)
    filter_bandwidth: float = _opt(_POS, D.FILTER_BANDWIDTH)
    anti_windup: bool = _opt(S.boolean(), D.ANTI_WINDUP)
    windup_band: float = _opt(S.number(gt=0, hi=1), D.WINDUP_BAND)
    velocity_bandwidth: float = _opt(S.number(gt=0, hi=1e9), D.VELOCITY_BANDWIDTH)
    adaptation_bandwidth: float = _opt(S.number(gt=0, hi=1e9), D.ADAPTATION_BANDWIDTH)
    adaptation_horizon: float | None = _opt(_NONNEG)
    traction: str | float | None = _opt(S.either(S.string(choices=("rule", "off")), S.number(gt=0, hi=1e9),
                                                 what="'rule', 'off' or a positive number (N m per wheel)"))
    traction_friction: float = _opt(S.number(gt=0, hi=10), D.TRACTION_FRICTION)
    traction_share: float = _opt(S.number(gt=0, hi=1), D.TRACTION_SHARE)
    nominal: Mapping[str, float] | None = _opt(S.numbers_table("a table of numbers (the preset's overrides)"))
    sim: SimOptions | None = _opt(SimOptions.as_field())


# ------------------------------------------------------------------------ the scenario
