"""The Python path's integrator runs of :func:`mobman.sim.simulate` (fixed-step RK4, ROS34PW2,
scipy's methods) over the output grid, with the budgets and the state check that stop them
(:func:`_guarded`, :class:`_Stop`); ``_PYTHON_PATH`` maps each :class:`Integrator` to its run."""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from mobman.numerics.status import Diverged, numeric_failure
from mobman.sim.arguments import MIN_STEP, Integrator
from mobman.sim.hooks import sample_hook


class _Stop(Exception):
    """Raised by the guarded right-hand side (:func:`_guarded`): a budget is exhausted or the
    closed loop met a singular matrix or an arithmetic error. ``t`` is the time of the
    failing call (None: the integrator reports the time it had reached)."""

    def __init__(self, what: str, t: float | None = None) -> None:
        super().__init__(what)
        self.what = what
        self.t = t

    def message(self, t_now: float) -> str:
        t = t_now if self.t is None else self.t
        return f"failed at t = {t:.6g} s: {self.what}"


def _guarded(rhs: Callable, counter: list[int], max_nfev: int, max_wall_time: float | None,
             t_start: float) -> Callable[[float, np.ndarray], np.ndarray]:
    """``rhs`` under the run's budget: before each call, stop (:class:`_Stop`) when
    ``max_nfev`` calls were made or ``max_wall_time`` seconds passed since ``t_start``;
    a LinAlgError, ArithmeticError or ValueError of the call (the controller at a state it
    cannot handle: a singular zeta map or exact inverse, a missing reference row) becomes a
    :class:`_Stop` at its time: a failed run, with its message, not an exception."""
    nfev_msg = f"{max_nfev:,} right-hand-side evaluations (max_nfev) reached"
    wall_msg = f"wall time {max_wall_time:g} s (max_wall_time) exceeded" if max_wall_time is not None else ""
    clock = time.perf_counter

    def f(t: float, x: np.ndarray) -> np.ndarray:
        if counter[0] >= max_nfev:
            raise _Stop(nfev_msg)
        if max_wall_time is not None and clock() - t_start > max_wall_time:
            raise _Stop(wall_msg)
        try:
            return rhs(t, x)
        except (np.linalg.LinAlgError, ArithmeticError) as exc:
            raise _Stop(numeric_failure(exc), float(t)) from None
        except ValueError as exc:   # the controller at a state it cannot handle (a singular map, ...)
            raise _Stop(str(exc).strip().splitlines()[0] if str(exc).strip() else "ValueError", float(t)) from None

    return f


def _rk4(rhs, x0: np.ndarray, grid: np.ndarray, substeps: int, progress, check
         ) -> tuple[np.ndarray, int, str]:
    xs = np.empty((grid.size, x0.size))
    xs[0] = x0
    x = x0.copy()
    sample = sample_hook(progress)
    for k in range(grid.size - 1):
        h = (grid[k + 1] - grid[k]) / substeps
        t = grid[k]
        try:
            for _ in range(substeps):
                k1 = rhs(t, x)
                k2 = rhs(t + h / 2, x + h / 2 * k1)
                k3 = rhs(t + h / 2, x + h / 2 * k2)
                k4 = rhs(t + h, x + h * k3)
                x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
                t += h
                check(t, x)
        except Diverged as exc:
            return xs[:k + 1], k + 1, str(exc)
        except _Stop as exc:
            return xs[:k + 1], k + 1, exc.message(t)
        xs[k + 1] = x
        if progress is not None and k % 50 == 0:
            progress(grid[k + 1])
            if sample is not None:
                sample(float(grid[k + 1]), xs[k + 1])
    return xs, grid.size, ""


def _scipy(rhs, x0, grid, method, rtol, atol, max_step, progress, check, min_step: float = MIN_STEP
           ) -> tuple[np.ndarray, int, str]:
    """Step scipy's solver by hand, filling the grid from its dense output as it goes, so
    that a divergence or a budget stop keeps every grid sample reached before it.

    An accepted step shorter than ``min_step * max(1, |t|)`` stops the run, except the
    first step after a (re)start (the initial step is a guess, not the error control's
    choice) and a step ending at the final time.
    """
    from scipy.integrate import DOP853, LSODA, RK45  # noqa: I001

    solver_cls = {"RK45": RK45, "DOP853": DOP853, "LSODA": LSODA}[method]
    xs = np.empty((grid.size, x0.size))
    xs[0] = x0
    dt = float(grid[1] - grid[0]) if grid.size > 1 else 1.0
    t_end = float(grid[-1])
    k = 1
    try:
        solver = solver_cls(rhs, grid[0], x0, t_end, rtol=rtol, atol=atol, max_step=max_step)
    except Diverged as exc:
        return xs[:1], 1, str(exc)
    except _Stop as exc:
        return xs[:1], 1, exc.message(float(grid[0]))
    cap = max_step
    n_acc = 0                      # accepted steps since the last (re)start
    sample = sample_hook(progress)
    while k < grid.size:
        t_old, y_old = solver.t, solver.y.copy()
        try:
            msg = solver.step()
            if solver.status == "failed":
                return xs[:k], k, f"failed at t = {solver.t:.6g} s: {method}: {msg}"
            t_new = solver.t
            if grid[k] <= t_new:
                dense = solver.dense_output()
                while k < grid.size and grid[k] <= t_new + 1e-12 * max(1.0, abs(t_new)):
                    x = dense(grid[k])
                    check(float(grid[k]), x)
                    xs[k] = x
                    k += 1
                if progress is not None:
                    progress(float(t_new))
                    if sample is not None:
                        sample(float(grid[k - 1]), xs[k - 1])
            h, smallest = t_new - t_old, min_step * max(1.0, abs(t_new))
            if n_acc > 0 and t_new != t_end and h < smallest:
                return xs[:k], k, (f"failed at t = {t_new:.6g} s: step size {h:.3g} s below the smallest "
                                   f"step {smallest:.3g} s (min_step)")
            n_acc += 1
        except Diverged as exc:
            # a trial step hit the divergence: retry from the last accepted state with
            # shorter steps until the divergence is located within one output interval
            span = exc.t - t_old
            if span > dt and np.isfinite(span):
                cap = min(cap, max(span / 4, dt / 4))
                try:
                    solver = solver_cls(rhs, t_old, y_old, t_end, rtol=rtol, atol=atol, max_step=cap)
                except Diverged as exc2:
                    return xs[:k], k, str(exc2)
                except _Stop as exc2:
                    return xs[:k], k, exc2.message(float(t_old))
                n_acc = 0
                continue
            return xs[:k], k, str(exc)
        except _Stop as exc:
            return xs[:k], k, exc.message(float(t_old))
    return xs, grid.size, ""


def _run_rk4(rhs, x0, grid, a, progress, check, names) -> tuple[np.ndarray, int, str]:
    return _rk4(rhs, x0, grid, a["substeps"], progress, check)


def _run_ros34pw2(rhs, x0, grid, a, progress, check, names) -> tuple[np.ndarray, int, str]:
    from mobman.sim.integrators import drive as stiff_drive    # the compiled path's kernel, run as Python

    xs, n_ok, msg, _ = stiff_drive.run_python(rhs, x0, grid, rtol=a["rtol"], atol=a["atol"], bound=a["bound"],
                                              max_step=a["max_step"], max_nfev=a["max_nfev"],
                                              min_step=a["min_step"], names=names, progress=progress)
    return xs, n_ok, msg


def _run_scipy(rhs, x0, grid, a, progress, check, names) -> tuple[np.ndarray, int, str]:
    return _scipy(rhs, x0, grid, a["method"].value, a["rtol"], a["atol"], a["max_step"], progress, check,
                  a["min_step"])


#: The Python path's runner of each integrator: (rhs, x0, grid, checked arguments, progress,
#: state check, state names) -> (states, samples done, "" or the stop message).
_PYTHON_PATH = {Integrator.RK4: _run_rk4, Integrator.ROS34PW2: _run_ros34pw2, Integrator.RK45: _run_scipy,
                Integrator.DOP853: _run_scipy, Integrator.LSODA: _run_scipy}
assert set(_PYTHON_PATH) == set(Integrator)
