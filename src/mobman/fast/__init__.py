"""The compiled fast path of the closed loop: numba code generated from the symbolic model.

:func:`try_simulate` has the semantics and output of :func:`mobman.sim.simulate` (same
SimResult fields, metadata, nfev counting right-hand-side calls, divergence handling)
and returns None where the fast path does not apply: an unknown controller, plant or
reference type, an unsupported option, a method other than RK45, RK4 and ROS34PW2
(:mod:`mobman.fast.stiff`), or arguments
simulate() would reject (so that simulate() reports them). The environment variable
``MOBMAN_FAST=0`` turns the fast path off.

Supported: :class:`~mobman.control.AdaptiveController` (with its robust options sigma,
e_modification, dead_zone and bounds) and :class:`~mobman.control.KnownParameterController`
with a :class:`~mobman.control.BacksteppingKinematic` (any task rows, inverse exact, pinv
or dls) or a :class:`~mobman.control.priority.TaskPriorityKinematic` (objectives "none"
and "joint_limits"; "manipulability" falls back), and
:class:`~mobman.control.ComputedTorqueController`, with any
:class:`~mobman.reference.Reference` and any :class:`~mobman.sim.effects.Effects`
(disturbance torques, sensor noise, actuator saturation).

The generated code is specialised to the structure (robot geometry, which parameters
are zero, task rows, inverse, parameter set, reference expressions, which options and
effects are on, disturbance expressions), not to gains, parameter values, noise tables,
limits, initial state or tolerances, and compiled once: numba caches the machine code
under the mobman cache folder, so later processes start in well under a second.
:class:`FastLoop` gives direct access to the compiled right-hand side.
"""

from __future__ import annotations

import logging
from pathlib import Path
import os
import time
import warnings
from typing import Any, Callable

import numpy as np

__all__ = ["try_simulate", "FastLoop", "get_loop"]

log = logging.getLogger(__name__)
_sim_log = logging.getLogger("mobman.sim.simulate")

_FAILED: set[str] = set()
_EPS = np.finfo(float).eps


class FastLoop:
    """The compiled closed loop of one (plant, controller, reference).

    Attributes
    ----------
    plan : mobman.fast.loopgen.Plan
    module : module
        The generated module (:mod:`mobman.fast.glue`): ``control``, ``rhs(t, x, P, W, out)``,
        ``rhs_packed(t, x, B)`` (see :meth:`packed`), ``output`` and ``make_cfuncs``; the
        integrators are in :mod:`mobman.fast.kernels`.
    P : ndarray
        Run-time inputs (parameters, gains, bound) for the objects it was built from.
    """

    def __init__(self, plan, module, plant, controller, p_plant: np.ndarray, bound: float, effects=None) -> None:
        import json

        self.plan = plan
        self.module = module
        lay = json.loads(module.LAYOUT_JSON)
        self._P = lay["P"]
        self._Wlay = lay["W"]
        self.nx = plan.nq + plan.ne + plan.nz
        self.P = self.params(plant, controller, p_plant, bound, effects)

    @property
    def rhs_c(self):
        """The closed-loop right-hand side as a first-class function (compiled on first use)."""
        return self._cfuncs()[0]

    @property
    def output_c(self):
        """The result row function as a first-class function (compiled on first use)."""
        return self._cfuncs()[1]

    def _cfuncs(self):
        mod = self.module
        if not hasattr(mod, "_mobman_cfuncs"):
            mod._mobman_cfuncs = mod.make_cfuncs()
        return mod._mobman_cfuncs

    # ---------------------------------------------------------------- arrays
    def params(self, plant, controller, p_plant: np.ndarray, bound: float, effects=None) -> np.ndarray:
        """The run-time input array P.

        Parameters
        ----------
        plant : Model
        controller : object
            The controller the plan was made for (its public ``law_inputs()`` and its
            kinematic level's are read).
        p_plant : ndarray
            The plant's parameters.
        bound : float
            The divergence bound.
        effects : Effects, optional
            The run's effects (noise tables, saturation limits).

        Returns
        -------
        ndarray
        """
        from mobman.fast import loopgen

        P = np.zeros(self._P["size"])
        values = {"pp": np.asarray(p_plant, dtype=float), "bound": np.array([bound], dtype=float),
                  **loopgen.run_inputs(controller, effects, self.plan.effects, self.plan.nq, self.plan.ne)}
        for name, (off, shape) in self._P["slots"].items():
            v = values[name].ravel()
            if v.size != int(np.prod(shape)):
                raise ValueError(f"fast path: input {name!r} has {v.size} values, the loop expects {shape}")
            P[off:off + v.size] = v
        return P

    def work(self) -> np.ndarray:
        """A fresh work array W."""
        return np.zeros(self._Wlay["size"])

    def packed(self, P: np.ndarray | None = None) -> np.ndarray:
        """[P, W, out] in one array for ``module.rhs_packed(t, x, B)`` (the cheapest call from
        Python); the derivative is ``B[-nx:]`` after the call."""
        return np.concatenate([self.P if P is None else P, self.work(), np.zeros(self.nx)])

    def rhs(self, t: float, x: np.ndarray, P: np.ndarray | None = None, W: np.ndarray | None = None) -> np.ndarray:
        """f(t, x), raising what closed_loop_rhs raises (Diverged, ValueError, LinAlgError)."""
        out = np.empty(self.nx)
        W = self.work() if W is None else W
        x = np.ascontiguousarray(x, dtype=float)
        st = self.module.rhs(float(t), x, self.P if P is None else P, W, out)
        if st:
            _raise(self, st, W[0], W[1], W[2], W, x)
        return out

    def compile_all(self) -> None:
        """Force compilation (or loading from the cache) of the kernels the simulations use."""
        compile_kernels(self.module)


def kernels_cached() -> bool:
    """True if numba's on-disk cache holds the integrators and the result assembly (they take
    any loop's first-class functions, one type for all loops, so one compile serves every
    loop on the machine)."""
    from mobman.fast import kernels as kn
    from mobman.fast import stiff

    try:
        return all(any(Path(f._cache._cache_path).glob(f"*.{f.py_func.__name__}-*.nbi"))
                   for f in (kn.rk4_run, kn.rk45_run, kn.assemble, kn.bench_rhs, stiff.ros34pw2_run))
    except (AttributeError, OSError):   # pragma: no cover (numba internals): compile where needed
        return False


def compile_kernels(module) -> None:
    """Compile (or load from numba's cache) the integrators and the result assembly for a loop
    module's first-class functions, on a two-point grid from the zero state (results discarded).

    Parameters
    ----------
    module : module
        A generated loop module (:mod:`mobman.fast.glue`).
    """
    import json

    from mobman.fast import kernels as kn
    from mobman.fast import stiff

    lay = json.loads(module.LAYOUT_JSON)
    if not hasattr(module, "_mobman_cfuncs"):
        module._mobman_cfuncs = module.make_cfuncs()
    rhs_c, output_c = module._mobman_cfuncs
    nx, ne, nzeta = module.NX, module.NE, module.NZETA
    P, W = np.zeros(lay["P"]["size"]), np.zeros(lay["W"]["size"])
    P[lay["P"]["slots"]["bound"][0]] = 1e6
    x = np.zeros(nx)
    grid = np.array([0.0, 1e-3])
    xs = np.zeros((2, nx))
    info = np.zeros(kn.N_INFO)
    kn.rk4_run(rhs_c, grid, 0, 0, 1, 1e6, P, W, xs, info, 1.0)
    kn.rk45_run(rhs_c, grid, 1e-3, np.ones(nx), 1e6, P, W, xs, info,
                np.array([0.0, 0.0, np.inf, 1.0, 0.0, 1.0, 0.0]), x.copy(), x.copy(), 0, np.zeros(3),
                np.array([1.0, 1e-12, np.inf]))
    z = [np.zeros((2, k)) for k in (ne, ne, ne, ne, 3, 3, 2, 2, nzeta, nzeta)]
    kn.assemble(output_c, grid, xs, 0, P, W, np.zeros(module.N_OUT), *z, np.zeros(2))
    kn.bench_rhs(rhs_c, 0, 0.0, x, P, W, np.empty(nx))
    stiff.compile_for(rhs_c, P, W, nx)


def _names(plan, idx: int) -> str:
    from mobman.status import state_name

    return state_name(idx, plan.nq, plan.ne)


def _raise(loop: FastLoop, st: int, a: float, b: float, c: float, W: np.ndarray | None = None,
           x: np.ndarray | None = None):
    from mobman import status
    from mobman.status import Diverged

    if st == status.DIVERGED:
        raise Diverged(a, f"{_names(loop.plan, int(b))} = {c:.6g}")
    J = None
    if st == status.EXACT_SINGULAR and W is not None:
        off, shape = loop._Wlay["slots"]["J"]
        J = W[off:off + int(np.prod(shape))].reshape(shape)
    raise status.error_of(st, rows=loop.plan.rows, theta_b=a if x is None else float(x[2]), J=J)


def _stop_message(loop: FastLoop, info: np.ndarray, W: np.ndarray, *, method: str, max_nfev: int) -> str:
    """The message of a run the kernels stopped (info[1] non-zero), as simulate() words it
    (the controller's errors during the run, a singular map or a missing reference row, are
    a failed run there too)."""
    from mobman.fast import kernels as kn
    from mobman.sim.simulate import numeric_failure

    st, t = int(info[1]), float(info[5])
    if st == kn.ST_DIVERGED:
        return f"diverged at t = {info[2]:.6g} s: {_names(loop.plan, int(info[3]))} = {info[4]:.6g}"
    if st == kn.ST_STEP_TOO_SMALL:
        return f"failed at t = {t:.6g} s: {method}: Required step size is less than spacing between numbers."
    if st == kn.ST_MAX_NFEV:
        return f"failed at t = {t:.6g} s: {max_nfev:,} right-hand-side evaluations (max_nfev) reached"
    if st == kn.ST_MIN_STEP:
        return (f"failed at t = {t:.6g} s: step size {info[2]:.3g} s below the smallest step "
                f"{info[3]:.3g} s (min_step)")
    if st == kn.ST_SINGULAR:
        return f"failed at t = {t:.6g} s: {numeric_failure(np.linalg.LinAlgError('Singular matrix'))}"
    try:
        _raise(loop, st, info[2], info[3], info[4], W)
    except ValueError as exc:   # as simulate() words the controller's ValueError during a run
        return f"failed at t = {t:.6g} s: {exc}"
    raise AssertionError  # pragma: no cover (_raise raises)


def get_loop(plant, controller, reference, *, plant_params: Any = None, bound: float = 1e6,
             effects=None, continuous: bool = True) -> FastLoop | None:
    """The compiled loop of (plant, controller, reference, effects), or None if unsupported.

    Generates and compiles on first use (cached on disk across processes).

    Parameters
    ----------
    plant : Model
    controller : object
    reference : Reference
    plant_params : array_like, optional
        The plant's standard parameters (default: its robot's).
    bound : float
        The divergence bound.
    effects : Effects, optional
        Disturbance, sensor noise and actuator saturation.
    continuous : bool
        Compile the continuous loop's first-class functions and the integrators now (a
        sampled run, which calls the glue's ``sample`` only, passes False).

    Returns
    -------
    FastLoop or None
    """
    try:
        import numba  # noqa: F401
    except ImportError:  # pragma: no cover
        return None
    from mobman.fast import loopgen

    p_plant = plant.parameter_vector() if plant_params is None else np.asarray(plant_params, float)
    plan = loopgen.make_plan(plant, controller, reference, p_plant, effects)
    if plan is None or plan.key in _FAILED:
        return None
    try:
        t0 = time.perf_counter()
        mod = loopgen.load_loop(plan, "continuous" if continuous else "sampled")
        first = not hasattr(mod, "_mobman_cfuncs")
        loop = FastLoop(plan, mod, plant, controller, p_plant, bound, effects)
        if first and continuous:
            loop.compile_all()
            mod._mobman_compile_s = time.perf_counter() - t0
    except Exception as exc:  # generation or compilation problem: fall back to the reference path
        _FAILED.add(plan.key)
        log.warning("fast path unavailable (%s: %s); using the reference path", type(exc).__name__, exc)
        return None
    return loop


#: RHS calls between two looks at the clock when a wall-time limit is set (a few ms to tens of
#: ms of compiled work, far more than the cost of returning to Python).
WALL_CHUNK = 10_000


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
    from mobman.sim.simulate import run_metadata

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
    from mobman.fast import stiff, stiff_drive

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
                    k = kend
        elif method is Integrator.ROS34PW2:
            n_ok, out_of_time, t_reached = stiff_drive.drive(
                stiff.ros34pw2_run, f, grid, xs, info, rtol=a["rtol"], atol=a["atol"], bound=bound_, P=P, W=W,
                max_step=a["max_step"], max_nfev=max_nfev_, min_step=a["min_step"], progress=progress,
                max_wall_time=wall_max, t_start=t_start)
        else:
            rtol_ = a["rtol"]
            if rtol_ < 100 * _EPS:
                warnings.warn("At least one element of `rtol` is too small. "
                              f"Setting `rtol = np.maximum(rtol, {100 * _EPS})`.", stacklevel=2)
                rtol_ = max(rtol_, 100 * _EPS)
            atol_v = np.ascontiguousarray(np.broadcast_to(a["atol"], (loop.nx,)), dtype=float)
            S = np.zeros(kn.N_S)
            S[:4] = [grid[0], 0.0, a["max_step"], 1.0]
            lim = np.array([float(max_nfev_), a["min_step"], np.inf])
            y = x0.copy()
            fbuf = np.empty(loop.nx)
            prog = np.empty(n + 1)
            if progress is None and wall_max is None:
                kn.rk45_run(f, grid, rtol_, atol_v, bound_, P, W, xs, info, S, y, fbuf, n, prog, lim)
            else:
                step = max(1, n // 100) if progress is not None else n
                while True:
                    if wall_max is not None:
                        if clock() - t_start > wall_max:
                            out_of_time, t_reached = True, float(S[0])
                            break
                        lim[2] = info[0] + WALL_CHUNK
                    kn.rk45_run(f, grid, rtol_, atol_v, bound_, P, W, xs, info, S, y, fbuf,
                                min(n, int(S[3]) + step), prog, lim)
                    if progress is not None:
                        for i in range(int(S[4])):
                            progress(float(prog[i]))
                    S[4] = 0.0
                    if info[1] != 0 or int(S[3]) >= n:
                        break
            n_ok = int(S[3])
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


def _register() -> None:
    from mobman.sim import backends

    from mobman.fast.sampled import sampled_parts

    backends.register("fast", run_checked)
    backends.register("fast.sampled", sampled_parts)


_register()
