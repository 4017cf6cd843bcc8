"""Issue 26: one closed-loop driver (``mobman.sim.driver.drive``) runs every plant, timing and
execution; each plugs in as a Loop.

The driver is checked on a loop whose answer is known exactly (x' = -x, x(t) = e^-t sampled
on the grid): pacing, the wall-time stop keeping what was computed, a stop's status, and that
a loop asked for stretches resumes to the same numbers. Then simulate() is checked to hand
every path to it, each with its own Loop, and the paths to pace progress alike.
"""

from __future__ import annotations

import logging
import sys

import numpy as np
import pytest

from mobman.scenarios import load_scenario
from mobman.sim import driver, simulate
from mobman.sim.result import SimResult


class Decay:
    """x' = -x sampled exactly on the grid: a Loop with a known answer.

    ``stop_at``: the output sample at which it stops with ``stop`` as its message;
    ``chunk``: the most samples a chunked call advances.
    """

    backend = "reference"

    def __init__(self, n: int = 201, stop_at: int | None = None, stop: str = "", chunk: int = 3) -> None:
        self.grid = np.linspace(0.0, 2.0, n)
        self.xs = np.zeros((n, 1))
        self.message = ""
        self.evaluations = 0
        self.k = 0
        self.stop_at, self.stop, self.chunk = stop_at, stop, chunk
        self.calls: list[tuple[int, bool]] = []

    def start(self) -> int:
        self.xs[0] = 1.0
        self.k = 1
        return 1

    def advance(self, target: int, chunked: bool) -> int:
        self.calls.append((target, chunked))
        end = min(target, self.k + self.chunk) if chunked else target
        while self.k < end:
            if self.stop_at is not None and self.k == self.stop_at:
                self.message = self.stop
                return self.k
            self.xs[self.k] = np.exp(-self.grid[self.k])
            self.evaluations += 1
            self.k += 1
        return self.k

    def time(self) -> float:
        return float(self.grid[self.k - 1])

    def state(self, k: int) -> np.ndarray:
        return self.xs[k]

    def finish(self, n: int) -> tuple[SimResult, str]:
        t, x = self.grid[:n], self.xs[:n]
        z = np.zeros((n, 1))
        res = SimResult(t=t, q=x, eta=z, eta_c=z, eta_c_dot=z, tau=z, tau_bar=z, p_hat=np.zeros((n, 0)),
                        ee=np.zeros((n, 3)), ee_d=np.zeros((n, 3)), base_vel=np.zeros((n, 2)),
                        base_vel_d=np.zeros((n, 2)), zeta=np.zeros((n, 0)), zeta_d=np.zeros((n, 0)))
        return res, ""

    def describe(self, metadata: dict) -> None:
        metadata["decay"] = True


class _Ctrl:
    def describe(self) -> dict:
        return {"kind": "none"}


OPTIONS = dict(method="exact", rtol=0.0, atol=0.0, dt=0.01, substeps=1, max_step=np.inf, t_final=2.0)


def _drive(loop, **kw):
    return driver.drive(loop, controller=_Ctrl(), effects=None, metadata={"who": "test"}, options=OPTIONS,
                        budget={"max_nfev": 10, "max_wall_time": kw.get("max_wall_time"), "min_step": 0.0}, **kw)


class Progress:
    def __init__(self) -> None:
        self.times: list[float] = []
        self.samples: list[tuple[float, float]] = []

    def __call__(self, t: float) -> None:
        self.times.append(t)

    def sample(self, t: float, x: np.ndarray) -> None:
        self.samples.append((t, float(x[0])))


def test_runs_a_loop_to_the_end_in_one_stretch_without_progress():
    loop = Decay()
    res = _drive(loop)
    assert res.status == "success" and res.message == "reached t = 2 s"
    assert loop.calls == [(201, False)]                        # the compiled kernels run uninterrupted
    np.testing.assert_allclose(res.q[:, 0], np.exp(-loop.grid), rtol=0, atol=0)
    assert res.nfev == 200 and res.metadata["decay"] and res.metadata["who"] == "test"
    assert res.metadata["backend"] == "reference" and res.metadata["integrator"]["method"] == "exact"


def test_pauses_about_every_percent_and_the_hook_sees_the_result():
    loop = Decay(n=1001)
    p = Progress()
    res = _drive(loop, progress=p)
    assert len(p.times) == 100 and p.times[-1] == pytest.approx(2.0)     # every 10 of 1000 intervals
    assert all(a < b for a, b in zip(p.times, p.times[1:]))
    for t, x in p.samples:
        k = int(round(t / 0.002))
        assert res.t[k] == pytest.approx(t) and res.q[k, 0] == x


def test_wall_time_stops_between_stretches_and_keeps_the_samples():
    loop = Decay(chunk=3)
    res = _drive(loop, max_wall_time=0.0)
    assert res.status == "failed" and res.message == "failed at t = 0 s: wall time 0 s (max_wall_time) exceeded"
    assert res.t.size == 1 and res.nfev == 0
    chunked, whole = Decay(chunk=3), Decay()
    a, b = _drive(chunked, max_wall_time=1e9), _drive(whole)
    assert all(c for _, c in chunked.calls) and len(chunked.calls) == 67     # 200 samples, 3 a stretch
    np.testing.assert_array_equal(a.q, b.q)


@pytest.mark.parametrize("stop, status", [("diverged at t = 1 s: q[0] = 1e+07", "diverged"),
                                          ("failed at t = 1 s: a singular matrix", "failed")])
def test_a_stop_keeps_what_was_computed(stop, status):
    loop = Decay(stop_at=100, stop=stop)
    seen: list[str] = []
    handler = logging.Handler(logging.WARNING)
    handler.emit = lambda record: seen.append(record.getMessage())     # the logger may not propagate
    driver.log.addHandler(handler)
    try:
        res = _drive(loop)
    finally:
        driver.log.removeHandler(handler)
    assert res.status == status and res.message == stop and res.t.size == 100
    np.testing.assert_allclose(res.q[:, 0], np.exp(-loop.grid[:100]), rtol=0, atol=0)
    assert seen == ["simulation stopped: " + stop]


# ------------------------------------------------------------------ every path goes through it
PATHS = [("reference", None, "PythonLoop"), ("fast", None, "CompiledLoop"), ("reference", 200.0, "SampledLoop"),
         ("fast", 200.0, "SampledLoop")]


@pytest.mark.parametrize("backend, rate, kind", PATHS)
def test_simulate_hands_every_path_to_the_driver(backend, rate, kind, monkeypatch):
    # loops other files compile anyway: case1-z1's improved controller (test_fast's, among others)
    # and, sampled at 200 Hz, with the rule's gains (test_traction's: the table's are unstable there)
    over = {"sim.t_final": 0.5, "sim.dt": 0.005}
    if rate is not None:
        over.update({"sim.control_rate": rate, "improved.K1": "rule", "improved.Gamma": "rule"})
    plant, ctrl, ref, kw = load_scenario("case1-z1", over).build("improved")
    seen = []
    real = driver.drive

    def spy(loop, **k):
        seen.append(type(loop).__name__)
        return real(loop, **k)

    sim_mod = sys.modules["mobman.sim.simulate"]       # the module (mobman.sim.simulate is the function)
    monkeypatch.setattr(sim_mod, "drive", spy)
    p = Progress()
    res = simulate(plant, ctrl, ref, backend=backend, progress=p, **kw)
    assert seen == [kind] and res.success and res.metadata["backend"] == backend
    assert len(p.times) == 100 and p.times[-1] == pytest.approx(0.5)
    ts = [t for t, _ in p.samples]
    np.testing.assert_allclose(ts, res.t[1 + np.arange(100)], rtol=0, atol=1e-12)
