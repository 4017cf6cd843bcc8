"""Issue 15 item 4: the improved controller knows the actuator limits (anti-windup, soft start)."""

from __future__ import annotations

import numpy as np
import pytest

import mobman
from mobman.control import AdaptiveController, defaults
from mobman.control.adaptive import saturation_share
from mobman.control.priority import TaskPriorityKinematic
from mobman.reference import Reference
from mobman.scenarios import load_scenario

CASE1_Z1 = dict(x_dot="0.1 + 0.05*sin(t)", y_dot="0.1 + 0.05*cos(t)", ee_x="0.1*t - 0.05*cos(t) + 1.05",
                ee_y="0.1*t + 0.05*sin(t) + 1", ee_z="1")


@pytest.fixture(scope="module")
def model():
    return mobman.Model(mobman.robots.thesis_5dof())


def _share(HB, tau_bar, tau_max, band):
    n = tau_bar.size
    return saturation_share(np.ascontiguousarray(HB, dtype=float), np.ascontiguousarray(tau_bar, dtype=float),
                            np.ascontiguousarray(tau_max, dtype=float), band, np.zeros(n * n + 2 * n))


def test_saturation_share_is_one_below_the_band_zero_at_the_limit_and_c1(model):
    q = np.array([0.3, -0.2, 0.7, 0.4, 1.1])
    HB = model.reduced_input_map(q)
    tau_max = np.array([10.0, 10.0, 40.0, 20.0])
    direction = np.array([0.2, -1.0, 0.5, 0.3])        # the right wheel's torque is the largest share
    band = 0.2

    def at(rho):                                        # the share where max_i |tau_i| / tau_max_i = rho
        tau = rho * direction / np.max(np.abs(direction) / tau_max)
        return _share(HB, HB @ tau, tau_max, band)

    assert at(0.0) == 1.0 and at(0.5) == 1.0 and at(1 - band) == 1.0   # the law itself, exactly
    assert at(1.0) == 0.0 and at(3.0) == 0.0
    rhos = np.linspace(0.79, 1.01, 2201)
    f = np.array([at(r) for r in rhos])
    assert np.all(np.diff(f) <= 1e-15)                  # monotone
    s = np.clip((1 - rhos) / band, 0, 1)
    np.testing.assert_allclose(f, s * s * (3 - 2 * s), atol=1e-12)   # the smoothstep of the solved torques
    slope = np.diff(f) / np.diff(rhos)
    assert np.max(np.abs(np.diff(slope))) < 0.05 * np.max(np.abs(slope))   # no jump in the slope: C1
    # infinite limits: never any scaling; a singular H^T B: left to the actuators (share 1)
    assert _share(HB, HB @ (1e9 * direction), np.full(4, np.inf), band) == 1.0
    assert _share(np.zeros((4, 4)), np.ones(4), tau_max, band) == 1.0


def test_the_controller_scales_only_the_estimates_rate_by_the_share(model):
    ref = Reference(**CASE1_Z1)
    kin = TaskPriorityKinematic(model, ref)
    q = np.array([0.2, 1.1, 0.4, -0.3, 0.2])
    eta = np.array([0.3, -0.2, 0.1, 0.05])
    z = np.full(6, 0.5)
    r = ref(1.0)
    common = dict(K1=80, Gamma=10, parameter_set="thesis6")
    plain = AdaptiveController(model, kin, **common)(1.0, q, eta, z, r)
    tau = np.linalg.solve(model.reduced_input_map(q), plain.tau_bar)
    for limit, expect in ((10 * np.max(np.abs(tau)), 1.0), (0.5 * np.max(np.abs(tau)), 0.0),
                          (np.max(np.abs(tau)) / (1 - defaults.WINDUP_BAND / 2), None)):   # inside the band
        out = AdaptiveController(model, kin, torque_limits=limit, **common)(1.0, q, eta, z, r)
        np.testing.assert_array_equal(out.tau_bar, plain.tau_bar)          # the torque law is unchanged
        f = _share(model.reduced_input_map(q), plain.tau_bar, np.full(4, limit), defaults.WINDUP_BAND)
        if expect is not None:
            assert f == expect
        else:
            assert 0.0 < f < 1.0
        np.testing.assert_array_equal(out.z_dot, f * plain.z_dot)
    # composite adaptation: only p_hat's rate, not its filters' states
    comp = dict(common, adaptation="composite")
    zc = AdaptiveController(model, kin, **comp).initial_state()
    full = AdaptiveController(model, kin, **comp)(1.0, q, eta, zc, r)
    lim = 0.5 * np.max(np.abs(np.linalg.solve(model.reduced_input_map(q), full.tau_bar)))
    cut = AdaptiveController(model, kin, torque_limits=lim, **comp)(1.0, q, eta, zc, r)
    np.testing.assert_array_equal(cut.z_dot[:6], 0.0)
    np.testing.assert_array_equal(cut.z_dot[6:], full.z_dot[6:])


def test_bad_limits_and_bands_are_refused_naming_the_field(model):
    kin = TaskPriorityKinematic(model, Reference(**CASE1_Z1))
    for bad in (0.0, -1.0, [1.0, 2.0], float("nan")):
        with pytest.raises(ValueError, match=r"controller\.torque_limits: expected a positive number or 4"):
            AdaptiveController(model, kin, parameter_set="thesis6", torque_limits=bad)
    for bad in (0.0, 1.5, "wide"):
        with pytest.raises(ValueError, match=r"controller\.windup_band: expected a number in \(0, 1\]"):
            AdaptiveController(model, kin, parameter_set="thesis6", torque_limits=5.0, windup_band=bad)
    with pytest.raises(ValueError, match=r"improved\.windup_band"):
        load_scenario("case1-z1", {"improved.windup_band": 2.0})


def test_a_scenario_hands_its_limits_to_the_improved_controller_and_the_rule_shortens_the_start():
    _, free, _, _ = load_scenario("case1-z1").build("improved")
    assert free.torque_limits is None and free.kinematic.ramp == defaults.SOFT_START
    _, ctrl, _, _ = load_scenario("case1-z1", {"actuators.saturation": 100.0}).build("improved")
    np.testing.assert_array_equal(ctrl.torque_limits, 100.0)
    assert ctrl.kinematic.ramp == defaults.SOFT_START_LIMITED
    assert ctrl.describe()["torque_limits"] == [100.0] * 4
    _, off, _, _ = load_scenario("case1-z1", {"actuators.saturation": 100.0,
                                              "improved.anti_windup": False}).build("improved")
    assert off.torque_limits is None and off.kinematic.ramp == defaults.SOFT_START
    # the seed controller is the thesis's law: it is never told
    _, seed, _, _ = load_scenario("case1-z1", {"actuators.saturation": 100.0}).build()
    assert seed.torque_limits is None


def test_saturated_case1_z1_meets_the_targets_and_the_estimates_stop_at_the_limits():
    """At 100 N m (the unlimited run peaks at 601 N m) the improved controller still meets
    case1-z1's targets: <= 1e-2 m after 2 s, <= 1e-3 m after 5 s, base velocity <= 1e-2 m/s
    (without the anti-windup: 2.5e-2 m after 2 s). While an actuator is at its limit the
    estimates do not move."""
    from mobman.runner import run_scenario

    scn = load_scenario("case1-z1", {"actuators.saturation": 100.0})
    result, m = run_scenario(scn, None, controller="improved", figures=False)
    assert result.success, result.message
    assert result.metadata["backend"] == "fast"
    assert m["ee_error"]["max_after"]["2"] <= 1e-2
    assert m["ee_error"]["max_after"]["5"] <= 1e-3
    assert m["base_velocity_error"]["max_after"]["5"] <= 1e-2
    at = np.any(np.abs(result.tau) >= 100.0 * (1 - 1e-12), axis=1)
    assert 5 <= at.sum() < at.size // 2                   # it does saturate, for a while
    # the compiled run's estimates: flat across every recorded interval spent at the limit
    both = at[1:] & at[:-1]
    dp = np.abs(np.diff(result.p_hat, axis=0))[both]
    scale = np.max(np.abs(np.diff(result.p_hat, axis=0)))
    assert np.max(dp) <= 1e-3 * scale


def test_the_compiled_loop_runs_the_same_anti_windup_per_call():
    """The compiled glue calls saturation_share with the controller model's H^T B and the law's
    torque: its right-hand side equals the Python path's at states below, inside and beyond the
    band (each kind is among the states checked)."""
    from mobman import fast
    from mobman.sim import simulate
    from mobman.sim.simulate import closed_loop_rhs

    # a wide band, so that the recorded states fall below, inside and beyond it
    plant, ctrl, ref, kw = load_scenario("case1-z1", {"actuators.saturation": 100.0,
                                                      "improved.windup_band": 0.2}).build("improved")
    eff = kw["effects"]
    loop = fast.get_loop(plant, ctrl, ref, effects=eff)
    assert loop is not None and loop.plan.kind == "adaptive"
    rhs = closed_loop_rhs(plant, ctrl, ref, effects=eff)
    res = simulate(plant, ctrl, ref, **kw)              # the states of the saturated run
    assert res.success, res.message
    kinds, worst = set(), 0.0
    for k in range(res.t.size):
        t, x = float(res.t[k]), np.concatenate([res.q[k], res.eta[k], res.p_hat[k]])
        out = ctrl(t, x[:5], x[5:9], x[9:], ref(t))
        tau = np.linalg.solve(ctrl.model.reduced_input_map(x[:5]), out.tau_bar)
        rho = np.max(np.abs(tau)) / 100.0
        kind = "below" if rho <= 0.8 else "band" if rho < 1 else "beyond"
        if kind != "band" and k % 25:
            continue
        kinds.add(kind)
        a, b = loop.rhs(t, x), rhs(t, x)
        worst = max(worst, float(np.max(np.abs(a - b)) / np.max(np.abs(b))))
    assert kinds == {"below", "band", "beyond"}
    assert worst <= 1e-9          # eta_c_dot is a central difference: rounding amplified about 1e5 times
