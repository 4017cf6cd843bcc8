"""Issue 5 pieces: prioritized kinematic level, robust adaptation, feasibility, plant effects."""

from __future__ import annotations

import numpy as np
import pytest

import mobman
from mobman.control import AdaptiveController, BacksteppingKinematic
from mobman.control.damping import damped_pinv
from mobman.control.priority import TaskPriorityKinematic
from mobman.model.feasibility import check_reference
from mobman.reference import Reference
from mobman.scenarios import load_scenario
from mobman.sim.effects import Disturbance, Effects, SensorNoise

CASE1_Z1 = dict(x_dot="0.1 + 0.05*sin(t)", y_dot="0.1 + 0.05*cos(t)", ee_x="0.1*t - 0.05*cos(t) + 1.05",
                ee_y="0.1*t + 0.05*sin(t) + 1", ee_z="1")


@pytest.fixture(scope="module")
def model():
    return mobman.Model(mobman.robots.thesis_5dof())


@pytest.fixture(scope="module")
def ref():
    return Reference(**CASE1_Z1)


def test_damped_pinv_exact_away_from_singularity_and_damped_near_it():
    rng = np.random.default_rng(1)
    J = rng.normal(size=(3, 4))
    inv, N, smin = damped_pinv(J, epsilon=1e-3, lambda_max=0.1)
    assert smin > 1e-3
    np.testing.assert_allclose(inv, np.linalg.pinv(J), atol=1e-12)
    np.testing.assert_allclose(J @ N, 0, atol=1e-12)
    np.testing.assert_allclose(N @ N, N, atol=1e-12)
    # near-singular: damping bounds the inverse
    Js = J.copy()
    Js[2] = Js[1] * (1 + 1e-9)
    inv_s, _, smin_s = damped_pinv(Js, epsilon=0.1, lambda_max=0.1)
    assert smin_s < 1e-8
    assert np.linalg.norm(inv_s, 2) <= 1 / (2 * 0.1) * 1.01 + np.linalg.norm(np.linalg.pinv(J[:2]), 2) * 10


def _fd_stencil(f, h):
    return (-f(2 * h) + 8 * f(h) - 8 * f(-h) + f(-2 * h)) / (12 * h)


def test_fd_stencil_matches_closed_form_derivative_of_seed_law(model, ref):
    """The fourth-order difference used for eta_c_dot has negligible error: on the seed law,
    whose eta_c_dot is in closed form, the two agree to 1e-9 relative."""
    kin = BacksteppingKinematic(model, inverse="dls", damping=1.01, gain=2.6)
    rng = np.random.default_rng(2)
    for _ in range(10):
        q = np.r_[rng.uniform(-1, 1, 2), rng.uniform(-np.pi, np.pi, 2), rng.uniform(-1.2, 1.2)]
        eta = rng.normal(size=4)
        t = rng.uniform(0, 10)
        qd = model.constraint_basis(q) @ eta
        exact = kin.command(q, eta, ref(t))[1]
        f = lambda s: kin.command(q + s * qd, eta, ref(t + s))[0]  # noqa: E731
        fd4 = _fd_stencil(f, 1e-3)
        fd2 = (f(1e-5) - f(-1e-5)) / 2e-5
        scale = max(1.0, np.linalg.norm(exact))
        assert np.linalg.norm(fd4 - exact) <= 1e-9 * scale
        assert np.linalg.norm(fd2 - exact) <= 1e-8 * scale


def test_priority_eta_c_dot_is_the_time_derivative(model, ref):
    kin = TaskPriorityKinematic(model, ref, K=2.6, epsilon=0.1, lambda_max=0.1)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = np.r_[rng.uniform(-1, 1, 2), rng.uniform(-np.pi, np.pi, 2), rng.uniform(-1.0, 1.0)]
        eta = rng.normal(size=4)
        t = rng.uniform(0, 10)
        qd = model.constraint_basis(q) @ eta
        _, d = kin.command(q, eta, ref(t), t)
        # an independent second-order difference with a much smaller step
        h = 1e-6
        d2 = (kin.velocity(q + h * qd, t + h) - kin.velocity(q - h * qd, t - h)) / (2 * h)
        assert np.linalg.norm(d - d2) <= 1e-6 * max(1.0, np.linalg.norm(d))


def test_priority_primary_task_exact_and_secondary_in_null_space(model, ref):
    kin = TaskPriorityKinematic(model, ref, K=2.6, epsilon=1e-3, lambda_max=0.1)
    q = np.array([0.2, 1.1, 0.4, -0.3, 0.2])
    t = 1.3
    r = ref(t)
    eta_c = kin.velocity(q, t, r)
    J1 = model.task_jacobian(q)
    nu1 = r.ee_vel + 2.6 * (r.ee - model.ee_position(q))
    np.testing.assert_allclose(J1 @ eta_c, nu1, atol=1e-10)
    # removing the secondary rows changes eta_c only inside the null space of J1
    plain = TaskPriorityKinematic(model, ref, K=2.6, epsilon=1e-3, lambda_max=0.1, w_heading=0.0, w_yaw=0.0)
    diff = eta_c - plain.velocity(q, t, r)
    np.testing.assert_allclose(J1 @ diff, 0, atol=1e-10)
    assert np.linalg.norm(diff) > 1e-6


def test_priority_rejects_bad_options(model, ref):
    with pytest.raises(ValueError, match="ee_rows"):
        TaskPriorityKinematic(model, ref, ee_rows=("x", "w"))
    with pytest.raises(ValueError, match="epsilon"):
        TaskPriorityKinematic(model, ref, epsilon=-1)
    with pytest.raises(ValueError, match="objective"):
        TaskPriorityKinematic(model, ref, objective="beauty")


def test_robust_adaptation_options(model, ref):
    kin = BacksteppingKinematic(model, inverse="dls", damping=1.01, gain=2.6)
    q = np.array([0.2, 1.1, 0.4, -0.3, 0.2])
    eta = np.array([0.3, -0.2, 0.1, 0.05])
    z = np.full(6, 0.5)
    r = ref(1.0)
    plain = AdaptiveController(model, kin, K1=80, Gamma=10, parameter_set="thesis6")
    e_norm = np.linalg.norm(eta - kin.command(q, eta, r)[0])
    dz = AdaptiveController(model, kin, K1=80, Gamma=10, parameter_set="thesis6", dead_zone=2 * e_norm)
    np.testing.assert_array_equal(dz(1.0, q, eta, z, r).z_dot, 0.0)
    sig = AdaptiveController(model, kin, K1=80, Gamma=10, parameter_set="thesis6", sigma=3.0)
    np.testing.assert_allclose(sig(1.0, q, eta, z, r).z_dot - plain(1.0, q, eta, z, r).z_dot,
                               -3.0 / 10 * z, atol=1e-12)
    lo, hi = np.zeros(6), np.full(6, 0.5)
    proj = AdaptiveController(model, kin, K1=80, Gamma=10, parameter_set="thesis6", bounds=[lo, hi])
    zd_plain = plain(1.0, q, eta, z, r).z_dot
    zd_proj = proj(1.0, q, eta, z, r).z_dot
    np.testing.assert_array_equal(zd_proj[zd_plain > 0], 0.0)
    np.testing.assert_allclose(zd_proj[zd_plain <= 0], zd_plain[zd_plain <= 0])
    with pytest.raises(ValueError, match="bounds"):
        AdaptiveController(model, kin, parameter_set="thesis6", bounds=[hi, lo])


def test_a_diagonal_gamma_takes_the_entrywise_product_with_the_same_numbers():
    """adaptation_rate's diagonal branch (n_p operations) gives what the dense product gives."""
    from mobman.control.adaptive import adaptation_rate

    rng = np.random.default_rng(4)
    Y, e, z = rng.normal(size=(4, 6)), rng.normal(size=4), rng.normal(size=6)
    Gi = np.diag(rng.uniform(0.1, 2.0, 6))
    out = {}
    for diag in (True, False):
        zd = np.zeros(6)
        adaptation_rate(Y, e, z, Gi, diag, 0.0, 0.3, False, np.zeros(6), False, z, z, np.zeros(6), zd)
        out[diag] = zd
    np.testing.assert_array_equal(out[True], out[False])
    np.testing.assert_allclose(out[True], Gi @ (-Y.T @ e - 0.3 * z), rtol=1e-13)
    kin = BacksteppingKinematic(mobman.Model(mobman.robots.thesis_5dof()))
    assert AdaptiveController(kin.model, kin, Gamma=10.0, parameter_set="thesis6")._diagonal
    full = np.eye(6) + 0.1
    assert not AdaptiveController(kin.model, kin, Gamma=full, parameter_set="thesis6")._diagonal


def test_feasibility_flags_thesis_cases_and_passes_a_feasible_reference(model):
    def status(name):
        plant, _, r, kw = load_scenario(name).build()
        return check_reference(plant, r, kw["q0"], kw["t_final"])

    c1 = status("case1")
    assert c1["status"] == "infeasible"
    assert any("boundary" in w for w in c1["warnings"])          # z_d = l1 + l2 (ERRATA S1)
    c2 = status("case2")
    assert c2["status"] == "infeasible" and c2["max_distance"] == pytest.approx(3.0, abs=0.01)   # S3
    ok = Reference(x_dot="0.1", y_dot="0", ee_x="0.1*t + 0.5", ee_y="1", ee_z="1.2")
    res = check_reference(model, ok, np.array([0.0, 1.0, 0.0, 0.0, 0.0]), 10.0)
    assert res["status"] == "feasible" and res["warnings"] == []


def test_effects_saturation_disturbance_and_noise():
    eff = Effects(disturbance=Disturbance(("5", "-5", "sin(t)", "0")), noise=SensorNoise(q_std=1e-2, eta_std=0.0, seed=4),
                  saturation=np.array([1.0, 1.0, 10.0, 10.0]))
    sat, applied = eff.actuate(np.pi / 2, np.eye(4), np.array([3.0, -0.5, -20.0, 2.0]))
    np.testing.assert_allclose(sat, [1.0, -0.5, -10.0, 2.0])
    np.testing.assert_allclose(applied, [6.0, -5.5, -9.0, 2.0])
    ts = np.linspace(0, 200, 20001)
    qs = np.array([eff.measure(t, np.zeros(5), np.zeros(4))[0] for t in ts])
    assert np.std(qs[:, 0]) == pytest.approx(1e-2, rel=0.2)
    again = np.array([eff.measure(t, np.zeros(5), np.zeros(4))[0] for t in ts[:50]])
    np.testing.assert_array_equal(again, qs[:50])       # deterministic in t
    with pytest.raises(ValueError, match="actuators.saturation"):
        Effects.from_dict({"actuators": {"saturation": -1}}, 4)
    with pytest.raises(ValueError, match="disturbance.torque"):
        Effects.from_dict({"disturbance": {"torque": ["1"]}}, 4)


def test_improved_scenarios_build():
    for name in ("case1", "case1-z1", "case2", "case3"):
        plant, ctrl, ref, kw = load_scenario(name).build("improved")
        assert isinstance(ctrl.kinematic, TaskPriorityKinematic)
        np.testing.assert_array_equal(ctrl.initial_state(), 0.0)      # p_hat(0) = 0


@pytest.mark.parametrize("rows", [dict(w_speed=0.0, w_heading=0.0, w_yaw=0.0),
                                  dict(ee_rows=("x", "y"), w_heading=1.0, w_yaw=0.0)])
def test_joint_limit_objective_moves_only_in_the_null_space_and_improves_it(model, ref, rows):
    """The tertiary objective (also with no secondary rows at all) changes eta_c only in
    the null space of the end-effector task and moves the arm towards mid-range."""
    lim = [[-1.0, 1.0], [-2.0, 2.0]]
    base = TaskPriorityKinematic(model, ref, **rows)
    obj = TaskPriorityKinematic(model, ref, objective="joint_limits", k_objective=1.0, joint_limits=lim, **rows)
    rng = np.random.default_rng(5)
    for _ in range(5):
        q = np.r_[rng.uniform(-1, 1, 2), rng.uniform(-np.pi, np.pi), rng.uniform(-0.9, 0.9), rng.uniform(0.3, 1.2)]
        t = rng.uniform(0, 10)
        d = obj.velocity(q, t) - base.velocity(q, t)
        assert np.linalg.norm(d) > 1e-6
        J1 = model.task_jacobian(q)[obj.idx]
        np.testing.assert_allclose(J1 @ d, 0, atol=1e-9)
        qd = model.constraint_basis(q) @ d
        # d/dt of the cost sum ((q - mid) / span)^2 along the extra motion is negative
        assert (2 * q[3] / 4 * qd[3] + 2 * q[4] / 16 * qd[4]) < 0


def _improved_metrics(name: str):
    from mobman.runner import run_scenario

    result, metrics = run_scenario(load_scenario(name), None, controller="improved", figures=False)
    assert result.success, result.message
    return result, metrics


def test_case1_z1_improved_meets_the_issue_targets():
    """Full dynamics, adaptive torque level, p_hat(0) = 0: the end effector converges
    (<= 1e-2 m after 2 s, <= 1e-3 m after 5 s) and the base velocity too (<= 1e-2 m/s)."""
    result, m = _improved_metrics("case1-z1")
    np.testing.assert_array_equal(result.p_hat[0], 0.0)
    assert m["ee_error"]["max_after"]["2"] <= 1e-2
    assert m["ee_error"]["max_after"]["5"] <= 1e-3
    assert m["base_velocity_error"]["max_after"]["5"] <= 1e-2


def test_case2_improved_tracks_the_end_effector_and_reports_the_infeasible_reference():
    result, m = _improved_metrics("case2")
    assert m["ee_error"]["max_after"]["40"] <= 1e-3
    assert m["reference_check"]["status"] == "infeasible"
    # the base cannot follow its velocity reference and keep the arm out of singularity:
    # the error stays of the order of the reference speed 0.2 pi m/s
    assert 0.3 < m["base_velocity_error"]["final"] < 0.7


@pytest.mark.slow   # a loop of its own (composite adaptation's glue), about 10 s cold
def test_case1_z1_improved_with_composite_adaptation_meets_the_issue_targets():
    """Composite adaptation (issue 14) keeps the improved controller's case1-z1 targets, with a
    0.4 s soft start and kappa = 0.01 (the [improved] gains otherwise; p_hat(0) = 0)."""
    from mobman.runner import run_scenario

    scn = load_scenario("case1-z1", {"improved.adaptation": "composite", "improved.ramp": 0.4,
                                     "improved.composite_gain": 0.01})
    result, m = run_scenario(scn, None, controller="improved", figures=False)
    assert result.success, result.message
    np.testing.assert_array_equal(result.p_hat[0, :6], 0.0)
    assert m["ee_error"]["max_after"]["2"] <= 1e-2
    assert m["ee_error"]["max_after"]["5"] <= 1e-3
    assert m["base_velocity_error"]["max_after"]["5"] <= 1e-2
