"""The typed scenario configuration: one frozen, keyword-only, validated dataclass per table.

A scenario file loads into a :class:`ScenarioConfig` (:meth:`ScenarioConfig.from_dict`,
:meth:`~ScenarioConfig.load`), built the way :class:`mobman.robot.RobotSpec` is: every
table, key, type, range and size is checked at construction and every problem is reported
at once with its field path (``controller.K1: expected a number ..., got a table``);
unknown keys are errors everywhere. :meth:`~Table.to_dict` and :meth:`~ScenarioConfig.to_toml`
give the content back, and loading that gives an equal configuration.

Each default is written once. The controllers' options default to the constants of
:mod:`mobman.control.defaults` (which the constructors use too); an option whose default
belongs to another part is ``None`` here, meaning "that part's default": the integrator's
options (``simulate()``'s), the sensor noise's (``SensorNoise``'s), the model form
(``Model``'s), ``improved.ee_rows`` (the reference's end-effector rows) and
``improved.fd_step`` (set by ``fd_order``). ``None`` fields are left out of ``to_dict``.

Checks that need the robot (the length of ``initial.q``, a gain matrix's size) happen when
the scenario is built (:meth:`mobman.scenarios.Scenario.build`), still before anything runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, ClassVar, Mapping, Union

from mobman.control import defaults as D
from mobman.robots.spec import RobotSpec
from mobman.scenarios import schema as S
from mobman.scenarios.schema import Table, option as _opt, required as _required
from mobman.scenarios.values import (_ADAPTATION, _EXPR, _GAIN, _KGAIN, _NONNEG, _POS, _PSET, _REAL, Expression,
                                     Gain)
from mobman.scenarios.interface_table import InterfaceConfig
from mobman.scenarios.verdict_table import VerdictConfig
from mobman.scenarios.world import ActuatorsConfig, DisturbanceConfig, NoiseConfig, PlantConfig

__all__ = ["ScenarioConfig", "RobotConfig", "ModelConfig", "ReferenceConfig", "InitialConfig",
           "SimOptions", "SimConfig", "BacksteppingAdaptiveConfig", "BacksteppingKnownConfig",
           "ComputedTorqueConfig", "ZetaAdaptiveConfig", "ControllerConfig", "ImprovedConfig", "DisturbanceConfig", "NoiseConfig",
           "ActuatorsConfig", "PlantConfig", "VerdictConfig", "InterfaceConfig", "CONTROLLER_KINDS"]


# ------------------------------------------------------------------------ robot, model, reference, initial
@dataclass(frozen=True, kw_only=True)
class RobotConfig(Table):
    """[robot]: the plant's robot, exactly one of ``preset``, ``file`` or ``spec``.

    Parameters
    ----------
    preset : str, optional
        A preset of :mod:`mobman.robots` (``thesis_5dof``, ...).
    overrides : mapping of str to float, optional
        The preset's keyword overrides (``m2 = 2.5``); only with ``preset``; checked against
        the preset when the scenario is built.
    file : str, optional
        A robot TOML file, relative to the scenario file.
    spec : RobotSpec, optional
        The robot description itself (a table as :meth:`RobotSpec.from_dict` reads it).
    """

    PATH: ClassVar[str] = "robot"
    preset: str | None = _opt(S.string(max_len=100))
    overrides: Mapping[str, float] | None = _opt(S.numbers_table("a table of numbers"))
    file: str | None = _opt(S.string(max_len=4096))
    spec: RobotSpec | None = _opt(S.Spec(lambda v, p, e: _robot_spec(v, p, e), "a robot description table"))

    def _check(self, path: str, errors: list[str]) -> None:
        given = [k for k in ("preset", "file", "spec") if getattr(self, k) is not None]
        if len(given) != 1:
            errors.append(f"{path}: expected exactly one of preset, file or spec, got "
                          f"{', '.join(given) if given else 'none'}")
        if self.overrides is not None and self.preset is None:
            errors.append(f"{path}.overrides: only with {path}.preset")


def _robot_spec(value: Any, path: str, errors: list[str]) -> Any:
    if isinstance(value, RobotSpec):
        return value
    if not isinstance(value, Mapping):
        return S.fail(errors, path, "a robot description table", value)
    try:
        return RobotSpec.from_dict(value)
    except ValueError as exc:
        errors.append(f"{path}: {exc}")
        return value


@dataclass(frozen=True, kw_only=True)
class ModelConfig(Table):
    """[model]: the model's form.

    Parameters
    ----------
    velocities : {"wheels", "vw"}, optional
        Base velocities in eta: wheel rates or (v, omega); None: :class:`mobman.Model`'s default.
    """

    PATH: ClassVar[str] = "model"
    velocities: str | None = _opt(S.string(choices=("wheels", "vw")))


"""An expression of t (:mod:`mobman.expr`): its text, or a number."""


@dataclass(frozen=True, kw_only=True)
class ReferenceConfig(Table):
    """[reference]: the desired trajectory, expressions of t.

    Parameters
    ----------
    x_dot, y_dot : str or float, optional
        Desired base velocity (both or neither).
    ee_x, ee_y, ee_z : str or float, optional
        Desired end-effector position.
    zeta : tuple of (str or float), optional
        Desired [y, theta_b, theta_1, ...] (computed torque).
    """

    PATH: ClassVar[str] = "reference"
    x_dot: Expression | None = _opt(_EXPR)
    y_dot: Expression | None = _opt(_EXPR)
    ee_x: Expression | None = _opt(_EXPR)
    ee_y: Expression | None = _opt(_EXPR)
    ee_z: Expression | None = _opt(_EXPR)
    zeta: tuple[Expression, ...] | None = _opt(S.array(_EXPR, min_len=1))

    def _check(self, path: str, errors: list[str]) -> None:
        if (self.x_dot is None) != (self.y_dot is None):
            errors.append(f"{path}.x_dot, {path}.y_dot: expected both or neither")
        if all(getattr(self, f.name) is None for f in fields(self)):
            errors.append(f"{path}: expected at least one of x_dot/y_dot, ee_x, ee_y, ee_z, zeta")


@dataclass(frozen=True, kw_only=True)
class InitialConfig(Table):
    """[initial]: the initial state.

    Parameters
    ----------
    q : tuple of float
        [x, y, theta_b, q_1, ..., q_n] (its length is checked against the robot at build).
    eta : tuple of float, optional
        Reduced velocities; None: at rest.
    """

    PATH: ClassVar[str] = "initial"
    q: tuple[float, ...] = _required(S.array(_REAL, min_len=4))
    eta: tuple[float, ...] | None = _opt(S.array(_REAL, min_len=3))


# ------------------------------------------------------------------------ the integrator
def _integrator() -> S.Spec:
    """One of simulate()'s integrators (their table is ``mobman.sim.arguments.INTEGRATORS``)."""
    from mobman.sim.arguments import INTEGRATORS

    return S.string(choices=tuple(INTEGRATORS))


@dataclass(frozen=True, kw_only=True)
class SimOptions(Table):
    """``simulate()``'s options: [improved.sim], which replaces the [sim] values it names.

    Every field left at None takes ``simulate()``'s default (or, in [improved.sim], the [sim] value).

    Parameters
    ----------
    t_final, dt : float, optional
        Span and output step, s.
    method : str, optional
        One of ``mobman.sim.arguments.INTEGRATORS`` (RK45, DOP853, LSODA, RK4, ...).
    rtol : float, optional
    atol : float or tuple of float, optional
    max_step : float, optional
        inf allowed.
    substeps : int, optional
        RK4 steps per output step.
    max_nfev : int, optional
        Right-hand-side evaluation budget.
    max_wall_time : float, optional
        Wall-time budget, s.
    min_step : float, optional
        Smallest step before the run fails.
    control_rate : float, optional
        Sampled-data control: the controller every 1 / control_rate s, zero-order hold (Hz);
        absent: continuous.
    delay : float, optional
        Measurement delay of a sampled controller, s (a whole number of control periods).
    """

    PATH: ClassVar[str] = "improved.sim"
    t_final: float | None = _opt(S.number(gt=0))
    dt: float | None = _opt(S.number(gt=0))
    method: str | None = _opt(S.Spec(lambda v, p, e: _integrator().check(v, p, e), "an integrator's name"))
    rtol: float | None = _opt(S.number(gt=0, hi=1))
    atol: float | tuple[float, ...] | None = _opt(S.either(S.number(gt=0), S.array(S.number(gt=0), min_len=1,
                                                                                   max_len=4096),
                                                           what="a positive number or an array of them"))
    max_step: float | None = _opt(S.number(gt=0, allow_inf=True))
    substeps: int | None = _opt(S.number(lo=1, hi=100_000, integer=True))
    max_nfev: int | None = _opt(S.number(lo=1, integer=True))
    max_wall_time: float | None = _opt(S.number(gt=0))
    min_step: float | None = _opt(S.number(lo=0))
    control_rate: float | None = _opt(S.number(gt=0, hi=1e6))
    delay: float | None = _opt(S.number(lo=0, hi=1e3))


@dataclass(frozen=True, kw_only=True)
class SimConfig(SimOptions):
    """[sim]: the integrator's options, ``t_final`` required (see :class:`SimOptions`)."""

    PATH: ClassVar[str] = "sim"
    t_final: float = _required(S.number(gt=0))


# ------------------------------------------------------------------------ the seed's controller
_BACKSTEPPING_KINDS = ("backstepping_adaptive", "backstepping_known")
@dataclass(frozen=True, kw_only=True)
class _Backstepping(Table):
    """The kinematic backstepping level's options (thesis Eq. 3.20, 3.22)."""

    PATH: ClassVar[str] = "controller"
    kind: str = _opt(S.string(choices=_BACKSTEPPING_KINDS), "backstepping_adaptive")
    rows: tuple[str, ...] = _opt(S.array(S.string(choices=D.ROWS), min_len=1, max_len=5), D.ROWS)
    inverse: str = _opt(S.string(choices=("exact", "pinv", "dls")), D.INVERSE)
    damping: float = _opt(_NONNEG, D.DAMPING)
    K: float | tuple[float, ...] = _opt(_KGAIN, D.K)
    K1: Gain = _opt(_GAIN, D.K1)


@dataclass(frozen=True, kw_only=True)
class BacksteppingAdaptiveConfig(_Backstepping):
    """[controller] of kind ``backstepping_adaptive``: backstepping with the adaptive torque level.

    Parameters
    ----------
    kind : "backstepping_adaptive"
    rows : tuple of str
        Task rows, of x_dot, y_dot, x, y, z.
    inverse : {"exact", "pinv", "dls"}
    damping : float
        DLS damping k.
    K : float or tuple of float
        End-effector gain (one per end-effector row).
    K1 : float, tuple or matrix
        Velocity-error gain of the torque level.
    Gamma : float, tuple or matrix
        Adaptation gain (SPD).
    parameter_set : {"standard", "minimal", "thesis6", "thesis8"}
    p_hat0 : "zero" or tuple of float
        Initial estimates.
    adaptation : {"gradient", "composite"}
        The update law (:class:`~mobman.control.AdaptiveController`).
    composite_gain, filter_bandwidth : float
        Composite adaptation's weight of the prediction error and filter bandwidth (1/s).
    """

    kind: str = _opt(S.string(choices=("backstepping_adaptive",)), "backstepping_adaptive")
    Gamma: Gain = _opt(_GAIN, D.GAMMA)
    parameter_set: str = _opt(_PSET, D.PARAMETER_SET)
    p_hat0: str | tuple[float, ...] = _opt(S.either(S.string(choices=("zero",)), S.array(_REAL),
                                                    what="'zero' or an array of numbers"), "zero")
    adaptation: str = _opt(_ADAPTATION, D.ADAPTATION)
    composite_gain: float = _opt(_POS, D.COMPOSITE_GAIN)
    filter_bandwidth: float = _opt(_POS, D.FILTER_BANDWIDTH)


@dataclass(frozen=True, kw_only=True)
class BacksteppingKnownConfig(_Backstepping):
    """[controller] of kind ``backstepping_known``: backstepping with the known-parameter torque level.

    Parameters
    ----------
    kind : "backstepping_known"
    rows, inverse, damping, K, K1
        As for :class:`BacksteppingAdaptiveConfig`.
    mismatch : float, tuple or matrix
        Relative error of the controller's parameters (0: the exact model).
    """

    kind: str = _opt(S.string(choices=("backstepping_known",)), "backstepping_known")
    mismatch: Gain = _opt(_GAIN, 0.0)


@dataclass(frozen=True, kw_only=True)
class ComputedTorqueConfig(Table):
    """[controller] of kind ``computed_torque``: the chapter-4 model-based law on zeta.

    Parameters
    ----------
    kind : "computed_torque"
    Kp, Kzeta, Ki : float, tuple or matrix
        Gains on the composite error, the zeta error and its integral.
    mismatch : float, tuple or matrix
        Relative error of the controller's parameters (0: the exact model).
    """

    PATH: ClassVar[str] = "controller"
    kind: str = _opt(S.string(choices=("computed_torque",)), "computed_torque")
    Kp: Gain = _opt(_GAIN, D.KP)
    Kzeta: Gain = _opt(_GAIN, D.KZETA)
    Ki: Gain = _opt(_GAIN, D.KI)
    mismatch: Gain = _opt(_GAIN, 0.0)


@dataclass(frozen=True, kw_only=True)
class ZetaAdaptiveConfig(Table):
    """[controller] of kind ``zeta_adaptive``: the adaptive torque level on a zeta reference.

    The kinematic level is the computed-torque law's reference velocity on
    zeta = [y, theta_b, theta_1..] (:class:`~mobman.control.computed_torque.ZetaKinematic`),
    the torque level :class:`~mobman.control.AdaptiveController` (``mobman excite`` writes it).

    Parameters
    ----------
    kind : "zeta_adaptive"
    Kzeta : float, tuple or matrix
        Gain on the zeta error.
    K1, Gamma, parameter_set, p_hat0, adaptation, composite_gain, filter_bandwidth
        As for :class:`BacksteppingAdaptiveConfig`.
    """

    PATH: ClassVar[str] = "controller"
    kind: str = _opt(S.string(choices=("zeta_adaptive",)), "zeta_adaptive")
    Kzeta: Gain = _opt(_GAIN, D.KZETA)
    K1: Gain = _opt(_GAIN, D.K1)
    Gamma: Gain = _opt(_GAIN, D.GAMMA)
    parameter_set: str = _opt(_PSET, D.PARAMETER_SET)
    p_hat0: str | tuple[float, ...] = _opt(S.either(S.string(choices=("zero",)), S.array(_REAL),
                                                    what="'zero' or an array of numbers"), "zero")
    adaptation: str = _opt(_ADAPTATION, D.ADAPTATION)
    composite_gain: float = _opt(_POS, D.COMPOSITE_GAIN)
    filter_bandwidth: float = _opt(_POS, D.FILTER_BANDWIDTH)


ControllerConfig = Union[BacksteppingAdaptiveConfig, BacksteppingKnownConfig, ComputedTorqueConfig,
                         ZetaAdaptiveConfig]
_CONTROLLERS: dict[str, type] = {"backstepping_adaptive": BacksteppingAdaptiveConfig,
                                 "backstepping_known": BacksteppingKnownConfig,
                                 "computed_torque": ComputedTorqueConfig,
                                 "zeta_adaptive": ZetaAdaptiveConfig}
CONTROLLER_KINDS = tuple(_CONTROLLERS)
"""The kinds of the [controller] table."""


def _controller(value: Any, path: str, errors: list[str]) -> Any:
    """[controller]: the table of its ``kind``."""
    if isinstance(value, tuple(_CONTROLLERS.values())):
        return value
    if not isinstance(value, Mapping):
        return S.fail(errors, path, "a table", value)
    if "kind" not in value:
        errors.append(f"{path}.kind: missing (one of {', '.join(CONTROLLER_KINDS)})")
        return None
    kind = value["kind"]
    if not isinstance(kind, str) or kind not in _CONTROLLERS:
        S.fail(errors, f"{path}.kind", f"one of {', '.join(CONTROLLER_KINDS)}", kind)
        return None
    sub: list[str] = []
    table = _CONTROLLERS[kind].build(value, path, sub)
    errors += [e.replace("unknown key (", f"unknown key for {kind} (", 1) for e in sub]
    return table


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
    nominal: Mapping[str, float] | None = _opt(S.numbers_table("a table of numbers (the preset's overrides)"))
    sim: SimOptions | None = _opt(SimOptions.as_field())


# ------------------------------------------------------------------------ the scenario
@dataclass(frozen=True, kw_only=True)
class ScenarioConfig(Table):
    """A scenario file's content, typed and checked.

    Parameters
    ----------
    name : str
        Letters, digits, '_', '.', '-' (it names the default output folder).
    summary : str, optional
    robot : RobotConfig
    model : ModelConfig, optional
    reference : ReferenceConfig
    initial : InitialConfig
    controller : BacksteppingAdaptiveConfig, BacksteppingKnownConfig, ComputedTorqueConfig or ZetaAdaptiveConfig
        The seed's controller, by its ``kind``.
    sim : SimConfig
    disturbance : DisturbanceConfig, optional
    noise : NoiseConfig, optional
    actuators : ActuatorsConfig, optional
    improved : ImprovedConfig, optional
        ``--controller improved``.
    plant : PlantConfig, optional
        The plant (default: the ideal plant).
    verdict : VerdictConfig, optional
        The verdict's thresholds (default :mod:`mobman.verdict`'s).
    interface : InterfaceConfig, optional
        The command interface (default: torques).

    Raises
    ------
    ValueError
        Every problem at once, each with its field path, on one line.
    """

    PATH: ClassVar[str] = ""
    name: str = _required(S.string(pattern=S.NAME_PATTERN, max_len=100))
    summary: str | None = _opt(S.string(max_len=2000))
    robot: RobotConfig = _required(RobotConfig.as_field())
    model: ModelConfig | None = _opt(ModelConfig.as_field())
    reference: ReferenceConfig = _required(ReferenceConfig.as_field())
    initial: InitialConfig = _required(InitialConfig.as_field())
    controller: ControllerConfig = _required(S.Spec(_controller, "a controller table"))
    sim: SimConfig = _required(SimConfig.as_field())
    disturbance: DisturbanceConfig | None = _opt(DisturbanceConfig.as_field())
    noise: NoiseConfig | None = _opt(NoiseConfig.as_field())
    actuators: ActuatorsConfig | None = _opt(ActuatorsConfig.as_field())
    improved: ImprovedConfig | None = _opt(ImprovedConfig.as_field())
    plant: PlantConfig | None = _opt(PlantConfig.as_field())
    verdict: VerdictConfig | None = _opt(VerdictConfig.as_field())
    interface: InterfaceConfig | None = _opt(InterfaceConfig.as_field())

    @property
    def has_improved(self) -> bool:
        """True if the [improved] table configures the improved controller (an empty table does not)."""
        return self.improved is not None and self.improved != ImprovedConfig()

    def _check(self, path: str, errors: list[str]) -> None:
        from mobman.sim.arguments import MAX_SAMPLES   # the limit simulate() applies

        base = self.sim.to_dict() if isinstance(self.sim, SimOptions) else {}
        for where, sim in (("sim", self.sim), ("improved.sim", getattr(self.improved, "sim", None))):
            if not isinstance(sim, SimOptions):
                continue
            merged = {**base, **sim.to_dict()}
            tf, dt = _finite(merged.get("t_final")), _finite(merged.get("dt", 0.01))
            if tf is not None and dt is not None and tf > 0 and dt > 0:
                n = tf / dt
                if dt > tf:
                    errors.append(f"{where}.dt: expected at most t_final = {tf:g}, got {dt:g}")
                elif n > MAX_SAMPLES:
                    errors.append(f"{where}.t_final, {where}.dt: {n:.3g} output samples, at most {MAX_SAMPLES:,} "
                                  "(raise dt or shorten t_final)")

    @classmethod
    def from_dict(cls, data: Any) -> "ScenarioConfig":
        """The configuration from a scenario's parsed TOML.

        Parameters
        ----------
        data : mapping

        Returns
        -------
        ScenarioConfig

        Raises
        ------
        ValueError
            Every problem at once, each ``field.path: expected X, got Y``, on one line.
        """
        if not isinstance(data, Mapping):
            raise ValueError(f"scenario: expected a table, got {S.type_name(data)}")
        return super().from_dict(data)

    def to_toml(self) -> str:
        """The configuration as TOML text (:meth:`from_toml` of it gives an equal configuration).

        Returns
        -------
        str
        """
        import tomli_w

        return tomli_w.dumps(self.to_dict())

    @classmethod
    def from_toml(cls, text: str, what: str = "scenario") -> "ScenarioConfig":
        """Parse and check TOML text.

        Parameters
        ----------
        text : str
        what : str
            How messages name the text's origin.

        Returns
        -------
        ScenarioConfig

        Raises
        ------
        ValueError
            Invalid TOML or content, naming ``what`` and every problem.
        """
        from mobman._io import parse_toml

        data = parse_toml(text, what)
        try:
            return cls.from_dict(data)
        except ValueError as exc:
            raise ValueError(f"{what}: {exc}") from None

    @classmethod
    def load(cls, path: str | Path) -> "ScenarioConfig":
        """Load a scenario TOML file.

        Parameters
        ----------
        path : path

        Returns
        -------
        ScenarioConfig

        Raises
        ------
        ValueError
            Naming the file: missing, not a regular file, too large, not UTF-8 or invalid content.
        """
        from mobman._io import read_text_file

        return cls.from_toml(read_text_file(path, "scenario"), f"scenario {path}")

    def save(self, path: str | Path) -> None:
        """Write the configuration to a TOML file atomically.

        Parameters
        ----------
        path : path
        """
        from mobman._io import atomic_write_text

        atomic_write_text(Path(path), self.to_toml())


def _finite(value: Any) -> float | None:
    """``value`` as a finite float, or None (not a number, overflowing, NaN or infinite)."""
    if not S.is_number(value):
        return None
    try:
        x = float(value)
    except OverflowError:
        return None
    return x if math.isfinite(x) else None
