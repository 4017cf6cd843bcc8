"""Sampled-data control (mobman.sim.sampled): zero-order hold, the discrete controller state,
the measurement delay, convergence to the continuous loop, and both paths equal."""

from __future__ import annotations

import numpy as np
import pytest

from mobman.scenarios import load_scenario
from mobman.sim import simulate


@pytest.fixture(scope="module")
def case1():
    plant, ctrl, ref, kw = load_scenario("case1").build()
    return plant, ctrl, ref, dict(q0=kw["q0"], eta0=kw["eta0"])


def test_converges_to_the_continuous_loop_at_first_order(case1):
    """A zero-order hold of period T perturbs the loop by O(T): halving T halves the distance
    to the continuous closed loop (a tight-tolerance RK45 run)."""
    plant, ctrl, ref, kw = case1
    cont = simulate(plant, ctrl, ref, t_final=1.0, dt=0.01, rtol=1e-10, atol=1e-12, **kw)
    errs = []
    for rate in (500, 1000, 2000):
        r = simulate(plant, ctrl, ref, t_final=1.0, dt=0.01, control_rate=rate, substeps=2, **kw)
        assert r.success, r.message
        assert r.metadata["sampled"]["control_rate"] == rate and r.metadata["integrator"]["method"] == "RK4"
        errs.append(np.abs(np.c_[r.q, r.eta] - np.c_[cont.q, cont.eta]).max())
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 0.85) & (orders < 1.15)), (errs, orders)


def test_torques_are_held_and_the_state_advances_by_euler(case1):
    """Between two samples the torques stay constant; z_j+1 = z_j + T z_dot_j with z_dot_j the
    controller's output at sample j (recomputed here by the Python controller)."""
    plant, ctrl, ref, kw = case1
    rate, dt = 1000.0, 0.00025                  # 4 output samples per control period
    r = simulate(plant, ctrl, ref, t_final=0.02, dt=dt, control_rate=rate, **kw)
    assert r.success, r.message
    per = 4
    for j in range(r.t.size // per):
        blk = r.tau[j * per:(j + 1) * per]
        assert np.all(blk == blk[0])
    nq, ne = plant.nq, plant.n_eta
    for j in range(3):
        k = j * per
        out = ctrl(r.t[k], r.q[k], r.eta[k], r.p_hat[k], ref(r.t[k]))
        np.testing.assert_allclose(r.p_hat[k + per], r.p_hat[k] + out.z_dot / rate, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(r.tau_bar[k], out.tau_bar, rtol=1e-10, atol=1e-10)
    assert nq + ne + r.p_hat.shape[1] > 0


def test_delay_feeds_the_controller_an_older_reading(case1):
    """With a delay of d periods the torque held from t_j is the controller's at the state
    recorded at t_j - d (its own state and the reference at t_j)."""
    plant, ctrl, ref, kw = case1
    rate, d = 1000.0, 3
    r = simulate(plant, ctrl, ref, t_final=0.03, dt=1 / rate, control_rate=rate, delay=d / rate, **kw)
    assert r.success, r.message
    assert r.metadata["sampled"]["delay"] == pytest.approx(d / rate)
    for k in (d, d + 5, 20):
        out = ctrl(r.t[k], r.q[k - d], r.eta[k - d], r.p_hat[k], ref(r.t[k]))
        np.testing.assert_allclose(r.tau_bar[k], out.tau_bar, rtol=1e-9, atol=1e-9)
    for k in range(d):     # before t = delay: the initial reading
        out = ctrl(r.t[k], r.q[0], r.eta[0], r.p_hat[k], ref(r.t[k]))
        np.testing.assert_allclose(r.tau_bar[k], out.tau_bar, rtol=1e-9, atol=1e-9)


def test_python_and_compiled_paths_agree(case1):
    plant, ctrl, ref, kw = case1
    args = dict(t_final=0.1, dt=0.01, control_rate=1000, **kw)
    a = simulate(plant, ctrl, ref, backend="fast", **args)
    b = simulate(plant, ctrl, ref, backend="reference", **args)
    assert a.metadata["backend"] == "fast" and b.metadata["backend"] == "reference"
    for k in ("q", "eta", "p_hat", "tau", "tau_bar", "eta_c", "ee"):
        np.testing.assert_allclose(getattr(a, k), getattr(b, k), rtol=1e-11, atol=1e-11, err_msg=k)
    assert a.nfev == b.nfev


@pytest.mark.parametrize("kwargs, words", [
    (dict(control_rate=-5), "control_rate: expected a rate in (0, 1e6] Hz, got -5"),
    (dict(control_rate="fast"), "control_rate: expected a rate in Hz, got 'fast'"),
    (dict(control_rate=100, delay=0.015),
     "delay: expected a whole multiple of the control period 1 / control_rate = 0.01 s, got 0.015 s"),
    (dict(delay=0.01), "delay: a measurement delay needs a sampled controller"),
    (dict(control_rate=100, delay=-1.0), "delay: expected a number of seconds >= 0, got -1.0"),
])
def test_bad_sampling_arguments_are_named(case1, kwargs, words):
    plant, ctrl, ref, kw = case1
    with pytest.raises(ValueError) as err:
        simulate(plant, ctrl, ref, t_final=0.1, **kw, **kwargs)
    assert words in str(err.value)


def test_a_diverging_sampled_loop_stops_and_keeps_its_samples(case1):
    """The thesis's wheel-rate loop (K1 = 80 on the thesis robot) is unstable at 50 Hz: the
    run ends 'diverged', with what it computed before."""
    plant, ctrl, ref, kw = case1
    r = simulate(plant, ctrl, ref, t_final=5.0, dt=0.01, control_rate=50, **kw)
    assert r.status == "diverged" and r.message.startswith("diverged at t = ")
    assert 1 < r.t.size < 501 and np.all(np.isfinite(r.q))


@pytest.mark.parametrize("kwargs, words", [
    (dict(t_final=100.0, control_rate=1e6), "control_rate, t_final: 1e+08 control periods, at most 10,000,000"),
    (dict(t_final=10.0, control_rate=1e5, delay=2.0), "delay: 2e+05 control periods, at most 100,000"),
])
def test_runs_too_long_to_sample_are_refused_before_they_start(case1, kwargs, words):
    plant, ctrl, ref, kw = case1
    with pytest.raises(ValueError) as err:
        simulate(plant, ctrl, ref, dt=1.0, **kw, **kwargs)
    assert words in str(err.value)


def test_a_sampled_run_after_a_continuous_one_runs_the_cached_code(case1):
    """The sampled part of a loop already loaded for continuous runs is compiled in a child
    process too (fast.loopgen.load_loop), so a sampled run is the same whether the process ran
    the loop continuously first or not: here against a fresh process's run."""
    import json
    import subprocess
    import sys

    plant, ctrl, ref, kw = case1
    simulate(plant, ctrl, ref, t_final=0.05, **kw)                      # continuous first
    r = simulate(plant, ctrl, ref, t_final=0.5, dt=0.01, control_rate=1000, **kw)
    code = ("import json; from mobman.scenarios import load_scenario; from mobman.sim import simulate; "
            "p, c, f, k = load_scenario('case1').build(); "
            "r = simulate(p, c, f, q0=k['q0'], eta0=k['eta0'], t_final=0.5, dt=0.01, control_rate=1000); "
            "print(json.dumps([r.q.tolist(), r.p_hat.tolist(), r.metadata['backend']]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    q, p_hat, backend = json.loads(out.strip().splitlines()[-1])
    assert backend == r.metadata["backend"] == "fast"
    assert np.array_equal(np.array(q), r.q) and np.array_equal(np.array(p_hat), r.p_hat)
