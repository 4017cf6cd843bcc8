"""Closed-loop properties of the controllers and of simulate().

- Adaptive control (thesis Eq. 3.34): V3 = 1/2 eta_e^T Mbar eta_e + 1/2 e_p^T Gamma e_p
  is non-increasing and V3(T) - V3(0) = -int eta_e^T K1 eta_e dt; eta -> eta_c.
- Frozen exact estimates reproduce the known-parameter law (Eq. 3.31).
- The controller sees (t, q, eta, z, reference) only, never the plant's parameters.
- Integrators: RK4 has order 4; RK45 and LSODA agree with DOP853 at tight tolerance.
- Divergence is detected, reported and the samples computed before it are kept.
- Computed torque (chapter 4): with the exact model 1/2 r^T M_L r is non-increasing and
  the error shrinks with the gains; a 30 % parameter mismatch leaves a bounded, larger
  error.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from mobman import Model
from mobman.control import (AdaptiveController, BacksteppingKinematic, ComputedTorqueController,
                            ControlOutput, KnownParameterController)
from mobman.model.params import random_states
from mobman.reference import RefSample, Reference
from mobman.robots import li_ge_ming_2007, thesis_5dof
from mobman.sim import SimResult, simulate

CASE1_REF = dict(x_dot="0.1 + 0.05*sin(t)", y_dot="0.1 + 0.05*cos(t)",
                 ee_x="0.1*t - 0.05*cos(t) + 0.05 + 1", ee_y="0.1*t + 0.05*sin(t) + 1", ee_z="2")
CASE1_Q0 = np.array([0.0, 1.0, 0.0, 0.0, np.pi / 2])
MBC_ZETA = ("1.5*sin(t)", "pi/2 + sin(t)", "pi/4*(1 - cos(t))", "0")

_MODELS: dict = {}


def model(name: str = "thesis_5dof", velocities: str = "wheels") -> Model:
    key = (name, velocities)
    if key not in _MODELS:
        robot = {"thesis_5dof": thesis_5dof, "li_ge_ming_2007": li_ge_ming_2007}[name]()
        _MODELS[key] = Model(robot, velocities=velocities)
    return _MODELS[key]


def case1_controller(ctrl_model: Model, *, K1=80.0, Gamma=10.0, **kw) -> AdaptiveController:
    kin = BacksteppingKinematic(ctrl_model, inverse="dls", damping=1.01, gain=2.6)
    return AdaptiveController(ctrl_model, kin, K1=K1, Gamma=Gamma, parameter_set="thesis6", **kw)


def trapezoid(y: np.ndarray, x: np.ndarray) -> float:
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x)))


def state(res: SimResult) -> np.ndarray:
    return np.hstack([res.q, res.eta, res.p_hat])


# ------------------------------------------------------------------ Lyapunov
@pytest.fixture(scope="module")
def case1_run():
    plant = model()
    ctrl = case1_controller(model())
    # dt = 0.004 rather than 0.01: the trapezoid rule on the output grid must resolve the
    # initial transient of eta_e to 1e-3 (at dt = 0.01 its own error is 2e-3)
    res = simulate(plant, ctrl, Reference(**CASE1_REF), q0=CASE1_Q0, t_final=3.0, dt=0.004,
                   method="DOP853", rtol=1e-10, atol=1e-10)
    return plant, ctrl, res


def test_adaptive_lyapunov_function(case1_run):
    plant, ctrl, res = case1_run
    assert res.status == "success", res.message
    p_true = plant.parameter_vector("thesis6")
    assert p_true.shape == (6,)
    gamma, k1 = ctrl.Gamma, ctrl.K1
    e = res.eta_error
    e_p = res.p_hat - p_true
    v_kin = np.array([0.5 * e[k] @ plant.reduced_dynamics(res.q[k], res.eta[k])[0] @ e[k] for k in range(res.t.size)])
    v3 = v_kin + 0.5 * np.einsum("ki,ij,kj->k", e_p, gamma, e_p)
    # non-increasing
    assert np.all(np.diff(v3) <= 1e-7 * v3[0]), f"V3 increases by up to {np.diff(v3).max():.3e}"
    assert v3[-1] < v3[0]
    # dissipation balance: V3(T) - V3(0) = -int eta_e^T K1 eta_e dt
    dissipation = np.einsum("ki,ij,kj->k", e, k1, e)
    integral = trapezoid(dissipation, res.t)
    assert integral > 0
    drop = v3[-1] - v3[0]
    assert abs(drop + integral) <= 1e-3 * integral, f"V3 drop {drop:.6g} vs -integral {-integral:.6g}"
    # the kinetic part does decrease a lot: eta tends to eta_c
    err = np.linalg.norm(e, axis=1)
    assert err.max() > 1.0
    assert err[-1] < 0.2 * err.max()
    assert v_kin[-1] < 0.05 * v_kin.max()


def test_adaptive_estimates_move_from_zero(case1_run):
    """p_hat starts at zero (completely unknown) and the adaptation actually runs."""
    _, _, res = case1_run
    assert np.all(res.p_hat[0] == 0.0)
    assert np.linalg.norm(res.p_hat[-1]) > 1e-2
    assert res.metadata["parameter_names"] == ["m_t", "m2 L2", "m2 L2^2", "I_b", "I1", "I2"]


# ------------------------------------------------------------ frozen estimates
@pytest.mark.parametrize("velocities", ["wheels", "vw"])
def test_frozen_exact_estimates_equal_known_parameter_law(velocities):
    m = model("thesis_5dof", velocities)
    kin = BacksteppingKinematic(m, inverse="dls", damping=1.01, gain=2.6)
    p_true = m.parameter_vector("thesis6")
    adaptive = AdaptiveController(m, kin, K1=80.0, Gamma=10.0, parameter_set="thesis6", p_hat0=p_true,
                                  adapt=False)
    known = KnownParameterController(m, kin, K1=80.0)
    assert np.array_equal(adaptive.initial_state(), p_true)
    ref = Reference(**CASE1_REF)
    for k, (q, eta, _, _) in enumerate(random_states(m, 20, seed=3)):
        t = 0.37 * k
        a = adaptive(t, q, eta, adaptive.initial_state(), ref(t))
        b = known(t, q, eta, known.initial_state(), ref(t))
        scale = max(1.0, float(np.linalg.norm(b.tau_bar)))
        assert np.linalg.norm(a.tau_bar - b.tau_bar) <= 1e-10 * scale
        assert np.array_equal(a.z_dot, np.zeros(6))
        assert np.array_equal(a.eta_c, b.eta_c) and np.array_equal(a.eta_c_dot, b.eta_c_dot)


def test_adaptation_law_sign():
    """p_hat_dot = -Gamma^-1 Y^T (eta - eta_c) (Gamma SPD, ERRATA C1)."""
    m = model()
    kin = BacksteppingKinematic(m, inverse="dls", damping=1.01, gain=2.6)
    gamma = np.diag([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    ctrl = AdaptiveController(m, kin, K1=80.0, Gamma=gamma, parameter_set="thesis6")
    q, eta, _, _ = next(random_states(m, 1, seed=11))
    z = np.arange(6.0)
    out = ctrl(0.5, q, eta, z, Reference(**CASE1_REF)(0.5))
    y = m.regressor(q, eta, out.eta_c, out.eta_c_dot, "thesis6")
    np.testing.assert_allclose(out.z_dot, -np.linalg.solve(gamma, y.T @ (eta - out.eta_c)), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(out.tau_bar, y @ z - 80.0 * (eta - out.eta_c), rtol=1e-12, atol=1e-12)


# --------------------------------------------------------- controller isolation
class Recorder:
    """Wraps a controller and records every call's arguments and output."""

    def __init__(self, inner):
        self.inner = inner
        self.n_state = inner.n_state
        self.calls: list[tuple] = []

    def initial_state(self):
        return self.inner.initial_state()

    def describe(self):
        return self.inner.describe()

    def __call__(self, t, q, eta, z, ref):
        out = self.inner(t, q, eta, z, ref)
        self.calls.append((t, np.array(q, copy=True), np.array(eta, copy=True), np.array(z, copy=True), ref, out))
        return out


def _contains(arr, vec, atol=1e-12) -> bool:
    a = np.ravel(np.asarray(arr, dtype=float))
    n = vec.size
    return any(np.allclose(a[i:i + n], vec, rtol=0, atol=atol) for i in range(a.size - n + 1))


def test_controller_sees_no_plant_parameters():
    nominal = model()
    heavy = Model(thesis_5dof(m2=5.0, I2=2.0))
    p_nom, p_heavy = nominal.parameter_vector(), heavy.parameter_vector()
    assert not np.allclose(p_nom, p_heavy)
    ctrl_model = Model(thesis_5dof())
    ref = Reference(**CASE1_REF)
    results, recorders = {}, {}
    for name, plant in (("nominal", nominal), ("heavy", heavy)):
        rec = Recorder(case1_controller(ctrl_model))
        results[name] = simulate(plant, rec, ref, q0=CASE1_Q0, t_final=0.5, dt=0.01)
        recorders[name] = rec
        assert results[name].status == "success"
    # the plant's parameters act: the trajectories differ
    assert np.max(np.abs(results["nominal"].q - results["heavy"].q)) > 1e-3
    # the controller's model keeps the nominal parameters
    for rec in recorders.values():
        assert np.array_equal(rec.inner.model.parameter_vector(), p_nom)
        assert np.array_equal(rec.inner.model.parameter_vector("thesis6"), nominal.parameter_vector("thesis6"))
    # what the controller was given: time, the measured state, its own state, the reference
    forbidden = [p_heavy, heavy.parameter_vector("thesis6")]
    for t, q, eta, z, ref_s, out in recorders["heavy"].calls:
        assert isinstance(t, float)
        assert q.shape == (5,) and eta.shape == (4,) and z.shape == (6,)
        assert type(ref_s) is RefSample
        fields = [q, eta, z] + [getattr(ref_s, f) for f in ref_s.__dataclass_fields__]
        for arr in fields:
            for vec in forbidden:
                assert not _contains(arr, vec)
    # same arguments, same output, whichever plant was simulated before
    ctrl = recorders["heavy"].inner
    sample = recorders["nominal"].calls[::25] + recorders["heavy"].calls[::25]
    fresh_ctrl = case1_controller(Model(thesis_5dof()))
    for t, q, eta, z, ref_s, out in sample:
        again = ctrl(t, q, eta, z, ref_s)
        for f in ("tau_bar", "z_dot", "eta_c", "eta_c_dot"):
            assert np.array_equal(getattr(again, f), getattr(out, f)), f
        fresh = fresh_ctrl(t, q, eta, z, ref_s)
        assert np.array_equal(fresh.tau_bar, out.tau_bar)


# ------------------------------------------------------------------ integrators
SLOW_GAINS = dict(K1=5.0, Gamma=10.0)   # K1 = 80 is too stiff for RK4 at dt = 0.02 (|lambda| ~ 700)


def _integrator_run(method, dt=0.02, **kw):
    return simulate(model(), case1_controller(model(), **SLOW_GAINS), Reference(**CASE1_REF), q0=CASE1_Q0,
                    t_final=1.0, dt=dt, method=method, **kw)


@pytest.fixture(scope="module")
def dop853_reference():
    res = _integrator_run("DOP853", rtol=1e-12, atol=1e-12)
    assert res.status == "success"
    return res


def test_rk4_fourth_order(dop853_reference):
    ref_x = state(dop853_reference)
    errors = []
    for dt in (0.02, 0.01, 0.005):
        res = _integrator_run("RK4", dt=dt, substeps=1)
        assert res.status == "success"
        stride = int(round(0.02 / dt))
        np.testing.assert_allclose(res.t[::stride], dop853_reference.t, rtol=0, atol=1e-12)
        errors.append(np.max(np.abs(state(res)[::stride] - ref_x)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 3.5) & (orders < 4.5)), f"errors {errors}, orders {orders}"


def test_rk4_substeps_equal_finer_grid():
    """substeps = 2 at dt = 0.02 is the same computation as dt = 0.01 on every other sample."""
    a = _integrator_run("RK4", dt=0.02, substeps=2)
    b = _integrator_run("RK4", dt=0.01, substeps=1)
    np.testing.assert_allclose(state(a), state(b)[::2], rtol=1e-12, atol=1e-12)
    assert a.metadata["integrator"]["substeps"] == 2


@pytest.mark.parametrize("method", ["RK45", "LSODA"])
def test_adaptive_methods_agree_with_dop853(dop853_reference, method):
    tight = _integrator_run(method, rtol=1e-10, atol=1e-10)
    loose = _integrator_run(method, rtol=1e-4, atol=1e-6)
    assert tight.status == loose.status == "success"
    assert tight.metadata["integrator"]["method"] == method
    assert tight.metadata["integrator"]["rtol"] == 1e-10
    np.testing.assert_array_equal(tight.t, dop853_reference.t)
    err_tight = np.max(np.abs(state(tight) - state(dop853_reference)))
    err_loose = np.max(np.abs(state(loose) - state(dop853_reference)))
    assert err_tight < 1e-6
    assert err_tight < err_loose      # the tolerances reach the solver
    assert tight.nfev > loose.nfev


# ------------------------------------------------------------------ divergence
class Bomb:
    """Zero torque until t_on, then an absurd ``size`` (1e12) on every input."""

    n_state = 0

    def __init__(self, n: int, t_on: float, size: float = 1e12):
        self.n, self.t_on, self.size = n, t_on, size

    def initial_state(self):
        return np.zeros(0)

    def describe(self):
        return {"kind": "bomb", "t_on": self.t_on}

    def __call__(self, t, q, eta, z, ref):
        tau = np.full(self.n, self.size if t >= self.t_on else 0.0)
        zeros = np.zeros(self.n)
        return ControlOutput(tau, np.zeros(0), zeros, zeros, np.zeros(0), np.zeros(0))


@pytest.mark.parametrize("method", ["RK45", "RK4"])
def test_divergence_is_reported_and_samples_kept(method):
    t_on, t_final, dt = 1.5, 3.0, 0.01
    res = simulate(model(), Bomb(4, t_on), Reference(**CASE1_REF), q0=CASE1_Q0, t_final=t_final, dt=dt,
                   method=method)
    assert res.status == "diverged"
    assert not res.success
    m = re.fullmatch(r"diverged at t = ([-+0-9.e]+) s: (q|eta|z)\[(\d+)\] = ([-+0-9.e]+|inf|nan)", res.message)
    assert m, res.message
    t_div = float(m.group(1))
    assert t_on - 1e-9 <= t_div < t_final
    if method == "RK4":
        assert t_div <= t_on + dt
    # the samples computed before the divergence are kept, on the output grid
    n = res.t.size
    assert n > 1 and res.t[-1] < t_final and res.t[-1] <= t_div
    np.testing.assert_allclose(res.t, dt * np.arange(n), rtol=0, atol=1e-12)
    chunk = dt                                   # the divergence is located within one interval
    assert res.t[-1] >= t_div - chunk - dt - 1e-9
    for name in ("q", "eta", "eta_c", "tau", "tau_bar", "p_hat", "ee", "ee_d"):
        arr = getattr(res, name)
        assert arr.shape[0] == n, name
    # every sample before the divergence time is a sane state (RK4 may keep, as its last
    # sample, the state that tripped the check)
    before = res.t < t_div - 1e-9
    assert before.sum() >= n - 1
    x = state(res)[before]
    assert np.all(np.isfinite(x)) and np.all(np.abs(x) <= 1e6)
    assert res.metadata["t_final"] == t_final


@pytest.mark.parametrize("method", ["RK45", "RK4"])
def test_bound_is_configurable(method):
    """A constant 100 N m for 0.2 s spins the wheels past 10 rad/s: that diverges with
    bound = 10 and not with the default bound."""
    kw = dict(q0=CASE1_Q0, t_final=0.2, dt=0.01, method=method)
    ok = simulate(model(), Bomb(4, 0.0, 100.0), Reference(**CASE1_REF), **kw)
    assert ok.status == "success" and np.max(np.abs(ok.eta)) > 10.0
    bad = simulate(model(), Bomb(4, 0.0, 100.0), Reference(**CASE1_REF), bound=10.0, **kw)
    assert bad.status == "diverged" and "eta[" in bad.message


# -------------------------------------------------------------- computed torque
def _mbc_initial(m: Model, theta1_error: float = 0.2):
    """On the reference at t = 0 (position and velocity) except theta_1 off by theta1_error."""
    ref = Reference(zeta=MBC_ZETA)(0.0)
    y, th, th1, th2 = ref.zeta
    q0 = np.array([0.0, y, th, th1 + theta1_error, th2])
    v, w = ref.zeta_vel[0] / np.sin(th), ref.zeta_vel[1]
    R, D = m.robot.base.wheel_radius, m.robot.base.half_track
    base = [v, w] if m.velocities == "vw" else [(v + D * w) / R, (v - D * w) / R]
    eta0 = np.array([*base, *ref.zeta_vel[2:]])
    return q0, eta0


_CT_RUNS: dict = {}


def ct_run(robot: str, velocities: str, gain: float, mismatch: float = 0.0, t_final: float = 5.0) -> SimResult:
    key = (robot, velocities, gain, mismatch, t_final)
    if key not in _CT_RUNS:
        plant = model(robot, velocities)
        ctrl_model = plant.with_parameters((1.0 + mismatch) * plant.parameter_vector())
        ctrl = ComputedTorqueController(ctrl_model, Kp=gain, Kzeta=gain)
        q0, eta0 = _mbc_initial(plant)
        _CT_RUNS[key] = simulate(plant, ctrl, Reference(zeta=MBC_ZETA), q0=q0, eta0=eta0, t_final=t_final,
                                 dt=0.01)
    return _CT_RUNS[key]


def zeta_error(res: SimResult) -> np.ndarray:
    return np.linalg.norm(res.zeta - res.zeta_d, axis=1)


GAINS = (1.0, 3.0, 10.0)


def test_computed_torque_initial_error():
    res = ct_run("li_ge_ming_2007", "vw", 1.0)
    np.testing.assert_allclose(res.zeta[0] - res.zeta_d[0], [0.0, 0.0, 0.2, 0.0], atol=1e-12)
    assert np.all(res.eta_c == 0.0)


def test_computed_torque_error_decreases_with_gain():
    finals = []
    for g in GAINS:
        res = ct_run("li_ge_ming_2007", "vw", g)
        assert res.status == "success", res.message
        err = zeta_error(res)
        assert err[-1] < 0.5 * err[0]
        finals.append(err[-1])
    assert finals[0] > finals[1] > finals[2], finals
    assert finals[2] < 1e-3


@pytest.mark.parametrize("gain", [3.0])
def test_computed_torque_storage_function(gain):
    """Exact model: M_L r_dot + (C_L + Kp) r = 0, so 1/2 r^T M_L r is non-increasing
    (r = e_dot + Kzeta e, M_L = L^T Mbar L, eta = L zeta_dot, L = diag(1/sin theta_b, 1..1)
    for (v, omega) velocities)."""
    plant = model("li_ge_ming_2007", "vw")
    res = ct_run("li_ge_ming_2007", "vw", gain)
    ref = Reference(zeta=MBC_ZETA)
    vs = []
    for k, t in enumerate(res.t):
        q, eta = res.q[k], res.eta[k]
        s = np.sin(q[2])
        zeta_dot = np.array([eta[0] * s, eta[1], *eta[2:]])
        rs = ref(t)
        r = (zeta_dot - rs.zeta_vel) + gain * (res.zeta[k] - rs.zeta)
        L = np.diag([1.0 / s, 1.0, 1.0, 1.0])
        mbar = plant.reduced_dynamics(q, eta)[0]
        vs.append(0.5 * r @ L.T @ mbar @ L @ r)
    vs = np.array(vs)
    assert vs[0] > 0
    assert np.all(np.diff(vs) <= 1e-6 * vs[0]), f"max increase {np.diff(vs).max():.3e}"
    assert vs[-1] < 0.05 * vs[0]


@pytest.mark.slow   # two loops of their own (about 11 s of compilation on a cold cache)
def test_computed_torque_on_thesis_robot_both_velocity_forms():
    """The law is written in zeta, so the closed loop does not depend on the velocity form."""
    a = ct_run("thesis_5dof", "wheels", 3.0)
    b = ct_run("thesis_5dof", "vw", 3.0)
    assert a.status == b.status == "success"
    err = zeta_error(a)
    assert err[-1] < 0.25 * err[0]
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-5)
    np.testing.assert_allclose(a.zeta, b.zeta, rtol=0, atol=1e-5)


def test_computed_torque_mismatch_bounded_and_worse():
    late = lambda r: zeta_error(r)[r.t >= 4.0].max()  # noqa: E731
    worse = []
    for g in GAINS:
        exact = ct_run("li_ge_ming_2007", "vw", g)
        off = ct_run("li_ge_ming_2007", "vw", g, mismatch=0.3)
        assert off.status == "success", off.message
        err = zeta_error(off)
        assert np.all(np.isfinite(err)) and err.max() < 2.0
        # bounded: no growth over the last two seconds
        assert err[off.t >= 4.0].max() <= 1.1 * err[(off.t >= 3.0) & (off.t < 4.0)].max() + 1e-3
        assert late(off) > 2.0 * late(exact), (g, late(off), late(exact))
        worse.append(late(off))
    # higher gains shrink the mismatch error too
    assert worse[0] > worse[1] > worse[2]
