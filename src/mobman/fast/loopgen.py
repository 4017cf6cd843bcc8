"""Plan, cache and load the compiled closed loop of one (plant, controller, reference).

A :class:`Plan` holds everything the generated code depends on structurally: sizes, the
plant's and the controller model's geometry keys, which parameters are exactly zero
(the model code is specialised to that pattern, not to the values), the controller kind,
the kinematic level (backstepping: task rows and inverse; task priority: the kept
secondary rows, objective and difference order), the parameter set's Pi, the reference
and disturbance expressions, whether noise (and how many components) and saturation are
on, the names and shapes of the run-time inputs, and a digest of every source the code
depends on. Gains, options, parameter values and tolerances are run-time inputs (the
array P, filled from the components' public ``law_inputs()``), so sweeps over them reuse
the compiled code.

The module of a plan (one file, under ``<cache>/fast/``) is written by
:mod:`mobman.fast.glue`: the derived model as numba functions and the glue that hands
slices of P and of a work array to the laws, which live (once) in :mod:`mobman.control`,
:mod:`mobman.sim.effects` and :mod:`mobman.plants.ode`. numba caches the machine code next
to the file; a new loop is compiled into that cache in a child process first
(:func:`compile_in_child`), so every process runs the same machine code. The emitted model
pieces are also cached as text (``<cache>/fast/pieces``), so that a new plan for a known
robot derives nothing again.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import logging
import threading
import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import sympy

from mobman import expr
from mobman._io import atomic_write_text
from mobman.fast.cache import FAST_VERSION, fast_cache_dir, sources_digest, versions
from mobman.fast.layout import Layout
from mobman.numerics.jit import cache_dir_of
from mobman.model import codegen

__all__ = ["Plan", "Layout", "make_plan", "load_loop", "fast_cache_dir", "FAST_VERSION", "sources_digest",
           "versions"]

log = logging.getLogger(__name__)

_LOCK = threading.Lock()
_LOADED: dict[str, Any] = {}


# ------------------------------------------------------------------ plan
@dataclass(frozen=True)
class Plan:
    """The structure of one compiled loop (see the module docstring)."""

    kind: str                    # "adaptive", "known", "computed_torque", "user"
    nq: int
    ne: int
    nz: int
    plant_key: str
    plant_zero: tuple[int, ...]
    n_pp: int
    ctrl_key: str
    ctrl_zero: tuple[int, ...]
    n_pc: int
    inputs: tuple[tuple[str, tuple[int, ...]], ...] = ()   # run-time inputs of the laws: (name, shape)
    rows: tuple[str, ...] = ()
    inverse: str = ""
    pi_digest: str = ""
    n_set: int = 0
    nzeta: int = 0               # zeta recorded (the computed-torque controller)
    nrz: int = 0                 # zeta expressions in the reference (its packed sample's size)
    reference: tuple[tuple[str, str], ...] = ()
    kin: str = ""                # "backstepping", "priority" or "zeta" (adaptive, known)
    prio: tuple = ()             # priority: (kept secondary rows (speed, heading, yaw), objective, fd_order)
    effects: tuple = ()          # () or (disturbance expressions, noise components (0: off), saturation)
    user: str = ""               # a user's law: its registry key
    scheduled: bool = False      # adaptive: K1(q) = w Mbar(q) (the controller's gain_bandwidth)
    sources: str = ""
    versions: str = ""
    extra: dict = field(default_factory=dict, compare=False, hash=False)

    @functools.cached_property
    def key(self) -> str:
        d = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "extra"}
        # the reference by its parsed expression, not its spelling: `1.05` and `0.05 + 1` generate
        # the same code (glue_model.py generates it from the parse), so they share one loop
        d["reference"] = [(k, sympy.srepr(expr.parse(v, k))) for k, v in self.reference]
        return codegen.digest(json.dumps(d, sort_keys=True), FAST_VERSION)

    @property
    def base_rows(self) -> bool:
        return "x_dot" in self.rows

    @property
    def ee_rows(self) -> tuple[int, ...]:
        return tuple(i for i, r in enumerate(("x", "y", "z")) if r in self.rows)

    @property
    def m(self) -> int:
        return (2 if self.base_rows else 0) + len(self.ee_rows)

    def layout(self) -> Layout:
        """The run-time input array P: the plant's parameters, the bound, the laws' inputs."""
        P = Layout()
        P.add("pp", self.n_pp)
        P.add("bound")
        for name, shape in self.inputs:
            P.add(name, *shape)
        return P


def _zero_pattern(p: np.ndarray) -> tuple[int, ...]:
    return tuple(int(i) for i in np.flatnonzero(np.asarray(p) == 0.0))


def _effects_plan(effects, ne: int) -> tuple | None:
    """The structure of the plant effects: () for none, None if unsupported."""
    from mobman.sim.effects import Disturbance, Effects, SensorNoise

    if effects is None or not effects.active:
        return ()
    if type(effects) is not Effects:
        return None
    dist: tuple[str, ...] = ()
    if effects.disturbance is not None:
        if type(effects.disturbance) is not Disturbance or len(effects.disturbance.torque) != ne:
            return None
        dist = tuple(str(d) for d in effects.disturbance.torque)
    comps = 0
    nz = effects.noise
    if nz is not None:
        if type(nz) is not SensorNoise:
            return None
        if not (nz.q_std == 0 and nz.eta_std == 0):   # as Effects.measure
            comps = int(nz.components)
    sat = effects.saturation is not None
    if sat and np.shape(effects.saturation) != (ne,):
        return None
    return (dist, comps, sat)


def effect_inputs(effects, plan_effects: tuple, nq: int, ne: int) -> dict[str, np.ndarray]:
    """The run-time inputs of the effects (noise tables, saturation limits), by name."""
    out: dict[str, np.ndarray] = {}
    if plan_effects:
        _, comps, sat = plan_effects
        if comps:
            w, ph, amp, _ = effects.noise.tables(nq, ne)
            out.update(nw=w, nph=ph, namp=amp)
        if sat:
            out["sat"] = np.asarray(effects.saturation, dtype=float)
    return out


def run_inputs(controller, effects, plan_effects: tuple, nq: int, ne: int) -> dict[str, np.ndarray]:
    """Every run-time input of a loop by name: the components' public ``law_inputs()``."""
    out: dict[str, np.ndarray] = {}
    kin = getattr(controller, "kinematic", None)
    if kin is not None:
        out.update(kin.law_inputs())
    out.update(controller.law_inputs())
    out.update(effect_inputs(effects, plan_effects, nq, ne))
    return {k: np.asarray(v, dtype=float) for k, v in out.items()}


def make_plan(plant, controller, reference, p_plant: np.ndarray, effects=None) -> Plan | None:
    """The plan of a supported (plant, controller, reference, effects); None if unsupported.

    Parameters
    ----------
    plant : Model
        The plant's model.
    controller : object
        The controller (supported: AdaptiveController and KnownParameterController with a
        BacksteppingKinematic or TaskPriorityKinematic, ComputedTorqueController, and a
        user's :class:`~mobman.control.user.LawController`).
    reference : Reference
        The reference of the run.
    p_plant : ndarray
        The plant's parameters (their zero pattern is structure).
    effects : Effects, optional
        Disturbance, sensor noise and saturation of the run.

    Returns
    -------
    Plan or None
    """
    from mobman.control.adaptive import AdaptiveController, KnownParameterController
    from mobman.control.computed_torque import ComputedTorqueController, ZetaKinematic
    from mobman.control.kinematic import BacksteppingKinematic
    from mobman.control.priority import TaskPriorityKinematic
    from mobman.control.user import LawController
    from mobman.model import Model
    from mobman.reference import Reference

    if type(plant) is not Model or type(reference) is not Reference:
        return None
    kind = {AdaptiveController: "adaptive", KnownParameterController: "known",
            ComputedTorqueController: "computed_torque"}.get(type(controller))
    if kind is None and isinstance(controller, LawController):
        kind = "user"
    if kind is None:
        return None
    cm = controller.model
    if type(cm) is not Model or cm.nq != plant.nq:
        return None
    eff = _effects_plan(effects, plant.n_eta)
    if eff is None:
        return None
    ref = tuple((k, str(v)) for k, v in reference.to_dict().items() if k != "zeta")
    if reference.zeta is not None:
        ref += tuple((f"zeta{i}", str(z)) for i, z in enumerate(reference.zeta))
    inputs = run_inputs(controller, effects, eff, plant.nq, plant.n_eta)
    common = dict(nq=plant.nq, ne=plant.n_eta, plant_key=plant.key, plant_zero=_zero_pattern(p_plant),
                  n_pp=plant.n_p, ctrl_key=cm.key, n_pc=cm.n_p, reference=ref, effects=eff,
                  inputs=tuple((k, tuple(int(d) for d in v.shape) or (1,)) for k, v in inputs.items()),
                  nrz=0 if reference.zeta is None else len(reference.zeta),
                  sources=sources_digest(), versions=versions())
    extra: dict = {"plant": plant, "ctrl_model": cm}
    # zeta is recorded by the computed-torque controller only (as on the Python path)
    nzeta = plant.n_eta if reference.zeta is not None and len(reference.zeta) == plant.n_eta else 0
    if kind == "user":
        return Plan(kind=kind, nz=controller.n_state, ctrl_zero=_zero_pattern(cm.parameter_vector()),
                    user=controller.law_key(), extra=extra, **common)
    if kind in ("adaptive", "known"):
        kin = controller.kinematic
        if type(kin) is BacksteppingKinematic:
            if kin.model.key != cm.key:
                return None
            rows = kin.rows
            # the reference must prescribe every row (else the reference path raises)
            if kin.base_rows and not reference.has_base_velocity:
                return None
            if any(r not in reference.ee_rows for r in kin.ee_rows):
                return None
            if kin.inverse == "exact" and len(rows) != plant.n_eta:
                return None
            kin_plan = dict(kin="backstepping", rows=rows, inverse=kin.inverse)
        elif type(kin) is TaskPriorityKinematic:
            if kin.model.key != cm.key or type(kin.reference) is not Reference:
                return None
            if kin.reference is not reference and kin.reference.to_dict() != reference.to_dict():
                return None   # eta_c_dot samples the kinematic level's own reference
            if any(r not in reference.ee_rows for r in kin.idx):
                return None   # the reference path raises
            if kin.objective not in ("none", "joint_limits"):
                return None   # manipulability: nested differences, reference path
            keep = tuple(bool(k) for k in np.asarray(kin.w) > 0)
            kin_plan = dict(kin="priority", rows=tuple(kin.rows),
                            prio=(keep, kin.objective, int(kin.fd_order)))
        elif type(kin) is ZetaKinematic:
            if kin.model.key != cm.key or reference.zeta is None or len(reference.zeta) != plant.n_eta:
                return None   # the reference path raises
            kin_plan = {"kin": "zeta"}
        else:
            return None
        if kind == "adaptive":
            if controller.parameter_set == "standard":
                Pi = np.eye(cm.n_p)
            else:
                Pi = np.asarray(cm.parameter_set(controller.parameter_set).Pi, dtype=float)
            extra["Pi"] = Pi
            pi_digest = hashlib.sha256(np.ascontiguousarray(Pi).tobytes() + str(Pi.shape).encode()).hexdigest()[:16]
            # nz: p_hat, and for composite adaptation its filter and gain states (controller.n_state)
            return Plan(kind=kind, nz=controller.n_state, ctrl_zero=(), pi_digest=pi_digest, n_set=Pi.shape[1],
                        scheduled=controller.gain_bandwidth > 0, extra=extra, **kin_plan, **common)
        return Plan(kind=kind, nz=0, ctrl_zero=_zero_pattern(cm.parameter_vector()), extra=extra,
                    **kin_plan, **common)
    if nzeta == 0:
        return None
    return Plan(kind=kind, nz=controller.n_state, ctrl_zero=_zero_pattern(cm.parameter_vector()), nzeta=nzeta,
                extra=extra, **common)


# ------------------------------------------------------------------ load
#: The first-class functions each use of a loop module compiles (numba cache entries), by part:
#: the continuous loop's (the integrators call them) and the sampled-data run's.
PART_FUNCTIONS = {"continuous": ("_rhs_c", "_output_c"), "sampled": ("_sample_c", "_plant_rhs_c", "sample")}

#: What a child process runs to compile a part (see :func:`compile_in_child`).
_CHILD_CODE = {
    "continuous": "m._mobman_cfuncs = m.make_cfuncs(); fast.kernels_cached() or fast.compile_kernels(m)",
    "sampled": ("m._mobman_sampled_cfuncs = m.make_sampled_cfuncs(); "
                "m.sample.compile('(float64, float64[::1], float64[::1], float64[::1], float64[::1])'); "
                "fast.kernels_cached() or fast.compile_kernels(m)"),
}


@contextlib.contextmanager
def _process_lock(path: Path):
    """An exclusive lock on ``path`` across processes (sweep workers, test workers): one
    process at a time checks, compiles and loads a loop, so that a second one waits for the
    first one's child and then loads its cached code instead of compiling the same loop in
    parallel (or in-process, with other last bits). No-op where fcntl is missing."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def load_loop(plan: Plan, part: str = "continuous"):
    """The compiled module of ``plan``: from this process, from disk, or generated now; the
    functions of ``part`` ("continuous" or "sampled", :data:`PART_FUNCTIONS`) compiled in a
    child process the first time (:func:`compile_in_child`)."""
    key = plan.key
    path = fast_cache_dir() / f"loop_{key}" / "loop.py"
    with _LOCK, _process_lock(path.parent / ".lock"):
        mod = _LOADED.get(key)
        if mod is not None:
            if part not in mod._mobman_parts:   # loaded for the other part: this one's code from a child too
                if not _cfuncs_cached(path, part) and _child_can_compile(plan):
                    compile_in_child(path, mod.__name__, part)
                mod._mobman_parts.add(part)
            return mod
        if not path.exists():
            t0 = time.perf_counter()
            from mobman.fast.glue import generate_source

            atomic_write_text(path, generate_source(plan))
            log.info("generated fast loop %s in %.2f s", key, time.perf_counter() - t0)
        name = f"mobman_fast_loop_{key}"
        if not _cfuncs_cached(path, part) and _child_can_compile(plan):
            compile_in_child(path, name, part)
            if not path.exists():   # the child failed to load it and removed it: write it again
                from mobman.fast.glue import generate_source

                atomic_write_text(path, generate_source(plan))
        mod = codegen.load_module(path, name)
        mod._mobman_parts = {part}
        _LOADED[key] = mod
        return mod


def _child_can_compile(plan: Plan) -> bool:
    """A child process can compile the loop unless it calls a user's law it cannot import."""
    if plan.kind != "user":
        return True
    from mobman.control.user import importable

    return importable(plan.user)


def _cfuncs_cached(path: Path, part: str = "continuous") -> bool:
    """True if numba's cache of the loop module ``path`` holds the functions of ``part``."""
    cache = cache_dir_of(path)
    return all(any(cache.glob(f"{path.stem}.{name}-*.nbi")) for name in PART_FUNCTIONS[part])


def compile_in_child(path: Path, name: str, part: str = "continuous") -> bool:
    """Compile the loop module at ``path`` (imported as ``name``, as this process will: numba's
    cache records the module's name) into numba's on-disk cache in a child process.

    numba's machine code for these functions differs in the last bits between a process
    that compiled it and one that loaded it from the cache (measured: the improved
    controller's case1-z1 run takes 90,398 right-hand-side evaluations with freshly
    compiled code, 90,410 with the cached code of the same source; with the callees cached
    but the first-class functions compiled afresh, 90,206), and an adaptive integrator turns
    that into another step sequence. Compiling in a throw-away child means every process,
    the first one included, runs the same cached code: a run gives the same numbers whether
    its loop was compiled today or loaded. (Much of that difference was numba's flag
    inheritance, a law compiled with its first caller's fastmath, which :mod:`mobman.jit`
    removes; the child also keeps the compilation's memory and time out of this process.)

    Returns
    -------
    bool
        False if the child failed (this process then compiles in-process, as before).
    """
    import subprocess
    import sys

    # a plain subprocess, not multiprocessing: Dask workers are daemonic and may not fork children
    # the integrators too, the first time on this machine: else the first process would run
    # freshly compiled integrator code and every later one the cached code
    code = ("import sys; from pathlib import Path; from mobman.model import codegen; from mobman import fast; "
            "m = codegen.load_module(Path(sys.argv[1]), sys.argv[2]); " + _CHILD_CODE[part])
    t0 = time.perf_counter()
    # the child sees this process's import path (a user's law may live in a module found only there)
    import os

    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    proc = subprocess.run([sys.executable, "-c", code, str(path), name], capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        log.warning("fast path: compiling %s in a child process failed (%s); compiling here",
                    path.parent.name, (proc.stderr.strip().splitlines() or ["?"])[-1])
        return False
    log.info("compiled fast loop %s in a child process in %.1f s", path.parent.name, time.perf_counter() - t0)
    return True
