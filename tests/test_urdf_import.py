"""URDF import (mobman.robots.urdf_import.from_urdf) checked against Pinocchio loading the same URDF itself.

Pinocchio gets the original file with a planar root joint (x, y, yaw; its velocity is the
root frame's, in the root frame) and the locked joints removed by ``buildReducedModel``
at the lock values. With the base frame at the root frame, mobman's q maps to it directly
and the velocities through T(theta) = blkdiag(Rz(theta)^T, 1, I). On the rolling manifold
the planar velocity is (v, 0, omega) whatever theta, so H_pin is constant and the reduced
dynamics are H^T M H, H^T (nle - g) and H^T g with nothing else to differentiate.

Three levels:

- small URDFs written here (two wheels, a swivel caster, a 2-link arm with rpy joint
  origins, off-axis CoMs, full inertias, a fixed joint in the chain, a head joint to lock):
  mobman.Model(spec) against Pinocchio, EE, G, M, Mbar, Cbar eta, Gbar at 20 states;
- TIAGo and a UR5 on a base (example-robot-data): the RobotSpec against Pinocchio through a
  small independent numpy FK / composite-body M and G computed here from the spec's links
  (fast), and the full mobman.Model (``slow``: the symbolic build takes about a minute);
- hostile or broken URDFs: one-line ValueErrors naming the problem.
"""

from __future__ import annotations

import math
import textwrap
import time
import xml.etree.ElementTree as ET
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

import mobman
from mobman.cli import main
from mobman.robots.spec import DiffDriveBase, RobotSpec
from mobman.robots.urdf_import import MAX_URDF_BYTES, from_urdf, import_urdf

pin = pytest.importorskip("pinocchio")

N_STATES = 100          # the issue: 100 seeded states within the joint limits
RTOL = 1e-9


# ------------------------------------------------------------------ helpers
def rel_err(a, b) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, (a.shape, b.shape)
    return float(np.linalg.norm(a - b) / max(1.0, float(np.linalg.norm(b))))


def assert_close(a, b, what: str, worst: dict | None = None) -> None:
    err = rel_err(a, b)
    if worst is not None:
        worst[what] = max(worst.get(what, 0.0), err)
    assert err <= RTOL, f"{what}: relative error {err:.3e} > {RTOL:.0e}\na={np.asarray(a)}\nb={np.asarray(b)}"


def rot_rpy(rpy) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return (np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]]) @ np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
            @ np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]]))


def rot_axis(axis, angle: float) -> np.ndarray:
    k = np.asarray(axis, dtype=float)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx


def spec_fk(robot: RobotSpec, q: np.ndarray):
    """World (rotation, origin) of each arm link and the EE point, straight from the spec."""
    rot = rot_axis((0, 0, 1), q[2])
    pos = np.array([q[0], q[1], 0.0]) + rot @ np.asarray(robot.mount_xyz)
    rot = rot @ rot_rpy(robot.mount_rpy)
    frames, axes = [], []
    for i, link in enumerate(robot.links):
        pos = pos + rot @ np.asarray(link.origin_xyz)
        rot = rot @ rot_rpy(link.origin_rpy)
        axes.append((rot @ np.asarray(link.axis), pos.copy(), link.joint == "prismatic"))
        if link.joint == "prismatic":
            pos = pos + rot @ np.asarray(link.axis) * q[3 + i]
        else:
            rot = rot @ rot_axis(link.axis, q[3 + i])
        frames.append((rot.copy(), pos.copy()))
    return frames, axes, pos + rot @ np.asarray(robot.ee_xyz)


def spec_dynamics(robot: RobotSpec, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """M(q) and G(q) of the spec by composite bodies: sum of m Jv^T Jv + Jw^T I Jw (numpy, no mobman model)."""
    nq = robot.nq
    frames, axes, _ = spec_fk(robot, q)
    ez = np.array([0.0, 0.0, 1.0])
    ob = np.array([q[0], q[1], 0.0])
    rb = rot_axis(ez, q[2])
    bodies = [(robot.base.mass, ob + rb @ np.asarray(robot.base.com),
               np.diag([0.0, 0.0, robot.base.yaw_inertia]), 0)]
    for i, link in enumerate(robot.links):
        r, o = frames[i]
        bodies.append((link.mass, o + r @ np.asarray(link.com), r @ np.asarray(link.inertia) @ r.T, i + 1))
    m_mat, g_vec = np.zeros((nq, nq)), np.zeros(nq)
    for mass, c, inertia, upto in bodies:
        jv, jw = np.zeros((3, nq)), np.zeros((3, nq))
        jv[0, 0] = jv[1, 1] = 1.0
        jv[:, 2], jw[:, 2] = np.cross(ez, c - ob), ez
        for k in range(upto):
            w, p, prismatic = axes[k]
            if prismatic:
                jv[:, 3 + k] = w
            else:
                jv[:, 3 + k], jw[:, 3 + k] = np.cross(w, c - p), w
        m_mat += mass * jv.T @ jv + jw.T @ inertia @ jw
        g_vec += mass * robot.gravity * jv[2]
    return m_mat, g_vec


class PinRobot:
    """A Pinocchio model of a URDF on a planar root, locked joints removed, mapped to mobman's q."""

    def __init__(self, path: Path | str, imp, lock: dict, gravity: float, xml: str | None = None) -> None:
        full = (pin.buildModelFromXML(xml, pin.JointModelPlanar()) if xml is not None
                else pin.buildModelFromUrdf(str(path), pin.JointModelPlanar()))
        q_ref = pin.neutral(full)
        for name, value in lock.items():
            self._set(full, q_ref, name, value)
        ids = [full.getJointId(n) for n in lock]
        self.model = pin.buildReducedModel(full, ids, q_ref) if ids else full
        self.model.gravity.linear = np.array([0.0, 0.0, -gravity])
        self.data = self.model.createData()
        self.imp = imp
        self.chain_v = [self.model.joints[self.model.getJointId(n)].idx_v for n in imp.chain]
        self.wheel_v = ([self.model.joints[self.model.getJointId(n)].idx_v for n in imp.wheels]
                        if imp.wheels and all(self.model.existJointName(n) for n in imp.wheels) else [])

    @staticmethod
    def _set(model, q, name, value) -> None:
        j = model.joints[model.getJointId(name)]
        if j.nq == 2:
            q[j.idx_q:j.idx_q + 2] = [math.cos(value), math.sin(value)]
        else:
            q[j.idx_q] = value

    def q(self, q_mm: np.ndarray, wheel_angles=(0.0, 0.0)) -> np.ndarray:
        out = pin.neutral(self.model)
        out[:4] = [q_mm[0], q_mm[1], math.cos(q_mm[2]), math.sin(q_mm[2])]
        for name, value in zip(self.imp.chain, q_mm[3:]):
            self._set(self.model, out, name, value)
        if self.wheel_v:
            for name, value in zip(self.imp.wheels, wheel_angles):
                self._set(self.model, out, name, value)
        return out

    def t_map(self, theta: float) -> np.ndarray:
        """v_pin (planar + chain, no wheels) = T qd_mobman."""
        n = len(self.imp.chain)
        t = np.eye(3 + n)
        c, s = math.cos(theta), math.sin(theta)
        t[:2, :2] = [[c, s], [-s, c]]
        return t

    def h_map(self, spec: RobotSpec) -> np.ndarray:
        """v_pin = H eta on the rolling manifold (eta = wheel rates, chain rates); constant."""
        R, D, n = spec.base.wheel_radius, spec.base.half_track, spec.n_links
        h = np.zeros((self.model.nv, n + 2))
        h[0, :2] = [R / 2, R / 2]
        h[2, :2] = [R / (2 * D), -R / (2 * D)]
        for k, iv in enumerate(self.chain_v):
            h[iv, 2 + k] = 1.0
        for k, iv in enumerate(self.wheel_v):
            h[iv, k] = self.imp.wheel_signs[k]
        return h

    def nonwheel(self) -> list[int]:
        return [0, 1, 2] + self.chain_v

    def mass(self, qp: np.ndarray) -> np.ndarray:
        m = pin.crba(self.model, self.data, qp).copy()
        return np.triu(m) + np.triu(m, 1).T


def random_q(rng, spec: RobotSpec, limits: dict | None = None) -> np.ndarray:
    q = np.empty(spec.nq)
    q[:2] = rng.uniform(-3.0, 3.0, 2)
    q[2] = rng.uniform(-math.pi, math.pi)
    q[3:] = rng.uniform(-math.pi, math.pi, spec.n_links)
    if limits:
        for k, lim in enumerate(limits.values()):
            if lim["lower"] is not None and lim["upper"] is not None:
                q[3 + k] = rng.uniform(lim["lower"], lim["upper"])
    return q


# ------------------------------------------------------------ small URDFs
def inertial(mass, xyz, rpy, ixx, ixy, ixz, iyy, iyz, izz) -> str:
    return (f'<inertial><origin xyz="{xyz}" rpy="{rpy}"/><mass value="{mass}"/>'
            f'<inertia ixx="{ixx}" ixy="{ixy}" ixz="{ixz}" iyy="{iyy}" iyz="{iyz}" izz="{izz}"/></inertial>')


def mobile_urdf(*, root_offset: str = "0 0 0.1", head_type: str = "revolute", arm_joint2: str = "continuous",
                extra: str = "", link2_inertia: str | None = None, left_rpy: str = "1.5707963267948966 0 0") -> str:
    """A two-wheel base (R = 0.1, D = 0.25), a swivel caster, a 2-link arm and a head joint."""
    l2 = link2_inertia or inertial(1.2, "0.12 0.02 -0.01", "0.1 0 0.2", 0.004, 0.0003, -0.0002, 0.006, 0.0004, 0.005)
    return textwrap.dedent(f"""\
    <?xml version="1.0"?>
    <robot name="minibot">
      <link name="base_footprint"/>
      <joint name="base_footprint_joint" type="fixed">
        <parent link="base_footprint"/><child link="base_link"/><origin xyz="{root_offset}" rpy="0 0 0"/>
      </joint>
      <link name="base_link">
        {inertial(20.0, "-0.05 0.01 0.15", "0 0 0", 0.5, 0.01, -0.02, 0.6, 0.015, 0.7)}
        <collision><geometry><box size="0.5 0.4 0.2"/></geometry></collision>
      </link>
      <joint name="wheel_right_joint" type="continuous">
        <parent link="base_link"/><child link="wheel_right_link"/>
        <origin xyz="0 -0.25 0" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
        <limit effort="6" velocity="10"/>
      </joint>
      <link name="wheel_right_link">
        {inertial(1.5, "0 0 0.003", "0 0 0", 0.004, 0, 0, 0.004, 0, 0.0075)}
        <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.1" length="0.04"/></geometry></collision>
      </link>
      <joint name="wheel_left_joint" type="continuous">
        <parent link="base_link"/><child link="wheel_left_link"/>
        <origin xyz="0 0.25 0" rpy="{left_rpy}"/><axis xyz="0 0 1"/>
      </joint>
      <link name="wheel_left_link">
        {inertial(1.5, "0 0 -0.003", "0 0 0", 0.004, 0, 0, 0.004, 0, 0.0075)}
        <collision><geometry><cylinder radius="0.1" length="0.04"/></geometry></collision>
      </link>
      <joint name="caster_swivel_joint" type="continuous">
        <parent link="base_link"/><child link="caster_swivel_link"/>
        <origin xyz="-0.2 0.01 -0.03" rpy="0 0 0.2"/><axis xyz="0 0 1"/>
      </joint>
      <link name="caster_swivel_link">
        {inertial(0.3, "-0.01 0.002 -0.02", "0 0 0", 1e-4, 1e-6, 2e-6, 1.2e-4, 1e-6, 0.8e-4)}
      </link>
      <joint name="caster_wheel_joint" type="continuous">
        <parent link="caster_swivel_link"/><child link="caster_wheel_link"/>
        <origin xyz="-0.02 0 -0.04" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
      </joint>
      <link name="caster_wheel_link">
        {inertial(0.2, "0 0 0", "0 0 0", 3e-5, 0, 0, 3e-5, 0, 5e-5)}
        <collision><geometry><sphere radius="0.03"/></geometry></collision>
      </link>
      <joint name="arm_mount_joint" type="fixed">
        <parent link="base_link"/><child link="arm_base_link"/><origin xyz="0.1 0.02 0.2" rpy="0 0 0.3"/>
      </joint>
      <link name="arm_base_link">
        {inertial(1.0, "0.01 -0.02 0.03", "0 0 0", 0.002, 0.0001, 0, 0.002, 0, 0.001)}
      </link>
      <joint name="joint1" type="revolute">
        <parent link="arm_base_link"/><child link="link1"/>
        <origin xyz="0.01 0 0.05" rpy="0.1 -0.2 0.3"/><axis xyz="0 0 1"/>
        <limit lower="-2.5" upper="2.5" effort="40" velocity="2"/>
      </joint>
      <link name="link1">
        {inertial(2.0, "0.03 0.01 0.12", "0.05 -0.1 0.2", 0.02, 0.001, -0.002, 0.025, 0.0015, 0.01)}
      </link>
      <joint name="link1_ext_joint" type="fixed">
        <parent link="link1"/><child link="link1_ext"/><origin xyz="0.02 0 0.25" rpy="0.2 0.1 0"/>
        <axis xyz="0 0 0"/>
      </joint>
      <link name="link1_ext">
        {inertial(0.5, "0.01 0.02 -0.03", "0 0 0", 0.001, 0.0001, 0.0002, 0.0012, -0.0001, 0.0009)}
      </link>
      <joint name="joint2" type="{arm_joint2}">
        <parent link="link1_ext"/><child link="link2"/>
        <origin xyz="0.05 0.01 0" rpy="1.2 0.3 -0.4"/><axis xyz="0 0.6 0.8"/>
        <limit lower="-3" upper="3" effort="20" velocity="3"/>
      </joint>
      <link name="link2">{l2}</link>
      <joint name="tool_joint" type="fixed">
        <parent link="link2"/><child link="tool_link"/><origin xyz="0.3 0 0.02" rpy="0.3 -0.1 0.5"/>
      </joint>
      <link name="tool_link"><inertial><mass value="0.1"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
      <joint name="head_joint" type="{head_type}">
        <parent link="arm_base_link"/><child link="head_link"/>
        <origin xyz="0 0.05 0.3" rpy="0 0.2 0"/><axis xyz="0 0 1"/>
        <limit lower="-1" upper="1" effort="5" velocity="3"/>
      </joint>
      <link name="head_link">
        {inertial(0.4, "0.05 0.02 0.01", "0 0 0", 0.001, 0.0001, 0, 0.0015, 0, 0.002)}
      </link>
      {extra}
      <transmission name="t1"><joint name="no_such_joint"/></transmission>
    </robot>
    """)


ARM_URDF = textwrap.dedent(f"""\
    <?xml version="1.0"?>
    <robot name="twolink">
      <link name="world"/>
      <joint name="world_joint" type="fixed"><parent link="world"/><child link="arm_base"/>
        <origin xyz="0 0 0.02" rpy="0 0 0.1"/></joint>
      <link name="arm_base">{inertial(3.0, "0.02 0.01 0.04", "0 0 0", 0.01, 0, 0, 0.01, 0, 0.012)}</link>
      <joint name="j1" type="revolute"><parent link="arm_base"/><child link="l1"/>
        <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <link name="l1">{inertial(2.0, "0.1 0.01 0.05", "0.1 0.2 0", 0.01, 0.001, 0.0005, 0.012, -0.001, 0.008)}</link>
      <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
        <origin xyz="0.2 0 0.1" rpy="1.0 0.2 0.1"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <link name="l2">{inertial(1.0, "0.15 0 0.01", "0 0 0", 0.002, 0.0001, 0, 0.006, 0, 0.006)}</link>
      <joint name="tip_joint" type="fixed"><parent link="l2"/><child link="tip"/><origin xyz="0.3 0 0"/></joint>
      <link name="tip"/>
    </robot>
    """)

ARM_BASE = DiffDriveBase(wheel_radius=0.12, half_track=0.3, mass=25.0, yaw_inertia=1.2, com=(-0.05, 0.01, 0.2),
                         wheel_inertia=0.015)


@pytest.fixture(scope="module")
def mini(tmp_path_factory):
    """The mobile test robot: its file, import record, model (built once) and Pinocchio model."""
    path = tmp_path_factory.mktemp("urdf") / "minibot.urdf"
    path.write_text(mobile_urdf())
    lock = {"head_joint": 0.4}
    imp = import_urdf(path, ee_link="tool_link", lock=lock)
    pin_lock = {"head_joint": 0.4, "caster_swivel_joint": 0.0, "caster_wheel_joint": 0.0}
    return path, imp, mobman.Model(imp.spec), PinRobot(path, imp, pin_lock, imp.spec.gravity)


# ------------------------------------------------------------ unit tests
def test_mobile_import_structure(mini):
    _, imp, _, _ = mini
    s = imp.spec
    assert imp.chain == ("joint1", "joint2")
    assert [link.name for link in s.links] == ["link1", "link2"]
    assert imp.wheels == ("wheel_right_joint", "wheel_left_joint")
    assert imp.wheel_signs == (1.0, -1.0)              # the left wheel's axis points to the right
    assert imp.wheel_radius_source == "collision cylinder"
    assert s.base.wheel_radius == 0.1 and s.base.half_track == pytest.approx(0.25, abs=1e-15)
    assert imp.locked == {"caster_swivel_joint": 0.0, "caster_wheel_joint": 0.0, "head_joint": 0.4}
    assert s.base.mass == pytest.approx(20.0 + 3.0 + 0.3 + 0.2 + 1.0 + 0.4, rel=1e-15)
    assert set(imp.merged["base"]) == {"base_footprint", "base_link", "wheel_right_link", "wheel_left_link",
                                       "caster_swivel_link", "caster_wheel_link", "arm_base_link", "head_link"}
    assert imp.merged["link1"] == ("link1", "link1_ext") and imp.merged["link2"] == ("link2", "tool_link")
    # spin inertia about the axle: izz (the CoM offset is along the axle)
    assert s.base.wheel_inertia == pytest.approx(0.0075, rel=1e-14)
    assert imp.limits["joint1"] == {"lower": -2.5, "upper": 2.5, "velocity": 2.0, "effort": 40.0}
    assert s.mount_xyz == (0.0, 0.0, 0.0)            # root frame on the ground under the axle midpoint
    text = imp.summary()
    assert "joint1, joint2" in text and "head_joint = 0.4" in text and "R = 0.1 m" in text
    assert from_urdf(mini[0], ee_link="tool_link", lock={"head_joint": 0.4}) == s
    again = RobotSpec.from_toml(s.to_toml())
    assert again == s


def test_mobile_model_matches_pinocchio(mini):
    _, imp, mm, pr = mini
    spec = imp.spec
    fid = pr.model.getFrameId("tool_link")
    rng = np.random.default_rng(7)
    worst: dict = {}
    for _ in range(N_STATES):
        q = random_q(rng, spec)
        wheels = rng.uniform(-math.pi, math.pi, 2)
        qp = pr.q(q, wheels)
        pin.framesForwardKinematics(pr.model, pr.data, qp)
        assert_close(mm.ee_position(q), pr.data.oMf[fid].translation, "EE", worst)
        t = pr.t_map(q[2])
        nw = pr.nonwheel()
        g_pin = pin.computeGeneralizedGravity(pr.model, pr.data, qp).copy()
        assert_close(mm.gravity(q), t.T @ g_pin[nw], "G", worst)
        m_pin = pr.mass(qp)
        assert_close(mm.mass_matrix(q), t.T @ m_pin[np.ix_(nw, nw)] @ t, "M", worst)
        # the axisymmetric wheels: spin inertia Iw, no coupling with anything else
        for k, iv in enumerate(pr.wheel_v):
            assert m_pin[iv, iv] == pytest.approx(spec.base.wheel_inertia, rel=1e-12)
            others = [i for i in range(pr.model.nv) if i != iv]
            assert np.max(np.abs(m_pin[iv, others])) < 1e-12
        # reduced dynamics: Hbar constant in Pinocchio's local planar velocities
        h = pr.h_map(spec)
        eta = rng.uniform(-2.0, 2.0, spec.n_links + 2)
        mbar, cbar, gbar = mm.reduced_dynamics(q, eta)
        assert_close(mbar, h.T @ m_pin @ h, "Mbar", worst)
        assert_close(gbar, h.T @ g_pin, "Gbar", worst)
        cv = pin.nonLinearEffects(pr.model, pr.data, qp, h @ eta).copy() - g_pin
        assert_close(cbar @ eta, h.T @ cv, "Cbar eta", worst)
        # the independent numpy composite-body model of the spec agrees too
        m_np, g_np = spec_dynamics(spec, q)
        assert_close(m_np, mm.mass_matrix(q), "numpy M", worst)
        assert_close(g_np, mm.gravity(q), "numpy G", worst)
    print("minibot worst relative errors:", {k: f"{v:.1e}" for k, v in worst.items()})


def test_offset_root_and_given_radius(tmp_path):
    """The root link at the axle (not on the ground): the base frame goes to the ground below it."""
    path = tmp_path / "offset.urdf"
    path.write_text(mobile_urdf(root_offset="0.03 0.0 0.0"))
    imp = import_urdf(path, ee_link="tool_link", lock={"head_joint": 0.4}, wheel_radius=0.12)
    assert imp.wheel_radius_source == "given" and imp.spec.base.wheel_radius == 0.12
    assert imp.base_pose[0] == pytest.approx((0.03, 0.0, -0.12), abs=1e-15)
    ref = import_urdf(_write(tmp_path / "ref.urdf", mobile_urdf()), ee_link="tool_link", lock={"head_joint": 0.4})
    rng = np.random.default_rng(3)
    for _ in range(5):       # the same robot, shifted: same EE heights relative to the axle
        q = random_q(rng, ref.spec)
        ee, ee_ref = spec_fk(imp.spec, q)[2], spec_fk(ref.spec, q)[2]
        np.testing.assert_allclose(ee - [0, 0, 0.12], ee_ref - [0, 0, 0.1], atol=1e-14)


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_arm_on_given_base_matches_pinocchio(tmp_path):
    path = _write(tmp_path / "arm.urdf", ARM_URDF)
    mount_xyz, mount_rpy = (0.15, -0.02, 0.3), (0.05, -0.1, 0.4)
    imp = import_urdf(path, ee_link="tip", base=ARM_BASE, mount_xyz=mount_xyz, mount_rpy=mount_rpy)
    spec = imp.spec
    assert imp.wheels is None and imp.chain == ("j1", "j2")
    assert spec.base.mass == 28.0 and spec.mount_xyz == mount_xyz and spec.ee_xyz == (0.3, 0.0, 0.0)
    assert imp.merged["base"] == ("world", "arm_base")
    mm = mobman.Model(spec)
    pr = PinRobot(path, imp, {}, spec.gravity, xml=wrap_on_base(ARM_URDF, "world", ARM_BASE, mount_xyz, mount_rpy))
    fid = pr.model.getFrameId("tip")
    rng = np.random.default_rng(11)
    hw = np.asarray(mm.wheel_map)
    worst: dict = {}
    for _ in range(N_STATES):
        q = random_q(rng, spec)
        qp = pr.q(q)
        pin.framesForwardKinematics(pr.model, pr.data, qp)
        assert_close(mm.ee_position(q), pr.data.oMf[fid].translation, "EE", worst)
        t = pr.t_map(q[2])
        g_pin = pin.computeGeneralizedGravity(pr.model, pr.data, qp).copy()
        m_pin = pr.mass(qp)
        assert_close(mm.gravity(q), t.T @ g_pin, "G", worst)
        assert_close(mm.mass_matrix(q), t.T @ m_pin @ t, "M", worst)
        h = pr.h_map(spec)
        eta = rng.uniform(-2.0, 2.0, spec.n_links + 2)
        mbar, cbar, gbar = mm.reduced_dynamics(q, eta)
        assert_close(mbar, h.T @ m_pin @ h + spec.base.wheel_inertia * hw.T @ hw, "Mbar", worst)
        assert_close(gbar, h.T @ g_pin, "Gbar", worst)
    print("arm on base worst relative errors:", {k: f"{v:.1e}" for k, v in worst.items()})


def wrap_on_base(urdf: str, root: str, base: DiffDriveBase, xyz, rpy) -> str:
    """The URDF with a link ``mobile_base`` carrying ``base`` and a fixed joint to its root at (xyz, rpy)."""
    tree = ET.fromstring(urdf)
    ib = base.yaw_inertia
    link = ET.fromstring(f'<link name="mobile_base">{inertial(base.mass, " ".join(map(repr, base.com)), "0 0 0", ib, 0, 0, ib, 0, ib)}</link>')
    joint = ET.fromstring(f'<joint name="mobile_mount" type="fixed"><parent link="mobile_base"/><child link="{root}"/>'
                          f'<origin xyz="{" ".join(map(repr, xyz))}" rpy="{" ".join(map(repr, rpy))}"/></joint>')
    tree.insert(0, joint)
    tree.insert(0, link)
    return ET.tostring(tree, encoding="unicode")


def test_chain_joint_locked_and_prismatic(tmp_path):
    extra = """
      <joint name="slide" type="prismatic"><parent link="link2"/><child link="slider"/>
        <origin xyz="0.1 0 0"/><axis xyz="1 0 0"/><limit lower="0" upper="0.2" effort="1" velocity="1"/></joint>
      <link name="slider"><inertial><mass value="0.2"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link>
      <joint name="wrist" type="revolute"><parent link="slider"/><child link="hand"/>
        <origin xyz="0.05 0 0" rpy="0 0.5 0"/><axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
      <link name="hand"><inertial><mass value="0.3"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link>
    """
    path = _write(tmp_path / "slide.urdf", mobile_urdf(extra=extra))
    free = import_urdf(path, ee_link="hand")
    assert free.chain == ("joint1", "joint2", "slide", "wrist")
    assert [link.joint for link in free.spec.links] == ["revolute", "revolute", "prismatic", "revolute"]
    assert free.limits["slide"]["lower"] == 0.0 and free.limits["slide"]["upper"] == 0.2
    # the prismatic chain against Pinocchio loading the URDF itself (wheels locked)
    pr = PinRobot(path, free, {w: 0.0 for w in free.wheels}, free.spec.gravity)
    worst = check_against_pinocchio(free.spec, free, pr, "hand", 25, model=mobman.Model(free.spec),
                                    extra_wheel=free.spec.base.wheel_inertia)
    print("prismatic chain worst relative errors:", {k: f"{v:.1e}" for k, v in worst.items()})
    imp = import_urdf(path, ee_link="hand", lock={"slide": 0.15, "joint2": 0.7})
    assert imp.chain == ("joint1", "wrist")
    assert imp.locked["slide"] == 0.15 and imp.locked["joint2"] == 0.7
    # the locked chain joints fold into the wrist's origin: FK equals the unlocked chain's at those values
    full = import_urdf(path, ee_link="hand", lock={"slide": 0.0})
    assert full.chain == ("joint1", "joint2", "wrist")
    q = np.array([0.3, -0.2, 0.4, 0.5, 0.2])
    ee = spec_fk(imp.spec, q)[2]
    q_full = np.array([0.3, -0.2, 0.4, 0.5, 0.7, 0.2])
    ee_full = spec_fk(full.spec, q_full)[2]
    shift = spec_fk(full.spec, q_full)[0][1][0] @ np.array([0.15, 0.0, 0.0])  # slide along link2's x
    np.testing.assert_allclose(ee, ee_full + shift, atol=1e-14)
    with pytest.raises(ValueError, match=r"lock\['slide'\]: expected a value within the joint limits"):
        from_urdf(path, ee_link="hand", lock={"slide": 0.5})


def test_off_chain_mimic_follows_its_master(tmp_path):
    finger = ('<joint name="finger_joint" type="prismatic"><parent link="head_link"/><child link="finger"/>'
              '<origin xyz="0.1 0 0"/><axis xyz="0 0 1"/><mimic joint="head_joint" multiplier="0.5" offset="0.01"/>'
              '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
              '<link name="finger">' + inertial(0.05, "0 0 0", "0 0 0", 1e-5, 0, 0, 1e-5, 0, 1e-5) + '</link>')
    imp = import_urdf(_write(tmp_path / "mimic.urdf", mobile_urdf(extra=finger)), ee_link="tool_link",
                      lock={"head_joint": 0.4})
    assert imp.locked["finger_joint"] == pytest.approx(0.5 * 0.4 + 0.01, rel=1e-15)
    assert "finger" in imp.merged["base"]


# ------------------------------------------------------------ real robots
def erd_path(*parts: str) -> Path:
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        pytest.skip("example-robot-data is not installed (pip install 'mobman[robots]')")
    for f in dist.files or ():
        if Path(*f.parts[-len(parts):]) == Path(*parts) and "robots" in f.parts:
            return Path(dist.locate_file(f))
    pytest.skip(f"example-robot-data has no {'/'.join(parts)}")


TIAGO_LOCK = {"torso_lift_joint": 0.15, "head_1_joint": 0.0, "head_2_joint": 0.0}
TIAGO_HEAD = {"head_1_joint": 0.0, "head_2_joint": 0.0}
UR5_MOUNT = ((0.12, 0.0, 0.35), (0.0, 0.0, 0.3))


@pytest.fixture(scope="module")
def tiago():
    path = erd_path("tiago_description", "robots", "tiago_no_hand.urdf")
    imp = import_urdf(path, ee_link="arm_tool_link", lock=TIAGO_LOCK)
    return path, imp


@pytest.fixture(scope="module")
def tiago_torso():
    """TIAGo with its prismatic torso on the chain (the head locked)."""
    path = erd_path("tiago_description", "robots", "tiago_no_hand.urdf")
    imp = import_urdf(path, ee_link="arm_tool_link", lock=TIAGO_HEAD)
    return path, imp


@pytest.fixture(scope="module")
def ur5():
    path = erd_path("ur_description", "urdf", "ur5_robot.urdf")
    imp = import_urdf(path, ee_link="ee_link", base=ARM_BASE, mount_xyz=UR5_MOUNT[0], mount_rpy=UR5_MOUNT[1])
    return path, imp


def test_tiago_import(tiago):
    path, imp = tiago
    s = imp.spec
    print("\n" + imp.summary())
    # the URDF's numbers: wheel joints at y = -+0.2022, collision cylinders of radius 0.0985
    assert s.base.wheel_radius == 0.0985 and s.base.half_track == 0.2022
    assert imp.wheels == ("wheel_right_joint", "wheel_left_joint") and imp.wheel_signs == (1.0, 1.0)
    assert s.base.wheel_inertia == pytest.approx(0.00839239692, rel=1e-9)
    assert imp.chain == tuple(f"arm_{i}_joint" for i in range(1, 8))
    assert imp.locked == TIAGO_LOCK
    assert set(imp.merged["arm_7_link"]) == {"arm_7_link", "arm_tool_link", "wrist_ft_link", "wrist_ft_tool_link"}
    assert {"caster_front_left_2_link", "wheel_left_link", "head_2_link", "torso_lift_link"} <= set(imp.merged["base"])
    root = ET.parse(path).getroot()
    total = sum(float(e.find("inertial/mass").get("value")) for e in root.findall("link")
                if e.find("inertial") is not None)
    assert s.base.mass + sum(link.mass for link in s.links) == pytest.approx(total, rel=1e-12)
    assert s.ee_xyz == (0.0, 0.0, 0.046) and s.mount_xyz == (0.0, 0.0, 0.0)
    # the limits are kept in the RobotSpec, as the URDF writes them
    lim = {e.get("name"): e.find("limit") for e in root.findall("joint")}
    for link, jn in zip(s.links, imp.chain):
        e = lim[jn]
        assert link.position_limits == (float(e.get("lower")), float(e.get("upper")))
        assert (link.effort_limit, link.velocity_limit) == (float(e.get("effort")), float(e.get("velocity")))
    assert s.base.wheel_effort_limit == float(lim["wheel_right_joint"].get("effort")) == 6.0
    assert s.base.wheel_velocity_limit == float(lim["wheel_right_joint"].get("velocity"))
    assert s.effort_limits()[2 + imp.chain.index("arm_5_joint")] == 3.0     # arm_5: 3 N m
    # the RobotSpec records what the import did, and its TOML keeps it
    assert s.source.startswith("imported from the URDF tiago_no_hand.urdf (ee_link arm_tool_link)")
    assert imp.summary() in s.source and "R = 0.0985 m" in s.source and "head_1_joint = 0" in s.source
    assert RobotSpec.from_toml(s.to_toml()).source == s.source


def check_against_pinocchio(spec: RobotSpec, imp, pr: PinRobot, ee_frame: str, seed: int,
                            model=None, extra_wheel: float = 0.0) -> dict:
    """EE, G, M (and with a model, Mbar, Gbar, Cbar eta) of the spec against Pinocchio; the worst errors."""
    fid = pr.model.getFrameId(ee_frame)
    rng = np.random.default_rng(seed)
    worst: dict = {}
    for _ in range(N_STATES):
        q = random_q(rng, spec, imp.limits)
        qp = pr.q(q)
        pin.framesForwardKinematics(pr.model, pr.data, qp)
        t = pr.t_map(q[2])
        nw = pr.nonwheel()
        g_pin = t.T @ pin.computeGeneralizedGravity(pr.model, pr.data, qp).copy()[nw]
        m_full = pr.mass(qp)
        m_pin = t.T @ m_full[np.ix_(nw, nw)] @ t
        assert_close(spec_fk(spec, q)[2], pr.data.oMf[fid].translation, "EE (numpy FK)", worst)
        m_np, g_np = spec_dynamics(spec, q)
        assert_close(m_np, m_pin, "M (numpy)", worst)
        assert_close(g_np, g_pin, "G (numpy)", worst)
        if model is not None:
            assert_close(model.ee_position(q), pr.data.oMf[fid].translation, "EE", worst)
            assert_close(model.mass_matrix(q), m_pin, "M", worst)
            assert_close(model.gravity(q), g_pin, "G", worst)
            h = pr.h_map(spec)
            hw = np.asarray(model.wheel_map)
            eta = rng.uniform(-1.0, 1.0, spec.n_links + 2)
            mbar, cbar, gbar = model.reduced_dynamics(q, eta)
            gp = pin.computeGeneralizedGravity(pr.model, pr.data, qp).copy()
            assert_close(mbar, h.T @ m_full @ h + extra_wheel * hw.T @ hw, "Mbar", worst)
            assert_close(gbar, h.T @ gp, "Gbar", worst)
            cv = pin.nonLinearEffects(pr.model, pr.data, qp, h @ eta).copy() - gp
            assert_close(cbar @ eta, h.T @ cv, "Cbar eta", worst)
            # the regressor: Y p = Mbar er_dot + Cbar er + Gbar, Cbar from Pinocchio's Christoffel C
            # (H is constant in Pinocchio's local planar velocities, so H_dot = 0 there)
            er, erd = rng.uniform(-1.0, 1.0, (2, spec.n_links + 2))
            c_pin = pin.computeCoriolisMatrix(pr.model, pr.data, qp, h @ eta).copy()
            want = (h.T @ m_full @ h + extra_wheel * hw.T @ hw) @ erd + h.T @ c_pin @ h @ er + h.T @ gp
            assert_close(model.regressor(q, eta, er, erd) @ model.parameter_vector(), want, "Y p", worst)
    return worst


def tiago_pin(path, imp, wheels_locked: bool = True) -> PinRobot:
    lock = dict(TIAGO_LOCK)
    if wheels_locked:
        lock.update({w: 0.0 for w in imp.wheels})
    return PinRobot(path, imp, lock, imp.spec.gravity)


def test_tiago_spec_against_pinocchio(tiago):
    path, imp = tiago
    worst = check_against_pinocchio(imp.spec, imp, tiago_pin(path, imp), "arm_tool_link", 21)
    print("TIAGo (numpy from the spec) worst relative errors:", {k: f"{v:.1e}" for k, v in worst.items()})
    # the wheels' spin inertia: Pinocchio's wheel diagonal with the wheels free
    pr = tiago_pin(path, imp, wheels_locked=False)
    m = pr.mass(pr.q(np.zeros(imp.spec.nq)))
    for iv in pr.wheel_v:
        assert m[iv, iv] == pytest.approx(imp.spec.base.wheel_inertia, rel=1e-12)


def test_ur5_spec_against_pinocchio(ur5):
    path, imp = ur5
    s = imp.spec
    assert imp.chain == ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
                         "wrist_2_joint", "wrist_3_joint")
    assert s.base.mass == ARM_BASE.mass + 4.0            # the UR5's base_link joins the base
    assert s.ee_xyz == (0.0, 0.0823, 0.0)
    xml = wrap_on_base(path.read_text(), "world", ARM_BASE, *UR5_MOUNT)
    worst = check_against_pinocchio(s, imp, PinRobot(path, imp, {}, s.gravity, xml=xml), "ee_link", 22)
    print("UR5 on a base (numpy from the spec) worst relative errors:", {k: f"{v:.1e}" for k, v in worst.items()})


def test_tiago_model_against_pinocchio(tiago_torso):
    """The model of TIAGo with its torso (8 joints, the first prismatic): about 1 s to build from a
    cold cache here (65 s before the recursive engine, with the torso locked)."""
    path, imp = tiago_torso
    assert imp.chain == ("torso_lift_joint",) + tuple(f"arm_{i}_joint" for i in range(1, 8))
    assert imp.spec.links[0].joint == "prismatic"
    t0 = time.perf_counter()
    model = mobman.Model(imp.spec)
    print(f"\nTIAGo Model build {time.perf_counter() - t0:.1f} s, timings {model.timings}")
    # wheels locked in Pinocchio (TIAGo's wheels are not exactly axisymmetric: products of inertia up to
    # 4.5e-8 couple spin and yaw, which mobman's model has not; with them free, Cbar eta differs by ~1.6e-9);
    # the spin inertia Iw, checked against Pinocchio's wheel diagonal above, enters Mbar as Iw Hw^T Hw
    pr = PinRobot(path, imp, {**TIAGO_HEAD, **{w: 0.0 for w in imp.wheels}}, imp.spec.gravity)
    worst = check_against_pinocchio(imp.spec, imp, pr, "arm_tool_link", 23, model=model,
                                    extra_wheel=imp.spec.base.wheel_inertia)
    print("TIAGo model worst relative errors:", {k: f"{v:.1e}" for k, v in worst.items()})


def test_ur5_model_against_pinocchio(ur5):
    """The model of the UR5 on a base (6 links): well under a second to build from a cold cache here."""
    path, imp = ur5
    t0 = time.perf_counter()
    model = mobman.Model(imp.spec)
    print(f"\nUR5 Model build {time.perf_counter() - t0:.1f} s, timings {model.timings}")
    xml = wrap_on_base(path.read_text(), "world", ARM_BASE, *UR5_MOUNT)
    pr = PinRobot(path, imp, {}, imp.spec.gravity, xml=xml)
    worst = check_against_pinocchio(imp.spec, imp, pr, "ee_link", 24, model=model,
                                    extra_wheel=imp.spec.base.wheel_inertia)
    print("UR5 model worst relative errors:", {k: f"{v:.1e}" for k, v in worst.items()})


# ------------------------------------------------------------ hostile URDFs
def one_line_error(path, match: str, **kw) -> str:
    kw.setdefault("ee_link", "tool_link")
    with pytest.raises(ValueError, match=match) as exc:
        from_urdf(path, **kw)
    msg = str(exc.value)
    assert "\n" not in msg and len(msg) < 600, msg
    return msg


def test_billion_laughs_refused(tmp_path):
    lol = ['<!ENTITY lol "lol">'] + [f'<!ENTITY lol{i} "{("&lol" + (str(i - 1) if i > 1 else "") + ";") * 10}">'
                                      for i in range(1, 10)]
    text = f'<?xml version="1.0"?>\n<!DOCTYPE robot [\n{chr(10).join(lol)}\n]>\n<robot name="&lol9;"><link name="a"/></robot>\n'
    msg = one_line_error(_write(tmp_path / "lol.urdf", text), "DOCTYPE declarations are not accepted")
    assert "lol.urdf" in msg
    one_line_error(_write(tmp_path / "ent.urdf", '<robot name="x"><!ENTITY a "b"><link name="a"/></robot>'),
                   "ENTITY declarations are not accepted")


def test_bad_files(tmp_path):
    huge = tmp_path / "huge.urdf"
    with open(huge, "w") as fh:
        fh.write('<robot name="big"><link name="a"/>')
        fh.write("<!--" + "x" * (MAX_URDF_BYTES + 10) + "-->")
        fh.write("</robot>")
    one_line_error(huge, r"has [\d,]+ bytes, at most 4,194,304")
    one_line_error(tmp_path / "missing.urdf", "file not found")
    one_line_error(tmp_path, "expected a file, got a directory")
    one_line_error(_write(tmp_path / "bad.urdf", "<robot name='x'><link name='a'></robot>"), "not well-formed XML")
    one_line_error(_write(tmp_path / "sdf.urdf", "<sdf/>"), "expected a <robot> root element, got <sdf>")
    (tmp_path / "latin.urdf").write_bytes(b"<robot name='\xe9'/>")
    one_line_error(tmp_path / "latin.urdf", "not UTF-8 text")


def test_input_problems(tmp_path):
    good = _write(tmp_path / "good.urdf", mobile_urdf())
    msg = one_line_error(good, r"^ee_link: no link 'foo' in the URDF \(links: arm_base_link, base_footprint, ",
                         ee_link="foo")
    assert "tool_link" in msg
    one_line_error(good, r"^base_link: no link 'nope'", base_link="nope")
    one_line_error(good, r"^ee_link: link 'tool_link' is not below base_link 'head_link'", base_link="head_link",
                   lock={"head_joint": 0.0})
    one_line_error(good, r"^base_link: joint 'joint1' \(revolute\) lies between the root link 'base_footprint' "
                         r"and 'link1'; lock it", base_link="link1")
    one_line_error(good, r"^lock: no joint 'neck'", lock={"neck": 0.0})
    one_line_error(good, r"^lock\['head_joint'\]: expected a finite number, got nan", lock={"head_joint": math.nan})
    one_line_error(good, r"^lock\['head_joint'\]: expected a value within the joint limits \[-1, 1\], got 2",
                   lock={"head_joint": 2.0})
    one_line_error(good, r"^lock\['tool_joint'\]: joint 'tool_joint' is fixed", lock={"tool_joint": 0.0})
    one_line_error(good, "base: the URDF has drive wheels", base=ARM_BASE)
    one_line_error(good, r"^mount_xyz, mount_rpy: only with base=", mount_xyz=(0.1, 0, 0))
    one_line_error(good, r"^ee_link: no revolute, continuous or prismatic joint between base_link 'base_footprint' and "
                         r"'arm_base_link'", ee_link="arm_base_link")
    one_line_error(good, r"^wheel_radius: expected a positive number", wheel_radius=-1.0)
    arm = _write(tmp_path / "arm.urdf", ARM_URDF)
    one_line_error(arm, r"^base: the URDF has no wheel joints .* pass base=DiffDriveBase", ee_link="tip")
    # locking both wheels lets an arm-with-wheels URDF take a given base
    imp = import_urdf(good, ee_link="tool_link", base=ARM_BASE,
                      lock={"wheel_right_joint": 0.0, "wheel_left_joint": 0.0})
    assert imp.wheels is None and imp.spec.base.wheel_radius == ARM_BASE.wheel_radius


def test_broken_elements(tmp_path):
    def bad(name: str, text: str, match: str, **kw) -> None:
        one_line_error(_write(tmp_path / f"{name}.urdf", text), match, **kw)

    bad("nan", mobile_urdf().replace('<origin xyz="0.05 0.01 0" rpy="1.2 0.3 -0.4"/>',
                                     '<origin xyz="nan 0.01 0" rpy="1.2 0.3 -0.4"/>'),
        r"^joint 'joint2' origin xyz: expected 3 finite numbers, got 'nan 0\.01 0'$")
    bad("rpy", mobile_urdf().replace('rpy="1.2 0.3 -0.4"', 'rpy="1.2 0.3"'),
        r"^joint 'joint2' origin rpy: expected 3 finite numbers, got '1\.2 0\.3'$")
    bad("negmass", mobile_urdf().replace('<mass value="2.0"/>', '<mass value="-2.0"/>'),
        r"^link 'link1': inertial mass: expected a non-negative number, got -2$")
    bad("nonpsd", mobile_urdf(link2_inertia=inertial(1.0, "0 0 0", "0 0 0", 0.01, 0.05, 0, 0.01, 0, 0.01)),
        r"^joint 'joint2' \(link 'link2', merged link2, tool_link\): .*positive semi-definite")
    bad("triangle", mobile_urdf(link2_inertia=inertial(1.0, "0 0 0", "0 0 0", 0.01, 0, 0, 0.01, 0, 0.05)),
        r"^joint 'joint2' .*triangle inequality")
    bad("noinertia", mobile_urdf().replace(
        '<inertia ixx="0.02" ixy="0.001" ixz="-0.002" iyy="0.025" iyz="0.0015" izz="0.01"/>', ''),
        r"^link 'link1': inertial: missing <inertia>$")
    bad("twoparents", mobile_urdf(extra='<joint name="j_extra" type="fixed"><parent link="base_link"/>'
                                         '<child link="link2"/></joint>'),
        r"^link 'link2': two parent joints \('joint2' and 'j_extra'\); a URDF is a tree$")
    loop = ('<robot name="l"><link name="r"/><link name="a"/><link name="b"/>'
            '<joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>'
            '<joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint></robot>')
    bad("loop", loop, r"^urdf: the joints form a loop through link\(s\) a, b", ee_link="b")
    bad("tworoots", ARM_URDF.replace('<link name="tip"/>', '<link name="tip"/><link name="stray"/>'),
        r"^urdf: 2 root links \(world, stray\)", ee_link="tip", base=ARM_BASE)
    bad("dangling", ARM_URDF.replace('<child link="tip"/>', '<child link="tipx"/>'),
        r"^joint 'tip_joint': child: no link 'tipx' in the URDF$", ee_link="l2", base=ARM_BASE)
    bad("type", ARM_URDF.replace('name="j2" type="revolute"', 'name="j2" type="ball"'),
        r"^joint 'j2': type: expected one of revolute, continuous, prismatic, fixed, floating, planar, got 'ball'$",
        ee_link="tip", base=ARM_BASE)
    bad("mimic", ARM_URDF.replace('<limit lower="-3" upper="3" effort="1" velocity="1"/></joint>\n  <link name="l2">',
                                  '<limit lower="-3" upper="3" effort="1" velocity="1"/><mimic joint="j1"/></joint>\n'
                                  '  <link name="l2">'),
        r"^joint 'j2': a mimic joint \(of 'j1'\) on the chain is not supported; lock it$", ee_link="tip", base=ARM_BASE)
    bad("name", ARM_URDF.replace('<link name="tip"/>', '<link name="tip&#10;x"/>'),
        r"^link 'tip\\nx': name: expected a printable string", ee_link="l2", base=ARM_BASE)
    bad("mimicloop", mobile_urdf(extra='<joint name="m1" type="revolute"><parent link="head_link"/><child link="f1"/>'
                                       '<mimic joint="m2"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
                                       '<link name="f1"/><joint name="m2" type="revolute"><parent link="head_link"/>'
                                       '<child link="f2"/><mimic joint="m1"/><limit lower="-1" upper="1" effort="1" '
                                       'velocity="1"/></joint><link name="f2"/>'),
        r"^joint 'm\d': mimic joints form a loop")
    bad("axis", ARM_URDF.replace('<axis xyz="0 1 0"/>', '<axis xyz="0 0 0"/>'),
        r"^joint 'j2': axis: expected a non-zero vector", ee_link="tip", base=ARM_BASE)
    bad("massless", ARM_URDF.replace(inertial(1.0, "0.15 0 0.01", "0 0 0", 0.002, 0.0001, 0, 0.006, 0, 0.006), ""),
        r"^joint 'j2': its link 'l2' \(with tip fixed to it\) has no mass", ee_link="tip", base=ARM_BASE)
    bad("nowheelradius", mobile_urdf().replace('<cylinder radius="0.1" length="0.04"/>', '<box size="0.1 0.1 0.1"/>'),
        r"^joint 'wheel_right_joint': the wheel link 'wheel_right_link' has no collision cylinder", lock={"head_joint": 0})
    bad("radii", mobile_urdf().replace('<cylinder radius="0.1" length="0.04"/></geometry></collision>\n  </link>\n'
                                       '  <joint name="wheel_left_joint"',
                                       '<cylinder radius="0.11" length="0.04"/></geometry></collision>\n  </link>\n'
                                       '  <joint name="wheel_left_joint"'),
        r"^wheels: radii differ")


def test_ur5_triangle_and_tiago_antennas_are_fine(tiago):
    """TIAGo's antenna links are not PSD on their own (1e-6 kg); merged into the base they are harmless."""
    path, imp = tiago
    root = ET.parse(path).getroot()
    ant = next(e for e in root.findall("link") if e.get("name") == "base_antenna_left_link")
    i = {k: float(v) for k, v in ant.find("inertial/inertia").attrib.items()}
    eig = np.linalg.eigvalsh([[i["ixx"], i["ixy"], i["ixz"]], [i["ixy"], i["iyy"], i["iyz"]],
                              [i["ixz"], i["iyz"], i["izz"]]])
    assert eig[0] < 0
    assert "base_antenna_left_link" in imp.merged["base"]


# ------------------------------------------------------------------ CLI
def test_cli_import(tmp_path, capsys):
    path = _write(tmp_path / "mini.urdf", mobile_urdf())
    out = tmp_path / "robot.toml"
    assert main(["robot", "import", str(path), "--ee-link", "tool_link", "--lock", "head_joint=0.4",
                 "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "joint1, joint2" in printed and f"wrote {out}" in printed
    assert RobotSpec.load(out) == from_urdf(path, ee_link="tool_link", lock={"head_joint": 0.4})
    arm = _write(tmp_path / "arm.urdf", ARM_URDF)
    out2 = tmp_path / "arm.toml"
    assert main(["robot", "import", str(arm), "--ee-link", "tip", "--base", "li_ge_ming_2007",
                 "--mount-xyz", "0.1,0,0.2", "--mount-rpy", "0,0,0.5", "--name", "arm_on_lgm", "-o", str(out2)]) == 0
    got = RobotSpec.load(out2)
    from mobman.robots import li_ge_ming_2007
    assert got.name == "arm_on_lgm" and got.mount_xyz == (0.1, 0.0, 0.2)
    assert got.base.wheel_radius == li_ge_ming_2007().base.wheel_radius
    assert got.base.mass == li_ge_ming_2007().base.mass + 3.0
    capsys.readouterr()
    for argv, match in (
        (["--ee-link", "foo"], "ee_link: no link 'foo'"),
        (["--ee-link", "tool_link", "--lock", "head_joint"], "--lock: expected JOINT=VALUE"),
        (["--ee-link", "tool_link", "--lock", "head_joint=abc"], "--lock: expected JOINT=VALUE"),
        (["--ee-link", "tool_link", "--mount-xyz", "1,2"], "--mount-xyz: expected X,Y,Z"),
        (["--ee-link", "tool_link", "--base", "nope"], "--base: expected a preset"),
    ):
        assert main(["robot", "import", str(path), *argv, "-o", str(tmp_path / "x.toml")]) == 2
        err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
        assert len(err) == 1 and err[0].startswith("mobman: error:") and match in err[0], err
    assert not (tmp_path / "x.toml").exists()


def test_robots_reexport():
    assert mobman.robots.from_urdf is from_urdf
