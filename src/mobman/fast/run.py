"""The compiled back end of :func:`mobman.sim.simulate`: a checked run on the compiled loop.

:func:`try_simulate` has the semantics and output of :func:`mobman.sim.simulate` (same
SimResult fields, metadata, nfev counting right-hand-side calls, divergence handling)
and returns None where the fast path does not apply (see :mod:`mobman.fast`).
:func:`run_checked` is the back end registered as "fast" (:func:`register`): it drives the
integrators of :mod:`mobman.sim.integrators` (RK4, RK45 and ROS34PW2)
over the loop of :func:`mobman.fast.loop.get_loop` and assembles the SimResult.
"""

from __future__ import annotations

import logging
import os
import time
from typing import Any, Callable

import numpy as np

from mobman.fast.loop import FastLoop, _stop_message, get_loop
from mobman.sim.integrators.drive import WALL_CHUNK

__all__ = ["try_simulate", "run_checked", "register", "WALL_CHUNK"]

log = logging.getLogger(__name__)
_sim_log = logging.getLogger("mobman.sim.simulate")


def try_simulate(plant, controller, reference, *, q0: Any, eta0: Any = None, t_final: float, dt: float = 0.01,
                 method: str = "RK45", rtol: float = 1e-6, atol: Any = 1e-9, max_step: float = np.inf,
                 substeps: int = 1, plant_params: Any = None, bound: float = 1e6, metadata: dict | None = None,
                 effects=None, progress: Callable[[float], None] | None = None, backend: str = "auto",
                 require: bool = False, max_nfev: int | None = None, max_wall_time: float | None = None,
                 min_step: float = 1e-12):
    """:func:`mobman.sim.simulate` on the compiled fast path; None where it does not apply.

    Parameters
    ----------
    plant, controller, reference, q0, eta0, t_final, dt, method, rtol, atol, max_step, substeps : Any
        As :func:`mobman.sim.simulate` takes them.
    plant_params, bound, metadata, effects, progress, max_nfev, max_wall_time, min_step : Any
        As :func:`mobman.sim.simulate` takes them: the same budget, ``max_nfev`` and
        ``min_step`` checked inside the compiled loops; with ``max_wall_time`` the kernels
        return to Python about every :data:`WALL_CHUNK` RHS calls (RK4: at the first output
        sample after that many) to read the clock, without it they run uninterrupted.
    backend : str
        Ignored.
    require : bool
        Raise a ValueError naming the reason instead of returning None.

    Returns
    -------
    SimResult or None
        None also for arguments simulate() rejects (so that simulate() reports them).
    """
    def no(reason: str):
        if require:
            raise ValueError(f"fast path: {reason}")
        log.debug("fast path not used: %s", reason)
        return None

    from mobman.sim.arguments import check_arguments

    # arguments simulate() rejects: let it report them
    try:
        a = check_arguments(plant, controller, q0=q0, eta0=eta0, t_final=t_final, dt=dt, method=method, rtol=rtol,
                            atol=atol, max_step=max_step, substeps=substeps, plant_params=plant_params, bound=bound,
                            max_nfev=max_nfev, max_wall_time=max_wall_time, min_step=min_step, metadata=metadata,
                            progress=progress, effects=effects)
    except (ValueError, TypeError, AttributeError) as exc:
        return no(f"invalid arguments ({exc})")
    return run_checked(plant, controller, reference, a, dict(method=method, rtol=rtol, atol=atol, dt=dt,
                                                             substeps=substeps, max_step=max_step, t_final=t_final),
                       metadata=metadata, effects=effects, progress=progress, require=require)


def run_checked(plant, controller, reference, a: dict, options: dict, *, metadata: dict | None = None, effects=None,
                progress: Callable[[float], None] | None = None, require: bool = False):
    """The compiled back end (registered in :mod:`mobman.sim.backends` as "fast").

    Parameters
    ----------
    plant, controller, reference : Any
        As :func:`mobman.sim.simulate` takes them.
    a : dict
        The checked arguments (:func:`mobman.sim.arguments.check_arguments`).
    options : dict
        The caller's method, rtol, atol, dt, substeps, max_step and t_final as given.
    metadata, effects, progress : Any
        As :func:`mobman.sim.simulate` takes them.
    require : bool
        Raise a ValueError naming the reason instead of returning None.

    Returns
    -------
    SimResult or None
        None where the compiled path does not apply.
    """
    def no(reason: str):
        if require:
            raise ValueError(f"fast path: {reason}")
        log.debug("fast path not used: %s", reason)
        return None

    method = a["method"]
    if os.environ.get("MOBMAN_FAST", "1") == "0":
        return no("disabled by MOBMAN_FAST=0")
    from mobman.sim.arguments import Integrator, budget_of
    from mobman.sim.metadata import run_metadata

    if not method.compiled:
        return no(f"method {method.value!r} (fast path: {', '.join(m.value for m in Integrator if m.compiled)})")

    if effects is not None and not effects.active:
        effects = None
    loop = get_loop(plant, controller, reference, plant_params=a["p_plant"], bound=a["bound"], effects=effects)
    if loop is None:
        kin = getattr(controller, "kinematic", None)
        return no(f"unsupported combination {type(plant).__name__}, {type(controller).__name__}"
                  f"{'' if kin is None else ' (' + type(kin).__name__ + ')'}, {type(reference).__name__}"
                  f"{'' if effects is None else ', effects'}")
    from mobman.fast import kernels as kn
    from mobman.sim.integrators import drive as adaptive, rosenbrock as stiff

    f = loop.rhs_c
    x0 = a["x0"]
    if x0.size != loop.nx:
        return no("controller state size")
    n = a["n_samples"]
    grid = np.linspace(0.0, (n - 1) * a["dt"], n)
    xs = np.empty((n, loop.nx))
    xs[0] = x0
    info = np.zeros(kn.N_INFO)
    P = loop.P
    W = loop.work()
    bound_ = a["bound"]
    max_nfev_ = a["max_nfev"]
    wall_max = a["max_wall_time"]
    clock = time.perf_counter
    t_start = clock()
    out_of_time = False
    from mobman.sim.hooks import sample_hook

    sample = sample_hook(progress)
    with np.errstate(all="ignore"):
        if method is Integrator.RK4:
            sub = a["substeps"]
            nfev_cap = float(max_nfev_)
            if progress is None and wall_max is None:
                n_ok = kn.rk4_run(f, grid, 0, n - 1, sub, bound_, P, W, xs, info, nfev_cap)
            else:
                per_chunk = max(1, WALL_CHUNK // (4 * sub))
                k = 0
                n_ok = 1
                while k < n - 1:
                    if wall_max is not None and clock() - t_start > wall_max:
                        out_of_time, t_reached = True, float(grid[k])
                        break
                    kend = n - 1
                    if progress is not None:
                        kstop = k if k % 50 == 0 else (k // 50 + 1) * 50
                        kend = min(kstop + 1, kend)
                    if wall_max is not None:
                        kend = min(k + per_chunk, kend)
                    n_ok = kn.rk4_run(f, grid, k, kend, sub, bound_, P, W, xs, info, nfev_cap)
                    if info[1] != 0:
                        break
                    if progress is not None and (kend - 1) % 50 == 0:
                        progress(grid[kend])
                        if sample is not None:
                            sample(float(grid[kend]), xs[kend])
                    k = kend
        elif method is Integrator.ROS34PW2:
            n_ok, out_of_time, t_reached = adaptive.drive(
                stiff.ros34pw2_run, f, grid, xs, info, rtol=a["rtol"], atol=a["atol"], bound=bound_, P=P, W=W,
                max_step=a["max_step"], max_nfev=max_nfev_, min_step=a["min_step"], progress=progress,
                max_wall_time=wall_max, t_start=t_start)
        else:
            n_ok, out_of_time, t_reached = adaptive.drive(
                kn.rk45_run, f, grid, xs, info, rtol=a["rtol"], atol=a["atol"], bound=bound_, P=P, W=W,
                max_step=a["max_step"], max_nfev=max_nfev_, min_step=a["min_step"], progress=progress,
                max_wall_time=wall_max, t_start=t_start, rosenbrock=False)
    wall = clock() - t_start
    if out_of_time:
        msg = f"failed at t = {t_reached:.6g} s: wall time {wall_max:g} s (max_wall_time) exceeded"
    elif info[1] != 0:
        msg = _stop_message(loop, info, W, method=method.value, max_nfev=max_nfev_)
    else:
        msg = ""
    status = "success" if not msg else ("diverged" if msg.startswith("diverged") else "failed")
    if msg:
        _sim_log.warning("simulation stopped: %s", msg)
    res = _assemble(loop, grid[:n_ok], xs[:n_ok], P, W)
    res.status, res.message = status, msg or f"reached t = {grid[n_ok - 1]:.6g} s"
    res.nfev, res.wall_time = int(info[0]), wall
    res.metadata = run_metadata(controller, effects, metadata, **options, budget=budget_of(a))
    return res


def _assemble(loop: FastLoop, t: np.ndarray, xs: np.ndarray, P: np.ndarray, W: np.ndarray, n: int | None = None):
    """The SimResult of the states xs at times t (the controller re-evaluated at each sample)."""
    from mobman.fast import kernels as kn
    from mobman.sim.result import SimResult

    plan = loop.plan
    nq, ne = plan.nq, plan.ne
    N = t.size if n is None else n
    q, eta, z = xs[:N, :nq], xs[:N, nq:nq + ne], xs[:N, nq + ne:]
    rows = max(N, 1)
    eta_c, eta_c_dot, tau_bar, tau = (np.zeros((rows, ne)) for _ in range(4))
    ee, ee_d = np.zeros((rows, 3)), np.empty((rows, 3))
    bv, bv_d = np.zeros((rows, 2)), np.empty((rows, 2))
    nzeta = plan.nzeta
    zeta = np.full((rows, nzeta), np.nan)
    zeta_d = np.full((rows, nzeta), np.nan)
    ok = np.zeros(rows)
    xs_c = np.ascontiguousarray(xs)
    kn.assemble(loop.output_c, t, xs_c, N, P, W, np.zeros(loop.module.N_OUT), eta_c, eta_c_dot, tau_bar, tau,
                ee, ee_d, bv, bv_d, zeta, zeta_d, ok)
    if n == 0:
        return None
    if nzeta:
        good = np.flatnonzero(ok)
        if good.size == 0:
            zeta = np.full((N, 0), np.nan)
            zeta_d = np.full((N, 0), np.nan)
        elif good.size < N:   # as simulate._assemble: successful rows first
            zz, zd = zeta[good].copy(), zeta_d[good].copy()
            zeta[:], zeta_d[:] = np.nan, np.nan
            zeta[:good.size], zeta_d[:good.size] = zz, zd
    return SimResult(t=t[:N], q=q, eta=eta, eta_c=eta_c, eta_c_dot=eta_c_dot, tau=tau, tau_bar=tau_bar, p_hat=z,
                     ee=ee, ee_d=ee_d, base_vel=bv, base_vel_d=bv_d, zeta=zeta, zeta_d=zeta_d)


def register() -> None:
    """Register the compiled back ends in :mod:`mobman.sim.backends` ("fast": :func:`run_checked`;
    "fast.sampled": :func:`mobman.fast.sampled.sampled_parts`)."""
    from mobman.fast.sampled import sampled_parts
    from mobman.sim import backends

    backends.register("fast", run_checked)
    backends.register("fast.sampled", sampled_parts)
