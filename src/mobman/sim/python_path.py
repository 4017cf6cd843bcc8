"""The continuous closed loop on the Python path (:class:`PythonLoop`, a
:class:`mobman.sim.driver.Loop`): the closed-loop right-hand side (:func:`closed_loop_rhs`: the
controller, the effects and the ideal plant's law), integrated by fixed-step RK4, ROS34PW2 (the
compiled path's kernel run as Python) or scipy's methods in stretches the driver asks for, with
the budgets and the state check that stop them (:func:`_guarded`, :class:`_Stop`)."""

from __future__ import annotations

import math
import time
from typing import Any, Callable

import numpy as np

from mobman.numerics.status import DIVERGED, SINGULAR, Diverged, numeric_failure, state_name
from mobman.plants.ode import check_state, ode_rhs
from mobman.sim.arguments import Integrator
from mobman.sim.effects import Effects
from mobman.sim.result import SimResult

__all__ = ["PythonLoop", "closed_loop_rhs", "state_check"]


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


def closed_loop_rhs(plant: Any, controller: Any, reference: Any, *,
                    plant_params: np.ndarray | None = None, bound: float = 1e6,
                    counter: list[int] | None = None, effects: Effects | None = None
                    ) -> Callable[[float, np.ndarray], np.ndarray]:
    """The closed-loop right-hand side f(t, x) with x = [q, eta, z].

    With ``effects``, the controller sees noisy measurements, its actuator torques are
    saturated, and disturbance torques are added before they reach the plant.
    """
    nq, ne = plant.nq, plant.n_eta
    p = plant.parameter_vector() if plant_params is None else np.asarray(plant_params, float)
    check = state_check(nq, ne, bound)

    work = np.zeros(ne * (ne + 2) + 4)

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        if counter is not None:
            counter[0] += 1
        check(t, x)
        q, eta, z = x[:nq], x[nq:nq + ne], x[nq + ne:]
        if effects is None:
            out = controller(t, q, eta, z, reference(t))
            tau_bar = out.tau_bar
        else:
            qm, em = effects.measure(t, q, eta)
            out = controller(t, qm, em, z, reference(t))
            tau_bar = effects.actuate(t, plant.reduced_input_map(q), out.tau_bar)[1]
        mbar, cbar, gbar = plant.reduced_dynamics(q, eta, p)
        eta = np.ascontiguousarray(eta, dtype=float)
        xdot = np.empty(nq + ne + np.size(out.z_dot))
        code = ode_rhs(plant.constraint_basis(q), eta, mbar, np.ascontiguousarray(cbar @ eta + gbar, dtype=float),
                       np.ascontiguousarray(tau_bar, dtype=float), np.ascontiguousarray(out.z_dot, dtype=float),
                       xdot, work)
        if code != 0:
            raise np.linalg.LinAlgError("Singular matrix")
        return xdot

    return rhs


def state_check(nq: int, ne: int, bound: float) -> Callable[[float, np.ndarray], None]:
    """A function raising :class:`Diverged`, naming the quantity, for a non-finite or
    out-of-bounds closed-loop state x = [q, eta, z]."""
    name = _state_name(nq, ne)
    W = np.zeros(3)

    def check(t: float, x: np.ndarray) -> None:
        if not check_state(float(t), np.ascontiguousarray(x, dtype=float), float(bound), W):
            raise Diverged(t, f"{name(int(W[1]))} = {W[2]:.6g}")

    return check


def _state_name(nq: int, ne: int) -> Callable[[int], str]:
    """Index of x = [q, eta, z] -> its name as :func:`state_check` words it (``eta[1]``)."""
    def name(i: int) -> str:
        return state_name(i, nq, ne)

    return name








class PythonLoop:
    """The continuous closed loop of :func:`mobman.sim.simulate` on the Python path, advanced by
    the checked arguments' integrator in the stretches :func:`mobman.sim.driver.drive` asks for.

    Parameters
    ----------
    plant : Model
        The ideal plant.
    controller, reference : Any
    a : dict
        The checked arguments (:func:`mobman.sim.arguments.check_arguments`).
    effects : Effects or None
    """

    backend = "reference"

    def __init__(self, plant: Any, controller: Any, reference: Any, a: dict, effects: Any) -> None:
        if effects is not None and not effects.active:
            effects = None
        self.plant, self.controller, self.reference, self.effects = plant, controller, reference, effects
        nq, ne = plant.nq, plant.n_eta
        n = a["n_samples"]
        self.grid = np.linspace(0.0, (n - 1) * a["dt"], n)
        self.xs = np.empty((n, a["x0"].size))
        self.xs[0] = a["x0"]
        self.message = ""
        self._counter = [0]
        rhs = closed_loop_rhs(plant, controller, reference, plant_params=a["p_plant"], bound=a["bound"],
                              counter=self._counter, effects=effects)
        self.rhs = _guarded(rhs, self._counter, a["max_nfev"], a["max_wall_time"], time.perf_counter())
        self.check = state_check(nq, ne, a["bound"])
        self.names = _state_name(nq, ne)
        self.a = a
        self._stepper = _STEPPERS[a["method"]](self)

    @property
    def evaluations(self) -> int:
        """Right-hand-side calls so far."""
        return self._counter[0]

    def start(self) -> int:
        """At t = 0: the initial state is output sample 0."""
        return 1

    def advance(self, target: int, chunked: bool) -> int:
        """Integrate until ``target`` samples are done or the run stops (``message``); the
        right-hand side reads the wall-time budget itself, so ``chunked`` changes nothing."""
        return self._stepper.advance(target)

    def time(self) -> float:
        """The time the integrator reached, s."""
        return self._stepper.t

    def state(self, k: int) -> np.ndarray:
        """Output sample k's state [q, eta, z]."""
        return self.xs[k]

    def finish(self, n: int) -> tuple[SimResult, str]:
        """The result of the first n samples (the controller evaluated at each)."""
        return _assemble(self.plant, self.controller, self.reference, self.grid[:n], self.xs[:n], self.effects)

    def describe(self, metadata: dict) -> None:
        """Nothing beyond the driver's metadata."""


class _Rk4:
    """Fixed-step RK4, ``substeps`` steps per output interval."""

    def __init__(self, loop: PythonLoop) -> None:
        self.loop, self.k, self.t = loop, 1, 0.0
        self.x = loop.xs[0].copy()

    def advance(self, target: int) -> int:
        L = self.loop
        rhs, check, grid, sub = L.rhs, L.check, L.grid, L.a["substeps"]
        x = self.x
        while self.k < target:
            k = self.k
            h = (grid[k] - grid[k - 1]) / sub
            t = grid[k - 1]
            try:
                for _ in range(sub):
                    k1 = rhs(t, x)
                    k2 = rhs(t + h / 2, x + h / 2 * k1)
                    k3 = rhs(t + h / 2, x + h / 2 * k2)
                    k4 = rhs(t + h, x + h * k3)
                    x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
                    t += h
                    check(t, x)
            except Diverged as exc:
                L.message, self.t = str(exc), t
                return k
            except _Stop as exc:
                L.message, self.t = exc.message(t), t
                return k
            L.xs[k] = x
            self.x, self.k, self.t = x, k + 1, float(grid[k])
        return self.k


class _Scipy:
    """scipy's solver stepped by hand, filling the grid from its dense output as it goes, so
    that a divergence or a budget stop keeps every grid sample reached before it.

    An accepted step shorter than ``min_step * max(1, |t|)`` stops the run, except the first
    step after a (re)start (the initial step is a guess, not the error control's choice) and a
    step ending at the final time. A trial step that meets a divergence is retried from the last
    accepted state with shorter steps until the divergence is located within one output
    interval.
    """

    def __init__(self, loop: PythonLoop) -> None:
        from scipy.integrate import DOP853, LSODA, RK45  # noqa: I001

        a = loop.a
        self.loop, self.k, self.t = loop, 1, 0.0
        self.cls = {"RK45": RK45, "DOP853": DOP853, "LSODA": LSODA}[a["method"].value]
        self.cap = a["max_step"]
        self.solver = None
        self.n_acc = 0                      # accepted steps since the last (re)start

    def _restart(self, t: float, y: np.ndarray) -> bool:
        L, a = self.loop, self.loop.a
        try:
            self.solver = self.cls(L.rhs, t, y, float(L.grid[-1]), rtol=a["rtol"], atol=a["atol"], max_step=self.cap)
        except Diverged as exc:
            L.message = str(exc)
            return False
        except _Stop as exc:
            L.message = exc.message(float(t))
            return False
        self.n_acc = 0
        return True

    def advance(self, target: int) -> int:
        L, a = self.loop, self.loop.a
        grid, xs, check = L.grid, L.xs, L.check
        if self.solver is None and not self._restart(float(grid[0]), xs[0]):
            return self.k
        dt = float(grid[1] - grid[0]) if grid.size > 1 else 1.0
        t_end = float(grid[-1])
        method = a["method"].value
        while self.k < target:
            solver = self.solver
            t_old, y_old = solver.t, solver.y.copy()
            try:
                msg = solver.step()
                if solver.status == "failed":
                    L.message = f"failed at t = {solver.t:.6g} s: {method}: {msg}"
                    return self.k
                t_new = self.t = float(solver.t)
                if grid[self.k] <= t_new:
                    dense = solver.dense_output()
                    while self.k < grid.size and grid[self.k] <= t_new + 1e-12 * max(1.0, abs(t_new)):
                        x = dense(grid[self.k])
                        check(float(grid[self.k]), x)
                        xs[self.k] = x
                        self.k += 1
                h, smallest = t_new - t_old, a["min_step"] * max(1.0, abs(t_new))
                if self.n_acc > 0 and t_new != t_end and h < smallest:
                    L.message = (f"failed at t = {t_new:.6g} s: step size {h:.3g} s below the smallest "
                                 f"step {smallest:.3g} s (min_step)")
                    return self.k
                self.n_acc += 1
            except Diverged as exc:
                span = exc.t - t_old
                if span > dt and np.isfinite(span):
                    self.cap = min(self.cap, max(span / 4, dt / 4))
                    if not self._restart(t_old, y_old):
                        return self.k
                    continue
                L.message = str(exc)
                return self.k
            except _Stop as exc:
                L.message = exc.message(float(t_old))
                return self.k
        return self.k


class _Ros34pw2:
    """ROS34PW2: the compiled path's kernel run as Python (its py_func) with the closed loop's
    Python right-hand side, through :class:`mobman.sim.integrators.drive.Adaptive`."""

    def __init__(self, loop: PythonLoop) -> None:
        from mobman.sim.integrators.core import N_INFO
        from mobman.sim.integrators.drive import Adaptive
        from mobman.sim.integrators.rosenbrock import ros34pw2_python

        a = loop.a
        self.loop = loop
        self.last: BaseException | None = None
        rhs = loop.rhs

        def prhs(t: float, x: np.ndarray, P: np.ndarray, W: np.ndarray, out: np.ndarray) -> int:
            try:
                out[:] = rhs(t, x)
            except Diverged as exc:
                self.last = exc
                W[0], W[1], W[2] = exc.t, -1.0, math.nan
                return DIVERGED
            except _Stop as exc:   # the path's budget or numeric stop: a failed run
                self.last = exc
                return SINGULAR
            self.last = None
            return 0

        self.info = np.zeros(N_INFO)
        self.run = Adaptive(ros34pw2_python, prhs, loop.grid, loop.xs, self.info, rtol=a["rtol"], atol=a["atol"],
                            bound=a["bound"], P=np.zeros(1), W=np.zeros(3), max_step=a["max_step"],
                            max_nfev=a["max_nfev"], min_step=a["min_step"])

    @property
    def t(self) -> float:
        return self.run.t

    def advance(self, target: int) -> int:
        from mobman.sim.integrators.drive import stop_message

        k = self.run.advance(target)
        st, info, exc = int(self.info[1]), self.info, self.last
        if st == DIVERGED and info[3] >= 0:
            self.loop.message = f"diverged at t = {info[2]:.6g} s: {self.loop.names(int(info[3]))} = {info[4]:.6g}"
        elif st == DIVERGED:
            self.loop.message = str(exc)
        elif st == SINGULAR and exc is not None:
            self.loop.message = exc.message(float(info[5]))
        elif st != 0:
            self.loop.message = stop_message(info, self.loop.a["max_nfev"])
        return k


_STEPPERS = {Integrator.RK4: _Rk4, Integrator.ROS34PW2: _Ros34pw2, Integrator.RK45: _Scipy,
             Integrator.DOP853: _Scipy, Integrator.LSODA: _Scipy}
assert set(_STEPPERS) == set(Integrator)

def _assemble(plant: Any, controller: Any, reference: Any, t: np.ndarray, xs: np.ndarray,
              effects: Effects | None) -> tuple[SimResult, str]:
    """The result's arrays on the samples (t, xs), and "" or the message of a stop.

    A controller that raises ValueError, LinAlgError or an ArithmeticError at a sample
    leaves that sample's controller outputs zero (e.g. a singular map at the last state);
    :class:`Diverged`, a LinAlgError or an ArithmeticError elsewhere (reference, effects,
    plant) ends the result before that sample, with a "diverged" or "failed" message.
    """
    nq, ne = plant.nq, plant.n_eta
    N = t.size
    eta_c = np.zeros((N, ne))
    eta_c_dot = np.zeros((N, ne))
    tau_bar = np.zeros((N, ne))
    tau = np.zeros((N, ne))
    ee = np.zeros((N, 3))
    ee_d = np.full((N, 3), np.nan)
    bv = np.zeros((N, 2))
    bv_d = np.full((N, 2), np.nan)
    zeta, zeta_d = [], []
    msg = ""
    for k in range(N):
        try:
            ref = reference(t[k])
            qm, em = (xs[k, :nq], xs[k, nq:nq + ne]) if effects is None else effects.measure(
                t[k], xs[k, :nq], xs[k, nq:nq + ne])
            try:
                out = controller(t[k], qm, em, xs[k, nq + ne:], ref)
            except (ValueError, np.linalg.LinAlgError, ArithmeticError):  # e.g. a singular map at the last state
                out = None
            q_k, eta_k = xs[k, :nq], xs[k, nq:nq + ne]
            hb = plant.reduced_input_map(q_k)
            h = plant.constraint_basis(q_k)
            tb_k = out.tau_bar if out is not None else np.zeros(ne)
            if effects is not None:   # the saturated actuator torques and what they give
                tau_k = effects.actuate(t[k], hb, tb_k)[0]
                tb_k = hb @ tau_k
            else:
                tau_k = Effects().actuate(t[k], hb, tb_k)[0]
            ee_k = plant.ee_position(q_k)
        except Diverged as exc:
            N, msg = k, str(exc)
            break
        except (np.linalg.LinAlgError, ArithmeticError) as exc:
            N, msg = k, f"failed at t = {t[k]:.6g} s: {numeric_failure(exc)}"
            break
        if out is not None:
            eta_c[k], eta_c_dot[k] = out.eta_c, out.eta_c_dot
            zeta.append(out.zeta)
            zeta_d.append(out.zeta_d)
        tau_bar[k], tau[k], ee[k], ee_d[k] = tb_k, tau_k, ee_k, ref.ee
        bv[k] = h[:2] @ eta_k
        bv_d[k] = ref.base_vel
    t, xs = t[:N], xs[:N]
    eta_c, eta_c_dot, tau_bar, tau, ee, ee_d, bv, bv_d = (a[:N] for a in (eta_c, eta_c_dot, tau_bar, tau, ee, ee_d,
                                                                          bv, bv_d))
    q, eta, z = xs[:, :nq], xs[:, nq:nq + ne], xs[:, nq + ne:]
    width = max((zz.size for zz in zeta), default=0)
    zeta_arr = np.full((N, width), np.nan)
    zeta_d_arr = np.full((N, width), np.nan)
    for k, (zz, zd) in enumerate(zip(zeta[:N], zeta_d[:N])):
        if zz.size == width:
            zeta_arr[k], zeta_d_arr[k] = zz, zd
    res = SimResult(t=t, q=q, eta=eta, eta_c=eta_c, eta_c_dot=eta_c_dot, tau=tau, tau_bar=tau_bar, p_hat=z,
                    ee=ee, ee_d=ee_d, base_vel=bv, base_vel_d=bv_d, zeta=zeta_arr, zeta_d=zeta_d_arr)
    return res, msg
