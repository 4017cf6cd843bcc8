"""The MuJoCo plant (mobman.plants.mujoco): what the controller reads, agreement with the ideal
plant under the same torques where rolling holds, slip where it cannot, the closed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco", reason="the MuJoCo plant needs the mujoco package (mobman[mujoco])")

from mobman.control.playback import TorquePlayback  # noqa: E402
from mobman.metrics import compute_metrics  # noqa: E402
from mobman.plants.mujoco import MujocoPlant  # noqa: E402
from mobman.scenarios import load_scenario  # noqa: E402
from mobman.sim import simulate  # noqa: E402
from mobman.sim.result import SimResult  # noqa: E402

#: The agreement test's plant: high friction and no-slip iterations (rolling holds), the
#: plant's defaults otherwise (single-point wheels, 2 ms contacts, casters 1e-4 m clear).
GRIP = {"friction": (2.0, 0.0, 0.0), "noslip_iterations": 10}


@pytest.fixture(scope="module")
def seed_z1():
    """case1-z1 with the thesis controller, and its torques recorded on the ideal plant at 1 kHz."""
    plant, ctrl, ref, kw = load_scenario("case1-z1").build()
    mj = MujocoPlant(plant, options=GRIP)
    ideal = mj.model            # the MJCF's robot: the wheel spin inertia raised to the plant's floor
    run = dict(q0=kw["q0"], eta0=kw["eta0"], t_final=5.0, dt=0.001)
    rec = simulate(ideal, ctrl, ref, control_rate=1000, **run)
    assert rec.success, rec.message
    return plant, ref, mj, ideal, rec, run


def test_the_controller_reads_the_pose_and_rates_it_was_given():
    plant, *_ = load_scenario("case1").build()
    mj = MujocoPlant(plant)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = np.r_[rng.uniform(-2, 2, 2), rng.uniform(-3, 3), rng.uniform(-1.5, 1.5, plant.nq - 3)]
        eta = rng.uniform(-1, 1, plant.n_eta)
        mj.reset(q, eta)
        x = mj.reading()
        np.testing.assert_allclose(x[:plant.nq], q, atol=1e-12)
        np.testing.assert_allclose(x[plant.nq:], eta, atol=1e-12)


def test_yaw_is_unwrapped_across_pi():
    plant, *_ = load_scenario("case1").build()
    mj = MujocoPlant(plant)
    q = np.zeros(plant.nq)
    q[2] = math.pi - 0.01
    mj.reset(q, np.zeros(plant.n_eta))
    mj.hold(np.array([5.0, -5.0, 0.0, 0.0]))      # right wheel forward: turn towards +yaw
    for k in range(200):
        mj.advance(k * 1e-3, (k + 1) * 1e-3)
    assert mj.reading()[2] > math.pi              # continuous heading, not wrapped to -pi


def test_agrees_with_the_ideal_plant_under_the_same_torques(seed_z1):
    """With grip, the two plants driven by one torque history stay together over 5 s: base
    within 1 mm, heading and arm within 5 mrad (measured 0.24 mm, 0.65 and 1.1 mrad; 4x margin).
    What remains (benchmarks/mujoco_agreement.py): on the base, MuJoCo's first-order time
    stepping (half the step halves it); on the heading and the arm, the contact's compliance
    (a 2 ms soft constraint; 20 ms makes them 3x larger) and the tilt onto a caster (at most
    clearance / caster distance, 1.6e-4 rad measured)."""
    plant, ref, mj, ideal, rec, run = seed_z1
    pb = TorquePlayback(ideal, rec.t, rec.tau)
    # the recording is the ideal plant's answer to these torques (replaying it reproduces it)
    short = dict(run, t_final=0.2)
    again = simulate(ideal, pb, ref, control_rate=1000, **short)
    np.testing.assert_allclose(again.q, rec.q[:again.t.size], atol=1e-12)
    r = simulate(mj, pb, ref, control_rate=1000, **run)
    assert r.success, r.message
    d = np.abs(r.q - rec.q)
    assert d[:, :2].max() <= 1e-3, d[:, :2].max()
    assert d[:, 2].max() <= 5e-3, d[:, 2].max()
    assert d[:, 3:].max() <= 5e-3, d[:, 3:].max()
    after = r.t >= 0.05        # past the first contact's settling
    assert r.extras["constraint"][after].max() <= 5e-3
    assert r.extras["wheel_load"][after].min() > 0


def test_low_friction_slips_where_grip_rolls(seed_z1):
    plant, ref, mj, ideal, rec, run = seed_z1
    pb = TorquePlayback(ideal, rec.t, rec.tau)
    short = dict(run, t_final=1.0)
    slick = MujocoPlant(plant, options={"friction": (0.05, 0.0, 0.0)})
    grip = simulate(mj, pb, ref, control_rate=1000, **short)
    ice = simulate(slick, pb, ref, control_rate=1000, **short)
    after = grip.t >= 0.05
    # 24 N m at a 0.5 m wheel pushes 48 N against at most 0.05 x 16 kg x 9.81 = 8 N of friction
    assert np.abs(ice.extras["slip"][after]).max() > 100 * np.abs(grip.extras["slip"][after]).max()
    assert np.abs(ice.extras["slip"][after]).max() > 0.1
    m = compute_metrics(ice)
    assert m["slip"]["longitudinal_max"] > 0.1 and m["slip"]["constraint_max"] > 0.1


def test_closed_loop_on_mujoco_is_compiled_and_records_the_contact(tmp_path):
    plant, ctrl, ref, kw = load_scenario("case1").build()
    mj = MujocoPlant(plant)
    r = simulate(mj, ctrl, ref, q0=kw["q0"], eta0=kw["eta0"], t_final=2.0, dt=0.01, control_rate=1000)
    assert r.success, r.message
    assert r.metadata["backend"] == "fast" and r.metadata["plant"]["engine"] == "mujoco"
    assert r.nfev == 2000 and r.metadata["sampled"]["samples"] == 2001
    assert set(r.extras) == {"roll_pitch", "slip", "constraint", "wheel_load"}
    # the site 'ee' where the model puts the end effector of the pose MuJoCo reports (level base)
    for k in (0, 100, 200):
        np.testing.assert_allclose(r.ee[k], mj.model.ee_position(r.q[k]), atol=2e-3)
    r.save(tmp_path)
    back = SimResult.load(tmp_path)
    assert back.equals(r), back.differences(r)


def test_engine_arguments_are_checked():
    plant, ctrl, ref, kw = load_scenario("case1").build()
    mj = MujocoPlant(plant)
    run = dict(q0=kw["q0"], eta0=kw["eta0"], t_final=0.1)
    with pytest.raises(ValueError, match="plant_params: the mujoco plant's parameters are its model's"):
        simulate(mj, ctrl, ref, plant_params=plant.parameter_vector(), **run)
    with pytest.raises(ValueError, match=r"control_rate \(its period\): expected a whole multiple of 0.001 s"):
        simulate(mj, ctrl, ref, control_rate=300, **run)
    with pytest.raises(ValueError, match="options: expected MjcfOptions or a table"):
        MujocoPlant(plant, options=3)


def test_metadata_names_every_option_and_warnings_go_to_logging(caplog):
    plant, *_ = load_scenario("case1").build()
    a, b = MujocoPlant(plant), MujocoPlant(plant, options={"caster_clearance": 0.01})
    assert a.describe() != b.describe() and b.describe()["caster_clearance"] == 0.01
    assert a.describe()["min_wheel_inertia"] == pytest.approx(0.05 * 32.0 * 0.25)
    import logging

    with caplog.at_level(logging.WARNING, logger="mobman.plants.mujoco"):
        a.d.qvel[:] = 1e30                       # an unstable step: MuJoCo warns
        mujoco.mj_step(a.m, a.d)
    assert any(r.getMessage().startswith("MuJoCo: ") for r in caplog.records)
