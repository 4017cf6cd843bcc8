"""Issue 23: the improved controller's sampled design limits the wheel torques it commands to
what traction carries (docs/theory.md section 14); continuous-time runs are unchanged."""

from __future__ import annotations

import numpy as np
import pytest

import mobman
from mobman.control import defaults
from mobman.control.laws import command_limit
from mobman.numerics.status import SINGULAR
from mobman.scenarios import load_scenario

RULE = {"improved.K1": "rule", "improved.Gamma": "rule"}


def _limit(HB, tau_bar, tau_max):
    out = np.array(tau_bar, dtype=float)
    n = out.size
    code = command_limit(np.ascontiguousarray(HB, dtype=float), out, np.asarray(tau_max, dtype=float),
                         np.zeros(n * n + 2 * n))
    return code, out


def test_the_traction_limit_of_the_thesis_robot_by_hand():
    """tau_w_max = mu_d s m g R / 2: the thesis robot's 38 kg (base 32, links 3 + 3), R = 0.5 m,
    g = 9.8 (its own): 0.5 * 0.5 * 38 * 9.8 * 0.5 / 2 = 23.275 N m per wheel, none on the arm."""
    robot = mobman.robots.thesis_5dof()
    assert robot.base.mass + sum(link.mass for link in robot.links) == 38.0
    assert (robot.gravity, robot.base.wheel_radius) == (9.8, 0.5)
    lim = defaults.traction_limits(robot)
    np.testing.assert_array_equal(lim[2:], np.inf)
    assert lim[0] == lim[1] == pytest.approx(23.275, rel=1e-14)
    # full friction and weight: about the 100 N m a wheel carries on MuJoCo's floor (friction 1.0)
    assert defaults.traction_limits(robot, friction=1.0, share=1.0)[0] == pytest.approx(93.1, rel=1e-14)
    for kw, words in ((dict(friction=0.0), "traction_friction: expected a positive number"),
                      (dict(share=1.5), "traction_share: expected a number in (0, 1]")):
        with pytest.raises(ValueError, match=words.replace("(", r"\(").replace("]", r"\]")):
            defaults.traction_limits(robot, **kw)
    with pytest.raises(ValueError, match="no traction to derive"):
        defaults.traction_limits(robot.replace(gravity=0.0))


def test_command_limit_clips_the_solved_torques_and_leaves_the_rest_bit_for_bit():
    model = mobman.Model(mobman.robots.thesis_5dof())
    HB = model.reduced_input_map(np.array([0.3, -0.2, 0.7, 0.4, 1.1]))
    tau = np.array([40.0, -5.0, 300.0, -12.0])
    tau_max = np.array([20.0, 20.0, np.inf, np.inf])
    code, out = _limit(HB, HB @ tau, tau_max)
    assert code == 0
    np.testing.assert_allclose(np.linalg.solve(HB, out), [20.0, -5.0, 300.0, -12.0], rtol=1e-12, atol=1e-10)
    inside = HB @ np.array([19.0, -5.0, 300.0, -12.0])
    code, out = _limit(HB, inside, tau_max)
    assert code == 0 and np.array_equal(out, inside)            # untouched: the same bits
    code, out = _limit(np.zeros((4, 4)), np.ones(4), tau_max)
    assert code == SINGULAR and np.array_equal(out, np.ones(4))  # left to the actuators


def test_the_rule_reaches_the_sampled_controller_only_and_the_plant_keeps_its_actuators():
    lim = defaults.traction_limits(mobman.robots.thesis_5dof())
    _, cont, _, kw = load_scenario("case1-z1").build("improved")
    assert cont.command_limits is None and "cmax" not in cont.law_inputs()
    assert "command_limits" not in cont.describe()
    _, ctrl, _, kw = load_scenario("case1-z1", {"sim.control_rate": 200.0, **RULE}).build("improved")
    np.testing.assert_array_equal(ctrl.command_limits, lim)
    assert kw.get("effects") is None                            # the plant's actuators: unlimited
    assert ctrl.torque_limits is None and ctrl.kinematic.ramp == defaults.SOFT_START
    d = ctrl.describe()
    assert d["command_limits"] == [lim[0], lim[0], None, None]
    assert d["command_limits_origin"]["friction"] == defaults.TRACTION_FRICTION
    assert d["command_limits_origin"]["share"] == defaults.TRACTION_SHARE
    np.testing.assert_array_equal(ctrl.law_inputs()["tmax"], lim)   # the anti-windup pauses there
    # with actuator limits too: the anti-windup pauses at the lower of the two, the metadata keeps both
    _, both, _, kw = load_scenario("case1-z1", {"sim.control_rate": 200.0, "actuators.saturation": 50.0,
                                                **RULE}).build("improved")
    np.testing.assert_array_equal(kw["effects"].saturation, 50.0)
    np.testing.assert_array_equal(both.law_inputs()["tmax"], [lim[0], lim[0], 50.0, 50.0])
    assert both.describe()["torque_limits"] == [50.0] * 4
    # the user's word: off, a number (also in continuous time), another friction and share
    for over, want in (({"improved.traction": "off"}, None),
                       ({"improved.traction": 30.0, "sim.control_rate": None}, [30.0, 30.0, np.inf, np.inf]),
                       ({"improved.traction_friction": 1.0, "improved.traction_share": 0.8}, 3.2 * lim),
                       ({"interface.command": "velocity"}, None)):             # the servo applies the torques
        _, c, _, _ = load_scenario("case1-z1", {"sim.control_rate": 200.0, **RULE, **over}).build("improved")
        if want is None:
            assert c.command_limits is None, over
        else:
            np.testing.assert_allclose(c.command_limits, want, rtol=1e-14, err_msg=str(over))
    _, known, _, _ = load_scenario("case1-z1", {"sim.control_rate": 200.0, "improved.torque": "known",
                                                **RULE}).build("improved")
    np.testing.assert_array_equal(known.command_limits, lim)


@pytest.mark.parametrize("value, words", [
    (-1.0, "improved.traction: expected 'rule', 'off' or a positive number (N m per wheel), got -1.0"),
    ("slip", "improved.traction: expected one of 'rule', 'off', got 'slip'"),
    (True, "improved.traction: expected 'rule', 'off' or a positive number (N m per wheel), got a boolean"),
])
def test_a_bad_traction_is_one_line_and_exit_2(capsys, tmp_path, value, words):
    from mobman.cli import main

    code = main(["run", "case1-z1", "--controller", "improved", "--set", f"improved.traction={_toml(value)}",
                 "--out", str(tmp_path / "o")])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and words in err, err


@pytest.mark.parametrize("key, value, words", [
    ("traction_friction", 0, "improved.traction_friction: expected a number > 0 <= 10, got 0"),
    ("traction_share", 1.5, "improved.traction_share: expected a number > 0 <= 1, got 1.5"),
    ("traction_share", "half", "improved.traction_share: expected a number > 0 <= 1, got a string"),
])
def test_bad_traction_rule_inputs_are_named(key, value, words):
    with pytest.raises(ValueError) as err:
        load_scenario("case1-z1", {f"improved.{key}": value})
    assert words in str(err.value) and "\n" not in str(err.value)


def _toml(value) -> str:
    return "true" if value is True else (f'"{value}"' if isinstance(value, str) else repr(value))


def test_the_commanded_wheel_torques_of_a_sampled_run_stay_inside_traction_on_both_paths():
    """case1-z1 starts 1.41 m off its reference: sampled at 200 Hz the rule's law asks the wheels
    for more than traction within 0.1 s. Both paths clip there, and agree."""
    from mobman.sim import simulate

    plant, ctrl, ref, kw = load_scenario("case1-z1", {"sim.control_rate": 200.0, "sim.t_final": 0.5,
                                                      **RULE}).build("improved")
    lim = ctrl.command_limits[0]
    a = simulate(plant, ctrl, ref, backend="fast", **kw)
    b = simulate(plant, ctrl, ref, backend="reference", **kw)
    assert a.success and b.success, (a.message, b.message)
    assert a.metadata["controller"]["command_limits"][0] == lim
    for r in (a, b):
        w = np.abs(r.tau[:, :2])
        assert np.max(w) <= lim * (1 + 1e-12)
        assert np.sum(w >= lim * (1 - 1e-9)) >= 5           # it binds, for a while
    for k in ("q", "eta", "p_hat", "tau", "tau_bar"):
        np.testing.assert_allclose(getattr(a, k), getattr(b, k), rtol=1e-9, atol=1e-9, err_msg=k)


def test_continuous_time_runs_are_the_same_as_without_the_traction_rule():
    """The rule belongs to the sampled design: case1-z1's continuous improved run is the run with
    the rule off, bit for bit (the same compiled loop: no command limit in it)."""
    from mobman.sim import simulate

    over = {"sim.t_final": 1.0, **RULE}
    runs = []
    for traction in ("rule", "off"):
        plant, ctrl, ref, kw = load_scenario("case1-z1", {**over, "improved.traction": traction}).build("improved")
        runs.append(simulate(plant, ctrl, ref, **kw))
    a, b = runs
    assert a.success and a.metadata["backend"] == "fast"
    for k in ("t", "q", "eta", "p_hat", "tau", "tau_bar"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    assert "command_limits" not in a.metadata["controller"]


@pytest.mark.slow
def test_case1_z1_on_mujoco_at_200_hz_tracks_inside_traction():
    """Issue 23's target: case1-z1 with the rule's gains on MuJoCo at 200 Hz, the default wheel
    inertia, no torque limits: EE error max after 5 s <= 2e-3 m from the saved arrays, the
    wheels' commanded torque within traction (without the limit the wheels slip and the run
    diverges at 0.22 s)."""
    pytest.importorskip("mujoco", reason="the MuJoCo plant needs the mujoco package (mobman[mujoco])")
    from mobman.runner import run_scenario

    scn = load_scenario("case1-z1", {"sim.control_rate": 200.0, "plant.engine": "mujoco", **RULE})
    res, m = run_scenario(scn, controller="improved", figures=False)
    assert res.success, res.message
    e = np.linalg.norm(np.asarray(res.ee) - np.asarray(res.ee_d), axis=1)
    assert e[np.asarray(res.t) >= 5.0].max() <= 2e-3
    assert m["verdict"]["result"] == "tracking"
    lim = defaults.traction_limits(mobman.robots.thesis_5dof())[0]
    assert np.abs(res.tau[:, :2]).max() <= lim * (1 + 1e-12)
    assert res.metadata["controller"]["command_limits"][:2] == [lim, lim]
    assert "saturation" not in res.metadata.get("effects", {})
