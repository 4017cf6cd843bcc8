"""Composite adaptation (AdaptiveController(adaptation="composite"), control/adaptive.composite_rate).

Against truth: on a short run of a thesis_5dof whose inertial values the controller never
sees (estimates from zero, a zeta reference that starts at rest), the law's filter states
satisfy W p_true = tau_f (the filtered momentum identity, exact from rest), the Lyapunov
function V = 1/2 e^T Mbar e + 1/2 e_p^T Q e_p never increases, Q grows from Gamma as a
symmetric positive definite matrix; and (slow) on an exciting trajectory the estimates reach
the true minimal parameters within 5 % in 60 s while the plain law (Eq. 3.34) does not.
"""

from __future__ import annotations

import numpy as np
import pytest

from mobman import robots
from mobman.control import AdaptiveController
from mobman.control.adaptive import composite_sizes
from mobman.control.computed_torque import ZetaKinematic
from mobman.model import Model
from mobman.reference import Reference
from mobman.sim.simulate import simulate

TRUTH = {"m_b": 24.1, "m1": 2.9, "m2": 3.3, "I_b": 1.7, "I1": 0.45, "I2": 1.1, "lc2": 0.7}
ZETA = ("0.3*(1 - cos(0.9*t)) + 0.1*(1 - cos(2.3*t))", "pi/2 + 0.4*(1 - cos(0.7*t)) - 0.2*(1 - cos(1.9*t))",
        "0.6*(1 - cos(1.1*t)) - 0.3*(1 - cos(2.9*t))", "0.3 + 0.5*(1 - cos(1.3*t)) + 0.2*(1 - cos(3.1*t))")
Q0 = np.array([0.0, 0.0, np.pi / 2, 0.0, 0.3])


@pytest.fixture(scope="module")
def plant() -> Model:
    return Model(robots.thesis_5dof(**TRUTH))


@pytest.fixture(scope="module")
def ctrl_model() -> Model:
    return Model(robots.thesis_5dof())


def _controller(ctrl_model, adaptation="composite", Gamma=0.1, kappa=100.0):
    return AdaptiveController(ctrl_model, ZetaKinematic(ctrl_model, Kzeta=5.0), K1=50.0, Gamma=Gamma,
                              parameter_set="minimal", adaptation=adaptation, composite_gain=kappa)


@pytest.fixture(scope="module")
def run(plant, ctrl_model):
    ctrl = _controller(ctrl_model)
    res = simulate(plant, ctrl, Reference(zeta=list(ZETA)), q0=Q0, t_final=3.0, dt=0.02, rtol=1e-9, atol=1e-11)
    assert res.success, res.message
    return ctrl, res


def _blocks(ctrl, z):
    n_p, n_tf, n_wz, _n_q = composite_sizes(ctrl.model.n_eta, ctrl.p_hat0.size)
    ne = ctrl.model.n_eta
    p_hat, tau_f = z[:n_p], z[n_p:n_p + n_tf]
    wz = z[n_p + n_tf:n_p + n_tf + n_wz].reshape(ne, n_p)
    q = z[n_p + n_tf + n_wz:].reshape(n_p, n_p)
    return p_hat, tau_f, wz, q


def test_state_layout(run, ctrl_model):
    ctrl, res = run
    n_p = ctrl_model.parameter_set("minimal").size
    assert ctrl.n_state == sum(composite_sizes(ctrl_model.n_eta, n_p)) == res.p_hat.shape[1]
    z0 = ctrl.initial_state()
    p_hat, tau_f, wz, q = _blocks(ctrl, z0)
    assert not p_hat.any() and not tau_f.any() and not wz.any()
    np.testing.assert_array_equal(q, ctrl.Gamma)


def test_filtered_momentum_identity_holds_with_the_true_parameters(run, plant):
    """W p = tau_f along the run, p the plant's minimal parameters (never seen by the controller)."""
    ctrl, res = run
    p = plant.parameter_vector("minimal")
    lam = ctrl.filter_bandwidth
    worst, scale = 0.0, 0.0
    for k in range(0, res.t.size, 5):
        _, tau_f, wz, _ = _blocks(ctrl, res.p_hat[k])
        ym, _ = ctrl.model.momentum_regressor(res.q[k], res.eta[k], "minimal")
        worst = max(worst, float(np.abs((lam * ym + wz) @ p - tau_f).max()))
        scale = max(scale, float(np.abs(tau_f).max()))
    assert scale > 1.0
    assert worst <= 1e-5 * scale, (worst, scale)


def test_lyapunov_function_never_increases(run, plant):
    ctrl, res = run
    p = plant.parameter_vector("minimal")
    V = []
    for k in range(res.t.size):
        p_hat, _, _, q = _blocks(ctrl, res.p_hat[k])
        mbar = plant.reduced_dynamics(res.q[k], res.eta[k])[0]
        e = res.eta[k] - res.eta_c[k]
        ep = p_hat - p
        V.append(0.5 * e @ mbar @ e + 0.5 * ep @ q @ ep)
    V = np.array(V)
    assert np.all(np.diff(V) <= 1e-6 * V[0]), np.diff(V).max()
    assert V[-1] < 0.2 * V[0]


def test_gain_grows_from_gamma_and_stays_positive_definite(run):
    ctrl, res = run
    prev = ctrl.Gamma
    for k in range(0, res.t.size, 10):
        q = _blocks(ctrl, res.p_hat[k])[3]
        np.testing.assert_allclose(q, q.T, atol=1e-9 * np.abs(q).max())
        assert np.linalg.eigvalsh(q - prev).min() >= -1e-9 * np.abs(q).max()
        prev = q


def test_options_are_checked(ctrl_model):
    with pytest.raises(ValueError, match="controller.adaptation: expected one of gradient, composite"):
        _controller(ctrl_model, adaptation="magic")
    with pytest.raises(ValueError, match="controller.composite_gain: expected a positive number"):
        _controller(ctrl_model, kappa=0.0)
    kin = ZetaKinematic(ctrl_model)
    with pytest.raises(ValueError, match="does not combine with sigma"):
        AdaptiveController(ctrl_model, kin, parameter_set="minimal", adaptation="composite", sigma=0.1)


@pytest.mark.slow   # two 60 s runs on the Python path (about 3 minutes)
def test_converges_to_the_truth_on_an_exciting_trajectory_where_the_plain_law_does_not(plant, ctrl_model):
    from mobman.identify.excite import ExciteOptions, exciting_trajectory

    traj = exciting_trajectory(ctrl_model, ExciteOptions(samples=60, max_iter=60))
    q0, eta0 = traj.initial_state(ctrl_model)
    ref = Reference(zeta=traj.expressions())
    p = plant.parameter_vector("minimal")
    err = {}
    for law in ("composite", "gradient"):
        res = simulate(plant, _controller(ctrl_model, adaptation=law), ref, q0=q0, eta0=eta0, t_final=60.0,
                       dt=0.05, rtol=1e-7, atol=1e-9)
        assert res.success, res.message
        err[law] = np.linalg.norm(res.p_hat[-1, :p.size] - p) / np.linalg.norm(p)
    assert err["composite"] <= 0.05, err
    assert err["gradient"] > 4 * err["composite"], err


@pytest.mark.slow   # compiles a loop of its own (about 10 s cold)
def test_compiled_loop_runs_the_same_law():
    """The improved controller with composite adaptation on case1-z1: the compiled glue hands the same
    inputs to composite_rate as the Python class (RK4: the same steps on both paths)."""
    from mobman.scenarios import load_scenario

    sc = load_scenario("case1-z1", {"improved.adaptation": "composite", "improved.K1": 50.0, "sim.t_final": 0.5,
                                    "improved.sim.method": "RK4", "improved.sim.substeps": 10})
    plant, ctrl, ref, kw = sc.build("improved")
    kw = {k: v for k, v in kw.items() if k != "backend"}
    fast = simulate(plant, ctrl, ref, backend="fast", **kw)
    slow = simulate(plant, ctrl, ref, backend="reference", **kw)
    assert fast.success and slow.success and fast.metadata["backend"] == "fast"
    scale = np.abs(slow.p_hat).max()
    np.testing.assert_allclose(fast.p_hat, slow.p_hat, rtol=0, atol=1e-8 * scale)
    np.testing.assert_allclose(fast.q, slow.q, rtol=0, atol=1e-10)


@pytest.mark.slow   # compiles a loop of its own (about 10 s cold)
def test_compiled_loop_runs_the_zeta_kinematic_level(plant, ctrl_model):
    """zeta_adaptive (ZetaKinematic + composite): the compiled glue hands computed_torque_reference's
    v, a to the adaptive laws as the Python class does (RK4: the same steps on both paths)."""
    ctrl = _controller(ctrl_model)
    ref = Reference(zeta=list(ZETA))
    kw = {"q0": Q0, "t_final": 1.0, "dt": 0.01, "method": "RK4", "substeps": 4}
    fast = simulate(plant, ctrl, ref, backend="fast", **kw)
    slow = simulate(plant, ctrl, ref, backend="reference", **kw)
    assert fast.success and slow.success and fast.metadata["backend"] == "fast"
    np.testing.assert_allclose(fast.p_hat, slow.p_hat, rtol=0, atol=1e-10 * np.abs(slow.p_hat).max())
    np.testing.assert_allclose(fast.q, slow.q, rtol=0, atol=1e-12)
