"""Budgets and failures of simulate() on both backends (issue 16).

Every integrator stops with status "failed" and a message naming the budget when it has
used ``max_nfev`` right-hand-side evaluations, taken an accepted step below ``min_step``
or run ``max_wall_time`` seconds, keeping every sample computed before (bit for bit the
unbudgeted run's); ``Diverged``, a singular matrix or an arithmetic error inside the run
become a status, never an exception; the output size and the argument types are checked
before anything is allocated. The compiled tests reuse case 1's structure (compiled once
by tests/test_fast.py on a cold cache).
"""

from __future__ import annotations

import time
import tracemalloc

import numpy as np
import pytest

from mobman.scenarios import load_scenario
from mobman.sim.simulate import MAX_SAMPLES, Diverged, default_max_nfev, simulate

BACKENDS = ["fast", "reference"]
FIELDS = ("t", "q", "eta", "p_hat", "eta_c", "eta_c_dot", "tau", "tau_bar", "ee", "ee_d", "base_vel", "base_vel_d")


def _case(**over):
    plant, ctrl, ref, kw = load_scenario("case1").build()
    kw.update(over)
    return plant, ctrl, ref, kw


def _needs_backend(backend: str) -> None:
    if backend == "fast":
        pytest.importorskip("numba")


def _is_prefix(part, full) -> bool:
    """The samples of ``part`` are the first samples of ``full``, bit for bit."""
    n = part.t.size
    return 0 < n <= full.t.size and all(np.array_equal(getattr(part, f), getattr(full, f)[:n]) for f in FIELDS)


class _RaisingController:
    """Delegates to ``inner`` and raises ``exc`` from t >= t_fail (the fast path declines it)."""

    def __init__(self, inner, t_fail: float, exc: Exception) -> None:
        self.inner, self.t_fail, self.exc = inner, t_fail, exc

    def initial_state(self) -> np.ndarray:
        return self.inner.initial_state()

    def describe(self) -> dict:
        return self.inner.describe()

    def __call__(self, t, q, eta, z, ref):
        if t >= self.t_fail:
            raise self.exc
        return self.inner(t, q, eta, z, ref)


class _RaisingReference:
    """Delegates to ``inner`` and raises ``exc`` at exactly t == t_bad (a grid time: only the
    result assembly samples the reference there)."""

    def __init__(self, inner, t_bad: float, exc: Exception) -> None:
        self.inner, self.t_bad, self.exc = inner, t_bad, exc

    def __call__(self, t):
        if t == self.t_bad:
            raise self.exc
        return self.inner(t)


# ------------------------------------------------------------------ the hang of issue 16
@pytest.mark.parametrize("backend", BACKENDS)
def test_stiff_gain_stops_quickly(backend, monkeypatch):
    """case1 with K1 = 1e12 ran for days on the compiled RK45 (1.9e8 RHS calls in 84 s)."""
    _needs_backend(backend)
    from mobman.runner import run_scenario

    if backend == "reference":
        monkeypatch.setenv("MOBMAN_FAST", "0")
    s = load_scenario("case1").with_overrides({"controller.K1": 1e12, "sim.t_final": 0.05})
    if backend == "fast":
        # the clock times the run, not the first compile of case 1's loop (K1 is a run-time
        # input of it), which on a cold cache and a loaded machine alone took 62 s
        from mobman import fast

        plant, ctrl, ref, kw = s.build()
        assert fast.get_loop(plant, ctrl, ref, effects=kw.get("effects")) is not None
    t0 = time.perf_counter()
    r, _ = run_scenario(s, None, figures=False)
    assert time.perf_counter() - t0 < 60.0          # sanity only; the budget is what stops it
    assert r.metadata["backend"] == backend
    assert r.status == "failed"
    assert "below the smallest step" in r.message and "(min_step)" in r.message
    assert r.nfev <= default_max_nfev(6, 0.05) and r.t.size >= 1
    assert r.metadata["integrator"]["min_step"] == 1e-12


@pytest.mark.parametrize("backend", BACKENDS)
def test_min_step_same_on_both_backends(backend):
    _needs_backend(backend)
    plant, ctrl, ref, kw = _case(t_final=0.5)
    r = simulate(plant, ctrl, ref, backend=backend, min_step=0.01, **kw)   # case 1 steps are ~1 ms
    assert r.status == "failed"
    assert r.message == "failed at t = 0.000625642 s: step size 0.000569 s below the smallest step 0.01 s (min_step)"
    assert r.nfev == 14


# ------------------------------------------------------------------ max_nfev
@pytest.mark.parametrize("backend, method, over", [
    ("fast", "RK45", {}), ("fast", "RK4", {"dt": 0.002}),
    ("reference", "RK45", {}), ("reference", "RK4", {"dt": 0.002}),
    ("reference", "DOP853", {}), ("reference", "LSODA", {}),
])
def test_max_nfev_stops_and_keeps_the_samples_before(backend, method, over):
    _needs_backend(backend)
    plant, ctrl, ref, kw = _case(t_final=0.3, method=method, **over)
    full = simulate(plant, ctrl, ref, backend=backend, **kw)
    assert full.status == "success" and full.nfev > 100
    cut = simulate(plant, ctrl, ref, backend=backend, max_nfev=100, **kw)
    assert cut.metadata["backend"] == backend
    assert cut.status == "failed" and cut.nfev == 100
    assert cut.message.startswith("failed at t = ")
    assert cut.message.endswith(" s: 100 right-hand-side evaluations (max_nfev) reached")
    assert 1 < cut.t.size < full.t.size
    assert _is_prefix(cut, full)
    assert cut.metadata["integrator"]["max_nfev"] == 100
    expected = 4 * 150 + 4 if method == "RK4" else 30_000     # 0.3 s: 4 per RK4 step, else 100,000 per s
    assert full.metadata["integrator"]["max_nfev"] == default_max_nfev(full.t.size, 0.3, method) == expected


def test_max_nfev_same_stop_on_both_backends():
    pytest.importorskip("numba")
    plant, ctrl, ref, kw = _case(t_final=0.3)
    a = simulate(plant, ctrl, ref, backend="fast", max_nfev=100, **kw)
    b = simulate(plant, ctrl, ref, backend="reference", max_nfev=100, **kw)
    assert a.message == b.message and a.t.size == b.t.size
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-9)


# ------------------------------------------------------------------ max_wall_time
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("method", ["RK45", "RK4"])
def test_max_wall_time_zero_stops_at_once(backend, method):
    _needs_backend(backend)
    plant, ctrl, ref, kw = _case(t_final=0.3, method=method, dt=0.002)
    r = simulate(plant, ctrl, ref, backend=backend, max_wall_time=0, **kw)
    assert r.metadata["backend"] == backend
    assert r.status == "failed" and r.nfev == 0 and r.t.size == 1
    assert r.message == "failed at t = 0 s: wall time 0 s (max_wall_time) exceeded"
    assert np.array_equal(r.q[0], kw["q0"])


@pytest.mark.parametrize("backend", BACKENDS)
def test_tiny_max_wall_time_stops_and_keeps_the_samples_before(backend):
    _needs_backend(backend)
    # the fast path reads the clock every fast.WALL_CHUNK (10,000) calls: case 1 over 10 s takes 15,000
    plant, ctrl, ref, kw = _case(t_final=10.0 if backend == "fast" else 0.3)
    full = simulate(plant, ctrl, ref, backend=backend, **kw)
    cut = simulate(plant, ctrl, ref, backend=backend, max_wall_time=1e-6, **kw)
    assert cut.status == "failed" and "wall time 1e-06 s (max_wall_time) exceeded" in cut.message
    assert cut.nfev < full.nfev and cut.t.size < full.t.size
    assert _is_prefix(cut, full) or cut.t.size == 1


@pytest.mark.parametrize("method, over", [("RK45", {"t_final": 2.0}), ("RK4", {"t_final": 0.3, "dt": 0.002})])
def test_fast_path_chunks_give_the_same_run_bit_for_bit(method, over, monkeypatch):
    """With a wall-time limit the kernels return to Python between chunks; resuming is exact."""
    pytest.importorskip("numba")
    from mobman import fast

    plant, ctrl, ref, kw = _case(method=method, **over)
    whole = simulate(plant, ctrl, ref, backend="fast", **kw)
    monkeypatch.setattr(fast, "WALL_CHUNK", 7)         # pause after (about) every step
    seen = []
    chunked = simulate(plant, ctrl, ref, backend="fast", max_wall_time=1e9, progress=seen.append, **kw)
    assert chunked.status == whole.status == "success" and chunked.nfev == whole.nfev
    assert _is_prefix(chunked, whole) and chunked.t.size == whole.t.size
    assert seen


# ------------------------------------------------------------------ Diverged never escapes
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("method", ["RK45", "RK4"])
def test_initial_state_beyond_the_bound_is_a_diverged_result(backend, method):
    _needs_backend(backend)
    plant, ctrl, ref, kw = _case(t_final=0.1, method=method)
    q0 = np.array(kw.pop("q0"), dtype=float)
    q0[0] = 1e7
    r = simulate(plant, ctrl, ref, backend=backend, q0=q0, **kw)
    assert r.metadata["backend"] == backend
    assert r.status == "diverged" and r.message == "diverged at t = 0 s: q[0] = 1e+07"
    assert r.t.size == 1 and r.q[0, 0] == 1e7 and r.nfev == 1


@pytest.mark.parametrize("method", ["RK45", "RK4", "LSODA"])
@pytest.mark.parametrize("exc, status, text", [
    (np.linalg.LinAlgError("Singular matrix"), "failed",
     "singular matrix in the controller or plant (numpy.linalg.LinAlgError: Singular matrix)"),
    (ZeroDivisionError("float division by zero"), "failed",
     "division by zero in the closed loop (ZeroDivisionError: float division by zero)"),
    (OverflowError("math range error"), "failed", "overflow in the closed loop (OverflowError: math range error)"),
    (FloatingPointError("overflow encountered"), "failed", "floating-point error in the closed loop"),
])
def test_controller_failing_mid_run_is_a_failed_result(method, exc, status, text):
    plant, ctrl, ref, kw = _case(t_final=0.3, method=method, dt=0.002 if method == "RK4" else 0.01)
    full = simulate(plant, ctrl, ref, backend="reference", **kw)
    r = simulate(plant, _RaisingController(ctrl, 0.2, exc), ref, **kw)
    assert r.metadata["backend"] == "reference"
    assert r.status == status
    assert r.message.startswith("failed at t = 0.2") and text in r.message
    assert r.t[-1] < 0.2 and _is_prefix(r, full)


@pytest.mark.parametrize("method", ["RK45", "RK4"])
def test_controller_raising_diverged_is_a_diverged_result(method):
    plant, ctrl, ref, kw = _case(t_final=0.3, method=method, dt=0.002 if method == "RK4" else 0.01)
    r = simulate(plant, _RaisingController(ctrl, 0.2, Diverged(0.2, "p_hat[0] = 1e+99")), ref, **kw)
    assert r.status == "diverged" and r.message == "diverged at t = 0.2 s: p_hat[0] = 1e+99"
    assert 0.15 < r.t[-1] < 0.2


def test_singular_matrix_on_the_fast_path_matches_the_reference(monkeypatch):
    """The compiled right-hand side's status 'singular matrix' (3) ends the run like a
    LinAlgError on the Python path: same message, same samples."""
    pytest.importorskip("numba")
    from numba import cfunc

    from mobman import fast
    from mobman.fast import kernels as kn

    plant, ctrl, ref, kw = _case(t_final=0.3)
    loop = fast.get_loop(plant, ctrl, ref)
    rhs = loop.module.rhs

    @cfunc(kn.RHS_SIG)
    def singular_late(t, x, P, W, out):
        if t >= 0.2:
            return kn.ST_SINGULAR
        return rhs(t, x, P, W, out)

    monkeypatch.setattr(loop.module, "_mobman_cfuncs", (singular_late, loop.module._mobman_cfuncs[1]))
    broken = _RaisingController(ctrl, 0.2, np.linalg.LinAlgError("Singular matrix"))
    for method, dt in (("RK45", 0.01), ("RK4", 0.002)):
        a = fast.try_simulate(plant, ctrl, ref, **{**kw, "method": method, "dt": dt})
        b = simulate(plant, broken, ref, **{**kw, "method": method, "dt": dt})
        assert a.status == b.status == "failed"
        assert a.message == b.message and "singular matrix in the controller or plant" in a.message
        assert a.nfev == b.nfev and a.t.size == b.t.size
        np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-9)


@pytest.mark.parametrize("exc, status, start", [(Diverged(0.1, "ee_d = inf"), "diverged", "diverged at t = 0.1 s"),
                                                (ZeroDivisionError("division by zero"), "failed", "failed at t = 0.1 s")])
def test_raise_in_the_result_assembly_keeps_the_samples_before(exc, status, start):
    plant, ctrl, ref, kw = _case(t_final=0.3)
    full = simulate(plant, ctrl, ref, backend="reference", **kw)
    t_bad = float(full.t[10])
    r = simulate(plant, ctrl, _RaisingReference(ref, t_bad, exc), backend="reference", **kw)
    assert r.status == status and r.message.startswith(start)
    assert r.t.size == 10 and _is_prefix(r, full)


def test_overflow_prints_no_runtime_warning(recwarn):
    plant, ctrl, ref, kw = _case(t_final=0.5, method="RK4")     # case 1 on RK4 at 10 ms blows up
    r = simulate(plant, ctrl, ref, backend="reference", bound=np.inf, **kw)
    # the state overflows (1e80 at t = 0.08 s); there Mbar is numerically singular (condition
    # about 1e29) and the plant's LU meets an exactly zero pivot, or the state reaches inf
    assert (r.status == "diverged" and ("= inf" in r.message or "= nan" in r.message)) or \
        (r.status == "failed" and "singular matrix" in r.message)
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]


# ------------------------------------------------------------------ sizes and types up front
def test_sample_limit_is_checked_before_allocation():
    plant, ctrl, ref, kw = _case()
    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match=r"^t_final, dt: 100,000,001 output samples, at most 2,000,000 "
                                             r"\(raise dt or shorten t_final\)$"):
            simulate(plant, ctrl, ref, **{**kw, "t_final": 1e6, "dt": 0.01})
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 20e6
    with pytest.raises(ValueError, match=r"^t_final, dt: more than 1e308 output samples"):
        simulate(plant, ctrl, ref, **{**kw, "t_final": 1e308})
    with pytest.raises(ValueError, match=r"^t_final: expected a number of float range"):
        simulate(plant, ctrl, ref, **{**kw, "t_final": 10 ** 401})
    n = MAX_SAMPLES - 1                          # exactly at the limit: accepted (checked, not run)
    from mobman.sim.simulate import check_arguments

    a = check_arguments(plant, ctrl, q0=kw["q0"], eta0=None, t_final=n * 0.5, dt=0.5, method="RK45", rtol=1e-6,
                        atol=1e-9, max_step=np.inf, substeps=1, plant_params=None, bound=1e6, max_nfev=None,
                        max_wall_time=None, min_step=1e-12)
    assert a["n_samples"] == MAX_SAMPLES and a["max_nfev"] == 100_000 * n * 0.5


@pytest.mark.parametrize("over, field", [
    ({"rtol": True}, "rtol"), ({"atol": "1.0"}, "atol"), ({"atol": [1e-9, 1e-9]}, "atol"),
    ({"max_step": "abc"}, "max_step"), ({"substeps": 2.5}, "substeps"), ({"substeps": True}, "substeps"),
    ({"substeps": 0}, "substeps"), ({"method": ["RK45"]}, "method"), ({"method": "rk45"}, "method"),
    ({"t_final": "1"}, "t_final"), ({"dt": None}, "dt"), ({"dt": float("nan")}, "dt"),
    ({"bound": "1e6"}, "bound"), ({"max_nfev": 0}, "max_nfev"), ({"max_nfev": True}, "max_nfev"),
    ({"max_nfev": 2.5}, "max_nfev"), ({"max_wall_time": -1.0}, "max_wall_time"),
    ({"max_wall_time": "60"}, "max_wall_time"), ({"min_step": -1e-12}, "min_step"),
    ({"q0": "abc"}, "q0"), ({"q0": [True] * 5}, "q0"), ({"eta0": ["0"] * 4}, "eta0"),
    ({"metadata": [1]}, "metadata"), ({"progress": 5}, "progress"), ({"backend": ["fast"]}, "backend"),
    ({"effects": "noise"}, "effects"),
])
def test_wrong_arguments_name_the_argument(over, field):
    from mobman import fast

    plant, ctrl, ref, kw = _case(t_final=0.1)
    with pytest.raises(ValueError, match=rf"^{field}: expected "):
        simulate(plant, ctrl, ref, **{**kw, **over})
    if "backend" not in over:
        assert fast.try_simulate(plant, ctrl, ref, **{**kw, **over}) is None    # left to simulate()


def test_atol_per_state_entry_is_accepted():
    plant, ctrl, ref, kw = _case(t_final=0.1)
    nx = plant.nq + plant.n_eta + ctrl.initial_state().size
    r = simulate(plant, ctrl, ref, backend="reference", **{**kw, "atol": np.full(nx, 1e-9), "substeps": 2.0})
    assert r.status == "success"


# the compiled variant compiles a loop of its own (about 6 s cold): slow
@pytest.mark.parametrize("backend", ["reference", pytest.param("fast", marks=pytest.mark.slow)])
def test_controller_value_error_during_run_is_a_failed_run(backend):
    """The computed-torque zeta map is singular at theta_b = 0: the run fails with the message,
    on both backends alike, keeping the samples before."""
    scn = load_scenario("mbc").with_overrides({"sim.t_final": 0.2})
    plant, ctrl, ref, kw = scn.build()
    kw["q0"] = np.array(kw["q0"], float)
    kw["q0"][2] = 0.0
    res = simulate(plant, ctrl, ref, backend=backend, **kw)
    assert res.status == "failed"
    assert res.message == "failed at t = 0 s: computed torque: zeta map singular at theta_b = 0 (sin theta_b = 0)"
    assert res.t.size >= 1
