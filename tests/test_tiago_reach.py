"""Issue 12 item 5: TIAGo as a preset and the tiago-reach scenario (needs example-robot-data)."""

from __future__ import annotations

import numpy as np
import pytest

from mobman import robots
from mobman.control import defaults
from mobman.scenarios import load_scenario


def _has_erd() -> bool:
    try:
        robots.example_robot_data_file("tiago_description", "robots", "tiago_no_hand.urdf")
    except (ModuleNotFoundError, FileNotFoundError):
        return False
    return True


needs_erd = pytest.mark.skipif(not _has_erd(), reason="example-robot-data is not installed (mobman[robots])")


def test_the_tiago_preset_names_what_it_needs_when_it_is_missing(monkeypatch):
    def missing(*parts):
        raise ModuleNotFoundError("example-robot-data is not installed (pip install 'mobman[robots]')")

    from mobman.robots import presets

    monkeypatch.setattr(presets, "example_robot_data_file", missing)   # where the presets look it up
    with pytest.raises(ValueError, match=r"^robot\.preset: 'tiago' needs example-robot-data is not installed"):
        robots.get("tiago")
    with pytest.raises(ValueError, match=r"robot\.overrides\.m_b: unknown override for tiago"):
        robots.get("tiago", m_b=3.0)


@needs_erd
def test_tiago_reach_builds_with_the_urdfs_limits():
    """The controller gets the URDF's ranges and rates (joint-limit barrier), its effort
    limits (anti-windup), no yaw row (arm_1 is off the turning axis), and the default gains (the
    scenario has no [improved] table)."""
    plant, ctrl, ref, kw = load_scenario("tiago-reach").build("improved")
    spec = robots.get("tiago")
    assert plant.robot == spec and plant.nq == 11
    np.testing.assert_array_equal(ctrl.torque_limits, spec.effort_limits())
    kin = ctrl.kinematic
    np.testing.assert_array_equal(kin.position_limits, spec.position_limits())
    np.testing.assert_array_equal(kin.rate_limits, spec.velocity_limits()[2:])
    assert kin.yaw_joint is None and kin.k_limit > 0     # arm_1 stands 9.4 cm off the base's turning axis
    lo, hi = spec.position_limits().T
    q_arm = kw["q0"][3:]
    assert np.all(q_arm > lo) and np.all(q_arm < hi)                   # it starts inside every range
    np.testing.assert_allclose(plant.ee_position(kw["q0"]), ref(0.0).ee, atol=1e-12)   # on its reference
    Mb = plant.reduced_dynamics(kw["q0"], np.zeros(plant.n_eta))[0]
    np.testing.assert_allclose(ctrl.K1, defaults.VELOCITY_BANDWIDTH * 0.5 * (Mb + Mb.T), rtol=1e-12)


@needs_erd
@pytest.mark.slow   # TIAGo's compiled loop, about a minute cold
def test_tiago_reach_meets_its_target_inside_every_limit():
    """EE error max after 5 s <= 1e-3 m with the estimates from zero, no joint range crossed,
    no rate more than 1 % above the URDF's, every torque inside its effort limit."""
    from mobman.runner import run_scenario

    result, m = run_scenario(load_scenario("tiago-reach"), None, controller="improved", figures=False)
    assert result.success, result.message
    assert result.metadata["backend"] == "fast"
    np.testing.assert_array_equal(result.p_hat[0], 0.0)
    assert m["ee_error"]["max_after"]["5"] <= 1e-3
    spec = robots.get("tiago")
    q = result.q[:, 3:]
    lo, hi = spec.position_limits().T
    assert np.all(q >= lo) and np.all(q <= hi)
    # the barrier steers each rate to 95 % of its limit but never gives up the end-effector task
    # for it: where the task needs the torso, it reaches 99.0 % of its 0.07 m/s (with the
    # rates 10,000/s and 20/s, 100.3 %)
    assert np.all(np.abs(result.eta[:, 2:]) <= 1.01 * spec.velocity_limits()[2:])
    assert np.all(np.abs(result.tau) <= spec.effort_limits() * (1 + 1e-12))
