"""The physical URDF export (``base="wheels"``) and the round trip export -> import (issue 12, item 6).

``from_urdf`` of either export form gives back the same model: Mbar, Cbar, Gbar and the
end effector at seeded states, against the model of the exported robot (with the wheel spin
inertia raised to the export's floor where it is smaller); MuJoCo's URDF loader accepts the
physical form (every moving body has mass and inertia).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import mobman
from conftest import three_link_robot
from mobman.benchmarks import general_robot
from mobman.model.urdf import robot_to_urdf
from mobman.plants.mjcf import MjcfOptions, equivalent_robot
from mobman.robots import from_urdf, thesis_5dof


def _prismatic_three_link():
    r = three_link_robot()
    return r.replace(name="three_link_prismatic",
                     links=(r.links[0], dataclasses.replace(r.links[1], joint="prismatic"), r.links[2]))


ROBOTS = {"thesis_5dof": thesis_5dof, "three_link": three_link_robot, "three_link_prismatic": _prismatic_three_link,
          "general5-p2": lambda: general_robot(5, prismatic=(2,))}


def _same_model(a: mobman.Model, b: mobman.Model, seed: int) -> float:
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(20):
        q, eta = rng.uniform(-1.0, 1.0, a.nq), rng.uniform(-1.0, 1.0, a.n_eta)
        for x, y in zip(a.reduced_dynamics(q, eta), b.reduced_dynamics(q, eta)):
            worst = max(worst, float(np.max(np.abs(x - y)) / max(1.0, np.max(np.abs(x)))))
        worst = max(worst, float(np.max(np.abs(a.ee_position(q) - b.ee_position(q)))))
    return worst


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_physical_form_round_trip(name, tmp_path):
    robot = ROBOTS[name]()
    path = tmp_path / "robot.urdf"
    path.write_text(mobman.Model(robot).to_urdf(base="wheels"))
    back = from_urdf(path, ee_link="end_effector", gravity=robot.gravity)
    want = equivalent_robot(robot, MjcfOptions(wheel_armature=0.0))
    assert back.base.wheel_radius == robot.base.wheel_radius and back.base.half_track == robot.base.half_track
    assert back.base.wheel_inertia == pytest.approx(want.base.wheel_inertia, rel=1e-12)
    assert [link.joint for link in back.links] == [link.joint for link in robot.links]
    assert _same_model(mobman.Model(want), mobman.Model(back), 3) <= 1e-12


@pytest.mark.parametrize("name", ["three_link", "three_link_prismatic", "general5-p2"])
def test_planar_form_round_trip(name, tmp_path):
    robot = ROBOTS[name]()
    assert robot.base.wheel_inertia > 0          # the planar form has wheel joints only then
    path = tmp_path / "robot.urdf"
    path.write_text(robot_to_urdf(robot))
    back = from_urdf(path, ee_link="end_effector", base_link="base_link", gravity=robot.gravity,
                     lock={"base_x": 0.0, "base_y": 0.0, "base_yaw": 0.0})
    assert _same_model(mobman.Model(robot), mobman.Model(back), 4) <= 1e-12


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_mujoco_loads_the_physical_form(name):
    mujoco = pytest.importorskip("mujoco")
    robot = ROBOTS[name]()
    m = mujoco.MjModel.from_xml_string(robot_to_urdf(robot, base="wheels"))
    types = {mujoco.mjtJoint.mjJNT_HINGE: "revolute", mujoco.mjtJoint.mjJNT_SLIDE: "prismatic"}
    names = [m.joint(i).name for i in range(m.njnt)]
    assert set(names) == {"wheel_right_joint", "wheel_left_joint"} | {f"joint{i + 1}" for i in range(robot.n_links)}
    for i, link in enumerate(robot.links):
        assert types[int(m.jnt_type[m.joint(f"joint{i + 1}").id])] == link.joint
    moving = [b for b in range(1, m.nbody) if m.body_jntnum[b] > 0]
    assert len(moving) == robot.n_links + 2
    assert all(m.body_mass[b] > 0 and np.all(m.body_inertia[b] > 0) for b in moving)
    arm = sum(link.mass for link in robot.links)
    assert float(np.sum(m.body_mass[moving])) - arm == pytest.approx(2 * _wheel_mass(robot), rel=1e-9)


def _wheel_mass(robot) -> float:
    from mobman.plants.mjcf import mass_split

    return mass_split(robot, MjcfOptions(wheel_armature=0.0)).wheel_mass


def test_physical_form_of_tiago_round_trip(tmp_path):
    robot = mobman.robots.tiago() if _has_erd() else pytest.skip("example-robot-data is not installed")
    path = tmp_path / "tiago.urdf"
    path.write_text(robot_to_urdf(robot, base="wheels"))
    back = from_urdf(path, ee_link="end_effector")
    assert back.links[0].joint == "prismatic"
    assert _same_model(mobman.Model(robot), mobman.Model(back), 5) <= 1e-12


def _has_erd() -> bool:
    try:
        mobman.robots.example_robot_data_file("tiago_description", "robots", "tiago_no_hand.urdf")
    except (ModuleNotFoundError, FileNotFoundError):
        return False
    return True


def test_base_form_checked_and_cli(tmp_path, capsys):
    from mobman.cli import main

    with pytest.raises(ValueError, match=r"^base: expected one of planar, wheels, got 'floating'$"):
        robot_to_urdf(thesis_5dof(), base="floating")
    out = tmp_path / "thesis.urdf"
    assert main(["export", "urdf", "thesis_5dof", "--base", "wheels", "-o", str(out)]) == 0
    assert out.read_text() == robot_to_urdf(thesis_5dof(), base="wheels")
    assert 'type="continuous"' in out.read_text() and "base_x" not in out.read_text()


def test_limits_survive_both_urdf_forms(tmp_path):
    """Position, velocity and effort limits written by the export come back from the import
    (arm joints in both forms; the wheels' in the physical form, where wheels are joints)."""
    from mobman.robots.spec import DiffDriveBase, Link, RobotSpec

    r = thesis_5dof()
    links = (dataclasses.replace(r.links[0], position_limits=(-2.0, 2.5), effort_limit=80.0, velocity_limit=3.0),
             dataclasses.replace(r.links[1], position_limits=(-0.5, 1.6)))
    robot = RobotSpec(name="limited", base=DiffDriveBase(**{**dataclasses.asdict(r.base), "wheel_effort_limit": 20.0,
                                                           "wheel_velocity_limit": 12.0}),
                      links=links, mount_xyz=r.mount_xyz, ee_xyz=r.ee_xyz, gravity=r.gravity)
    path = tmp_path / "limited.urdf"
    path.write_text(robot_to_urdf(robot, base="wheels"))
    back = from_urdf(path, ee_link="end_effector")
    np.testing.assert_array_equal(back.position_limits(), robot.position_limits())
    np.testing.assert_array_equal(back.effort_limits(), robot.effort_limits())
    np.testing.assert_array_equal(back.velocity_limits(), robot.velocity_limits())
    assert isinstance(back.links[1], Link) and back.links[1].effort_limit is None   # none stays none
