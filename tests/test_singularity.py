"""Issue 15: singularity-avoiding redundancy resolution and the improved controller's default gains."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import mobman
from mobman.control import defaults
from mobman.control.damping import smallest_singular_value_gradient
from mobman.control.priority import TaskPriorityKinematic
from mobman.reference import Reference
from mobman.scenarios import load_scenario

# the base drives along x with the arm to its right; the arm's direction relative to the
# heading swings through -pi/2, where the end-effector Jacobian of this robot loses rank
CROSSING = {"x_dot": "0.1", "y_dot": "0", "ee_x": "0.1*t + 0.8*cos(-pi/2 - 0.4 + 0.8*sin(0.2*t))",
                "ee_y": "0.8*sin(-pi/2 - 0.4 + 0.8*sin(0.2*t))", "ee_z": "1.6"}
Q0 = np.array([0.0, 0.0, 0.0, -math.pi / 2 - 0.4, math.asin(0.6)])


@pytest.fixture(scope="module")
def model():
    return mobman.Model(mobman.robots.thesis_5dof())


def _smin(model, q):
    return np.linalg.svd(model.task_jacobian(q), compute_uv=False).min()


def _stack(model, q):
    return np.vstack([model.task_jacobian_dot(q, e) for e in np.eye(model.n_eta)])


def test_smallest_singular_value_gradient_is_its_derivative(model):
    """Against central differences of sigma_min along q_dot = H e_j (numpy's SVD)."""
    rng = np.random.default_rng(15)
    for _ in range(6):
        q = np.r_[rng.uniform(-1, 1, 2), rng.uniform(-np.pi, np.pi), np.pi / 2 + rng.uniform(-0.5, 0.5),
                  rng.uniform(0.2, 1.0)]
        U, s, Vt = np.linalg.svd(model.task_jacobian(q), full_matrices=False)
        g = np.zeros(model.n_eta)
        smin = smallest_singular_value_gradient(_stack(model, q), U, s, np.ascontiguousarray(Vt.T), g)
        assert smin == s.min()
        H = model.constraint_basis(q)
        h = 1e-6
        fd = [(_smin(model, q + h * H[:, j]) - _smin(model, q - h * H[:, j])) / (2 * h) for j in range(model.n_eta)]
        np.testing.assert_allclose(g, fd, atol=1e-7 * max(1.0, np.abs(fd).max()))


def test_far_from_the_singularity_the_law_is_the_strict_priority(model):
    ref = Reference(**CROSSING)
    on = TaskPriorityKinematic(model, ref, k_sing=10.0, margin=0.1)
    off = TaskPriorityKinematic(model, ref, k_sing=0.0)
    q = np.array([0.0, 0.0, 0.0, -0.3, 0.6])
    assert np.linalg.svd(model.task_jacobian(q), compute_uv=False).min() > 0.1
    np.testing.assert_array_equal(on.velocity(q, 1.0), off.velocity(q, 1.0))


def test_near_the_singularity_only_the_null_space_changes_and_the_barrier_holds(model):
    ref = Reference(**CROSSING)
    kw = {"epsilon": 1e-3, "lambda_max": 0.05}          # no damping: the primary task is exact
    on = TaskPriorityKinematic(model, ref, k_sing=5.0, margin=0.1, **kw)
    off = TaskPriorityKinematic(model, ref, k_sing=0.0, **kw)
    q = np.array([0.0, 0.0, 0.0, -math.pi / 2 - 0.15, 0.6])
    s = _smin(model, q)
    assert 1e-3 < s < 0.1
    H = model.constraint_basis(q)
    h = 1e-6

    def rate(eta):          # sigma_min_dot under eta, by a central difference
        return (_smin(model, q + h * H @ eta) - _smin(model, q - h * H @ eta)) / (2 * h)
    pushed = 0
    for t in np.linspace(0.0, 10.0, 11):
        e_on, e_off = on.velocity(q, t), off.velocity(q, t)
        np.testing.assert_allclose(model.task_jacobian(q) @ (e_on - e_off), 0.0, atol=1e-10)
        bound = -5.0 * (s - 0.1)
        if rate(e_off) >= bound:           # the barrier holds by itself: nothing added
            np.testing.assert_array_equal(e_on, e_off)
        else:                              # made up, to the floor's share
            g = np.zeros(model.n_eta)
            U, sv, Vt = np.linalg.svd(model.task_jacobian(q), full_matrices=False)
            smallest_singular_value_gradient(_stack(model, q), U, sv, np.ascontiguousarray(Vt.T), g)
            N = np.eye(model.n_eta) - Vt.T @ Vt
            a2 = float(g @ N @ g)
            pushed += 1
            assert rate(e_off) < rate(e_on) <= bound + 1e-6
            assert rate(e_on) >= bound - (bound - rate(e_off)) * (1 - a2 / (a2 + 1e-2 * g @ g)) - 0.05 * 5.0 * 0.1
    assert pushed > 0


def _kinematic_run(model, kin, ref, t_final=30.0):
    sol = solve_ivp(lambda t, q: model.constraint_basis(q) @ kin.velocity(q, t), (0, t_final), Q0,
                    rtol=1e-8, atol=1e-10, dense_output=True, max_step=0.05)
    ts = np.linspace(5.0, t_final, 501)
    err = max(np.linalg.norm(model.ee_position(sol.sol(t)) - ref(t).ee) for t in ts)
    smin = min(np.linalg.svd(model.task_jacobian(sol.sol(t)), compute_uv=False).min() for t in ts)
    return err, smin


def test_the_kinematic_level_crosses_no_singularity_where_the_heading_would_drag_it(model):
    """Following the heading alone drives the arm across the heading (error of order 1e-3 m
    from the damping); with the barrier the task stays conditioned and exact."""
    ref = Reference(**CROSSING)
    err0, smin0 = _kinematic_run(model, TaskPriorityKinematic(model, ref, k_sing=0.0), ref)
    err1, smin1 = _kinematic_run(model, TaskPriorityKinematic(model, ref), ref)
    assert smin0 < defaults.EPSILON / 2 and err0 > 1e-3
    assert smin1 >= defaults.EPSILON and err1 < 1e-6


def test_improved_gains_follow_the_rule(model, monkeypatch):
    ref = Reference(**CROSSING)
    kin = TaskPriorityKinematic(model, ref)
    seen = {}
    floors_of = defaults.gamma_floors

    def capture(info, p, share):                 # the information the rule computed, and its floors
        seen["info"], seen["f"] = np.array(info), floors_of(info, p, share)
        return seen["f"]

    monkeypatch.setattr(defaults, "gamma_floors", capture)
    g = defaults.improved_gains(model, kin, Q0, 30.0, parameter_set="thesis6")
    Mb = model.reduced_dynamics(Q0, np.zeros(model.n_eta))[0]
    np.testing.assert_allclose(g["K1"], defaults.VELOCITY_BANDWIDTH * Mb, rtol=1e-12)
    # Gamma = (the information along the reference + a diagonal floor) / omega_a: SPD, the
    # information positive semi-definite, each floor at most GAMMA_FLOOR of its largest eigenvalue
    info, floors = seen["info"], seen["f"]
    lam_info = np.linalg.eigvalsh(info)
    assert lam_info.min() >= -1e-12 * lam_info.max() and lam_info.max() > 0
    assert np.linalg.eigvalsh(g["Gamma"]).min() > 0
    np.testing.assert_allclose(g["Gamma"] * defaults.ADAPTATION_BANDWIDTH, info + np.diag(floors), rtol=1e-12)
    assert np.all(floors > 0) and np.all(floors <= defaults.GAMMA_FLOOR * lam_info.max() * (1 + 1e-12))
    assert g["ramp"] == defaults.SOFT_START                          # no limits
    # limits the controller knows bound the torque: the shorter soft start, whatever their size
    for limit in (1e-3, 200.0, [50.0, 50.0, 100.0, 100.0]):
        lim = defaults.improved_gains(model, kin, Q0, 30.0, parameter_set="thesis6", saturation=limit)
        assert lim["ramp"] == defaults.SOFT_START_LIMITED < defaults.SOFT_START
        np.testing.assert_array_equal(lim["K1"], g["K1"])
        np.testing.assert_array_equal(lim["Gamma"], g["Gamma"])
    with pytest.raises(ValueError, match="q0: expected 5 numbers, got 4"):
        defaults.improved_gains(model, kin, Q0[:4], 30.0)


def _information(rng, scales, rank):
    """A positive semi-definite information of the given rank for parameters of these sizes
    (the regressor's column j scales as 1 / scales[j], so that Y p is of order one)."""
    Y = rng.standard_normal((rank, len(scales))) / np.asarray(scales)
    return Y.T @ Y / rank


def test_gamma_floors_are_one_share_of_the_information_in_relative_parameters():
    """Each floor times p_i^2 is the same share of lam_max(P info P); none above the absolute
    floor; a parameter with a nominal 0 gets the absolute floor."""
    rng = np.random.default_rng(15)
    p = np.array([25.0, -1.2, 0.3, 4e-2, -6e-4, 1e-4])            # a mass beside wrist inertias (TIAGo)
    info = _information(rng, p, 4)                                  # rank 4 of 6: two directions unexcited
    f = defaults.gamma_floors(info, p, 1e-3)
    P = np.abs(p)
    lam_rel = np.linalg.eigvalsh(P[:, None] * info * P[None, :]).max()
    ceiling = 1e-3 * np.linalg.eigvalsh(info).max()
    np.testing.assert_allclose(f, np.minimum(1e-3 * lam_rel / p**2, ceiling), rtol=1e-12)
    assert f[0] < ceiling / 100                                      # the mass: far under the absolute floor
    # the same robot in other units (the last two parameters in kg cm^2): the floors of the
    # relative errors do not change, the absolute rule's would
    # (the absolute ceiling is not unit-free: compare where neither is at it)
    s = np.array([1.0, 1.0, 1.0, 1.0, 1e4, 1e4])
    info_u = info / np.outer(s, s)
    f_units = defaults.gamma_floors(info_u, p * s, 1e-3)
    free = (f < ceiling * (1 - 1e-9)) & (f_units < 1e-3 * np.linalg.eigvalsh(info_u).max() * (1 - 1e-9))
    assert free.sum() >= 3
    np.testing.assert_allclose((f_units * (p * s) ** 2)[free], (f * p**2)[free], rtol=1e-9)
    # a nominal 0: its relative error is undefined, it gets the absolute floor
    p0 = p.copy()
    p0[2] = 0.0
    f0 = defaults.gamma_floors(info, p0, 1e-3)
    assert f0[2] == ceiling
    # nothing excited: the 1e-9 that keeps Gamma positive definite
    np.testing.assert_array_equal(defaults.gamma_floors(np.zeros((6, 6)), p, 1e-3), 1e-9)
    with pytest.raises(ValueError, match=r"info: expected a \(6, 6\) matrix, got shape \(5, 5\)"):
        defaults.gamma_floors(info[:5, :5], p, 1e-3)
    with pytest.raises(ValueError, match="share: expected a positive number, got 0"):
        defaults.gamma_floors(info, p, 0.0)


def test_a_scenario_without_an_improved_table_gets_the_derived_gains_and_a_table_overrides():
    base = load_scenario("case1-z1", {"improved": None})
    plant, ctrl, _ref, kw = base.build("improved")
    assert isinstance(ctrl.kinematic, TaskPriorityKinematic)
    Mb = ctrl.model.reduced_dynamics(kw["q0"], np.zeros(plant.n_eta))[0]
    np.testing.assert_allclose(ctrl.K1, defaults.VELOCITY_BANDWIDTH * Mb, rtol=1e-12)
    np.testing.assert_array_equal(ctrl.initial_state(), 0.0)
    _, tuned, _, _ = load_scenario("case1-z1").build("improved")
    np.testing.assert_array_equal(tuned.K1, 500.0 * np.eye(plant.n_eta))
    assert tuned.kinematic.ramp == 0.5


def test_heading_error_shape_is_the_error_up_to_2_rad_and_c1_through_pi():
    from mobman.control.priority import HEADING_LINEAR, heading_error_shape

    x = np.linspace(-np.pi, np.pi, 40001)
    y = np.array([heading_error_shape(v) for v in x])
    small = np.abs(x) <= HEADING_LINEAR
    np.testing.assert_array_equal(y[small], x[small])
    np.testing.assert_allclose(y, -y[::-1], atol=1e-12)                 # odd
    assert abs(heading_error_shape(np.pi)) < 1e-12                      # periodic: f(pi) = f(-pi) = 0
    slope = np.diff(y) / np.diff(x)
    assert np.abs(np.diff(slope)).max() < 1e-2                          # no jump in the slope
    inner = ~small & (np.abs(x) < np.pi - 1e-9)
    assert np.all(np.sign(y[inner]) == np.sign(x[inner]))               # still turns the right way


# ------------------------------------------------------------ the yaw row on other robots
def _prismatic_first():
    """thesis_5dof with a vertical prismatic lift before its arm (TIAGo's layout)."""
    from mobman.robots.spec import Link

    r = mobman.robots.thesis_5dof()
    lift = Link(name="lift", mass=3.0, com=(0.0, 0.0, 0.05), inertia=((0.01, 0, 0), (0, 0.01, 0), (0, 0, 0.01)),
                axis=(0.0, 0.0, 1.0), joint="prismatic")
    return r.replace(links=(lift, *r.links))


def test_the_yaw_row_turns_the_first_vertical_revolute_joint_and_only_that():
    """theta_b_dot + theta_1_dot = 0 is the arm's world yaw only where theta_1 turns about the
    vertical about the base's own turning axis: the thesis robot's first joint; after a
    prismatic lift, the joint after it; with a first revolute joint that is not vertical or
    stands off that axis, no joint, and the row is not used."""
    from mobman.control.priority import TaskPriorityKinematic, yaw_joint
    from conftest import three_link_robot

    ref = Reference(x_dot="0.1", y_dot="0.0", ee_x="1 + 0.1*t", ee_y="0", ee_z="1")
    thesis = mobman.Model(mobman.robots.thesis_5dof())
    assert yaw_joint(thesis.robot) == (0, 1.0)
    lifted = mobman.Model(_prismatic_first())
    assert yaw_joint(lifted.robot) == (1, 1.0)
    for model, col in ((thesis, 2), (lifted, 3)):
        kin = TaskPriorityKinematic(model, ref)
        row = kin.secondary_jacobian[2]
        want = np.zeros(model.n_eta)
        want[:2], want[col] = model.to_vw[1], 1.0
        np.testing.assert_array_equal(row, defaults.W_YAW * want)   # never the lift's rate
        # the row holds the arm's world yaw: the rate of theta_b + theta_1 along q_dot = H eta
        eta = np.arange(1.0, model.n_eta + 1)
        qd = model.constraint_basis(np.zeros(model.nq)) @ eta
        assert row @ eta == pytest.approx(defaults.W_YAW * (qd[2] + qd[col + 1]), rel=1e-12)
    tilted = three_link_robot()                  # mount and shoulder origins rotated: not vertical
    assert yaw_joint(tilted) is None
    # vertical but off the base's turning axis (TIAGo's arm_1 stands 9.4 cm ahead of the axle):
    # no yaw row; on the axis to within COAXIAL_TOL: the row
    import dataclasses

    spec = mobman.robots.thesis_5dof()
    for dx, want in ((0.094, None), (1e-7, (0, 1.0))):
        shifted = dataclasses.replace(spec, mount_xyz=(dx, 0.0, 0.0))
        assert yaw_joint(shifted) == want
    kin = TaskPriorityKinematic(mobman.Model(tilted), ref)
    assert kin.w[2] == 0.0 and not np.any(kin.secondary_jacobian[2]) and kin.describe()["yaw_joint"] is None


def test_the_joint_limit_objective_takes_the_robots_limits_or_names_what_is_missing(tmp_path):
    import dataclasses

    data = load_scenario("case1-z1").data
    data["improved"].update(objective="joint_limits", k_objective=1.0)
    from mobman.scenarios import scenario_from_data

    with pytest.raises(ValueError, match=r"improved\.joint_limits: expected \(lo, hi\) for every arm joint .*"
                                         r"the robot gives none for link1, link2"):
        scenario_from_data(data, "<test>").build("improved")
    data["improved"]["joint_limits"] = [[-3.0, 3.0], [-1.0, 2.0]]
    _, ctrl, _, _ = scenario_from_data(data, "<test>").build("improved")
    np.testing.assert_array_equal(ctrl.kinematic.joint_limits, [[-3.0, 3.0], [-1.0, 2.0]])
    # a robot that has them: its own
    r = mobman.robots.thesis_5dof()
    limited = r.replace(links=(dataclasses.replace(r.links[0], position_limits=(-2.0, 2.0)),
                               dataclasses.replace(r.links[1], position_limits=(-0.5, 1.8))))
    limited.save(tmp_path / "limited.toml")
    del data["improved"]["joint_limits"]
    data["robot"] = {"file": str(tmp_path / "limited.toml")}
    _, ctrl, _, _ = scenario_from_data(data, "<test>").build("improved")
    np.testing.assert_array_equal(ctrl.kinematic.joint_limits, [[-2.0, 2.0], [-0.5, 1.8]])


# ------------------------------------------------------------------ the joint-limit barrier
def _limited(lo: float, hi: float):
    import dataclasses

    r = mobman.robots.thesis_5dof()
    return r.replace(links=(dataclasses.replace(r.links[0], position_limits=(lo, hi)), r.links[1]))


def test_the_joint_limit_barrier_keeps_a_joint_inside_its_range_and_the_task_exact():
    """On CROSSING the base turns under the arm: theta_1 runs from -1.97 to -4.43 rad. With a
    range of [-3.5, -1] the barrier turns the base less instead (the null space), theta_1 stays
    inside and the end-effector task stays exact; k_limit = 0 crosses the limit."""
    model = mobman.Model(_limited(-3.5, -1.0))
    ref = Reference(**CROSSING)

    def run(kin):
        sol = solve_ivp(lambda t, q: model.constraint_basis(q) @ kin.velocity(q, t), (0, 30.0), Q0,
                        rtol=1e-8, atol=1e-10, dense_output=True, max_step=0.05)
        ts = np.linspace(0.0, 30.0, 601)
        qs = np.array([sol.sol(t) for t in ts])
        err = max(np.linalg.norm(model.ee_position(q) - ref(t).ee) for t, q in zip(ts, qs) if t >= 5.0)
        return qs[:, 3].min(), err

    low0, err0 = run(TaskPriorityKinematic(model, ref, k_limit=0.0))
    low1, err1 = run(TaskPriorityKinematic(model, ref))
    assert low0 < -4.0 and err0 < 1e-8                      # the task alone crosses the limit
    assert -3.5 < low1 and err1 < 1e-8                       # inside, the task as exact
    # no range given (the thesis robot): the barrier never acts
    plain = mobman.Model(mobman.robots.thesis_5dof())
    kin = TaskPriorityKinematic(plain, ref)
    assert np.all(np.isinf(kin.position_limits)) and kin.k_limit == defaults.K_LIMIT
    q = Q0 + np.array([0.0, 0.0, 0.3, -2.5, 0.1])
    np.testing.assert_array_equal(kin.velocity(q, 3.0), TaskPriorityKinematic(plain, ref, k_limit=0.0).velocity(q, 3.0))


def test_the_compiled_loop_runs_the_same_joint_limit_barrier_per_call(tmp_path):
    from mobman import fast
    from mobman.scenarios import scenario_from_data
    from mobman.sim.simulate import closed_loop_rhs

    _limited(-0.3, 0.3).save(tmp_path / "limited.toml")
    data = load_scenario("case1-z1").data
    data["robot"] = {"file": str(tmp_path / "limited.toml")}
    plant, ctrl, ref, kw = scenario_from_data(data, "<test>").build("improved")
    assert ctrl.kinematic.position_limits[0].tolist() == [-0.3, 0.3]
    loop = fast.get_loop(plant, ctrl, ref)
    assert loop is not None
    rhs = closed_loop_rhs(plant, ctrl, ref)
    free = TaskPriorityKinematic(ctrl.model, ref, k_limit=0.0, **{k: getattr(ctrl.kinematic, k) for k in (
        "K", "K_theta", "epsilon", "lambda_max", "k_sing", "margin", "ramp")})
    rng = np.random.default_rng(11)
    acted, worst = 0, 0.0
    for _ in range(16):
        t = float(rng.uniform(0.6, 4.0))
        q = kw["q0"] + np.array([0.0, 0.0, 0.0, rng.uniform(-0.5, 0.5), -0.5]) + 0.05 * rng.normal(size=5)
        x = np.concatenate([q, 0.1 * rng.normal(size=4), ctrl.initial_state()])
        acted += not np.allclose(ctrl.kinematic.velocity(q, t), free.velocity(q, t, ramp=ctrl.kinematic.ramp))
        a, b = loop.rhs(t, x), rhs(t, x)
        worst = max(worst, float(np.max(np.abs(a - b)) / np.max(np.abs(b))))
    assert acted >= 4
    assert worst <= 1e-9


def test_the_rules_bandwidths_are_options_of_the_table():
    """K1 scales with velocity_bandwidth; Gamma with K1^-1 and 1 / adaptation_bandwidth."""
    base = load_scenario("case1-z1", {"improved": None}).build("improved")[1]
    fast = load_scenario("case1-z1", {"improved": {"velocity_bandwidth": 3000.0, "adaptation_bandwidth": 20.0}})
    ctrl = fast.build("improved")[1]
    kv, ka = 3000.0 / defaults.VELOCITY_BANDWIDTH, 20.0 / defaults.ADAPTATION_BANDWIDTH
    np.testing.assert_allclose(ctrl.K1, kv * base.K1, rtol=1e-12)
    # info = mean Y^T K1^-1 Y is kv x smaller, and so are its floors; Gamma = (info + floors) / omega_a
    # another ka x
    np.testing.assert_allclose(ctrl.Gamma, base.Gamma / (kv * ka), rtol=1e-9, atol=1e-12 * np.abs(base.Gamma).max())
    with pytest.raises(ValueError, match=r"improved\.velocity_bandwidth: expected a number > 0"):
        load_scenario("case1-z1", {"improved.velocity_bandwidth": 0.0})


def test_the_joint_limit_barrier_caps_a_joint_rate_at_its_limit():
    """theta_1 turns at up to 4.2 rad/s on CROSSING; with a rate limit of 0.1 rad/s in the
    RobotSpec the barrier keeps it there (within its smoothing, 10 % of the limit) and the base
    makes up the rest: the task stays exact."""
    import dataclasses

    r = mobman.robots.thesis_5dof()
    model = mobman.Model(r.replace(links=(dataclasses.replace(r.links[0], velocity_limit=0.1), r.links[1])))
    ref = Reference(**CROSSING)
    kin = TaskPriorityKinematic(model, ref)
    sol = solve_ivp(lambda t, q: model.constraint_basis(q) @ kin.velocity(q, t), (0, 30.0), Q0,
                    rtol=1e-8, atol=1e-10, dense_output=True, max_step=0.05)
    ts = np.linspace(0.0, 30.0, 601)
    rate = max(abs(kin.velocity(sol.sol(t), t)[2]) for t in ts)
    err = max(np.linalg.norm(model.ee_position(sol.sol(t)) - ref(t).ee) for t in ts if t >= 5.0)
    assert 0.09 < rate <= 0.11 and err < 1e-8
    free = TaskPriorityKinematic(model, ref, k_limit=0.0)
    assert max(abs(free.velocity(sol.sol(t), t)[2]) for t in ts) > 0.5      # without it: not capped
