"""A user's own controller (control/user.py): one numba law, run from Python and compiled.

Independent truth: joint-space PD with gravity compensation is globally asymptotically
stable for a fully actuated arm (V = kinetic energy + 1/2 Kp |q_arm - q_d|^2 decreases
as -Kd |eta|^2), so the arm must come to rest at q_d; the compiled path and the Python
path run the very same function and must agree.
"""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

import mobman
from mobman.control import LawController
from mobman.numerics.jit import jit
from mobman.reference import Reference
from mobman.sim import simulate


@jit
def pid_law(t, q, eta, z, ref, Mbar, bias, gbar, J, J_dot, p_ee, params, tau_bar, z_dot):
    """Joint-space PID on the arm, params = [Kp, Kd, Ki, gravity (0/1), t_fail]: tau_bar =
    gravity Gbar - Kd eta - Kp e - Ki z with z_dot = e (e = q_arm - q_arm_d from ref's zeta);
    it refuses to act after t_fail (a law's own failure). One law serves every test here, so
    the default run compiles one loop."""
    for i in range(eta.shape[0]):
        tau_bar[i] = params[3] * gbar[i] - params[1] * eta[i]
    for k in range(z.shape[0]):
        e = q[k + 3] - ref[13 + k + 2]
        z_dot[k] = e
        tau_bar[k + 2] -= params[0] * e + params[2] * z[k]
    return 1 if t > params[4] else 0


REF = Reference(zeta=("0", "0", "0.6", "-0.4"))


@pytest.fixture(scope="module")
def model():
    return mobman.Model(mobman.robots.thesis_5dof())


def test_pd_gravity_runs_compiled_and_reaches_the_target(model):
    pd = LawController(model, pid_law, [40.0, 15.0, 0.0, 1.0, 1e9], n_state=2, name="PD + gravity")
    res = simulate(model, pd, REF, q0=np.zeros(5), t_final=10.0)
    assert res.metadata["backend"] == "fast" and res.status == "success"
    np.testing.assert_allclose(res.q[-1, 3:], [0.6, -0.4], atol=1e-4)
    assert np.abs(res.eta[-1]).max() < 1e-3
    # V = kinetic energy + 1/2 Kp |q_arm - q_d|^2 has V_dot = -Kd |eta|^2 with gravity compensated:
    # it decreases along the run (sampled, to the integration tolerance)
    V = np.array([0.5 * e @ model.reduced_dynamics(q, e)[0] @ e + 0.5 * 40.0 * np.sum((q[3:] - [0.6, -0.4]) ** 2)
                  for q, e in zip(res.q[::20], res.eta[::20])])
    assert V[-1] < 1e-6 * V[0] and np.all(np.diff(V) <= 1e-6 * V[0])
    slow = simulate(model, pd, REF, q0=np.zeros(5), t_final=2.0, backend="reference")
    fast = simulate(model, pd, REF, q0=np.zeros(5), t_final=2.0)
    assert slow.metadata["backend"] == "reference" and slow.nfev == fast.nfev
    np.testing.assert_allclose(fast.q, slow.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.tau_bar, slow.tau_bar, rtol=0, atol=1e-9)


def test_internal_state_and_params_are_run_time_inputs(model):
    c1 = LawController(model, pid_law, [30.0, 10.0, 5.0, 0.0, 1e9], n_state=2)
    c2 = LawController(model, pid_law, [60.0, 12.0, 8.0, 1.0, 1e9], n_state=2)
    from mobman.fast.loopgen import make_plan

    p = model.parameter_vector()
    assert make_plan(model, c1, REF, p).key == make_plan(model, c2, REF, p).key   # gains are not structure
    r = simulate(model, c1, REF, q0=np.zeros(5), t_final=3.0)
    ref = simulate(model, c1, REF, q0=np.zeros(5), t_final=3.0, backend="reference")
    assert r.metadata["backend"] == "fast" and r.p_hat.shape == (r.t.size, 2)
    np.testing.assert_allclose(r.p_hat, ref.p_hat, rtol=0, atol=1e-10)
    # z integrates the arm error: its derivative is the error itself
    dz = np.gradient(r.p_hat[:, 0], r.t)
    np.testing.assert_allclose(dz[5:-5], (r.q[:, 3] - 0.6)[5:-5], atol=2e-3)


def test_a_failing_law_ends_the_run_with_its_status(model):
    c = LawController(model, pid_law, [30.0, 10.0, 5.0, 0.0, 0.5], n_state=2)   # the same compiled loop
    runs = [simulate(model, c, REF, q0=np.zeros(5), t_final=1.0, backend=b) for b in ("auto", "reference")]
    assert [r.metadata["backend"] for r in runs] == ["fast", "reference"]
    for r in runs:
        assert r.status == "failed" and "the compiled law returned a failure status" in r.message
        assert 0.4 < r.t[-1] <= 0.5          # what was computed before the failure is kept
    assert runs[0].message == runs[1].message and runs[0].t.size == runs[1].t.size


def test_bad_arguments_are_named(model):
    with pytest.raises(ValueError, match=r"^law: expected a numba.njit function"):
        LawController(model, lambda *a: 0, [1.0])
    with pytest.raises(ValueError, match=r"^params: expected finite numbers"):
        LawController(model, pid_law, [np.nan])
    with pytest.raises(ValueError, match=r"^n_state: expected a non-negative integer"):
        LawController(model, pid_law, [1.0], n_state=-1)
    with pytest.raises(ValueError, match=r"^z0: expected 2 finite numbers"):
        LawController(model, pid_law, [1.0], n_state=2, z0=[1.0])


def test_a_law_without_its_flags_warns(model):
    """numba compiles a law that leaves fastmath and error_model unset with its first caller's
    flags (mobman.numerics.jit); the controller says so and names the fix."""
    bare = njit(pid_law.py_func)
    with pytest.warns(UserWarning, match=r"^law: fastmath and error_model not set: .*mobman\.numerics\.jit\.jit"):
        LawController(model, bare, [1.0])
    with pytest.warns(UserWarning, match=r"^law: error_model not set"):
        LawController(model, njit(fastmath=True)(pid_law.py_func), [1.0])
