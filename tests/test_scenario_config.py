"""The typed scenario configuration (mobman.scenarios.config): frozen keyword-only tables, every
problem at once with its field path, exact TOML round trips, defaults identical to the constructors'."""

from __future__ import annotations

import dataclasses
import inspect
import pickle

import numpy as np
import pytest

from mobman.control import (
    AdaptiveController,
    BacksteppingKinematic,
    ComputedTorqueController,
    KnownParameterController,
    defaults,
)
from mobman.control.kinematic import TASK_ROWS
from mobman.control.priority import TaskPriorityKinematic
from mobman.scenarios import Scenario, list_scenarios, load_scenario, scenario_from_data
from mobman.scenarios import config as C


@pytest.mark.parametrize("name", list(list_scenarios()))
def test_every_builtin_round_trips_exactly(name, tmp_path):
    cfg = load_scenario(name).config
    assert isinstance(cfg, C.ScenarioConfig)
    assert C.ScenarioConfig.from_toml(cfg.to_toml()) == cfg
    assert C.ScenarioConfig.from_dict(cfg.to_dict()) == cfg
    assert cfg.to_dict() == C.ScenarioConfig.from_dict(cfg.to_dict()).to_dict()
    cfg.save(tmp_path / "s.toml")
    assert C.ScenarioConfig.load(tmp_path / "s.toml") == cfg
    assert pickle.loads(pickle.dumps(cfg)) == cfg                  # sweeps send configurations to workers
    assert scenario_from_data(cfg.to_dict(), "x").config == cfg


def test_round_trip_of_values_that_toml_spells_differently():
    data = load_scenario("robust").data
    data["sim"].update(max_step=float("inf"), substeps=4.0, atol=[1e-9] * 9, max_nfev=10**12)
    data["controller"]["K1"] = [[1, 0, 0, 0], [0, 2, 0, 0], [0, 0, 3, 0], [0, 0, 0, 4]]
    data["improved"]["sim"] = {"rtol": 1e-8}
    cfg = C.ScenarioConfig.from_dict(data)
    assert cfg.sim.substeps == 4 and type(cfg.sim.substeps) is int       # typed: a whole number is an int
    assert cfg.controller.K1[1] == (0.0, 2.0, 0.0, 0.0) and type(cfg.controller.K1[1][1]) is float
    assert C.ScenarioConfig.from_toml(cfg.to_toml()) == cfg


def test_every_problem_at_once_with_its_field_path():
    data = load_scenario("robust").data
    data["sim"]["rtol"] = 2.0
    data["controller"]["Gamma"] = "x"
    data["improved"]["sigma"] = -1
    data["improved"]["sim"] = {"method": "Euler"}
    data["noise"]["bandwidth"] = True
    data["robot"]["file"] = "r.toml"
    data["initial"]["q"][2] = "x"
    data["disturbance"]["torque"][1] = "foo(t)"
    data["actuators"] = {"saturation": [1.0, -1.0]}
    with pytest.raises(ValueError) as info:
        C.ScenarioConfig.from_dict(data)
    msg = str(info.value)
    for needle in ("sim.rtol: expected a number > 0 <= 1, got 2.0", "controller.Gamma: expected",
                   "improved.sigma: expected a number >= 0, got -1.0", "improved.sim.method: expected one of",
                   "noise.bandwidth: expected a number > 0.1 <= 1e+06, got a boolean (true)",
                   "robot: expected exactly one of preset, file or spec, got preset, file",
                   "initial.q[2]: expected a number", "disturbance.torque[1]: function 'foo'",
                   "actuators.saturation[1]: expected a number > 0, got -1.0"):
        assert needle in msg, (needle, msg)
    assert msg.count("; ") >= 8 and "\n" not in msg                 # (the expression message has one too)


def test_tables_built_by_keyword_check_themselves():
    with pytest.raises(ValueError) as info:
        C.SimConfig(t_final=-1.0, rtol=2.0, method="Euler")
    assert str(info.value).count("; ") == 2 and str(info.value).startswith("sim.t_final: expected a number > 0")
    with pytest.raises(ValueError, match=r"^improved\.K1: expected a number"):
        C.ImprovedConfig(K1="fast")
    with pytest.raises(TypeError):
        C.SimConfig(1.0)                                     # keyword-only
    with pytest.raises(TypeError):
        C.InitialConfig()                                    # q is required
    sim = C.SimConfig(t_final=2)
    assert sim.t_final == 2.0 and type(sim.t_final) is float and sim.to_dict() == {"t_final": 2.0}
    with pytest.raises(dataclasses.FrozenInstanceError):
        sim.t_final = 3.0                                    # frozen
    cfg = load_scenario("case1").config
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.controller.K1 = 1.0
    assert cfg.replace(sim=sim).sim == sim and cfg.sim != sim


def test_a_scenario_built_from_typed_tables_runs_like_its_file():
    file = load_scenario("case1").config
    by_hand = C.ScenarioConfig(
        name="case1", summary=file.summary, robot=C.RobotConfig(preset="thesis_5dof"),
        model=C.ModelConfig(velocities="wheels"), reference=file.reference,
        initial=C.InitialConfig(q=[0.0, 1.0, 0.0, 0.0, 1.5707963267948966], eta=[0.0] * 4),
        controller=C.BacksteppingAdaptiveConfig(damping=1.01, K=2.6, parameter_set="thesis6"),
        sim=C.SimConfig(t_final=10.0, dt=0.01, method="RK45", rtol=1e-6, atol=1e-9), improved=file.improved)
    assert by_hand == file


# ---------------------------------------------------------------------------- one place per default
def _default(func, name):
    return inspect.signature(func).parameters[name].default


def _config_default(klass, name):
    return {f.name: f.default for f in dataclasses.fields(klass)}[name]


@pytest.mark.parametrize("klass", [C.BacksteppingAdaptiveConfig, C.BacksteppingKnownConfig])
def test_seed_defaults_are_the_constructors(klass):
    kin = BacksteppingKinematic.__init__
    for key, arg in (("rows", "rows"), ("inverse", "inverse"), ("damping", "damping"), ("K", "gain")):
        assert _config_default(klass, key) == _default(kin, arg), key
    torque = AdaptiveController.__init__ if klass is C.BacksteppingAdaptiveConfig else KnownParameterController.__init__
    assert _config_default(klass, "K1") == _default(torque, "K1") == defaults.K1 == 80.0
    if klass is C.BacksteppingAdaptiveConfig:
        for key in ("Gamma", "parameter_set"):
            assert _config_default(klass, key) == _default(AdaptiveController.__init__, key), key
    assert defaults.ROWS == TASK_ROWS


def test_computed_torque_and_improved_defaults_are_the_constructors():
    for key in ("Kp", "Kzeta", "Ki"):
        assert _config_default(C.ComputedTorqueConfig, key) == _default(ComputedTorqueController.__init__, key)
    for key in ("K", "K_theta", "w_speed", "w_heading", "w_yaw", "epsilon", "lambda_max", "objective",
                "k_objective", "joint_limits", "fd_step", "fd_order", "k_sing", "margin"):
        assert _config_default(C.ImprovedConfig, key) == _default(TaskPriorityKinematic.__init__, key), key
    for key in ("parameter_set", "sigma", "e_modification", "dead_zone", "bounds"):
        assert _config_default(C.ImprovedConfig, key) == _default(AdaptiveController.__init__, key), key
    # left out, these come from the robot, the reference and the limits (defaults.improved_gains)
    for key in ("K1", "Gamma", "ramp"):
        assert _config_default(C.ImprovedConfig, key) is None, key


def test_a_table_that_leaves_options_out_builds_the_constructors_defaults():
    data = load_scenario("case1").data
    data["controller"] = {"kind": "backstepping_adaptive"}
    data["improved"] = {"ee_rows": ["x", "y", "z"]}
    scn = scenario_from_data(data, "<test>")
    plant, ctrl, ref, _ = scn.build()
    kin = BacksteppingKinematic(plant)
    assert ctrl.kinematic.rows == kin.rows and ctrl.kinematic.inverse == kin.inverse
    assert (ctrl.K1 == AdaptiveController(plant, kin).K1).all()
    _, imp, _, kw = scn.build("improved")
    prio = TaskPriorityKinematic(plant, ref)
    for key in ("K", "K_theta", "epsilon", "lambda_max", "k_sing", "margin"):
        assert getattr(imp.kinematic, key) == getattr(prio, key), key
    # what the rule derives (no actuator limits: the shortest soft start)
    assert imp.kinematic.ramp == defaults.SOFT_START
    Mb = plant.reduced_dynamics(kw["q0"], np.zeros(plant.n_eta))[0]
    np.testing.assert_allclose(imp.K1, defaults.VELOCITY_BANDWIDTH * Mb, rtol=1e-12)


def test_scenario_holds_the_config():
    scn = load_scenario("case1-z1")
    assert isinstance(scn, Scenario) and scn.data == scn.config.to_dict()
    again = scn.with_overrides({"controller.K1": 250, "robot.m2": 2.5})
    assert again.config.controller.K1 == 250.0 and dict(again.config.robot.overrides) == {"m2": 2.5}
    assert scn.config.controller.K1 == 80.0                  # the original is untouched


def test_an_empty_improved_table_is_no_improved_controller():
    data = load_scenario("case1").data
    data["improved"] = {}
    scn = scenario_from_data(data, "<test>")
    assert scn.config.improved == C.ImprovedConfig() and not scn.config.has_improved
    # an empty table is no table: the improved controller of the defaults (issue 15)
    data.pop("improved")
    _, none, _, _ = scenario_from_data(data, "<test>").build("improved")
    _, empty, _, _ = scn.build("improved")
    np.testing.assert_array_equal(empty.K1, none.K1)
    np.testing.assert_array_equal(empty.Gamma, none.Gamma)
    assert empty.kinematic.describe() == none.kinematic.describe()
    assert load_scenario("case1").config.has_improved
