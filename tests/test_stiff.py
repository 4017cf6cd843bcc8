"""The stiff integrator ROS34PW2 (mobman.sim.integrators.rosenbrock).

- Order 3, measured on a linear stiff system with forcing and exact solution.
- L-stability: no blow-up and damped stiff modes with steps 1e7 times beyond explicit stability.
- The improved controller's case1-z1: agreement with the compiled RK45 within stated
  tolerances, at an eighth of the evaluations.
- The budget: max_nfev stops it with status failed and simulate()'s message, on both paths.
- The Python path runs the very same kernel: its py_func gives the compiled kernel's numbers
  bit for bit; simulate(backend="reference") agrees with the compiled path.
"""

import math

import numpy as np
import pytest
from numba import cfunc

from mobman.fast import kernels as kn
from mobman.sim.integrators import drive as stiff_drive, rosenbrock as stiff
from mobman.scenarios import load_scenario
from mobman.sim import simulate
from mobman.sim.arguments import INTEGRATORS


@cfunc(kn.RHS_SIG, cache=True)
def _linear(t, x, P, W, out):
    """y' = L (y - g(t)) + g'(t), g = (sin t, cos t); L = P[:4] row-major. Exact:
    y = g(t) + expm(L t) (y0 - g(0))."""
    g0 = math.sin(t)
    g1 = math.cos(t)
    d0 = x[0] - g0
    d1 = x[1] - g1
    out[0] = P[0] * d0 + P[1] * d1 + g1
    out[1] = P[2] * d0 + P[3] * d1 - g0
    return 0


def _run(rhs, L, x0, t_end, *, rtol, atol, max_step=np.inf, n=2, max_nfev=10**7, P=None):
    grid = np.linspace(0.0, t_end, n)
    xs = np.zeros((n, 2))
    xs[0] = x0
    info = np.zeros(kn.N_INFO)
    P = np.asarray(L, float).ravel() if P is None else P
    n_ok = stiff_drive.drive(stiff.ros34pw2_run, rhs, grid, xs, info, rtol=rtol, atol=atol, bound=1e6, P=P,
                             W=np.zeros(3), max_step=max_step, max_nfev=max_nfev, min_step=0.0)
    return grid, xs, info, n_ok


def _exact(L, x0, t):
    from scipy.linalg import expm

    g = lambda s: np.array([math.sin(s), math.cos(s)])
    return g(t) + expm(np.asarray(L) * t) @ (np.asarray(x0) - g(0.0))


def test_listed_and_tableau_consistent():
    assert stiff.METHOD in INTEGRATORS
    T = stiff.tableau()
    b, a, G, g = T["b"], T["alpha"], T["Gamma"], T["g"][0]
    beta = (a + G - np.diag(np.diag(G))).sum(axis=1)     # sum_j (alpha_ij + gamma_ij), j < i
    al = a.sum(axis=1)
    bij = a + G - np.diag(np.diag(G))
    # the Rosenbrock order conditions up to 3 and stiff accuracy (b = last row of alpha + Gamma)
    assert b.sum() == pytest.approx(1.0, abs=1e-14)
    assert b @ beta == pytest.approx(0.5 - g, abs=1e-14)
    assert b @ al ** 2 == pytest.approx(1 / 3, abs=1e-14)
    assert b @ bij @ beta == pytest.approx(1 / 6 - g + g * g, abs=1e-14)
    np.testing.assert_allclose(b, (a + G)[3], atol=1e-15)
    # the embedded method: order 2
    bh = T["bhat"]
    assert bh.sum() == pytest.approx(1.0, abs=1e-14)
    assert bh @ beta == pytest.approx(0.5 - g, abs=1e-14)


def test_order_three_on_a_stiff_linear_system():
    """Fixed steps (tolerances loose, max_step = h): the error at t = 1 falls as h^3."""
    L = [[-1.0, 0.5], [0.0, -200.0]]
    x0 = [1.0, 0.0]
    exact = _exact(L, x0, 1.0)
    errs = []
    hs = [0.04, 0.02, 0.01, 0.005]
    for h in hs:
        _, xs, info, n_ok = _run(_linear, L, x0, 1.0, rtol=1e3, atol=1e3, max_step=h)
        assert info[1] == kn.ST_OK and n_ok == 2
        errs.append(np.abs(xs[-1] - exact).max())
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert orders.min() > 2.7, (errs, orders)
    assert orders.mean() == pytest.approx(3.0, abs=0.3), orders


def test_adaptive_error_follows_the_tolerance():
    L = [[-1.0, 0.5], [0.0, -200.0]]
    x0 = [1.0, 0.0]
    exact = _exact(L, x0, 2.0)
    prev = np.inf
    for rtol in (1e-3, 1e-5, 1e-7):
        _, xs, _, _ = _run(_linear, L, x0, 2.0, rtol=rtol, atol=rtol)
        err = np.abs(xs[-1] - exact).max()
        assert err < 20 * rtol and err < prev
        prev = err


def test_l_stable_far_beyond_explicit_stability():
    """lambda = -1e9: explicit methods need h < 3e-9; ROS34PW2 crosses 10 s in a few hundred
    evaluations, the stiff mode damped at every step (L-stability: R(inf) = 0)."""
    L = [[-1e9, 0.0], [1.0, -1e6]]
    x0 = [5.0, -3.0]
    grid, xs, info, n_ok = _run(_linear, L, x0, 10.0, rtol=1e-4, atol=1e-6, n=101)
    assert info[1] == kn.ST_OK and n_ok == 101
    assert info[0] < 2000, info[0]
    g = np.column_stack([np.sin(grid), np.cos(grid)])
    assert np.all(np.isfinite(xs))
    # the transient is gone by the first sample; between step ends the cubic Hermite
    # interpolant's error (steps near 1 s: h^4 / 384) shows, the step ends are exact
    assert np.abs(xs[1:] - g[1:]).max() < 1e-2
    assert np.abs(xs[-1] - g[-1]).max() < 1e-6
    # a single step of h = 1 (h |lambda| = 1e9) leaves no trace of the stiff initial deviation
    _, xs1, _, _ = _run(_linear, L, x0, 1.0, rtol=1e6, atol=1e6, max_step=1.0)
    assert abs(xs1[-1, 0] - math.sin(1.0)) < 0.1


def test_budget_stops_with_failed():
    _, _, info, n_ok = _run(_linear, [[-1.0, 0.0], [0.0, -1.0]], [1.0, 0.0], 1.0, rtol=1e-10, atol=1e-12,
                            max_nfev=50, n=11)
    assert info[1] == kn.ST_MAX_NFEV and info[0] == 50 and 1 <= n_ok < 11
    assert stiff_drive.stop_message(info, 50).endswith("50 right-hand-side evaluations (max_nfev) reached")


@pytest.fixture(scope="module")
def improved():
    plant, ctrl, ref, kw = load_scenario("case1-z1").build("improved")
    return plant, ctrl, ref, kw


def _state(r):
    return np.column_stack([r.q, r.eta, r.p_hat])


def test_improved_case1_z1_agrees_with_rk45(improved):
    """Tolerance: q 1e-6, eta 1e-4, p_hat 2e-4 (RK45's own error against a 1e-11 run: 9e-8,
    1.7e-5, 7e-5; ROS34PW2's: 5e-8, 5e-6, 1.3e-5), the EE and base-velocity metrics 1e-6."""
    plant, ctrl, ref, kw = improved
    kw = {**kw, "rtol": 1e-6, "atol": 1e-9}
    r45 = simulate(plant, ctrl, ref, **{**kw, "method": "RK45"}, backend="fast")
    ros = simulate(plant, ctrl, ref, **{**kw, "method": "ROS34PW2"}, backend="fast")
    assert ros.status == "success" and ros.metadata["integrator"]["method"] == "ROS34PW2"
    assert ros.nfev < r45.nfev / 5, (ros.nfev, r45.nfev)
    d = np.abs(_state(ros) - _state(r45)).max(axis=0)
    nq, ne = plant.nq, plant.n_eta
    assert d[:nq].max() < 1e-6 and d[nq:nq + ne].max() < 1e-4 and d[nq + ne:].max() < 2e-4, d
    for r in (ros, r45):
        e = np.linalg.norm(r.ee - r.ee_d, axis=1)
        r.m = (e[r.t >= 2].max(), e[r.t >= 5].max(),
               np.linalg.norm(r.base_vel - r.base_vel_d, axis=1)[r.t >= 5].max())
    np.testing.assert_allclose(ros.m, r45.m, atol=1e-6)
    assert ros.m[0] <= 1e-2 and ros.m[1] <= 1e-3 and ros.m[2] <= 1e-2


def test_budget_on_both_paths(improved):
    plant, ctrl, ref, kw = improved
    kw = {**kw, "method": "ROS34PW2", "t_final": 0.5}
    for backend in ("fast", "reference"):
        r = simulate(plant, ctrl, ref, **kw, max_nfev=300, backend=backend)
        assert r.status == "failed" and r.nfev == 300, (backend, r.message)
        assert r.message.endswith("300 right-hand-side evaluations (max_nfev) reached"), r.message


def test_python_path_runs_the_same_kernel(improved):
    """The kernel's py_func with the loop's own (njit) rhs gives the compiled kernel's numbers
    bit for bit; simulate(backend="reference") (Python closed loop) agrees to rounding."""
    from mobman import fast

    plant, ctrl, ref, kw = improved
    loop = fast.get_loop(plant, ctrl, ref)
    x0 = np.concatenate([kw["q0"], kw["eta0"], ctrl.initial_state()])
    out = []
    for kernel, rhs in ((stiff.ros34pw2_run, loop.rhs_c), (stiff.ros34pw2_python, loop.module.rhs)):
        grid = np.linspace(0.0, 0.1, 11)
        xs = np.zeros((grid.size, loop.nx))
        xs[0] = x0
        info = np.zeros(kn.N_INFO)
        stiff_drive.drive(kernel, rhs, grid, xs, info, rtol=1e-6, atol=1e-9, bound=1e6, P=loop.P, W=loop.work(),
                    max_step=np.inf, max_nfev=10**6, min_step=1e-12)
        out.append((xs, info))
    assert out[0][1][1] == 0 and out[0][1][0] == out[1][1][0]
    np.testing.assert_array_equal(out[0][0], out[1][0])
    kw = {**kw, "method": "ROS34PW2", "t_final": 0.1}
    rf = simulate(plant, ctrl, ref, **kw, backend="fast")
    rp = simulate(plant, ctrl, ref, **kw, backend="reference")
    assert rp.metadata["backend"] == "reference" and rp.status == "success"
    assert abs(rp.nfev - rf.nfev) <= 0.02 * rf.nfev
    np.testing.assert_allclose(_state(rp), _state(rf), atol=1e-7)
    np.testing.assert_allclose(rp.ee, rf.ee, atol=1e-9)


def test_divergence_and_progress(improved):
    """A run beyond its bound stops 'diverged' naming the quantity, as RK45 does; progress is
    reported and the wall-time pause resumes to the same numbers."""
    plant, ctrl, ref, kw = improved
    kw = {**kw, "method": "ROS34PW2", "t_final": 1.0}
    times = []
    a = simulate(plant, ctrl, ref, **kw, backend="fast")
    b = simulate(plant, ctrl, ref, **kw, backend="fast", progress=times.append, max_wall_time=100.0)
    assert times and times[-1] == pytest.approx(1.0)
    assert a.nfev == b.nfev
    np.testing.assert_array_equal(a.q, b.q)
    d = simulate(plant, ctrl, ref, **{**kw, "bound": 10.0}, backend="fast")    # p_hat[0] passes 10 at 0.29 s
    r = simulate(plant, ctrl, ref, **{**kw, "bound": 10.0, "method": "RK45"}, backend="fast")
    assert d.status == r.status == "diverged"
    assert d.message.split(": ", 1)[1].split(" = ")[0] == r.message.split(": ", 1)[1].split(" = ")[0] == "z[0]"
    assert abs(d.t[-1] - r.t[-1]) <= 0.011 and 0.2 < d.t[-1] < 0.3
