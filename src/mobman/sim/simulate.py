"""simulate(): plant with true parameters + controller with its own model + reference.

The closed-loop state is x = [q, eta, z] (z: controller state such as p_hat). The plant
integrates Mbar(q) eta_dot = tau_bar - Cbar eta - Gbar with its own parameters; the
controller is called with (t, q, eta, z, reference(t)) only. Output is on a uniform
grid. A run that produces a non-finite or out-of-bounds state stops with status
"diverged", the time and the quantity, and keeps what it had computed.
"""

from __future__ import annotations

import logging
import time
from typing import Any, Callable

import numpy as np

from mobman.control.base import Controller
from mobman.model import Model
from mobman.reference import Reference
from mobman.sim.effects import Effects
from mobman.sim.result import SimResult

__all__ = ["simulate", "INTEGRATORS", "closed_loop_rhs", "Diverged"]

log = logging.getLogger(__name__)

INTEGRATORS = {
    "RK45": "scipy solve_ivp RK45 (Dormand-Prince 5(4), MATLAB's ode45)",
    "DOP853": "scipy solve_ivp DOP853 (Dormand-Prince 8(5,3))",
    "LSODA": "scipy solve_ivp LSODA (Adams/BDF switching)",
    "RK4": "classical fixed-step Runge-Kutta 4, step = dt / substeps",
}


class Diverged(Exception):
    """Raised inside the right-hand side when the state leaves sane bounds."""

    def __init__(self, t: float, what: str) -> None:
        super().__init__(f"diverged at t = {t:.6g} s: {what}")
        self.t = t
        self.what = what


def closed_loop_rhs(plant: Model, controller: Controller, reference: Reference, *,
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
            hbt = plant.constraint_basis(q).T @ plant.input_matrix(q)
            tau_bar = hbt @ effects.actuate(t, np.linalg.solve(hbt, out.tau_bar))[1]
        mbar, cbar, gbar = plant.reduced_dynamics(q, eta, p)
        eta_dot = np.linalg.solve(mbar, tau_bar - cbar @ eta - gbar)
        return np.concatenate([plant.constraint_basis(q) @ eta, eta_dot, out.z_dot])

    return rhs


def state_check(nq: int, ne: int, bound: float) -> Callable[[float, np.ndarray], None]:
    """A function raising :class:`Diverged`, naming the quantity, for a non-finite or
    out-of-bounds closed-loop state x = [q, eta, z]."""
    names = ("q", "eta", "z")

    def check(t: float, x: np.ndarray) -> None:
        if np.all(np.isfinite(x)) and (x.size == 0 or float(np.max(np.abs(x))) <= bound):
            return
        bad = int(np.argmax(~np.isfinite(x) | (np.abs(x) > bound)))
        part = 0 if bad < nq else (1 if bad < nq + ne else 2)
        off = (0, nq, nq + ne)[part]
        raise Diverged(t, f"{names[part]}[{bad - off}] = {x[bad]:.6g}")

    return check


def _rk4(rhs, x0: np.ndarray, grid: np.ndarray, substeps: int, progress, check
         ) -> tuple[np.ndarray, int, str]:
    xs = np.empty((grid.size, x0.size))
    xs[0] = x0
    x = x0.copy()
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
        xs[k + 1] = x
        if progress is not None and k % 50 == 0:
            progress(grid[k + 1])
    return xs, grid.size, ""


def _scipy(rhs, x0, grid, method, rtol, atol, max_step, progress, check
           ) -> tuple[np.ndarray, int, str]:
    """Step scipy's solver by hand, filling the grid from its dense output as it goes, so
    that a divergence keeps every grid sample reached before it."""
    from scipy.integrate import DOP853, LSODA, RK45  # noqa: I001

    solver_cls = {"RK45": RK45, "DOP853": DOP853, "LSODA": LSODA}[method]
    xs = np.empty((grid.size, x0.size))
    xs[0] = x0
    dt = float(grid[1] - grid[0]) if grid.size > 1 else 1.0
    k = 1
    solver = solver_cls(rhs, grid[0], x0, grid[-1], rtol=rtol, atol=atol, max_step=max_step)
    cap = max_step
    while k < grid.size:
        t_old, y_old = solver.t, solver.y.copy()
        try:
            msg = solver.step()
            if solver.status == "failed":
                return xs[:k], k, f"integrator failed at t = {solver.t:.6g} s: {msg}"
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
        except Diverged as exc:
            # a trial step hit the divergence: retry from the last accepted state with
            # shorter steps until the divergence is located within one output interval
            span = exc.t - t_old
            if span > dt and np.isfinite(span):
                cap = min(cap, max(span / 4, dt / 4))
                solver = solver_cls(rhs, t_old, y_old, grid[-1], rtol=rtol, atol=atol, max_step=cap)
                continue
            return xs[:k], k, str(exc)
    return xs, grid.size, ""


def simulate(plant: Model, controller: Controller, reference: Reference, *, q0: Any, eta0: Any = None,
             t_final: float, dt: float = 0.01, method: str = "RK45", rtol: float = 1e-6,
             atol: float = 1e-9, max_step: float = np.inf, substeps: int = 1,
             plant_params: Any = None, bound: float = 1e6, metadata: dict | None = None,
             effects: Effects | None = None, progress: Callable[[float], None] | None = None,
             backend: str = "auto") -> SimResult:
    """Simulate the closed loop.

    Parameters
    ----------
    plant : Model
        The plant's model; its parameter vector (or ``plant_params``) is the truth.
    controller : Controller
        Sees only (t, q, eta, its state z, reference sample).
    reference : Reference
    q0, eta0 : array_like
        Initial coordinates (nq,) and reduced velocities (n_eta,; default zero).
    t_final, dt : float
        Final time and output grid spacing (s).
    method : {"RK45", "DOP853", "LSODA", "RK4"}
    rtol, atol, max_step : float
        solve_ivp tolerances and maximum step (adaptive methods).
    substeps : int
        RK4 steps per output interval.
    plant_params : array_like, optional
        Standard parameters of the plant (default: the plant model's robot).
    bound : float
        A state entry beyond this magnitude counts as divergence.
    metadata : dict, optional
        Extra metadata stored in the result.
    effects : Effects, optional
        Disturbance torques, sensor noise and actuator saturation.
    progress : callable, optional
        Called with the simulated time as the run advances (for progress bars).
    backend : {"auto", "fast", "reference"}
        "auto" (default) uses the compiled fast path (:mod:`mobman.fast`) where it
        supports the controller, integrator and options, and this Python path otherwise;
        "fast" requires the fast path; "reference" forces this path. ``MOBMAN_FAST=0``
        in the environment disables the fast path.

    Returns
    -------
    SimResult
    """
    if method not in INTEGRATORS:
        raise ValueError(f"method: expected one of {', '.join(INTEGRATORS)}, got {method!r}")
    if not (np.isfinite(t_final) and t_final > 0):
        raise ValueError(f"t_final: expected a positive number, got {t_final}")
    if not (np.isfinite(dt) and 0 < dt <= t_final):
        raise ValueError(f"dt: expected a number in (0, t_final], got {dt}")
    if int(substeps) < 1:
        raise ValueError(f"substeps: expected an integer >= 1, got {substeps}")
    if backend not in ("auto", "fast", "reference"):
        raise ValueError(f"backend: expected 'auto', 'fast' or 'reference', got {backend!r}")
    if backend != "reference":
        from mobman.fast import try_simulate

        res = try_simulate(plant, controller, reference, q0=q0, eta0=eta0, t_final=t_final, dt=dt, method=method,
                           rtol=rtol, atol=atol, max_step=max_step, substeps=substeps, plant_params=plant_params,
                           bound=bound, metadata=metadata, effects=effects, progress=progress,
                           require=backend == "fast")
        if res is not None:
            res.metadata["backend"] = "fast"
            return res
    nq, ne = plant.nq, plant.n_eta
    q0 = plant._vec(q0, "q0", nq)
    eta0 = np.zeros(ne) if eta0 is None else plant._vec(eta0, "eta0", ne)
    p_plant = plant.parameter_vector() if plant_params is None else plant._vec(plant_params, "plant_params", plant.n_p)
    z0 = np.asarray(controller.initial_state(), float)
    x0 = np.concatenate([q0, eta0, z0])
    n_steps = int(round(t_final / dt))
    grid = np.linspace(0.0, n_steps * dt, n_steps + 1)
    counter = [0]
    if effects is not None and not effects.active:
        effects = None
    rhs = closed_loop_rhs(plant, controller, reference, plant_params=p_plant, bound=bound, counter=counter,
                          effects=effects)
    t0 = time.perf_counter()
    check = state_check(nq, ne, bound)
    if method == "RK4":
        xs, n_ok, msg = _rk4(rhs, x0, grid, int(substeps), progress, check)
    else:
        xs, n_ok, msg = _scipy(rhs, x0, grid, method, rtol, atol, max_step, progress, check)
    wall = time.perf_counter() - t0
    status = "success" if not msg else ("diverged" if msg.startswith("diverged") else "failed")
    if msg:
        log.warning("simulation stopped: %s", msg)
    res = _assemble(plant, controller, reference, grid[:n_ok], xs[:n_ok], effects)
    res.status, res.message = status, msg or f"reached t = {grid[n_ok - 1]:.6g} s"
    res.nfev, res.wall_time = counter[0], wall
    res.metadata = run_metadata(controller, effects, metadata, method=method, rtol=rtol, atol=atol, dt=dt,
                                substeps=substeps, max_step=max_step, t_final=t_final)
    res.metadata["backend"] = "reference"
    return res


def run_metadata(controller: Any, effects: Effects | None, metadata: dict | None, *, method: str, rtol: Any,
                 atol: Any, dt: float, substeps: int, max_step: float, t_final: float) -> dict:
    """The metadata of a run (integrator, controller, effects, the caller's ``metadata``), the
    same for both backends."""
    out = {"integrator": {"method": method, "rtol": rtol, "atol": atol, "dt": dt, "substeps": int(substeps),
                          "max_step": None if np.isinf(max_step) else max_step},
           "controller": controller.describe(), "t_final": t_final,
           "effects": effects.describe() if effects is not None else {}, **(metadata or {})}
    if hasattr(controller, "parameter_names"):
        out["parameter_names"] = controller.parameter_names()
    return out


def _assemble(plant: Model, controller: Controller, reference: Reference, t: np.ndarray, xs: np.ndarray,
              effects: Effects | None) -> SimResult:
    nq, ne = plant.nq, plant.n_eta
    N = t.size
    q, eta, z = xs[:, :nq], xs[:, nq:nq + ne], xs[:, nq + ne:]
    eta_c = np.zeros((N, ne))
    eta_c_dot = np.zeros((N, ne))
    tau_bar = np.zeros((N, ne))
    tau = np.zeros((N, ne))
    ee = np.zeros((N, 3))
    ee_d = np.full((N, 3), np.nan)
    bv = np.zeros((N, 2))
    bv_d = np.full((N, 2), np.nan)
    zeta, zeta_d = [], []
    for k in range(N):
        ref = reference(t[k])
        qm, em = (q[k], eta[k]) if effects is None else effects.measure(t[k], q[k], eta[k])
        try:
            out = controller(t[k], qm, em, z[k], ref)
        except (ValueError, np.linalg.LinAlgError):  # e.g. a singular map at the last state
            out = None
        if out is not None:
            eta_c[k], eta_c_dot[k], tau_bar[k] = out.eta_c, out.eta_c_dot, out.tau_bar
            zeta.append(out.zeta)
            zeta_d.append(out.zeta_d)
        hb = plant.input_matrix(q[k])
        h = plant.constraint_basis(q[k])
        tau[k] = np.linalg.solve(h.T @ hb, tau_bar[k])
        if effects is not None:
            tau[k] = effects.actuate(t[k], tau[k])[0]
            tau_bar[k] = h.T @ hb @ tau[k]
        ee[k] = plant.ee_position(q[k])
        ee_d[k] = ref.ee
        bv[k] = h[:2] @ eta[k]
        bv_d[k] = ref.base_vel
    width = max((zz.size for zz in zeta), default=0)
    zeta_arr = np.full((N, width), np.nan)
    zeta_d_arr = np.full((N, width), np.nan)
    for k, (zz, zd) in enumerate(zip(zeta, zeta_d)):
        if zz.size == width:
            zeta_arr[k], zeta_d_arr[k] = zz, zd
    return SimResult(t=t, q=q, eta=eta, eta_c=eta_c, eta_c_dot=eta_c_dot, tau=tau, tau_bar=tau_bar, p_hat=z,
                     ee=ee, ee_d=ee_d, base_vel=bv, base_vel_d=bv_d, zeta=zeta_arr, zeta_d=zeta_d_arr)
