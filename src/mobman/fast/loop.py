"""The compiled closed loop of one (plant, controller, reference): :class:`FastLoop`, :func:`get_loop`.

:func:`get_loop` plans the loop (:mod:`mobman.fast.loopgen`), loads (generating and
compiling on first use) its module and wraps it with the run-time input array P; the
kernels the simulations use are compiled for it once (:func:`compile_kernels`). A status
code a compiled call returns becomes the exception (:func:`_raise`) or the message of a
stopped run (:func:`_stop_message`) that the Python path gives, in the same words.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

__all__ = ["FastLoop", "get_loop", "kernels_cached", "compile_kernels"]

log = logging.getLogger(__name__)

_FAILED: set[str] = set()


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

    def rhs_entry(self) -> Callable[[float, np.ndarray, np.ndarray], int]:
        """The compiled ``rhs_packed(t, x, B)`` without numba's dispatcher: its CPython entry
        for (float64, float64[::1], float64[::1]), the cheapest call of the RHS from Python.

        The dispatcher works out the arguments' types on every call (measured: half of
        a call's cost from Python); the entry does not check them. ``t`` must be a float,
        ``x`` a C-contiguous float64 array of ``nx`` entries and ``B`` an array of
        :meth:`packed`; anything else is read as if it were (wrong results, or a crash).
        Call :attr:`module`'s ``rhs_packed`` (or :meth:`rhs`) where that is not certain.

        Returns
        -------
        callable
            ``entry(t, x, B) -> status``; the derivative is ``B[-nx:]`` after the call.
        """
        fn = self.module.rhs_packed
        entry = fn.compile("(float64, float64[::1], float64[::1])")   # from numba's cache when it is there
        if not callable(entry):   # pragma: no cover (numba internals): the dispatcher itself
            return fn
        return entry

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
    from mobman.sim.integrators import rosenbrock as stiff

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
    from mobman.sim.integrators import rosenbrock as stiff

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
                np.array([0.0, 0.0, np.inf, 1.0, 0.0, 1.0, 0.0] + [0.0] * (kn.N_S - 7)), x.copy(), x.copy(), 0, np.zeros(3),
                np.array([1.0, 1e-12, np.inf]))
    z = [np.zeros((2, k)) for k in (ne, ne, ne, ne, 3, 3, 2, 2, nzeta, nzeta)]
    kn.assemble(output_c, grid, xs, 0, P, W, np.zeros(module.N_OUT), *z, np.zeros(2))
    kn.bench_rhs(rhs_c, 0, 0.0, x, P, W, np.empty(nx))
    stiff.compile_for(rhs_c, P, W, nx)


def _names(plan, idx: int) -> str:
    from mobman.numerics.status import state_name

    return state_name(idx, plan.nq, plan.ne)


def _raise(loop: FastLoop, st: int, a: float, b: float, c: float, W: np.ndarray | None = None,
           x: np.ndarray | None = None):
    from mobman.numerics import status
    from mobman.numerics.status import Diverged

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
    from mobman.numerics.status import numeric_failure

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
