"""URDF export checked with Pinocchio, and the numeric model checked against Pinocchio.

Canonical ("ext") coordinate order used throughout: [x, y, theta_b, theta_1..theta_n]
followed, when the URDF has wheels, by [phi_R, phi_L]. Pinocchio orders the joints
differently (the wheels alphabetically: left before right), so every comparison goes
through :func:`pinocchio_index_map`.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import mobman

from conftest import three_link_robot
from mobman.model.urdf import robot_to_urdf
from mobman.robots.spec import DiffDriveBase, Link, RobotSpec
from mobman.robots import li_ge_ming_2007, thesis_5dof

pin = pytest.importorskip("pinocchio")

ROBOTS = {"thesis_5dof": thesis_5dof, "li_ge_ming_2007": li_ge_ming_2007,
          "three_link": three_link_robot}
N_STATES = 200


# ------------------------------------------------------------------ helpers
def assert_close(a, b, rtol: float = 1e-9, what: str = "") -> None:
    """Assert norm(a - b) <= rtol * max(1, norm(b))."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, f"{what}: shape {a.shape} != {b.shape}"
    err, scale = np.linalg.norm(a - b), max(1.0, float(np.linalg.norm(b)))
    assert err <= rtol * scale, f"{what}: |a - b| = {err:.3e} > {rtol:.1e} * {scale:.3e}\na={a}\nb={b}"


def pinocchio_index_map(model) -> np.ndarray:
    """Pinocchio velocity indices of [base_x, base_y, base_yaw, joint1..joint_n, wheel_right, wheel_left].

    The wheels are included when the model has them. Every joint is 1-dof (nq == nv), so
    the same indices address the configuration vector.
    """
    names = ["base_x", "base_y", "base_yaw"]
    i = 1
    while model.existJointName(f"joint{i}"):
        names.append(f"joint{i}")
        i += 1
    names += [w for w in ("wheel_right", "wheel_left") if model.existJointName(w)]
    return np.array([model.idx_vs[model.getJointId(name)] for name in names], dtype=int)


def build_pinocchio(robot: RobotSpec, wheels: bool = True):
    """Pinocchio model (gravity set from the spec), its data and the index map."""
    model = pin.buildModelFromXML(robot_to_urdf(robot, wheels=wheels))
    model.gravity.linear = np.array([0.0, 0.0, -robot.gravity])
    return model, model.createData(), pinocchio_index_map(model)


def to_pin(idx: np.ndarray, x_ext: np.ndarray) -> np.ndarray:
    """Scatter an ext-ordered vector into Pinocchio order."""
    out = np.zeros(len(idx))
    out[idx] = x_ext
    return out


def sym_crba(model, data, q_pin: np.ndarray) -> np.ndarray:
    m = pin.crba(model, data, q_pin).copy()
    return np.triu(m) + np.triu(m, 1).T


def rot_rpy(rpy) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def rot_axis(axis, angle: float) -> np.ndarray:
    k = np.asarray(axis, dtype=float)
    k = k / np.linalg.norm(k)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx


def fk_numpy(robot: RobotSpec, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World rotation and position of the end-effector frame, straight from the spec."""
    rot = rot_axis((0, 0, 1), q[2])
    pos = np.array([q[0], q[1], 0.0])
    pos = pos + rot @ np.asarray(robot.mount_xyz)
    rot = rot @ rot_rpy(robot.mount_rpy)
    for i, link in enumerate(robot.links):
        pos = pos + rot @ np.asarray(link.origin_xyz)
        rot = rot @ rot_rpy(link.origin_rpy) @ rot_axis(link.axis, q[3 + i])
    return rot, pos + rot @ np.asarray(robot.ee_xyz)


def random_q(rng: np.random.Generator, nq: int) -> np.ndarray:
    q = rng.uniform(-math.pi, math.pi, nq)
    q[:2] = rng.uniform(-5.0, 5.0, 2)
    return q


def has_wheels(robot: RobotSpec) -> bool:
    return robot.base.wheel_inertia > 0


@pytest.fixture(params=sorted(ROBOTS))
def robot(request) -> RobotSpec:
    return ROBOTS[request.param]()


# --------------------------------------------------------------- URDF only
def test_parses_with_one_dof_joints(robot):
    for wheels in (True, False):
        model, _, idx = build_pinocchio(robot, wheels=wheels)
        n_w = 2 if (wheels and has_wheels(robot)) else 0
        assert model.nq == model.nv == 3 + robot.n_links + n_w
        assert model.njoints == 1 + model.nv          # universe + one joint per dof
        assert sorted(idx) == list(range(model.nv))
        assert all(model.idx_qs[j] == model.idx_vs[j] for j in range(1, model.njoints))
        assert model.existFrame("end_effector") and model.existFrame("mount")


def test_pinocchio_joint_order(three_link_robot):
    model, _, _ = build_pinocchio(three_link_robot)
    assert list(model.names) == ["universe", "base_x", "base_y", "base_yaw", "joint1", "joint2",
                                 "joint3", "wheel_left", "wheel_right"]


def test_floats_exact_in_xml(three_link_robot):
    r = three_link_robot
    root = ET.fromstring(robot_to_urdf(r))
    links = {e.get("name"): e for e in root.iter("link")}
    joints = {e.get("name"): e for e in root.iter("joint")}
    fl = lambda s: [float(x) for x in s.split()]  # noqa: E731
    assert fl(joints["mount"].find("origin").get("rpy")) == list(r.mount_rpy)
    for i, link in enumerate(r.links):
        j = joints[f"joint{i + 1}"]
        assert fl(j.find("origin").get("xyz")) == list(link.origin_xyz)
        assert fl(j.find("origin").get("rpy")) == list(link.origin_rpy)
        assert fl(j.find("axis").get("xyz")) == list(link.axis)
        inertial = links[link.name].find("inertial")
        assert float(inertial.find("mass").get("value")) == link.mass
        assert fl(inertial.find("origin").get("xyz")) == list(link.com)
        ie = inertial.find("inertia")
        got = {k: float(ie.get(k)) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        ii = link.inertia
        assert got == {"ixx": ii[0][0], "ixy": ii[0][1], "ixz": ii[0][2], "iyy": ii[1][1],
                       "iyz": ii[1][2], "izz": ii[2][2]}


def test_inertias_in_pinocchio(robot):
    model, _, _ = build_pinocchio(robot)
    body = model.inertias[model.getJointId("base_yaw")]
    assert body.mass == robot.base.mass
    np.testing.assert_array_equal(body.lever, robot.base.com)
    assert body.inertia[2, 2] == robot.base.yaw_inertia
    for j in ("base_x", "base_y"):
        assert model.inertias[model.getJointId(j)].mass == 0.0
    for i, link in enumerate(robot.links):
        ine = model.inertias[model.getJointId(f"joint{i + 1}")]
        assert ine.mass == link.mass
        np.testing.assert_array_equal(ine.lever, link.com)
        np.testing.assert_array_equal(ine.inertia, np.asarray(link.inertia))


def test_end_effector_matches_numpy_fk(robot):
    model, data, idx = build_pinocchio(robot)
    fid = model.getFrameId("end_effector")
    rng = np.random.default_rng(1)
    for _ in range(50):
        q_ext = random_q(rng, model.nq)
        pin.framesForwardKinematics(model, data, to_pin(idx, q_ext))
        rot, pos = fk_numpy(robot, q_ext[:robot.nq])
        np.testing.assert_allclose(data.oMf[fid].translation, pos, rtol=0, atol=1e-12)
        np.testing.assert_allclose(data.oMf[fid].rotation, rot, rtol=0, atol=1e-12)


def test_mass_matrix_wheel_block(three_link_robot):
    for robot in (three_link_robot, li_ge_ming_2007()):
        model, data, idx = build_pinocchio(robot)
        model_nw, data_nw, idx_nw = build_pinocchio(robot, wheels=False)
        nq, iw = robot.nq, robot.base.wheel_inertia
        rng = np.random.default_rng(2)
        for _ in range(20):
            q_ext = random_q(rng, nq + 2)
            m = sym_crba(model, data, to_pin(idx, q_ext))[np.ix_(idx, idx)]
            np.testing.assert_allclose(m[nq:, nq:], iw * np.eye(2), rtol=0, atol=1e-14)
            np.testing.assert_allclose(m[:nq, nq:], 0.0, rtol=0, atol=1e-14)
            m_nw = sym_crba(model_nw, data_nw, to_pin(idx_nw, q_ext[:nq]))[np.ix_(idx_nw, idx_nw)]
            assert_close(m[:nq, :nq], m_nw, 1e-13, "non-wheel block vs URDF without wheels")


def test_pinocchio_coriolis_is_christoffel(robot):
    """Pinocchio's C equals the Christoffel form of its own M (finite differences of crba).

    The numeric model's C is the Christoffel form, so this is what makes the
    computeCoriolisMatrix comparison below meaningful.
    """
    model, data, idx = build_pinocchio(robot)
    nv, h = model.nv, 1e-6
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, v = to_pin(idx, random_q(rng, nv)), rng.uniform(-math.pi, math.pi, nv)
        dm = np.empty((nv, nv, nv))                   # dm[k] = dM/dq_k
        for k in range(nv):
            e = np.zeros(nv)
            e[k] = h
            dm[k] = (sym_crba(model, data, q + e) - sym_crba(model, data, q - e)) / (2 * h)
        # C_ij = 1/2 sum_k (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) v_k
        c_ref = 0.5 * (np.einsum("kij,k->ij", dm, v) + np.einsum("jik,k->ij", dm, v)
                       - np.einsum("ijk,k->ij", dm, v))
        c_pin = pin.computeCoriolisMatrix(model, data, q, v).copy()
        assert_close(c_pin, c_ref, 1e-7, "Pinocchio C vs Christoffel")


def test_planar_base_has_no_gravity(robot):
    model, data, idx = build_pinocchio(robot)
    rng = np.random.default_rng(4)
    g = pin.computeGeneralizedGravity(model, data, to_pin(idx, random_q(rng, model.nq)))[idx]
    tol = 1e-12 * max(1.0, float(np.linalg.norm(g)))
    np.testing.assert_allclose(g[:3], 0.0, rtol=0, atol=tol)
    if has_wheels(robot):
        np.testing.assert_allclose(g[-2:], 0.0, rtol=0, atol=tol)


def test_visual_geometry_loads(robot):
    if not hasattr(pin, "buildGeomFromUrdfString"):
        pytest.skip("Pinocchio built without geometry support")
    model, _, _ = build_pinocchio(robot)
    geom = pin.buildGeomFromUrdfString(model, robot_to_urdf(robot), pin.GeometryType.VISUAL)
    n_wheels = 2 if has_wheels(robot) else 0
    assert geom.ngeoms == 1 + 2 * robot.n_links + n_wheels


def test_wheels_flag_and_zero_wheel_inertia():
    r = thesis_5dof()                                 # wheel_inertia == 0: never any wheels
    assert "wheel_right" not in robot_to_urdf(r, wheels=True)
    r2 = li_ge_ming_2007()
    assert "wheel_right" in robot_to_urdf(r2) and "wheel_left" not in robot_to_urdf(r2, wheels=False)


def test_reserved_link_name_rejected():
    base = DiffDriveBase(wheel_radius=0.1, half_track=0.2, mass=1.0, yaw_inertia=0.1)
    eye = ((0.1, 0.0, 0.0), (0.0, 0.1, 0.0), (0.0, 0.0, 0.1))
    for bad in ("base_link", "mount", "joint1", "end_effector", "world"):
        r = RobotSpec(name="bad", base=base, links=(Link(name=bad, mass=1.0, com=(0, 0, 0), inertia=eye),))
        with pytest.raises(ValueError, match="clash"):
            robot_to_urdf(r)


# --------------------------------------------------- numeric model vs Pinocchio
def _model_class():
    import mobman

    model_cls = getattr(mobman, "Model", None)
    if model_cls is None:
        pytest.skip("mobman.Model not available yet")
    return model_cls


@pytest.fixture(scope="module")
def models():
    """name -> (robot, mobman.Model, pinocchio model, pinocchio data, index map), built once."""
    model_cls = _model_class()
    out = {}
    for name, factory in ROBOTS.items():
        robot = factory()
        out[name] = (robot, model_cls(robot), *build_pinocchio(robot))
    return out


def _states(robot: RobotSpec, n_pin: int, seed: int):
    """Seeded random (q_ext, qd_ext) with wheel entries when n_pin > nq."""
    rng = np.random.default_rng(seed)
    for _ in range(N_STATES):
        yield random_q(rng, n_pin), rng.uniform(-math.pi, math.pi, n_pin)


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_model_mass_matrix(models, name):
    robot, mm, model, data, idx = models[name]
    nq = robot.nq
    for q, _ in _states(robot, model.nv, 10):
        m_pin = sym_crba(model, data, to_pin(idx, q))[np.ix_(idx, idx)]
        assert_close(mm.mass_matrix(q[:nq]), m_pin[:nq, :nq], what=f"{name} M")


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_model_coriolis(models, name):
    robot, mm, model, data, idx = models[name]
    nq = robot.nq
    for q, qd in _states(robot, model.nv, 11):
        qp, vp = to_pin(idx, q), to_pin(idx, qd)
        c_model = mm.coriolis_matrix(q[:nq], qd[:nq])
        c_pin = pin.computeCoriolisMatrix(model, data, qp, vp).copy()[np.ix_(idx, idx)]
        assert_close(c_model, c_pin[:nq, :nq], what=f"{name} C")
        nle = pin.nonLinearEffects(model, data, qp, vp).copy()
        cqd_pin = (nle - pin.computeGeneralizedGravity(model, data, qp).copy())[idx]
        assert_close(c_model @ qd[:nq], cqd_pin[:nq], what=f"{name} C qd")


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_model_gravity_and_ee(models, name):
    robot, mm, model, data, idx = models[name]
    nq, fid = robot.nq, model.getFrameId("end_effector")
    for q, _ in _states(robot, model.nv, 12):
        qp = to_pin(idx, q)
        g_pin = pin.computeGeneralizedGravity(model, data, qp).copy()[idx]
        assert_close(mm.gravity(q[:nq]), g_pin[:nq], what=f"{name} G")
        pin.framesForwardKinematics(model, data, qp)
        assert_close(mm.ee_position(q[:nq]), data.oMf[fid].translation, what=f"{name} ee")


def _h_ext(mm, robot: RobotSpec, q: np.ndarray, with_wheels: bool) -> np.ndarray:
    h = np.asarray(mm.constraint_basis(q), dtype=float)
    return np.vstack([h, np.asarray(mm.wheel_map, dtype=float)]) if with_wheels else h


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_model_reduced_dynamics(models, name):
    robot, mm, model, data, idx = models[name]
    nq, n = robot.nq, robot.n_links
    wheels = model.nv > nq
    R, D = robot.base.wheel_radius, robot.base.half_track
    hw = np.asarray(mm.wheel_map, dtype=float)
    assert hw.shape == (2, n + 2)
    rng = np.random.default_rng(13)
    for k, (q_full, _) in enumerate(_states(robot, model.nv, 14)):
        q = q_full[:nq]
        eta = rng.uniform(-math.pi, math.pi, n + 2)
        h = np.asarray(mm.constraint_basis(q), dtype=float)
        assert h.shape == (nq, n + 2)
        # independent check of H and Hw: no side slip, rolling without slipping
        qd, w = h @ eta, hw @ eta
        th = q[2]
        assert_close(math.sin(th) * qd[0] - math.cos(th) * qd[1], 0.0, 1e-12, "no side slip")
        assert_close(math.cos(th) * qd[0] + math.sin(th) * qd[1], R / 2 * (w[0] + w[1]), what="v")
        assert_close(qd[2], R / (2 * D) * (w[0] - w[1]), what="omega")
        # H depends on theta_b only, through cos and sin (first harmonic): the derivative is
        # exactly (H(theta + pi/2) - H(theta - pi/2)) / 2
        e_th = np.zeros(nq)
        e_th[2] = math.pi / 2
        dh_dth = (_h_ext(mm, robot, q + e_th, wheels) - _h_ext(mm, robot, q - e_th, wheels)) / 2
        if k < 3:
            fd_step = np.zeros(nq)
            fd_step[2] = 1e-6
            fd = (_h_ext(mm, robot, q + fd_step, wheels) - _h_ext(mm, robot, q - fd_step, wheels)) / 2e-6
            assert_close(dh_dth, fd, 1e-7, "harmonic derivative of H")
            for j in (0, 1, 3):
                step = np.zeros(nq)
                step[j] = 0.37
                assert_close(_h_ext(mm, robot, q + step, wheels), _h_ext(mm, robot, q, wheels), 1e-14,
                             "H depends on theta_b only")
        h_ext = _h_ext(mm, robot, q, wheels)
        h_pin = np.zeros((model.nv, n + 2))
        h_pin[idx] = h_ext
        hdot_pin = np.zeros_like(h_pin)
        hdot_pin[idx] = dh_dth * qd[2]
        qp = to_pin(idx, q_full if wheels else q)
        vp = h_pin @ eta
        m_pin = sym_crba(model, data, qp)
        c_pin = pin.computeCoriolisMatrix(model, data, qp, vp).copy()
        g_pin = pin.computeGeneralizedGravity(model, data, qp).copy()
        mbar, cbar, gbar = (np.asarray(x, dtype=float) for x in mm.reduced_dynamics(q, eta))
        assert_close(mbar, h_pin.T @ m_pin @ h_pin, what=f"{name} Mbar")
        assert_close(cbar, h_pin.T @ (c_pin @ h_pin + m_pin @ hdot_pin), what=f"{name} Cbar")
        assert_close(gbar, h_pin.T @ g_pin, what=f"{name} Gbar")


def test_model_to_urdf_is_the_exported_robot():
    Model = getattr(mobman, "Model", None)
    if Model is None:
        pytest.skip("mobman.Model not available yet")
    robot = mobman.robots.thesis_5dof()
    model = Model(robot)
    text = model.to_urdf()
    assert text == robot_to_urdf(robot)
    pm = pin.buildModelFromXML(text)
    assert pm.nq == model.nq
