"""The random references for a robot without a closed-form arm (benchmarks/robot_references.py,
issue 15 item 6: TIAGo).

Independent of the generator's own inverse kinematics: the scenario's reference expressions,
parsed by mobman.reference, put the end effector where the robot's forward kinematics (the
RobotSpec's model, checked against Pinocchio in test_urdf_import) puts it at q0, with the
base heading along its velocity reference; q0 keeps the margin inside every range, and the
reference's speeds stay within the set's 0.3 m/s. The scenario file loads and names the URDF's
effort limits.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import mobman
from mobman import robots
from mobman.reference import Reference
from mobman.scenarios import load_scenario

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import robot_references as rr  # noqa: E402

try:
    robots.example_robot_data_file("tiago_description", "robots", "tiago_no_hand.urdf")
except (ModuleNotFoundError, FileNotFoundError):
    pytest.skip("example-robot-data is not installed (mobman[robots])", allow_module_level=True)


@pytest.fixture(scope="module")
def tiago_ref():
    spec = robots.get("tiago")
    model = mobman.Model(spec)
    ref = rr.random_reference("spline", np.random.default_rng(3), model, spec, rr.BOX["tiago"])
    return spec, model, ref


def test_the_reference_starts_where_the_robot_is(tiago_ref):
    spec, model, ref = tiago_ref
    r = Reference(**ref["reference"])
    q0 = np.asarray(ref["q0"])
    s = r(0.0)
    np.testing.assert_allclose(model.ee_position(q0), s.ee, atol=1e-8)
    assert np.isclose(np.arctan2(s.base_vel[1], s.base_vel[0]), q0[2], atol=1e-12)
    L = spec.position_limits()
    share = np.minimum(q0[3:] - L[:, 0], L[:, 1] - q0[3:]) / (L[:, 1] - L[:, 0])
    assert share.min() >= rr.MARGIN - 1e-12


def test_the_reference_keeps_to_the_speed_limit(tiago_ref):
    _, _, ref = tiago_ref
    r = Reference(**ref["reference"])
    ts = np.linspace(0.0, rr.T_FINAL, 601)
    vb = np.array([np.linalg.norm(r(t).base_vel) for t in ts])
    ve = np.array([np.linalg.norm(r(t).ee_vel) for t in ts])
    assert 0.02 <= vb.min() and vb.max() <= rr.V_MAX and ve.max() <= rr.V_MAX
    assert ref["max_speed"][1] == pytest.approx(ve.max(), rel=0.02)


def test_the_scenario_carries_the_urdf_effort_limits(tiago_ref, tmp_path):
    spec, _, ref = tiago_ref
    p = tmp_path / "r.toml"
    p.write_text(rr.scenario_toml({**ref, "name": "ref00"}))
    scn = load_scenario(p)
    assert scn.config.actuators.saturation == tuple(spec.effort_limits())
    assert "improved" not in scn.data


def test_bad_family_is_named(tiago_ref):
    spec, model, _ = tiago_ref
    with pytest.raises(ValueError, match=r"^kind: expected one of line"):
        rr.random_reference("zigzag", np.random.default_rng(0), model, spec, rr.BOX["tiago"])
