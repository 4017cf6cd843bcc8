"""Issue 24: the whole-body QP controller and the kinematic plant.

Truth here: an independent ODE integration of q_dot = H(q) eta (the kinematic plant), the
four QP solvers against one another (the same problem), the limits read back from the run's
own arrays, the second-order convergence of the sampled task in T, and the CLI's exit codes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mobman import Model
from mobman.robots import presets


def _has_erd() -> bool:
    try:
        presets.example_robot_data_file("panda_description", "urdf", "panda.urdf")
        return True
    except (ModuleNotFoundError, FileNotFoundError):
        return False


needs_erd = pytest.mark.skipif(not _has_erd(), reason="example-robot-data is not installed (mobman[robots])")


def thesis_qp(rate: float, **controller) -> dict:
    """A whole_body_qp scenario on the thesis robot (no URDF needed)."""
    return {"name": "qp", "robot": {"preset": "thesis_5dof"},
            "reference": {"ee_x": "0.1*t - 0.05*cos(t) + 0.05 + 1", "ee_y": "0.1*t + 0.05*sin(t) + 1",
                          "ee_z": "1.5"},
            "initial": {"q": [0.0, 1.0, 0.0, 0.0, 1.0]},
            "controller": {"kind": "whole_body_qp", **controller},
            "interface": {"command": "velocity"}, "plant": {"engine": "kinematic"},
            "sim": {"t_final": 3.0, "dt": 0.01, "control_rate": rate}}


def run(data: dict, controller: str = "seed"):
    from mobman.scenarios import scenario_from_data
    from mobman.sim import simulate

    plant, ctrl, ref, kw = scenario_from_data(data).build(controller)
    return simulate(plant, ctrl, ref, **kw), ctrl


# ---------------------------------------------------------------- the kinematic plant
@pytest.mark.parametrize("ramp", [False, True])
def test_kinematic_plant_integrates_the_command_exactly(ramp):
    """advance() against solve_ivp at rtol 1e-12 of q_dot = H(q) (c + (t - t_c) c_dot): the base
    rolls (its lateral velocity is zero along the ODE's solution by H), the arm integrates."""
    from mobman.plants.kinematic import KinematicPlant

    model = Model(presets.thesis_5dof())
    rng = np.random.default_rng(3)
    plant = KinematicPlant(model)
    q0 = np.array([0.3, -0.2, 0.7, 0.4, 1.1])
    plant.reset(q0, np.zeros(model.n_eta))
    c = rng.normal(size=model.n_eta)
    cd = rng.normal(size=model.n_eta) * 3 if ramp else np.zeros(model.n_eta)
    t_c, t0, t1 = 0.1, 0.1, 0.137
    plant.command(t_c, c, cd)
    plant.advance(t0, t1)
    sol = solve_ivp(lambda t, q: model.constraint_basis(q) @ (c + (t - t_c) * cd), (t0, t1), q0,
                    rtol=1e-12, atol=1e-14, method="DOP853")
    x = plant.state()
    assert np.abs(x[:model.nq] - sol.y[:, -1]).max() < 1e-11
    assert np.allclose(x[model.nq:], c + (t1 - t_c) * cd, rtol=0, atol=1e-14)


def test_kinematic_plant_refuses_torques_in_one_line(tmp_path, capsys):
    """The seed's torque controller on the kinematic plant: exit 2, one line naming the interface."""
    from mobman.cli import main

    assert main(["run", "case1", "--plant", "kinematic", "--out", str(tmp_path / "o"),
                 "--set", "sim.control_rate=100"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "interface" in err and "velocity" in err, err


# ---------------------------------------------------------------- the QP
def test_sampled_task_converges_at_second_order_in_T():
    """Dead-beat task (task_share = 1, no posture) on the kinematic plant: what remains after
    each period is the step's second-order residual, so halving T quarters the EE error."""
    errs = []
    for rate in (100.0, 200.0, 400.0):
        r, _ = run(thesis_qp(rate, task_share=1.0, posture=0.0, task_max=1e6))
        assert r.success, r.message
        errs.append(np.linalg.norm(r.ee - r.ee_d, axis=1)[r.t >= 2.0].max())
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 1.8) & (orders < 2.2)), (errs, orders)
    assert errs[0] < 1e-6


def test_base_and_acceleration_limits_hold_and_are_reached():
    """A reference too fast for the base (the circle's 2 m/s): every limit of the QP holds in the
    run's arrays and the binding ones are reached; the task's slack takes what is left."""
    rate, v_max, w_max, acc = 100.0, 0.4, 0.8, 2.0
    data = thesis_qp(rate, accel=acc, rate_margin=0.0, self_collision=False)
    data["reference"] = {"ee_x": "1 + cos(2*t)", "ee_y": "1 + sin(2*t)", "ee_z": "1.5"}
    data["interface"].update(speed=v_max, reverse=v_max, turn=w_max, accel=1.0, turn_accel=1.0)
    r, ctrl = run(data)
    assert r.success, r.message
    vw = np.array([ctrl.model.to_vw @ e[:2] for e in r.eta])
    assert np.abs(vw[:, 0]).max() <= v_max * (1 + 1e-9) and np.abs(vw[:, 0]).max() > 0.99 * v_max
    assert np.abs(vw[:, 1]).max() <= w_max * (1 + 1e-9)
    dvw = np.array([ctrl.model.to_vw @ e[:2] for e in r.eta_c_dot])      # the ramp's slope: <= accel
    assert np.abs(dvw[:, 0]).max() <= 1.0 + 1e-9 and np.abs(dvw[:, 0]).max() > 0.99
    assert np.abs(r.eta_c_dot[:, 2:]).max() <= acc + 1e-9 and ctrl.relaxed == 0
    e = np.linalg.norm(r.ee - r.ee_d, axis=1)
    assert e[-1] > 0.05                                               # the slack took the rest


@needs_erd
def test_joint_limit_damper_keeps_the_joint_in_range():
    """The posture term pulls the Panda's wrist (panda_joint7, range [-2.8973, 2.8973], on the
    hand's axis: free in the task's null space) to 3.5, past its range: the damper stops it at
    its safety distance and the run never leaves the range."""
    from mobman.scenarios import load_scenario
    from mobman.sim import simulate

    sc = load_scenario("panda-base-circle", {"sim.t_final": 6.0, "plant.engine": "kinematic",
                                             "controller.posture": 5.0,
                                             "controller.q_nominal": [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 3.5]})
    plant, ctrl, ref, kw = sc.build()
    r = simulate(plant, ctrl, ref, **kw)
    assert r.success, r.message
    lo, hi = np.asarray(plant.robot.position_limits()).T
    q = r.q[:, 3:]
    assert np.all(q >= lo) and np.all(q <= hi)
    gap = hi[6] - q[:, 6].max()
    safety = ctrl.joint_damper["safety"]
    assert safety - 1e-9 <= gap < 1.5 * safety, gap          # it went to the damper's edge, not past
    e = np.linalg.norm(r.ee - r.ee_d, axis=1)
    assert e[r.t >= 3.0].max() < 1e-4                         # and the task held meanwhile


@needs_erd
def test_qp_solvers_agree_on_the_same_problem():
    """One step's QP of panda-base-circle (at its start: the accel bounds active) solved by DAQP,
    ProxQP, quadprog and OSQP (at tight tolerances: at its defaults OSQP is 5e-3 off): the same
    minimiser."""
    pytest.importorskip("qpsolvers")
    from mobman.control import qp
    from mobman.scenarios import load_scenario

    plant, ctrl, ref, kw = load_scenario("panda-base-circle").build()
    captured = {}
    real = qp.solve

    def spy(*args, **kwargs):
        captured["args"] = args
        return real(*args, **kwargs)

    qp.solve = spy
    try:
        ctrl(0.0, np.asarray(kw["q0"]), np.zeros(plant.n_eta), np.zeros(0), ref(0.0))
    finally:
        qp.solve = real
    args = captured["args"]
    ref_y = real(*args, solver="daqp")
    for s in ("proxqp", "quadprog", "osqp"):
        try:
            qp.require(s)
        except ValueError:
            continue
        opts = {"eps_abs": 1e-8, "eps_rel": 1e-8, "max_iter": 200000, "polish": True} if s == "osqp" else {}
        y = real(*args, solver=s, **opts)
        tol = {"osqp": 1e-5, "proxqp": 1e-5}.get(s, 1e-8)
        assert np.abs(y - ref_y).max() < tol * max(1.0, np.abs(ref_y).max()), s


@needs_erd
def test_panda_base_circle_tracks_on_the_kinematic_plant(tmp_path):
    """The issue's figure, recomputed from the saved q with Pinocchio on the original URDF:
    EE max after 5 s <= 0.05 mm at 100 Hz, every URDF rate limit held, verdict tracking."""
    import json

    import pinocchio as pin
    from mobman.cli import main

    out = tmp_path / "run"
    assert main(["run", "panda-base-circle", "--plant", "kinematic", "--set", "sim.t_final=8", "--out", str(out),
                 "--quiet"]) == 0
    verdict = json.loads((out / "metrics.json").read_text())["verdict"]
    assert verdict["result"] == "tracking", verdict
    arrays = np.load(out / "result.npz")
    pm = pin.buildModelFromUrdf(str(presets.example_robot_data_file("panda_description", "urdf", "panda.urdf")))
    pd = pm.createData()
    fid = pm.getFrameId("panda_hand")
    err = []
    for t, q in zip(arrays["t"], arrays["q"]):
        if t < 5.0:
            continue
        qa = pin.neutral(pm)
        qa[:7] = q[3:]
        pin.framesForwardKinematics(pm, pd, qa)
        p_arm = pd.oMf[fid].translation + np.array([0.15, 0.0, 0.38])
        c, s = math.cos(q[2]), math.sin(q[2])
        p = np.array([q[0] + c * p_arm[0] - s * p_arm[1], q[1] + s * p_arm[0] + c * p_arm[1], p_arm[2]])
        p_d = np.array([0.6 + math.sin(math.pi * t / 10), 1.0 - math.cos(math.pi * t / 10), 0.8])
        err.append(np.linalg.norm(p - p_d))
    assert max(err) <= 5e-5, max(err)
    rates = np.abs(arrays["eta"][:, 2:]).max(axis=0)
    assert np.all(rates <= np.asarray(presets.panda_base().velocity_limits())[2:] * (1 + 1e-12))


@pytest.mark.parametrize("sets, words", [
    (["controller.task_share=2"], "controller.task_share"),
    (["controller.weights.speed=1"], "controller.weights.speed"),
    (["sim.control_rate=0"], "sim.control_rate"),
    (["interface.command=torque"], "interface.command"),
    (["controller.accel=[1, 2]"], "controller.accel"),
    (["controller.joint_damper.safety=0.5"], "controller.joint_damper"),
    (["controller.orientation='sideways'"], "controller.orientation"),
])
def test_bad_qp_input_is_one_line_and_exit_2(tmp_path, capsys, sets, words):
    from mobman.cli import main

    if not _has_erd():
        pytest.skip("example-robot-data is not installed (mobman[robots])")
    args = ["run", "panda-base-circle", "--plant", "kinematic", "--out", str(tmp_path / "o")]
    for s in sets:
        args += ["--set", s]
    assert main(args) == 2, sets
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err, err


@needs_erd
def test_the_qp_is_the_kinematic_level_of_the_adaptive_torque_controller():
    """AdaptiveController on the QP's command (its ramp's rate as eta_c_dot), torques at 500 Hz
    on the ideal plant, estimates from zero: the hand closes on the circle inside the URDF's
    effort limits."""
    from mobman.control import AdaptiveController
    from mobman.scenarios import load_scenario
    from mobman.sim import simulate

    plant, qpc, ref, kw = load_scenario("panda-base-circle", {"sim.control_rate": 500.0,
                                                              "sim.t_final": 2.0}).build()
    kw = {k: v for k, v in kw.items() if k != "interface"}
    ctrl = AdaptiveController(plant, qpc, K1=100.0 * plant.reduced_mass(np.asarray(kw["q0"])), Gamma=10.0)
    r = simulate(plant, ctrl, ref, backend="reference", **kw)
    assert r.success, r.message
    e = np.linalg.norm(r.ee - r.ee_d, axis=1)
    assert e[0] > 0.09 and e[-1] < 5e-3, (e[0], e[-1])
    effort = np.asarray(plant.robot.effort_limits())
    assert np.all(np.abs(r.tau).max(axis=0) <= effort + 1e-9)


def test_rotation_vector_against_scipy():
    """The log map against scipy's as_rotvec, including angles near 0 and near pi."""
    from scipy.spatial.transform import Rotation

    from mobman.control.wholebody import rotation_vector

    rng = np.random.default_rng(5)
    vecs = list(rng.normal(size=(20, 3))) + [np.array([1e-9, 0, 0]), np.array([0, 0, math.pi - 1e-7]),
                                             np.array([0.0, math.pi, 0.0])]
    for v in vecs:
        R = Rotation.from_rotvec(v).as_matrix()
        got = rotation_vector(R)
        want = Rotation.from_matrix(R).as_rotvec()
        if abs(np.linalg.norm(want) - math.pi) < 1e-6:        # +-axis both right at pi
            assert np.allclose(np.abs(got), np.abs(want), atol=1e-6), (v, got, want)
        else:
            assert np.allclose(got, want, atol=1e-9), (v, got, want)


@needs_erd
def test_angular_jacobian_against_pinocchio_and_finite_differences():
    """The last link's rotation from Chain equals Pinocchio's panda_hand rotation up to a constant
    (the hand's fixed offset), and its angular Jacobian matches the rotation's finite difference."""
    import pinocchio as pin
    from mobman.robots.kinematics import Chain
    from mobman.control.wholebody import rotation_vector

    robot = presets.panda_base()
    ch = Chain(robot)
    pm = pin.buildModelFromUrdf(str(presets.example_robot_data_file("panda_description", "urdf", "panda.urdf")))
    pd = pm.createData()
    fid = pm.getFrameId("panda_hand")
    rng = np.random.default_rng(2)
    lo, hi = np.asarray(robot.position_limits()).T
    offsets = []
    for _ in range(5):
        q = np.concatenate((rng.normal(size=3), rng.uniform(lo, hi)))
        qa = pin.neutral(pm)
        qa[:7] = q[3:]
        pin.framesForwardKinematics(pm, pd, qa)
        c, s = math.cos(q[2]), math.sin(q[2])
        Rb = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
        R_pin = Rb @ pd.oMf[fid].rotation
        R = ch.frames(q)[-1, :3, :3]
        offsets.append(R.T @ R_pin)
        J = ch.angular_jacobian(ch.frames(q))
        qd = rng.normal(size=q.size)
        h = 1e-6
        dR = ch.frames(q + h * qd)[-1, :3, :3] @ ch.frames(q - h * qd)[-1, :3, :3].T
        np.testing.assert_allclose(rotation_vector(dR) / (2 * h), J @ qd, atol=1e-7)
    for o in offsets[1:]:
        np.testing.assert_allclose(o, offsets[0], atol=1e-12)


@needs_erd
def test_orientation_hold_keeps_the_hands_orientation(tmp_path):
    """orientation = "hold" on panda-base-circle (kinematic plant): the hand keeps its start
    orientation to 1e-3 rad after 5 s while the position task still tracks to 0.1 mm; without it
    the hand turns with the circle."""
    from mobman.robots.kinematics import Chain
    from mobman.control.wholebody import rotation_vector

    ch = Chain(presets.panda_base())
    errs = {}
    for o in ("hold", None):
        ov = {"sim.t_final": 8.0, "plant.engine": "kinematic"}
        if o:
            ov["controller.orientation"] = o
        from mobman.scenarios import load_scenario
        from mobman.sim import simulate

        plant, ctrl, ref, kw = load_scenario("panda-base-circle", ov).build()
        r = simulate(plant, ctrl, ref, **kw)
        assert r.success, r.message
        R0 = ch.frames(r.q[0])[-1, :3, :3]
        late = r.t >= 5.0
        errs[o] = max(np.linalg.norm(rotation_vector(R0 @ ch.frames(x)[-1, :3, :3].T)) for x in r.q[late])
        e = np.linalg.norm(r.ee - r.ee_d, axis=1)[late].max()
        assert e < 1e-4, (o, e)
    assert errs["hold"] < 1e-3 and errs[None] > 0.1, errs
