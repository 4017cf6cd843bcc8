"""The compiled back end of :func:`mobman.sim.simulate`: a checked run on the compiled loop.

:func:`try_simulate` has the semantics and output of :func:`mobman.sim.simulate` (same
SimResult fields, metadata, nfev counting right-hand-side calls, divergence handling)
and returns None where the fast path does not apply (see :mod:`mobman.fast`).
:func:`compiled_loop` is the back end registered as "fast" (:func:`register`): the run's
:class:`CompiledLoop`, the loop of :func:`mobman.fast.loop.get_loop` under the integrators of
:mod:`mobman.sim.integrators` (RK4, RK45 and ROS34PW2), which the one closed-loop driver
(:func:`mobman.sim.driver.drive`) runs and turns into the SimResult.
"""

from __future__ import annotations

import logging
import os
from typing import Any, Callable

import numpy as np

from mobman.fast.loop import FastLoop, _stop_message, get_loop
from mobman.sim.integrators.drive import WALL_CHUNK

__all__ = ["try_simulate", "compiled_loop", "CompiledLoop", "register", "WALL_CHUNK"]

log = logging.getLogger(__name__)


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
    loop = compiled_loop(plant, controller, reference, a, effects=effects, require=require)
    if loop is None:
        return None
    from mobman.sim.arguments import budget_of
    from mobman.sim.driver import drive

    return drive(loop, controller=controller, effects=effects, metadata=metadata, progress=progress,
                 options=dict(method=method, rtol=rtol, atol=atol, dt=dt, substeps=substeps, max_step=max_step,
                              t_final=t_final), budget=budget_of(a), max_wall_time=a["max_wall_time"])


def compiled_loop(plant, controller, reference, a: dict, *, effects=None, require: bool = False):
    """The compiled back end (registered in :mod:`mobman.sim.backends` as "fast"): the run's
    :class:`CompiledLoop`, or None where the compiled path does not apply.

    Parameters
    ----------
    plant, controller, reference : Any
        As :func:`mobman.sim.simulate` takes them.
    a : dict
        The checked arguments (:func:`mobman.sim.arguments.check_arguments`).
    effects : Effects, optional
    require : bool
        Raise a ValueError naming the reason instead of returning None.

    Returns
    -------
    CompiledLoop or None
    """
    def no(reason: str):
        if require:
            raise ValueError(f"fast path: {reason}")
        log.debug("fast path not used: %s", reason)
        return None

    method = a["method"]
    if os.environ.get("MOBMAN_FAST", "1") == "0":
        return no("disabled by MOBMAN_FAST=0")
    from mobman.sim.arguments import Integrator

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
    if a["x0"].size != loop.nx:
        return no("controller state size")
    return CompiledLoop(loop, a)


class CompiledLoop:
    """The continuous closed loop on the compiled path (a :class:`mobman.sim.driver.Loop`): the
    loop's generated right-hand side integrated by the compiled RK4, RK45 or ROS34PW2 kernel,
    which runs uninterrupted unless the driver asks for stretches (progress, wall time: then it
    returns to Python about every :data:`WALL_CHUNK` right-hand-side calls).

    Parameters
    ----------
    loop : FastLoop
    a : dict
        The checked arguments.
    """

    backend = "fast"

    def __init__(self, loop: FastLoop, a: dict) -> None:
        from mobman.fast import kernels as kn
        from mobman.sim.arguments import Integrator
        from mobman.sim.integrators import drive as adaptive, rosenbrock as stiff

        self.loop, self.a = loop, a
        n = a["n_samples"]
        self.grid = np.linspace(0.0, (n - 1) * a["dt"], n)
        self.xs = np.empty((n, loop.nx))
        self.xs[0] = a["x0"]
        self.info = np.zeros(kn.N_INFO)
        self.P, self.W = loop.P, loop.work()
        self.message = ""
        self.method = a["method"]
        self.k = 1
        self.run = None
        if self.method is not Integrator.RK4:
            ros = self.method is Integrator.ROS34PW2
            self.run = adaptive.Adaptive(stiff.ros34pw2_run if ros else kn.rk45_run, loop.rhs_c, self.grid, self.xs,
                                         self.info, rtol=a["rtol"], atol=a["atol"], bound=a["bound"], P=self.P,
                                         W=self.W, max_step=a["max_step"], max_nfev=a["max_nfev"],
                                         min_step=a["min_step"], rosenbrock=ros)

    @property
    def evaluations(self) -> int:
        """Right-hand-side calls so far."""
        return int(self.info[0])

    def start(self) -> int:
        """At t = 0: the initial state is output sample 0."""
        return 1

    def advance(self, target: int, chunked: bool) -> int:
        """Integrate until ``target`` samples are done or the kernel stops (``message``)."""
        from mobman.fast import kernels as kn

        if self.run is not None:
            self.k = self.run.advance(target, chunked)
        else:
            sub = self.a["substeps"]
            kend = target - 1
            if chunked:
                kend = min(self.k - 1 + max(1, WALL_CHUNK // (4 * sub)), kend)
            self.k = kn.rk4_run(self.loop.rhs_c, self.grid, self.k - 1, kend, sub, self.a["bound"], self.P, self.W,
                                self.xs, self.info, float(self.a["max_nfev"]))
        if self.info[1] != 0:
            self.message = _stop_message(self.loop, self.info, self.W, method=self.method.value,
                                         max_nfev=self.a["max_nfev"])
        return self.k

    def time(self) -> float:
        """The time the integrator reached, s."""
        return self.run.t if self.run is not None else float(self.grid[self.k - 1])

    def state(self, k: int) -> np.ndarray:
        """Output sample k's state [q, eta, z]."""
        return self.xs[k]

    def finish(self, n: int):
        """The result of the first n samples (the compiled controller evaluated at each)."""
        return _assemble(self.loop, self.grid[:n], self.xs[:n], self.P, self.W), ""

    def describe(self, metadata: dict) -> None:
        """Nothing beyond the driver's metadata."""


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
        elif good.size < N:   # as python_path._assemble: successful rows first
            zz, zd = zeta[good].copy(), zeta_d[good].copy()
            zeta[:], zeta_d[:] = np.nan, np.nan
            zeta[:good.size], zeta_d[:good.size] = zz, zd
    return SimResult(t=t[:N], q=q, eta=eta, eta_c=eta_c, eta_c_dot=eta_c_dot, tau=tau, tau_bar=tau_bar, p_hat=z,
                     ee=ee, ee_d=ee_d, base_vel=bv, base_vel_d=bv_d, zeta=zeta, zeta_d=zeta_d)


def register() -> None:
    """Register the compiled back ends in :mod:`mobman.sim.backends` ("fast": :func:`compiled_loop`;
    "fast.sampled": :func:`mobman.fast.sampled.sampled_parts`)."""
    from mobman.fast.sampled import sampled_parts
    from mobman.sim import backends

    backends.register("fast", compiled_loop)
    backends.register("fast.sampled", sampled_parts)
