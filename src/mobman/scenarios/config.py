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
from mobman.scenarios.improved_table import ImprovedConfig
from mobman.scenarios.interface_table import InterfaceConfig
from mobman.scenarios.qp_table import WholeBodyQpConfig
from mobman.scenarios.scene_table import SceneConfig
from mobman.scenarios.sim_table import SimConfig, SimOptions
from mobman.scenarios.verdict_table import VerdictConfig
from mobman.scenarios.world import ActuatorsConfig, DisturbanceConfig, NoiseConfig, PlantConfig

__all__ = ["ScenarioConfig", "RobotConfig", "ModelConfig", "ReferenceConfig", "InitialConfig",
           "SimOptions", "SimConfig", "BacksteppingAdaptiveConfig", "BacksteppingKnownConfig",
           "ComputedTorqueConfig", "ZetaAdaptiveConfig", "WholeBodyQpConfig", "ControllerConfig", "ImprovedConfig",
           "DisturbanceConfig", "NoiseConfig", "ActuatorsConfig", "PlantConfig", "VerdictConfig", "InterfaceConfig",
           "SceneConfig", "CONTROLLER_KINDS"]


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
                         ZetaAdaptiveConfig, WholeBodyQpConfig]
_CONTROLLERS: dict[str, type] = {"backstepping_adaptive": BacksteppingAdaptiveConfig,
                                 "backstepping_known": BacksteppingKnownConfig,
                                 "computed_torque": ComputedTorqueConfig,
                                 "zeta_adaptive": ZetaAdaptiveConfig,
                                 "whole_body_qp": WholeBodyQpConfig}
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
    controller : BacksteppingAdaptiveConfig, BacksteppingKnownConfig, ComputedTorqueConfig, ZetaAdaptiveConfig or WholeBodyQpConfig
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
    scene : SceneConfig, optional
        The obstacles (``[[scene.obstacles]]``; default: none).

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
    scene: SceneConfig | None = _opt(SceneConfig.as_field())

    @property
    def obstacles(self) -> tuple:
        """The ``[[scene.obstacles]]`` as :class:`~mobman.model.obstacles.Obstacle` (empty without a [scene])."""
        return tuple(self.scene.obstacles) if self.scene is not None else ()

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
