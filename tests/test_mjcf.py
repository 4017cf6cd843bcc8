"""MJCF export checked with MuJoCo: mass matrix, gravity, end effector, physics, names, CLI.

The independent truth is MuJoCo's own dynamics of the exported file. On the rolling manifold
(roll = pitch = 0, z on the ground, no slip) MuJoCo's velocities are a linear function of
mobman's eta = [theta_R_dot, theta_L_dot, q_arm_dot]: qvel = H_mj(q) eta, with the free joint's
linear velocity the world-frame velocity of the base frame origin (x_dot, y_dot, 0) and its
angular velocity in the base frame (0, 0, theta_dot). Then H_mj^T M_mj H_mj must be mobman's
Mbar and H_mj^T qfrc_bias (at zero velocity) its Gbar.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import mobman
from conftest import three_link_robot
from mobman.plants.mjcf import MjcfOptions, equivalent_robot, mass_split, robot_to_mjcf
from mobman.robots.spec import DiffDriveBase, Link, RobotSpec
from mobman.robots import li_ge_ming_2007, thesis_5dof

mujoco = pytest.importorskip("mujoco")

ROBOTS = {"thesis_5dof": thesis_5dof, "li_ge_ming_2007": li_ge_ming_2007, "three_link": three_link_robot}


def three_link_prismatic() -> RobotSpec:
    """The three-link robot with its second joint prismatic (a slide in MuJoCo)."""
    import dataclasses

    r = three_link_robot()
    return r.replace(name="three_link_prismatic",
                     links=(r.links[0], dataclasses.replace(r.links[1], joint="prismatic"), r.links[2]))
N_STATES = 50


# ------------------------------------------------------------------ helpers
def load(robot: RobotSpec, **options):
    m = mujoco.MjModel.from_xml_string(robot_to_mjcf(robot, options=MjcfOptions(**options)))
    return m, mujoco.MjData(m)


def full_mass_matrix(m, d) -> np.ndarray:
    out = np.zeros((m.nv, m.nv))
    try:
        mujoco.mj_fullM(m, d, out)          # MuJoCo 4.x: (m, d, dst)
    except TypeError:
        mujoco.mj_fullM(m, out, d.qM)       # MuJoCo 3.x: (m, dst, M)
    return out


def addresses(m, robot: RobotSpec) -> tuple[dict[str, int], dict[str, int]]:
    names = ["base", "wheel_right", "wheel_left"] + [link.name for link in robot.links]
    return ({n: int(m.jnt_qposadr[m.joint(n).id]) for n in names},
            {n: int(m.jnt_dofadr[m.joint(n).id]) for n in names})


def set_state(m, d, robot: RobotSpec, q: np.ndarray, wheels=(0.0, 0.0)) -> None:
    qa, _ = addresses(m, robot)
    d.qpos[:] = 0.0
    b = qa["base"]
    d.qpos[b:b + 7] = [q[0], q[1], 0.0, math.cos(q[2] / 2), 0.0, 0.0, math.sin(q[2] / 2)]
    d.qpos[qa["wheel_right"]], d.qpos[qa["wheel_left"]] = wheels
    for i, link in enumerate(robot.links):
        d.qpos[qa[link.name]] = q[3 + i]
    d.qvel[:] = 0.0


def velocity_map(m, robot: RobotSpec, model: mobman.Model, q: np.ndarray) -> np.ndarray:
    """H_mj(q): MuJoCo qvel = H_mj eta on the rolling manifold."""
    _, va = addresses(m, robot)
    h = model.constraint_basis(q)
    hm = np.zeros((m.nv, model.n_eta))
    b = va["base"]
    hm[b:b + 2] = h[0:2]              # world-frame linear velocity of the base frame origin
    hm[b + 5] = h[2]                  # body-frame angular velocity: (0, 0, theta_dot)
    hm[va["wheel_right"]], hm[va["wheel_left"]] = model.wheel_map
    for i, link in enumerate(robot.links):
        hm[va[link.name]] = h[3 + i]
    return hm


def rel_err(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.linalg.norm(a - b) / max(1.0, np.linalg.norm(b)))


def roll_pitch_yaw(quat) -> tuple[float, float, float]:
    w, x, y, z = quat
    return (math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)),
            math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x)))),
            math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


# ------------------------------------------------- (a) dynamics against mobman
@pytest.mark.parametrize("name", [*ROBOTS, "three_link_prismatic"])
def test_mass_matrix_gravity_and_ee_match_mobman(name):
    robot = ROBOTS[name]() if name in ROBOTS else three_link_prismatic()
    m, d = load(robot)
    model = mobman.Model(equivalent_robot(robot), velocities="wheels")
    rng = np.random.default_rng(13)
    worst = {"Mbar": 0.0, "Gbar": 0.0, "ee": 0.0}
    for _ in range(N_STATES):
        q = np.concatenate([rng.uniform(-2.0, 2.0, 2), rng.uniform(-math.pi, math.pi, robot.nq - 2)])
        set_state(m, d, robot, q, wheels=rng.uniform(-3.0, 3.0, 2))
        mujoco.mj_forward(m, d)
        hm = velocity_map(m, robot, model, q)
        mbar, _, gbar = model.reduced_dynamics(q, np.zeros(model.n_eta))
        worst["Mbar"] = max(worst["Mbar"], rel_err(hm.T @ full_mass_matrix(m, d) @ hm, mbar))
        worst["Gbar"] = max(worst["Gbar"], rel_err(hm.T @ d.qfrc_bias, gbar))
        worst["ee"] = max(worst["ee"], rel_err(d.site("ee").xpos, model.ee_position(q)))
    assert max(worst.values()) <= 1e-9, worst
    total = robot.base.mass + sum(link.mass for link in robot.links)
    assert float(np.sum(m.body_mass)) == pytest.approx(total, rel=1e-12)
    assert m.opt.gravity[2] == -robot.gravity


def test_mass_split_keeps_the_base_totals():
    for robot in (f() for f in ROBOTS.values()):
        s = mass_split(robot)
        b, D, R = robot.base, robot.base.half_track, robot.base.wheel_radius
        assert s.base_mass + 2 * s.wheel_mass == pytest.approx(b.mass, rel=1e-14)
        first = s.base_mass * np.asarray(s.base_com) + s.wheel_mass * np.array([0.0, 0.0, 2 * R])
        assert first == pytest.approx(b.mass * np.asarray(b.com), abs=1e-12)
        yaw = (s.base_inertia + s.base_mass * (s.base_com[0] ** 2 + s.base_com[1] ** 2)
               + 2 * (s.wheel_mass * D * D + 0.5 * s.wheel_spin))
        assert yaw == pytest.approx(b.yaw_inertia + b.mass * (b.com[0] ** 2 + b.com[1] ** 2), rel=1e-12)
        assert s.wheel_spin + s.wheel_armature == pytest.approx(max(b.wheel_inertia, s.wheel_inertia))
        assert s.base_inertia > 0 and s.wheel_spin > 0
    # the thesis robot has no spin inertia: the floor, armature-free
    s = mass_split(thesis_5dof())
    assert s.wheel_inertia == pytest.approx(1e-3 * 32.0 * 0.25) and s.wheel_armature == 0.0
    assert equivalent_robot(thesis_5dof()).base.wheel_inertia == s.wheel_inertia
    assert equivalent_robot(li_ge_ming_2007()) == li_ge_ming_2007()


def test_wheel_parts_that_do_not_fit_are_refused():
    with pytest.raises(ValueError, match="wheel_mass.*yaw inertia"):
        robot_to_mjcf(thesis_5dof(), options=MjcfOptions(wheel_mass=0.6))   # 2 m_w D^2 > I_b = 1
    with pytest.raises(ValueError, match="wheel_armature: expected less than"):
        robot_to_mjcf(thesis_5dof(), options=MjcfOptions(wheel_armature=1.0))
    with pytest.raises(ValueError, match="base.yaw_inertia"):
        robot_to_mjcf(thesis_5dof(I_b=0.0))


# ----------------------------------------------------------- (b) physics
def _passive(robot: RobotSpec, ctrl_arm: np.ndarray | None = None, t_end: float = 1.0):
    m, d = load(robot)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    if ctrl_arm is not None:
        d.ctrl[2:] = ctrl_arm
    casters = [g for g in range(m.ngeom) if m.geom(g).name.startswith("caster_")]
    z = roll = pitch = 0.0
    gap = math.inf
    while d.time < t_end - 1e-9:
        mujoco.mj_step(m, d)
        r, p, _ = roll_pitch_yaw(d.qpos[3:7])
        z, roll, pitch = max(z, abs(d.qpos[2])), max(roll, abs(r)), max(pitch, abs(p))
        gap = min([gap] + [d.geom_xpos[g][2] - m.geom_size[g][0] for g in casters])
    caster_dist = min(abs(m.geom_pos[g][0]) for g in casters)
    return m, d, {"z": z, "roll": roll, "pitch": pitch, "gap": gap, "caster_dist": caster_dist}


@pytest.mark.parametrize("name", list(ROBOTS))
def test_passive_robot_stays_on_the_ground(name):
    robot = ROBOTS[name]()
    R = robot.base.wheel_radius
    model = mobman.Model(equivalent_robot(robot))
    hold = model.reduced_dynamics(np.zeros(robot.nq), np.zeros(model.n_eta))[2][2:]
    for ctrl in (None, hold):    # zero ctrl: the arm falls; mobman's gravity torques: it holds
        m, d, s = _passive(robot, ctrl)
        assert s["z"] <= R / 100, s                                   # wheels on the ground
        tilt = math.atan((R / 50) / s["caster_dist"])                 # resting on a caster
        assert s["pitch"] <= 2 * tilt and s["roll"] <= 1e-3, s
        assert s["gap"] >= -R / 100, s                                # casters at most barely touching
    assert np.max(np.abs(d.qpos[9:])) < 0.05                          # the held arm stays (pitch aside)
    assert np.linalg.norm(d.qpos[:2]) < 0.01


@pytest.mark.parametrize("name", list(ROBOTS))
def test_ctrl_signs_are_mobmans(name):
    robot = ROBOTS[name]()
    home = np.zeros(robot.nq)
    home[:3] = (0.3, -0.2, 0.6)
    m, d = load(robot, home=tuple(home))
    model = mobman.Model(equivalent_robot(robot))
    hold = model.reduced_dynamics(home, np.zeros(model.n_eta))[2][2:]
    tau = 0.05 * robot.base.wheel_radius * robot.gravity * float(np.sum(m.body_mass)) / 2
    heading = np.array([math.cos(0.6), math.sin(0.6)])
    for right, left in ((tau, tau), (tau, -tau)):
        mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
        d.ctrl[:] = (right, left, *hold)
        while d.time < 0.5:
            mujoco.mj_step(m, d)
        moved = d.qpos[:2] - home[:2]
        turned = roll_pitch_yaw(d.qpos[3:7])[2] - 0.6
        forward, lateral = moved @ heading, moved @ (-heading[1], heading[0])
        D = robot.base.half_track
        if left > 0:   # forward along the heading (no slip sideways), hardly turning
            assert forward > 0.01 and abs(lateral) < 0.05 * forward and abs(turned) < 0.1 * forward / D
        else:          # right forward, left back: mobman's positive yaw, hardly moving
            assert turned > 0.01 and abs(forward) < 0.25 * turned * D
    _, va = addresses(m, robot)
    for i, link in enumerate(robot.links):
        mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
        mujoco.mj_forward(m, d)
        acc0 = d.qacc.copy()
        d.ctrl[2 + i] = 1.0
        mujoco.mj_forward(m, d)
        assert d.qfrc_actuator[va[link.name]] == 1.0
        assert d.qacc[va[link.name]] - acc0[va[link.name]] > 0      # (Mbar^-1)_ii > 0 in mobman


def test_home_keyframe_and_options_are_written():
    robot = three_link_robot()
    q = (0.5, -1.0, 2.0, 0.1, -0.2, 0.3)
    m, d = load(robot, home=q, friction=(0.7, 0.01, 0.0), cone="pyramidal", timestep=0.002,
                noslip_iterations=7, solref=(0.005, 1.0), integrator="RK4", damping=0.5)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_forward(m, d)
    assert d.site("ee").xpos == pytest.approx(mobman.Model(robot).ee_position(np.array(q)), abs=1e-12)
    assert m.opt.timestep == 0.002 and m.opt.noslip_iterations == 7
    assert m.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL and m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    w = m.geom("wheel_right")
    assert list(w.friction) == [0.7, 0.01, 0.0] and w.condim[0] == 4 and list(w.solref) == [0.005, 1.0]
    assert m.geom("caster_0").condim[0] == 1
    assert m.dof_damping[m.jnt_dofadr[m.joint("shoulder").id]] == 0.5
    m0, _ = load(robot)   # defaults: no damping, stiffness or armature
    assert not np.any(m0.dof_damping) and not np.any(m0.jnt_stiffness) and not np.any(m0.dof_armature)


def test_options_report_every_problem():
    with pytest.raises(ValueError) as exc:
        MjcfOptions(friction=(1.0, -1.0), cone="round", solref=(0.001, 1.0), timestep=0.001,
                    noslip_iterations=-1, integrator="leapfrog", wheel_mass=0.0, home=(0.0, 0.0))
    msg = str(exc.value)
    for field in ("friction: expected 3 numbers", "cone: expected one of", "integrator: expected one of",
                  "noslip_iterations: expected a non-negative integer", "wheel_mass: expected a positive",
                  "home: expected"):
        assert field in msg, (field, msg)
    with pytest.raises(ValueError, match=r"solref: expected a time constant of at least 2 \* timestep"):
        MjcfOptions(solref=(0.001, 1.0))
    with pytest.raises(ValueError, match="home: expected 5 numbers"):
        robot_to_mjcf(thesis_5dof(), options=MjcfOptions(home=(0.0,) * 6))
    with pytest.raises(TypeError):
        MjcfOptions(0.5)  # keyword-only


def test_to_mjcf_delegates():
    robot = thesis_5dof()
    model = mobman.Model(robot)
    assert model.to_mjcf(timestep=0.002) == robot_to_mjcf(robot, options=MjcfOptions(timestep=0.002))


# -------------------------------------------------------------- (c) names
def test_names_with_markup_characters_round_trip():
    base = DiffDriveBase(wheel_radius=0.2, half_track=0.3, mass=10.0, yaw_inertia=0.5)
    eye = ((0.01, 0.0, 0.0), (0.0, 0.01, 0.0), (0.0, 0.0, 0.01))
    names = ['arm "1"', "a<b>&c", "it's & <done/>"]
    links = tuple(Link(name=n, mass=1.0, com=(0.1, 0.0, 0.0), inertia=eye, origin_xyz=(0.0, 0.0, 0.2 * (i > 0)),
                       axis=(0.0, 0.0, 1.0) if i == 0 else (0.0, 1.0, 0.0)) for i, n in enumerate(names))
    robot = RobotSpec(name='robot "x" <&> \'y\'', base=base, links=links, ee_xyz=(0.2, 0.0, 0.0))
    text = robot_to_mjcf(robot)
    root = ET.fromstring(text)
    assert root.get("model") == robot.name
    m = mujoco.MjModel.from_xml_string(text)
    for n in names:
        assert m.body(n).name == n and m.joint(n).name == n and m.actuator(n).name == n
    assert m.nu == 2 + len(names)


def test_names_xml_cannot_hold_or_that_clash_are_refused():
    robot = thesis_5dof()
    bad = robot.replace(name="robot")
    object.__setattr__(bad, "name", "bell\x07")     # past RobotSpec's own check
    with pytest.raises(ValueError, match="name: expected text XML can hold"):
        robot_to_mjcf(bad)
    clash = robot.replace(links=(robot.links[0], Link(**{**robot.links[1].__dict__, "name": "wheel_left"})))
    with pytest.raises(ValueError, match="clash with generated MJCF names"):
        robot_to_mjcf(clash)


# ---------------------------------------------------------------- (d) CLI
def test_cli_export_mjcf(tmp_path, capsys):
    from mobman.cli import main

    path = tmp_path / "robot.xml"
    assert main(["export", "mjcf", "thesis_5dof", "-o", str(path), "--friction", "0.4", "--timestep", "0.002",
                 "--cone", "pyramidal", "--noslip-iterations", "3"]) == 0
    m = mujoco.MjModel.from_xml_path(str(path))
    assert m.nu == 4 and m.opt.timestep == 0.002 and m.opt.noslip_iterations == 3
    assert m.geom("wheel_left").friction[0] == 0.4 and m.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    capsys.readouterr()
    assert main(["export", "mjcf", str(tmp_path / "missing.toml"), "-o", str(path)]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("mobman: error:") and "missing.toml" in err[0]
    assert main(["export", "mjcf", "thesis_5dof", "-o", str(path), "--timestep", "-1"]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "timestep: expected a positive number" in err[0]
