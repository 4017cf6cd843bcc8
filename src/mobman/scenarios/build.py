"""From a typed scenario configuration to the parts of a run: plant, controller, reference, arguments.

The configuration (:mod:`mobman.scenarios.config`) has checked every value on its own;
here the values meet the robot: the length of ``initial.q``, a gain's size, the task rows'
references, a reference that is not finite on the run's span. Every such problem names its
field and is raised before anything runs.
"""

from __future__ import annotations

import contextlib
import re
from pathlib import Path
from typing import Any, Iterator, Mapping

import numpy as np

from mobman.scenarios.config import ImprovedConfig, ScenarioConfig

__all__ = ["robot_spec", "build_seed", "build_improved"]


def robot_spec(cfg: ScenarioConfig, source: str) -> Any:
    """The plant's RobotSpec.

    Parameters
    ----------
    cfg : ScenarioConfig
    source : str
        The scenario file (``robot.file`` is relative to it), or ``<...>`` for none.

    Returns
    -------
    RobotSpec

    Raises
    ------
    ValueError
        Naming ``robot.preset``, ``robot.overrides.*`` or ``robot.file``.
    """
    from mobman import robots
    from mobman.robots.spec import RobotSpec

    r = cfg.robot
    if r.preset is not None:
        return robots.get(r.preset, **dict(r.overrides or {}))
    if r.file is not None:
        path = Path(source).parent / r.file if not str(source).startswith("<") else Path(r.file)
        return RobotSpec.load(path, what="robot.file")
    return r.spec


def _common(cfg: ScenarioConfig, source: str, sim_extra: Mapping[str, Any] | None = None):
    """(plant, reference, simulate() keyword arguments), checked against the robot."""
    from mobman.model import Model
    from mobman.reference import Reference
    from mobman.sim.effects import Effects

    robot = robot_spec(cfg, source)
    velocities = cfg.model.velocities if cfg.model is not None else None
    plant = Model(robot) if velocities is None else Model(robot, velocities=velocities)
    reference = Reference.from_dict(cfg.reference.to_dict())
    sim = {**cfg.sim.to_dict(), **dict(sim_extra or {})}
    t_final = float(sim.get("t_final", 0.0))
    errors = []
    q0 = np.asarray(cfg.initial.q, float)
    if q0.shape != (plant.nq,):
        errors.append(f"initial.q: expected {plant.nq} numbers (x, y, theta_b and {plant.nq - 3} joint "
                      f"coordinates of robot {robot.name!r}), got {q0.size}")
    eta0 = np.zeros(plant.n_eta) if cfg.initial.eta is None else np.asarray(cfg.initial.eta, float)
    if eta0.shape != (plant.n_eta,):
        errors.append(f"initial.eta: expected {plant.n_eta} numbers, got {eta0.size}")
    if reference.zeta is not None and len(reference.zeta) != plant.n_eta:
        errors.append(f"reference.zeta: expected {plant.n_eta} expressions [y, theta_b, theta_1..], "
                      f"got {len(reference.zeta)}")
    try:
        reference.check_span(t_final)
    except ValueError as exc:
        errors.append(str(exc))
    effects = Effects()
    tables = {k: getattr(cfg, k).to_dict() for k in ("disturbance", "noise", "actuators")
              if getattr(cfg, k) is not None}
    try:
        effects = Effects.from_dict(tables, plant.n_eta)
        if effects.disturbance is not None:
            effects.disturbance.check_span(t_final)
    except ValueError as exc:
        errors.append(str(exc))
    interface = None
    if cfg.interface is not None and cfg.interface.command != "torque":
        interface = cfg.interface.interface()
        engine = cfg.plant.engine if cfg.plant is not None else "ode"
        try:
            if engine == "ode" or (engine == "mujoco" and sim.get("control_rate") is not None):
                interface.check_rate(sim.get("control_rate"))
        except ValueError as exc:
            errors.append(str(exc))
    if cfg.plant is not None and cfg.plant.engine == "kinematic" and interface is None:
        errors.append("plant.engine: 'kinematic' carries out velocity commands; expected "
                      "[interface] command = 'velocity' (--set interface.command=velocity)")
    if errors:
        raise ValueError("; ".join(errors))
    kwargs = dict(q0=q0, eta0=eta0, effects=effects if effects.active else None, **sim)
    if interface is not None:
        kwargs["interface"] = interface
    return plant, reference, kwargs


def _p_hat0(value: Any) -> Any:
    """The constructors' p_hat0: None for "zero", an array otherwise."""
    return None if isinstance(value, str) else np.asarray(value, dtype=float)


def build_seed(cfg: ScenarioConfig, source: str):
    """Plant model, the [controller] table's controller, reference and simulate() arguments.

    Parameters
    ----------
    cfg : ScenarioConfig
    source : str

    Returns
    -------
    plant : Model
    controller
    reference : Reference
    kwargs : dict
        simulate()'s keyword arguments.

    Raises
    ------
    ValueError
        For content that does not fit the robot, naming the field.
    """
    from mobman.control import AdaptiveController, BacksteppingKinematic, ComputedTorqueController
    from mobman.control import KnownParameterController

    plant, reference, kwargs = _common(cfg, source)
    c = cfg.controller
    ref = cfg.reference
    if c.kind == "whole_body_qp":
        return plant, _whole_body_qp(cfg, plant, kwargs), reference, kwargs
    if c.kind in ("computed_torque", "zeta_adaptive"):
        if ref.zeta is None:
            raise ValueError(f"reference.zeta: missing ({c.kind} tracks zeta = [y, theta_b, theta_1..])")
    else:
        need = {"x_dot": "x_dot", "y_dot": "y_dot", "x": "ee_x", "y": "ee_y", "z": "ee_z"}
        missing = [need[r] for r in c.rows if getattr(ref, need[r]) is None]
        if missing:
            raise ValueError(f"reference.{missing[0]}: missing (controller.rows needs "
                             f"{', '.join('reference.' + m for m in missing)})")
    with _field_errors("controller"):
        mismatch = np.asarray(getattr(c, "mismatch", 0.0), dtype=float)
        if mismatch.ndim and mismatch.shape != (plant.n_p,):
            raise ValueError(f"controller.mismatch: expected a number or {plant.n_p} numbers "
                             f"(standard parameters {', '.join(plant.param_names)}), got {mismatch.size}")
        ctrl_model = plant.with_parameters(plant.parameter_vector() * (1.0 + mismatch))
        if c.kind == "computed_torque":
            return plant, ComputedTorqueController(ctrl_model, Kp=c.Kp, Kzeta=c.Kzeta, Ki=c.Ki), reference, kwargs
        if c.kind == "zeta_adaptive":
            from mobman.control.computed_torque import ZetaKinematic

            ctrl = AdaptiveController(ctrl_model, ZetaKinematic(ctrl_model, Kzeta=c.Kzeta), K1=c.K1, Gamma=c.Gamma,
                                      parameter_set=c.parameter_set, p_hat0=_p_hat0(c.p_hat0),
                                      adaptation=c.adaptation, composite_gain=c.composite_gain,
                                      filter_bandwidth=c.filter_bandwidth)
            return plant, ctrl, reference, kwargs
        kin = BacksteppingKinematic(ctrl_model, rows=c.rows, inverse=c.inverse, damping=c.damping, gain=c.K)
        if c.kind == "backstepping_adaptive":
            ctrl = AdaptiveController(ctrl_model, kin, K1=c.K1, Gamma=c.Gamma, parameter_set=c.parameter_set,
                                      p_hat0=_p_hat0(c.p_hat0), adaptation=c.adaptation,
                                      composite_gain=c.composite_gain, filter_bandwidth=c.filter_bandwidth)
        else:
            ctrl = KnownParameterController(ctrl_model, kin, K1=c.K1)
    return plant, ctrl, reference, kwargs


def _whole_body_qp(cfg: ScenarioConfig, model, kwargs: Mapping[str, Any]):
    """The [controller] table's whole-body QP (:class:`mobman.control.wholebody.WholeBodyQP`)."""
    from mobman.control import defaults as D
    from mobman.control.wholebody import WholeBodyQP
    from mobman.sim.interface import base_limits

    c, ref = cfg.controller, cfg.reference
    missing = [k for k in ("ee_x", "ee_y", "ee_z") if getattr(ref, k) is None]
    if missing:
        raise ValueError(f"reference.{missing[0]}: missing (whole_body_qp tracks the end effector's x, y, z)")
    rate = kwargs.get("control_rate")
    if rate is None:
        raise ValueError("sim.control_rate: missing (whole_body_qp runs sampled: one QP per control step)")
    iface = kwargs.get("interface")
    if iface is None or iface.command != "velocity":
        raise ValueError("interface.command: whole_body_qp sends velocity commands; expected 'velocity', got "
                         f"{'torque' if iface is None else iface.command!r}")
    n_arm = model.n_eta - 2
    if c.q_nominal is not None and len(c.q_nominal) != n_arm:
        raise ValueError(f"controller.q_nominal: expected {n_arm} numbers (the arm joints), got {len(c.q_nominal)}")
    if c.accel is not None and not isinstance(c.accel, (int, float)) and len(c.accel) != n_arm:
        raise ValueError(f"controller.accel: expected a number or {n_arm} numbers (the arm joints), "
                         f"got {len(c.accel)}")
    collision = None
    if cfg.obstacles or c.self_collision:
        from mobman.model.collision import CollisionModel

        od = {**D.QP_OBSTACLE_DAMPER, **(dict(c.obstacle_damper) if c.obstacle_damper is not None else {})}
        collision = CollisionModel.build(model.robot, model, cfg.obstacles, self_collision=c.self_collision,
                                         min_gap=float(od.get("safety", 0.0)))
    with _field_errors("controller"):
        return WholeBodyQP(model, control_rate=float(rate), base=base_limits(model.robot, iface),
                           collision=collision, rate_margin=c.rate_margin,
                           task_share=c.task_share, task_max=c.task_max, task_speed=c.task_speed,
                           orientation=c.orientation, orientation_weight=c.orientation_weight, weights=None if c.weights is None else dict(c.weights),
                           posture=c.posture, q_nominal=c.q_nominal, accel=c.accel,
                           joint_damper=None if c.joint_damper is None else dict(c.joint_damper),
                           obstacle_damper=None if c.obstacle_damper is None else dict(c.obstacle_damper),
                           solver=c.solver)


def build_improved(cfg: ScenarioConfig, source: str):
    """Plant model, the [improved] table's controller, reference and simulate() arguments.

    The task-priority kinematic level with the (robust) adaptive or known-parameter torque
    level; [improved.sim] replaces the [sim] values it names. What the [improved] table (or
    its absence) leaves out is the defaults': K1, Gamma and the soft start from the robot,
    the reference and the actuator limits (:func:`mobman.control.defaults.improved_gains`).

    Parameters
    ----------
    cfg : ScenarioConfig
    source : str

    Returns
    -------
    plant, controller, reference, kwargs
        As :func:`build_seed`.

    Raises
    ------
    ValueError
        Content that does not fit the robot, naming the field.
    """
    from mobman.control import AdaptiveController, KnownParameterController
    from mobman.control.priority import TaskPriorityKinematic
    from mobman.model import Model

    imp: ImprovedConfig = cfg.improved if cfg.improved is not None else ImprovedConfig()
    plant, reference, kwargs = _common(cfg, source, imp.sim.to_dict() if imp.sim is not None else None)
    ref = cfg.reference
    rows = imp.ee_rows or tuple(r for r in ("x", "y", "z") if getattr(ref, f"ee_{r}") is not None)
    missing = [f"ee_{r}" for r in rows if getattr(ref, f"ee_{r}") is None]
    if missing or not rows:
        raise ValueError(f"reference.{missing[0] if missing else 'ee_x'}: missing (the improved controller "
                         "tracks an end-effector reference: improved.ee_rows, or ee_x/ee_y/ee_z)")
    with _field_errors("improved"):
        # the controller's own model: the plant's robot, or a nominal robot (preset overrides)
        ctrl_model = plant
        if imp.nominal is not None:
            if cfg.robot.preset is None:
                raise ValueError("improved.nominal: needs robot.preset (nominal = the preset with these overrides)")
            from mobman import robots

            try:
                nominal = robots.get(cfg.robot.preset, **dict(imp.nominal))
            except ValueError as exc:
                raise ValueError(f"improved.nominal: {exc}") from None
            ctrl_model = Model(nominal, velocities=plant.velocities)
        def kinematic(ramp: float):
            return TaskPriorityKinematic(
                ctrl_model, reference, ee_rows=rows, K=imp.K, K_theta=imp.K_theta, w_speed=imp.w_speed,
                w_heading=imp.w_heading, w_yaw=imp.w_yaw, epsilon=imp.epsilon, lambda_max=imp.lambda_max,
                objective=imp.objective, k_objective=imp.k_objective, joint_limits=imp.joint_limits,
                fd_step=imp.fd_step, fd_order=imp.fd_order, ramp=ramp, k_sing=imp.k_sing, margin=imp.margin,
                k_limit=imp.k_limit)
        eff = kwargs.get("effects")
        limits = None if eff is None else eff.saturation     # the actuators the controller drives
        known_limits = limits if imp.anti_windup else None
        from mobman.control.defaults import soft_start

        kin = kinematic(imp.ramp if imp.ramp is not None else soft_start(known_limits))
        K1 = None if imp.K1 == "rule" else imp.K1          # "rule": the derived value, as if left out
        Gamma = None if imp.Gamma == "rule" else imp.Gamma
        horizon, gain_bw = imp.adaptation_horizon, 0.0
        rate = control_rate(cfg, kwargs)
        rule_K1, rule_Gamma = K1 is None, Gamma is None
        if rule_K1 or (rule_Gamma and imp.torque != "known"):
            # what the table leaves out comes from the robot and the reference (a run along it:
            # only when needed; a Monte Carlo sweep over masses would otherwise redo it every run)
            derived = _derived_gains(ctrl_model, kin, reference, kwargs["q0"], float(kwargs.get("t_final", 0.0)),
                                     imp.parameter_set, known_limits, imp.velocity_bandwidth,
                                     imp.adaptation_bandwidth, rate, _delay_steps(kwargs, rate))
            if rule_K1:   # the rule's K1: scheduled on Mbar(q)
                K1, gain_bw = derived["K1"], derived["gain_bandwidth"]
            if rule_Gamma:
                Gamma = derived["Gamma"]
        if horizon is None:   # it belongs to the rule's K1 and Gamma together; else Eq. 3.34 as it is
            horizon = derived["adaptation_horizon"] if rule_K1 and rule_Gamma else 0.0
        iface = kwargs.get("interface")
        torque_interface = iface is None or iface.command == "torque"
        if rate is not None and gain_bw == 0.0 and torque_interface:
            _warn_sampled_gain(ctrl_model, K1, kwargs["q0"], rate)
        command, origin = _traction(imp, ctrl_model, rate, torque_interface)
        if imp.torque == "known":
            ctrl = KnownParameterController(ctrl_model, kin, K1=K1, command_limits=command, command_origin=origin)
        else:
            p0 = (ctrl_model.parameter_vector(imp.parameter_set) if imp.p_hat0 == "nominal"
                  else _p_hat0(imp.p_hat0))
            ctrl = AdaptiveController(ctrl_model, kin, K1=K1, Gamma=Gamma, parameter_set=imp.parameter_set,
                                      p_hat0=p0, sigma=imp.sigma, e_modification=imp.e_modification,
                                      dead_zone=imp.dead_zone, bounds=imp.bounds, adaptation=imp.adaptation,
                                      composite_gain=imp.composite_gain, filter_bandwidth=imp.filter_bandwidth,
                                      torque_limits=limits if imp.anti_windup else None,
                                      windup_band=imp.windup_band,
                                      adaptation_horizon=0.0 if imp.adaptation == "composite" else horizon,
                                      gain_bandwidth=gain_bw, command_limits=command, command_origin=origin)
    return plant, ctrl, reference, kwargs


_GAINS: dict = {}


def _traction(imp: ImprovedConfig, model, rate: float | None, torque_interface: bool):
    """The improved controller's own limit on the wheel torques it commands, and where it comes
    from (for the run's metadata): [improved] traction's rule when the controller runs sampled
    (:func:`mobman.control.defaults.traction_limits`), its number, or none ("off", continuous
    time with the rule, or a velocity interface, whose servo applies the torques)."""
    rule = imp.traction is None or imp.traction == "rule"
    if imp.traction == "off" or not torque_interface or (rule and rate is None):
        return None, None
    robot = model.robot
    if rule:
        from mobman.control.defaults import traction_limits

        limits = traction_limits(robot, imp.traction_friction, imp.traction_share)
        mass = robot.base.mass + sum(link.mass for link in robot.links)
        origin = {"rule": "traction: mu_d s m g R / 2 per driving wheel", "friction": imp.traction_friction,
                  "share": imp.traction_share, "mass": mass, "gravity": robot.gravity,
                  "wheel_radius": robot.base.wheel_radius, "wheel_torque": float(limits[0]), "control_rate": rate}
        return limits, origin
    limits = np.array([float(imp.traction)] * 2 + [np.inf] * (model.n_eta - 2))
    return limits, {"rule": "improved.traction", "wheel_torque": float(imp.traction)}


def _warn_sampled_gain(model, K1, q0, rate: float) -> None:
    """Log a warning when a table's constant K1 puts the sampled velocity loop past its bound at
    q0: e_k+1 = (I - T Mbar^-1 K1) e_k needs T eig(Mbar^-1 K1) < 2 (docs/theory.md section 14)."""
    import logging

    from mobman.control.base import as_gain_matrix

    n = model.n_eta
    K = as_gain_matrix(K1, n, "improved.K1")
    a = float(np.max(np.abs(np.linalg.eigvals(np.linalg.solve(model.reduced_mass(q0), K))))) / float(rate)
    if a >= 2.0:
        logging.getLogger("mobman.scenarios").warning(
            "improved.K1: the table's gain gives the sampled velocity loop T eig(Mbar^-1 K1) = %.3g at q0, past "
            "the bound 2 at %g Hz (it is unstable there; --set improved.K1=rule --set improved.Gamma=rule uses "
            "the gains designed for the period)", a, rate)


def control_rate(cfg: ScenarioConfig, kwargs: Mapping[str, Any]) -> float | None:
    """The rate (Hz) the controller of a scenario runs at: [sim] control_rate, or on an engine
    plant without it every engine step (1 / [plant] timestep); None: continuous time.

    Parameters
    ----------
    cfg : ScenarioConfig
    kwargs : mapping
        simulate()'s keyword arguments (:func:`_common`'s, with [improved.sim] applied).

    Returns
    -------
    float or None
    """
    if kwargs.get("control_rate") is not None:
        return float(kwargs["control_rate"])
    if cfg.plant is not None and cfg.plant.engine == "mujoco":
        from mobman.plants.mjcf import MjcfOptions

        step = cfg.plant.timestep if getattr(cfg.plant, "timestep", None) is not None else MjcfOptions.timestep
        return 1.0 / float(step)
    return None


def _delay_steps(kwargs: Mapping[str, Any], rate: float | None) -> int:
    """The measurement delay in control periods (0 in continuous time)."""
    delay = float(kwargs.get("delay") or 0.0)
    return 0 if rate is None or delay <= 0 else int(round(delay * rate))


def _derived_gains(model, kin, reference, q0, t_final: float, parameter_set: str, saturation,
                   velocity_bandwidth: float, adaptation_bandwidth: float, rate: float | None = None,
                   delay_steps: int = 0) -> dict:
    """:func:`mobman.control.defaults.improved_gains`, computed once per process for each set of
    what it depends on (a sweep builds the same run again and again)."""
    import json

    from mobman.control.defaults import improved_gains

    sat = None if saturation is None else np.asarray(saturation, dtype=float).tobytes()
    key = (model.key, np.asarray(model.parameter_vector(), float).tobytes(),
           json.dumps(reference.to_dict(), sort_keys=True, default=str), np.asarray(q0, float).tobytes(),
           float(t_final), json.dumps(kin.describe(), sort_keys=True, default=str), parameter_set, sat,
           float(velocity_bandwidth), float(adaptation_bandwidth), rate, int(delay_steps))
    if key not in _GAINS:
        if len(_GAINS) > 256:
            _GAINS.clear()
        _GAINS[key] = improved_gains(model, kin, q0, t_final, parameter_set=parameter_set, saturation=saturation,
                                     velocity_bandwidth=velocity_bandwidth, adaptation_bandwidth=adaptation_bandwidth,
                                     control_rate=rate, delay_steps=delay_steps)
    return {k: np.array(v, copy=True) if isinstance(v, np.ndarray) else v for k, v in _GAINS[key].items()}


@contextlib.contextmanager
def _field_errors(table: str) -> Iterator[None]:
    """Name the scenario table in a controller's ValueError (its constructor names the option only)."""
    try:
        yield
    except np.linalg.LinAlgError as exc:
        raise ValueError(f"{table}: {exc}") from None
    except ValueError as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else "invalid value"
        for pre in ("controller.", "improved."):
            if msg.startswith(pre):
                msg = msg[len(pre):]
                break
        key = msg.split(":", 1)[0]
        if key in _CONSTRUCTOR_NAMES:            # the law's argument name -> the scenario's key
            msg = _CONSTRUCTOR_NAMES[key] + msg[len(key):]
        elif not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.\[\]]*", key):   # a message naming no field (numpy's)
            msg = f"invalid values ({msg})"
        raise ValueError(f"{table}.{msg}" if not msg.startswith("invalid values") else f"{table}: {msg}") from None


_CONSTRUCTOR_NAMES = {"gain": "K"}
"""Constructor arguments whose scenario key differs (BacksteppingKinematic's gain is controller.K)."""
