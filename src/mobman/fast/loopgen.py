"""Plan, generate, cache and load the compiled closed loop of one (plant, controller, reference).

A :class:`Plan` holds everything the generated code depends on structurally: sizes, the
plant's and the controller model's geometry keys, which parameters are exactly zero
(the code is specialised to that pattern, not to the values), the controller kind, the
kinematic level (backstepping: task rows and inverse; task priority: the kept secondary
rows, objective and difference order), which robust adaptation options are on, the
parameter set's Pi, the reference and disturbance expressions, whether noise (and how
many components) and saturation are on, and the versions of the generators. Gains, parameter values and tolerances are run-time inputs (arrays P),
so sweeps over them reuse the compiled code.

The generated module (one file per plan, under ``<cache>/fast/``) holds ``control``,
``rhs``, ``rhs_packed`` and ``output`` (one row of the result) as straight-line scalar code:
the symbolic pieces of :mod:`mobman.fast.pieces` and the reference inlined, the small
linear algebra unrolled (LDL^T for the symmetric positive definite systems, with a
partial-pivoting LU fallback), all ``@njit(cache=True)``; and ``make_cfuncs()`` giving the
first-class versions that the spec-independent integrators of :mod:`mobman.fast.kernels`
call. numba caches the machine code next to the file, so another process loads it
without compiling. The emitted pieces are also cached as text (``<cache>/fast/pieces``),
so that a new plan for a known robot does not derive anything again.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import json
import logging
import re
import threading
import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from mobman._io import atomic_write_text
from mobman.model import codegen

__all__ = ["Plan", "Layout", "make_plan", "load_loop", "fast_cache_dir", "FAST_VERSION"]

log = logging.getLogger(__name__)

FAST_VERSION = "2"
_LOCK = threading.Lock()
_LOADED: dict[str, Any] = {}


def fast_cache_dir() -> Path:
    """Folder of the generated loop modules and pieces."""
    return codegen.cache_dir() / "fast"


@functools.lru_cache(maxsize=None)
def _sources_digest() -> str:
    """Hash of every source the generated code depends on (generators and the derivation)."""
    derive_mod = importlib.import_module("mobman.model.derive")
    here = Path(__file__).parent
    parts = [(here / name).read_text() for name in ("emit.py", "pieces.py", "loopgen.py", "kernels.py")]
    parts.append(Path(derive_mod.__file__).read_text())
    return hashlib.sha256("\x00".join(parts).encode()).hexdigest()[:16]


@functools.lru_cache(maxsize=None)
def _versions() -> str:
    import numba
    import symengine
    import sympy

    return f"numba {numba.__version__} symengine {symengine.__version__} sympy {sympy.__version__}"


# ------------------------------------------------------------------ layouts
class Layout:
    """Named slots in a flat float64 array."""

    def __init__(self) -> None:
        self.slots: dict[str, tuple[int, tuple[int, ...]]] = {}
        self.size = 0

    def add(self, name: str, *shape: int) -> int:
        n = int(np.prod(shape)) if shape else 1
        self.slots[name] = (self.size, tuple(shape) if shape else (1,))
        self.size += n
        return self.slots[name][0]

    def off(self, name: str) -> int:
        return self.slots[name][0]

    def to_dict(self) -> dict:
        return {"size": self.size, "slots": {k: [o, list(s)] for k, (o, s) in self.slots.items()}}


# ------------------------------------------------------------------ plan
@dataclass(frozen=True)
class Plan:
    """The structure of one compiled loop (see the module docstring)."""

    kind: str                    # "adaptive", "known", "computed_torque"
    nq: int
    ne: int
    nz: int
    plant_key: str
    plant_zero: tuple[int, ...]
    n_pp: int
    ctrl_key: str
    ctrl_zero: tuple[int, ...]
    n_pc: int
    rows: tuple[str, ...] = ()
    inverse: str = ""
    pi_digest: str = ""
    n_set: int = 0
    nzeta: int = 0
    reference: tuple[tuple[str, str], ...] = ()
    kin: str = ""                # "backstepping" or "priority" (adaptive, known)
    prio: tuple = ()             # priority: (kept secondary rows (speed, heading, yaw), objective, fd_order)
    robust: tuple = ()           # adaptive: (dead zone, sigma, e-modification, bounds) switched on
    effects: tuple = ()          # () or (disturbance expressions, noise components (0: off), saturation)
    sources: str = ""
    versions: str = ""
    extra: dict = field(default_factory=dict, compare=False, hash=False)

    @functools.cached_property
    def key(self) -> str:
        d = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "extra"}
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


def make_plan(plant, controller, reference, p_plant: np.ndarray, effects=None) -> Plan | None:
    """The plan of a supported (plant, controller, reference, effects); None if unsupported.

    Parameters
    ----------
    plant : Model
        The plant's model.
    controller : object
        The controller (supported: AdaptiveController and KnownParameterController with a
        BacksteppingKinematic or TaskPriorityKinematic, ComputedTorqueController).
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
    from mobman.control.computed_torque import ComputedTorqueController
    from mobman.control.kinematic import BacksteppingKinematic
    from mobman.control.priority import TaskPriorityKinematic
    from mobman.model import Model
    from mobman.reference import Reference

    if type(plant) is not Model or type(reference) is not Reference:
        return None
    kind = {AdaptiveController: "adaptive", KnownParameterController: "known",
            ComputedTorqueController: "computed_torque"}.get(type(controller))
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
    common = dict(nq=plant.nq, ne=plant.n_eta, plant_key=plant.key, plant_zero=_zero_pattern(p_plant),
                  n_pp=plant.n_p, ctrl_key=cm.key, n_pc=cm.n_p, reference=ref, effects=eff,
                  sources=_sources_digest(), versions=_versions())
    extra: dict = {"plant": plant, "ctrl_model": cm}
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
        else:
            return None
        if kind == "adaptive":
            robust = (bool(controller.dead_zone > 0), bool(controller.sigma > 0),
                      bool(controller.sigma > 0 and controller.e_modification), controller.bounds is not None)
            if controller.parameter_set == "standard":
                Pi = np.eye(cm.n_p)
            else:
                Pi = np.asarray(cm.parameter_set(controller.parameter_set).Pi, dtype=float)
            extra["Pi"] = Pi
            pi_digest = hashlib.sha256(np.ascontiguousarray(Pi).tobytes() + str(Pi.shape).encode()).hexdigest()[:16]
            return Plan(kind=kind, nz=Pi.shape[1], ctrl_zero=(), pi_digest=pi_digest, n_set=Pi.shape[1],
                        robust=robust, extra=extra, **kin_plan, **common)
        return Plan(kind=kind, nz=0, ctrl_zero=_zero_pattern(cm._p), extra=extra, **kin_plan, **common)
    if reference.zeta is None or len(reference.zeta) != plant.n_eta:
        return None
    wc = np.asarray(controller._W)
    if wc.shape != (plant.n_eta, plant.n_eta) or np.any(wc[2:, 2:] != np.eye(plant.n_eta - 2)) \
            or np.any(wc[:2, 2:] != 0) or np.any(wc[2:, :2] != 0):
        return None   # the generated solve assumes blockdiag(base 2x2, identity)
    return Plan(kind=kind, nz=controller.n_state, ctrl_zero=_zero_pattern(cm._p), nzeta=plant.n_eta,
                extra=extra, **common)


# ------------------------------------------------------------------ layouts of a plan
def layouts(plan: Plan) -> tuple[Layout, Layout]:
    """(P, W): run-time inputs and work array."""
    ne, nq = plan.ne, plan.nq
    P = Layout()
    P.add("pp", plan.n_pp)
    P.add("bound")
    P.add("tovw", 2, 2)
    P.add("rd", 2)
    W = Layout()
    W.add("diag", 3)
    W.add("R", 13 + 3 * plan.nzeta)
    W.add("trig", 2, nq)
    W.add("ec", ne)
    W.add("ecd", ne)
    W.add("tb", ne)
    W.add("zd", max(plan.nz, 1))
    W.add("zeta", max(plan.nzeta, 1))
    nmax = max(ne, plan.m)
    W.add("fbA", nmax, nmax)
    W.add("fbb", nmax)
    W.add("piv", nmax)
    if plan.kind in ("adaptive", "known"):
        if plan.kin == "priority":
            P.add("K")
            P.add("Kth")
            P.add("w", 3)
            P.add("J2", 3, ne)
            P.add("ktovw", 2, 2)
            P.add("eps")
            P.add("lmax")
            P.add("kobj")
            P.add("ramp")
            P.add("fdh")
            if plan.prio[1] == "joint_limits":
                P.add("jl", nq - 3, 2)
        else:
            P.add("gain", max(len(plan.ee_rows), 1))
            P.add("damp")
        P.add("K1", ne, ne)
        if plan.kind == "adaptive":
            P.add("Gi", plan.n_set, plan.n_set)
            P.add("adapt")
            if plan.robust[0]:
                P.add("dz")
            if plan.robust[1]:
                P.add("sigma")
                P.add("p0", plan.n_set)
            if plan.robust[3]:
                P.add("lo", plan.n_set)
                P.add("hi", plan.n_set)
        else:
            P.add("pc", plan.n_pc)
        if plan.inverse in ("pinv", "exact"):
            W.add("J", plan.m, ne)
    else:
        P.add("pc", plan.n_pc)
        P.add("Kp", ne, ne)
        P.add("Kz", ne, ne)
        P.add("Ki", ne, ne)
        P.add("Wc", ne, ne)
    if plan.effects:
        _, comps, sat = plan.effects
        if comps:
            P.add("nw", nq + ne, comps)
            P.add("nph", nq + ne, comps)
            P.add("namp", nq + ne)
            W.add("xm", nq + ne + plan.nz)
        if sat:
            P.add("sat", ne)
    return P, W


# ------------------------------------------------------------------ source generation
class _Code:
    """Lines of a generated function, tracking the local names that are structurally zero
    (every assignment to them is ``0.0``) so that products with them are left out."""

    _ASSIGN = re.compile(r"^\s*([A-Za-z_][A-Za-z_0-9]*) = (.*)$")

    def __init__(self) -> None:
        self.lines: list[str] = []
        self._zero: set[str] = set()
        self._nonzero: set[str] = set()

    def _track(self, line: str) -> None:
        m = self._ASSIGN.match(line)
        if m:
            (self._zero if m.group(2).strip() == "0.0" else self._nonzero).add(m.group(1))

    def __call__(self, line: str, ind: int = 1) -> None:
        self._track(line)
        self.lines.append("    " * ind + line)

    def extend(self, lines) -> None:
        for line in lines:
            self._track(line)
            self.lines.append(line)

    def is_zero(self, factor: str) -> bool:
        f = factor.strip()
        return f == "0.0" or (f in self._zero and f not in self._nonzero)

    def live(self, term: str) -> bool:
        """False if the product ``term`` has a zero factor."""
        return not any(self.is_zero(f) for f in term.split(" * "))

    def sum(self, terms: list[str]) -> str:
        kept = [t for t in terms if self.live(t)]
        return " + ".join(kept) if kept else "0.0"

    def comb(self, name: str, pos: list[str], neg: list[str], mul: str | None = None, ind: int = 1) -> None:
        """name = (sum(pos) - sum(neg)) * mul, leaving out zero products."""
        p = [t for t in pos if self.live(t)]
        n = [t for t in neg if self.live(t)]
        if not p and not n:
            self(f"{name} = 0.0", ind)
            return
        expr = " + ".join(p) if p else ""
        for t in n:
            expr += f" - {t}" if expr else f"-{t}"
        if mul is not None:
            expr = f"({expr}) * {mul}"
        self(f"{name} = {expr}", ind)

    def text(self) -> str:
        return "\n".join(self.lines) + "\n"


def _ref_lines(plan: Plan) -> list[str]:
    """Scalar reference slots ref0.. (NaN where absent), as in mobman.reference (lambdify, math):
    the expressions parsed by mobman.expr (never sympify: the text is not evaluated) and
    printed by sympy's Python printer, so no user text reaches the generated source."""
    from sympy.printing.pycode import PythonCodePrinter

    from mobman import expr as _expr

    pr = PythonCodePrinter({"fully_qualified_modules": True, "inline": True, "allow_unknown_functions": False})
    ref = dict(plan.reference)

    def ders(text: str):
        return _expr.derivatives(text, "reference")

    slots: dict[int, Any] = {}
    for i, key in enumerate(("x_dot", "y_dot")):
        if key in ref:
            d = ders(ref[key])
            slots[i], slots[2 + i] = d[0], d[1]
    for i, key in enumerate(("ee_x", "ee_y", "ee_z")):
        if key in ref:
            slots[4 + i], slots[7 + i], slots[10 + i] = ders(ref[key])
    k = plan.nzeta
    for i in range(k):
        slots[13 + i], slots[13 + k + i], slots[13 + 2 * k + i] = ders(ref[f"zeta{i}"])
    out = []
    for s in range(13 + 3 * k):
        out.append(f"    ref{s} = {'float(' + pr.doprint(slots[s]) + ')' if s in slots else 'np.nan'}")
    return out


def _piece(kind: str, key_parts: list, build) -> list[str]:
    """A generated block's lines, cached as text under a key of everything it depends on."""
    key = codegen.digest(json.dumps([kind, key_parts, _sources_digest(), _versions()], sort_keys=True))
    path = fast_cache_dir() / "pieces" / f"{kind}_{key}.txt"
    if path.exists():
        return path.read_text().splitlines()
    t0 = time.perf_counter()
    lines = build()
    atomic_write_text(path, "\n".join(lines))
    log.info("generated %s in %.2f s", kind, time.perf_counter() - t0)
    return lines


def _bind(block, **sources) -> dict:
    """Bindings of a block's input groups: sources[name] is a function of the entry index."""
    out = {}
    for name, syms in block.inputs.items():
        f = sources.get(name)
        if f is None:
            continue
        for i, s in enumerate(syms):
            out[s] = f(i)
    return out


def _emit(block, bindings: dict, targets: dict, prefix: str) -> list[str]:
    from mobman.fast.emit import emit_block

    outs = []
    for name, (shape, exprs) in block.outputs.items():
        tname = targets[name]
        for idx, e in enumerate(exprs):
            if len(shape) == 1:
                outs.append((f"{tname}{idx}", e))
            else:
                outs.append((f"{tname}{idx // shape[1]}_{idx % shape[1]}", e))
    return emit_block(bindings, block.defs, outs, prefix)


def _trig_sources(nq: int) -> dict:
    return {"sq": lambda k: f"sq{k}" if k >= 2 else "0.0", "cq": lambda k: f"cq{k}" if k >= 2 else "1.0"}


def _kin_lines(plan: Plan, nq: int, ne: int) -> list[str]:
    from mobman.fast import pieces as pc

    cm = plan.extra["ctrl_model"]

    def build():
        sm = cm.symbolic
        blk = pc.kin_block(sm, plan.base_rows, plan.ee_rows, pc.specialisation(sm, ()))
        b = _bind(blk, q=lambda k: f"x[{k}]", e=lambda k: f"e{k}", tr=lambda k: f"x[{k}]", **_trig_sources(nq))
        return _emit(blk, b, {"J": "J_", "Jd": "Jd_", "pe": "pe"}, "k_")

    return _piece("kin", [plan.ctrl_key, plan.base_rows, plan.ee_rows], build)


def _reg_lines(plan: Plan, nq: int, ne: int) -> list[str]:
    from mobman.fast import pieces as pc

    cm, Pi = plan.extra["ctrl_model"], plan.extra["Pi"]

    def build():
        sm = cm.symbolic
        blk = pc.reg_block(sm, Pi, pc.specialisation(sm, ()))
        b = _bind(blk, q=lambda k: f"x[{k}]", e=lambda k: f"e{k}", er=lambda k: f"ec{k}", erd=lambda k: f"ecd{k}",
                  **_trig_sources(nq))
        return _emit(blk, b, {"Y": "Y_"}, "g_")

    return _piece("reg", [plan.ctrl_key, plan.pi_digest], build)


def _invdyn_lines(plan: Plan, nq: int, ne: int, p_off: int) -> list[str]:
    from mobman.fast import pieces as pc

    cm = plan.extra["ctrl_model"]

    def build():
        sm = cm.symbolic
        blk = pc.invdyn_block(sm, pc.specialisation(sm, plan.ctrl_zero))
        b = _bind(blk, q=lambda k: f"x[{k}]", e=lambda k: f"e{k}", v=lambda k: f"va{k}", a=lambda k: f"aa{k}",
                  p=lambda k: f"P[{p_off + k}]", **_trig_sources(nq))
        return _emit(blk, b, {"out": "tau"}, "v_")

    return _piece("invdyn", [plan.ctrl_key, plan.ctrl_zero, p_off], build)


def _dyn_lines(plan: Plan, nq: int, ne: int, p_off: int) -> list[str]:
    from mobman.fast import pieces as pc

    plant = plan.extra["plant"]

    def build():
        sm = plant.symbolic
        blk = pc.dyn_block(sm, pc.specialisation(sm, plan.plant_zero))
        b = _bind(blk, q=lambda k: f"x[{k}]", e=lambda k: f"e{k}", p=lambda k: f"P[{p_off + k}]",
                  **_trig_sources(nq))
        return _emit(blk, b, {"Mb": "Mb_", "bias": "bias"}, "d_")

    return _piece("dyn", [plan.plant_key, plan.plant_zero, p_off], build)


def _ee_lines(plan: Plan, nq: int, o_ee: int) -> list[str]:
    from mobman.fast import pieces as pc

    plant = plan.extra["plant"]

    def build():
        sm = plant.symbolic
        blk = pc.ee_block(sm)
        b = _bind(blk, q=lambda k: f"x[{k}]", **_trig_sources(nq))
        return _emit(blk, b, {"out": "eeo"}, "o_")

    return _piece("ee", [plan.plant_key], build)


def _ldl(code: _Code, A, n: int, name: str, ind: int = 1) -> str:
    """Emit the LDL^T factors of the symmetric matrix A(i, j) (i >= j read); return the test of
    positive pivots (false also for NaN)."""
    for j in range(n):
        for k in range(j):
            code.comb(f"{name}_t{j}_{k}", [f"{name}_l{j}_{k} * {name}_d{k}"], [], None, ind)
        code.comb(f"{name}_d{j}", [A(j, j)], [f"{name}_l{j}_{k} * {name}_t{j}_{k}" for k in range(j)], None, ind)
        code(f"{name}_i{j} = 1.0 / {name}_d{j}", ind)
        for i in range(j + 1, n):
            code.comb(f"{name}_l{i}_{j}", [A(i, j)], [f"{name}_l{i}_{k} * {name}_t{j}_{k}" for k in range(j)],
                      f"{name}_i{j}", ind)
    return " and ".join(f"{name}_d{j} > 0.0" for j in range(n))


def _ldl_solve(code: _Code, name: str, n: int, b: list[str], x: list[str], ind: int) -> None:
    for i in range(n):
        code.comb(f"{name}_y{i}", [b[i]], [f"{name}_l{i}_{k} * {name}_y{k}" for k in range(i)], None, ind)
    for i in reversed(range(n)):
        code.comb(x[i], [f"{name}_y{i} * {name}_i{i}"], [f"{name}_l{k}_{i} * {x[k]}" for k in range(i + 1, n)],
                  None, ind)


def _lu_solve(code: _Code, W: Layout, A, n: int, b: list[str], x: list[str], ind: int, singular: int = 3,
              relative: bool = False) -> None:
    """Partial-pivoting LU solve through the work array; status ``singular`` if a pivot is exactly
    zero (np.linalg's criterion) or, with ``relative``, below n eps max|A| (numerically singular:
    where np.linalg finds an exact zero pivot in a structurally singular matrix, rounding
    elsewhere may leave a tiny one)."""
    fa, fb, fp = W.off("fbA"), W.off("fbb"), W.off("piv")
    code(f"fA = W[{fa}:{fa + n * n}].reshape(({n}, {n}))", ind)
    for i in range(n):
        for j in range(n):
            code(f"fA[{i}, {j}] = {A(i, j)}", ind)
    code(f"fp = W[{fp}:{fp + n}]", ind)
    tol = f"{n * np.finfo(float).eps!r} * np.abs(fA).max()" if relative else "0.0"
    code(f"if lu_factor(fA, fp, {n}, {tol}) != 0:", ind)
    code(f"return {singular}", ind + 1)
    code(f"fb = W[{fb}:{fb + n}]", ind)
    for i in range(n):
        code(f"fb[{i}] = {b[i]}", ind)
    code(f"lu_solve(fA, fp, {n}, fb)", ind)
    for i in range(n):
        code(f"{x[i]} = fb[{i}]", ind)


def _spd_solve(code: _Code, W: Layout, A, n: int, name: str, rhs_list: list, ind: int = 1) -> None:
    """Solve A x = b for each (b, x) in rhs_list, A symmetric: LDL^T when the pivots are positive,
    else partial-pivoting LU (the reference path's np.linalg semantics for singular A)."""
    cond = _ldl(code, A, n, name, ind)
    code(f"if {cond}:", ind)
    for b, x in rhs_list:
        _ldl_solve(code, name, n, b(), x, ind + 1)
    code("else:", ind)
    for b, x in rhs_list:
        full = lambda i, j: A(max(i, j), min(i, j))  # noqa: E731
        _lu_solve(code, W, full, n, b(), x, ind + 1)


def _kinv_lines(plan: Plan, nq: int) -> list[str]:
    """The end-effector task rows J and coordinates pe at a configuration array ``q`` (no
    derivative: the priority level differentiates numerically)."""
    from mobman.fast import pieces as pc

    cm = plan.extra["ctrl_model"]

    def build():
        sm = cm.symbolic
        blk = pc.kin_block(sm, False, plan.ee_rows, pc.specialisation(sm, ()))
        blk = pc.Block(blk.inputs, blk.defs, {k: v for k, v in blk.outputs.items() if k != "Jd"})
        b = _bind(blk, q=lambda k: f"q[{k}]", e=lambda k: f"_no_eta{k}", tr=lambda k: f"q[{k}]",
                  **_trig_sources(nq))
        return _emit(blk, b, {"J": "J_", "pe": "pe"}, "kv_")

    return _piece("kinv", [plan.ctrl_key, plan.ee_rows], build)


def _priority_source(plan: Plan, P: Layout, W: Layout) -> str:
    """``velocity(t, q, P, out)`` = TaskPriorityKinematic.velocity and ``priority(t, x, P, W)``
    = its command (eta_c, and eta_c_dot by the same central difference along (H eta, 1))."""
    nq, ne, m = plan.nq, plan.ne, plan.m
    ee = plan.ee_rows
    keep, objective, fd_order = plan.prio
    oP = P.off
    code = _Code()
    code.lines += ["@njit(cache=True, error_model='numpy', fastmath=_FM)", "def velocity(t, q, P, out):",
                   '    """eta_c = f(q, t) (TaskPriorityKinematic.velocity) into out; 0, or 8: no ee reference."""']
    for k in range(2, nq):
        code(f"sq{k} = math.sin(q[{k}])")
        code(f"cq{k} = math.cos(q[{k}])")
    code.extend(_ref_lines(plan))
    code.extend(_kinv_lines(plan, nq))
    code(f"K = P[{oP('K')}]")
    code(f"nu = np.empty({m})")
    for a, r in enumerate(ee):
        code(f"nu[{a}] = ref{7 + r} + K * (ref{4 + r} - pe{a})")
    code(f"if not ({' and '.join(f'math.isfinite(nu[{a}])' for a in range(m))}):")
    code("return 8", 2)
    # damped_pinv: J1 = U diag(sv) V^T, variable damping from sigma_min, N1 = I - V V^T.
    # Jacobi SVD of J1^T (tiny: much cheaper than LAPACK); LAPACK's gesdd as np.linalg.svd
    # where J1 is (nearly) rank deficient, its singular directions ill-determined
    code(f"G = np.empty(({ne}, {m}))")
    for a in range(m):
        for j in range(ne):
            code(f"G[{j}, {a}] = J_{a}_{j}")
    code(f"U = np.empty(({m}, {m}))")
    code(f"sv = np.empty({m})")
    code("jacobi_svd(G, U, sv)")
    code("smax = sv.max()")
    code("smin = sv.min()")
    code(f"V = np.empty(({ne}, {m}))")
    code("if smin > 1e-10 * smax:")
    code(f"for k in range({m}):", 2)
    code(f"for i in range({ne}):", 3)
    code("V[i, k] = G[i, k] / sv[k]", 4)
    code("else:")
    code(f"J1 = np.empty(({m}, {ne}))", 2)
    for a in range(m):
        for j in range(ne):
            code(f"J1[{a}, {j}] = J_{a}_{j}", 2)
    code("Ul, sl, Vt = np.linalg.svd(J1)", 2)
    code(f"for k in range({m}):", 2)
    code("sv[k] = sl[k]", 3)
    code(f"for a in range({m}):", 3)
    code("U[a, k] = Ul[a, k]", 4)
    code(f"for i in range({ne}):", 3)
    code("V[i, k] = Vt[k, i]", 4)
    code(f"smin = sl[{m - 1}]", 2)
    code(f"eps = P[{oP('eps')}]")
    code("lam2 = 0.0")
    code("if smin < eps:")
    code(f"lam2 = P[{oP('lmax')}] ** 2 * (1.0 - (smin / eps) ** 2) ** 2", 2)
    code(f"eta1 = np.zeros({ne})")
    code(f"for k in range({m}):")
    code("uk = 0.0", 2)
    code(f"for a in range({m}):", 2)
    code("uk += U[a, k] * nu[a]", 3)
    code("ck = sv[k] / (sv[k] ** 2 + lam2) * uk", 2)
    code(f"for i in range({ne}):", 2)
    code("eta1[i] += V[i, k] * ck", 3)
    code(f"N1 = np.eye({ne})")
    code(f"for i in range({ne}):")
    code(f"for j in range({ne}):", 2)
    code("acc = 0.0", 3)
    code(f"for k in range({m}):", 3)
    code("acc += V[i, k] * V[j, k]", 4)
    code("N1[i, j] -= acc", 3)
    # tertiary objective gradient in eta space (H^T g: the arm entries of g)
    obj = objective != "none"
    if obj:
        jl = oP("jl")
        code(f"gr = np.zeros({ne})")
        for i in range(nq - 3):
            lo, hi = f"P[{jl + 2 * i}]", f"P[{jl + 2 * i + 1}]"
            code(f"gr[{2 + i}] = -2.0 * (q[{3 + i}] - ({lo} + {hi}) / 2) / ({hi} - {lo}) ** 2")
        code(f"kobj = P[{oP('kobj')}]")
    code(f"eta = np.empty({ne})")
    rows = [r for r in range(3) if keep[r]]
    code("nk = 0")
    if rows:
        code("vnone = not (math.isfinite(ref0) and math.isfinite(ref1))")
        code("omega = 0.0")
        code("v_d = 0.0")
        code("if not vnone:")
        code("speed2 = ref0 * ref0 + ref1 * ref1", 2)
        code("speed = math.sqrt(speed2)", 2)
        code("if speed > 1e-9:", 2)
        code("th_d = math.atan2(ref1, ref0)", 3)
        code("th_d_dot = (ref0 * ref3 - ref1 * ref2) / speed2", 3)
        code("dth = (th_d - q[2] + math.pi) % (2 * math.pi) - math.pi", 3)
        code(f"omega = th_d_dot + P[{oP('Kth')}] * dth", 3)
        code("v_d = speed * math.cos(dth)", 3)
        code(f"J2k = np.empty((3, {ne}))")
        code("nu2 = np.empty(3)")
        oJ2, ow = oP("J2"), oP("w")
        for r in rows:
            ind = 1
            if r == 0:
                code("if not vnone:")
                ind = 2
            for j in range(ne):
                code(f"J2k[nk, {j}] = P[{oJ2 + r * ne + j}]", ind)
            code(f"nu2[nk] = {('v_d', 'omega', '0.0')[r]} * P[{ow + r}]", ind)
            code("nk += 1", ind)
    code("if nk == 0:")
    code(f"for i in range({ne}):", 2)
    code("eta[i] = eta1[i]", 3)
    if obj:
        code("if kobj > 0.0:", 2)
        code(f"for i in range({ne}):", 3)
        code("acc = 0.0", 4)
        code(f"for j in range({ne}):", 4)
        code("acc += N1[i, j] * gr[j]", 5)
        code("eta[i] = eta[i] + kobj * acc", 4)
    if rows:
        code("else:")
        code(f"JN = np.empty((nk, {ne}))", 2)
        code("for a in range(nk):", 2)
        code(f"for j in range({ne}):", 3)
        code("acc = 0.0", 4)
        code(f"for i in range({ne}):", 4)
        code("acc += J2k[a, i] * N1[i, j]", 5)
        code("JN[a, j] = acc", 4)
        # JNi = np.linalg.pinv(JN, rcond=1e-9): singular values <= 1e-9 s_max dropped
        code(f"G2 = np.empty(({ne}, nk))", 2)
        code("for a in range(nk):", 2)
        code(f"for j in range({ne}):", 3)
        code("G2[j, a] = JN[a, j]", 4)
        code("R2 = np.empty((nk, nk))", 2)
        code("s2 = np.empty(nk)", 2)
        code("jacobi_svd(G2, R2, s2)", 2)
        code("cut = 1e-9 * s2.max()", 2)
        code(f"JNi = np.zeros(({ne}, nk))", 2)
        code("for k in range(nk):", 2)
        code("if s2[k] > cut:", 3)
        code(f"for i in range({ne}):", 4)
        code("vk = G2[i, k] / s2[k] / s2[k]", 5)
        code("for a in range(nk):", 5)
        code("JNi[i, a] += vk * R2[a, k]", 6)
        code("rr = np.empty(nk)", 2)
        code("for a in range(nk):", 2)
        code("acc = 0.0", 3)
        code(f"for i in range({ne}):", 3)
        code("acc += J2k[a, i] * eta1[i]", 4)
        code("rr[a] = nu2[a] - acc", 3)
        code(f"yy = np.zeros({ne})", 2)
        code(f"for i in range({ne}):", 2)
        code("for a in range(nk):", 3)
        code("yy[i] += JNi[i, a] * rr[a]", 4)
        code(f"for i in range({ne}):", 2)
        code("acc = 0.0", 3)
        code(f"for j in range({ne}):", 3)
        code("acc += N1[i, j] * yy[j]", 4)
        code("eta[i] = eta1[i] + acc", 3)
        if obj:
            # N12 = N1 (I - JN^+ JN)
            code("if kobj > 0.0:", 2)
            code(f"Mm = np.eye({ne})", 3)
            code(f"for i in range({ne}):", 3)
            code(f"for j in range({ne}):", 4)
            code("acc = 0.0", 5)
            code("for a in range(nk):", 5)
            code("acc += JNi[i, a] * JN[a, j]", 6)
            code("Mm[i, j] -= acc", 5)
            code(f"gm = np.zeros({ne})", 3)
            code(f"for k in range({ne}):", 3)
            code(f"for j in range({ne}):", 4)
            code("gm[k] += Mm[k, j] * gr[j]", 5)
            code(f"for i in range({ne}):", 3)
            code("acc = 0.0", 4)
            code(f"for k in range({ne}):", 4)
            code("acc += N1[i, k] * gm[k]", 5)
            code("eta[i] = eta[i] + kobj * acc", 4)
    # soft start
    code(f"ramp = P[{oP('ramp')}]")
    code("if ramp > 0.0 and t < ramp:")
    code("u = max(t, 0.0) / ramp", 2)
    code("sc = u * u * (3.0 - 2.0 * u)", 2)
    code(f"for i in range({ne}):", 2)
    code("out[i] = sc * eta[i]", 3)
    code("else:")
    code(f"for i in range({ne}):", 2)
    code("out[i] = eta[i]", 3)
    code("return 0")

    tv = oP("ktovw")
    code.lines += ["", "", "@njit(cache=True, error_model='numpy', fastmath=_FM)", "def priority(t, x, P, W):",
                   '    """TaskPriorityKinematic.command at (t, x): eta_c, eta_c_dot into W; 0 or a status."""']
    code(f"q = np.empty({nq})")
    code(f"for i in range({nq}):")
    code("q[i] = x[i]", 2)
    code("c = math.cos(x[2])")
    code("s = math.sin(x[2])")
    code(f"qd = np.empty({nq})")
    code(f"qd[0] = (c * P[{tv}]) * x[{nq}] + (c * P[{tv + 1}]) * x[{nq + 1}]")
    code(f"qd[1] = (s * P[{tv}]) * x[{nq}] + (s * P[{tv + 1}]) * x[{nq + 1}]")
    code(f"qd[2] = P[{tv + 2}] * x[{nq}] + P[{tv + 3}] * x[{nq + 1}]")
    for k in range(3, nq):
        code(f"qd[{k}] = x[{nq + k - 1}]")
    code(f"ec = np.empty({ne})")
    code("st = velocity(t, q, P, ec)")
    code("if st != 0:")
    code("return st", 2)
    code(f"h = P[{oP('fdh')}]")
    code(f"qs = np.empty({nq})")
    steps = (("fp1", "h"), ("fm1", "-h")) if fd_order == 2 else \
        (("fp2", "2 * h"), ("fp1", "h"), ("fm1", "-h"), ("fm2", "-2 * h"))
    for name, sv in steps:
        code(f"sh = {sv}")
        code(f"for i in range({nq}):")
        code("qs[i] = q[i] + sh * qd[i]", 2)
        code(f"{name} = np.empty({ne})")
        code(f"st = velocity(t + sh, qs, P, {name})")
        code("if st != 0:")
        code("return st", 2)
    oec, oecd = W.off("ec"), W.off("ecd")
    code(f"for i in range({ne}):")
    code(f"W[{oec} + i] = ec[i]", 2)
    if fd_order == 2:
        code(f"W[{oecd} + i] = (fp1[i] - fm1[i]) / (2 * h)", 2)
    else:
        code(f"W[{oecd} + i] = (-fp2[i] + 8 * fp1[i] - 8 * fm1[i] + fm2[i]) / (12 * h)", 2)
    code("return 0")
    return code.text()


def _robust_lines(code: _Code, plan: Plan, P: Layout) -> None:
    """z_dot of AdaptiveController.__call__ with its robust options, from g = Y^T eta_e
    (indented under the adapt test)."""
    ns, ne = plan.n_set, plan.ne
    dz, sig, emod, bounds = plan.robust
    gi = P.off("Gi")
    for j in range(ns):
        code(f"upd{j} = -g{j}", 2)                                   # update = -(Y^T e)
    if dz or emod:
        code(f"nrm = math.sqrt({' + '.join(f'err{i} * err{i}' for i in range(ne))})", 2)
    if dz:
        code(f"fac = min(1.0, max(0.0, nrm / P[{P.off('dz')}] - 1.0))", 2)
        for j in range(ns):
            code(f"upd{j} = upd{j} * fac", 2)
    if sig:
        s_, p0 = P.off("sigma"), P.off("p0")
        for j in range(ns):
            leak = f"P[{s_}] * (z{j} - P[{p0 + j}])"
            code(f"upd{j} = upd{j} - {leak} * nrm" if emod else f"upd{j} = upd{j} - {leak}", 2)
    for j in range(ns):
        code(f"zd{j} = {' + '.join(f'P[{gi + j * ns + k}] * upd{k}' for k in range(ns))}", 2)
    if bounds:
        lo, hi = P.off("lo"), P.off("hi")
        for j in range(ns):
            code(f"if (z{j} >= P[{hi + j}] and zd{j} > 0.0) or (z{j} <= P[{lo + j}] and zd{j} < 0.0):", 2)
            code(f"zd{j} = 0.0", 3)


def _control_source(plan: Plan, P: Layout, W: Layout) -> str:
    ne, nq, nz = plan.ne, plan.nq, plan.nz
    oP = P.off
    code = _Code()
    code.lines += ["@njit(cache=True, error_model='numpy', fastmath=_FM)", "def control(t, x, P, W):",
                   '    """The controller at (t, x): eta_c, eta_c_dot, tau_bar, z_dot (and zeta) into W; 0 or a status.',
                   "",
                   "    Needs sin/cos of the coordinates in W (see rhs), writes the reference sample to W.", '    """']
    ot = W.off("trig")
    for k in range(2, nq):
        code(f"sq{k} = W[{ot + k}]")
        code(f"cq{k} = W[{ot + nq + k}]")
    for i in range(ne):
        code(f"e{i} = x[{nq + i}]")
    for j in range(nz):
        code(f"z{j} = x[{nq + ne + j}]")
    code.extend(_ref_lines(plan))
    oR = W.off("R")
    for s in range(13 + 3 * plan.nzeta):
        code(f"W[{oR + s}] = ref{s}")
    if plan.kind in ("adaptive", "known"):
        if plan.kin == "priority":
            # TaskPriorityKinematic.command: eta_c and its central difference (see _priority_source)
            code("st = priority(t, x, P, W)")
            code("if st != 0:")
            code("return st", 2)
            for i in range(ne):
                code(f"ec{i} = W[{W.off('ec') + i}]")
                code(f"ecd{i} = W[{W.off('ecd') + i}]")
        else:
            m = plan.m
            ee = plan.ee_rows
            code.extend(_kin_lines(plan, nq, ne))
            row = 0
            if plan.base_rows:
                code("nu0 = ref0")
                code("nu1 = ref1")
                code("nud0 = ref2")
                code("nud1 = ref3")
                row = 2
            for idx, r in enumerate(ee):
                j = row + idx
                g = f"P[{oP('gain') + idx}]"
                code(f"pdot = {code.sum([f'J_{j}_{k} * e{k}' for k in range(ne)])}")
                code(f"nu{j} = ref{7 + r} + {g} * (ref{4 + r} - pe{idx})")
                code(f"nud{j} = ref{10 + r} + {g} * (ref{7 + r} - pdot)")
            code(f"if not ({' and '.join(f'math.isfinite(nu{a})' for a in range(m))}):")
            code("return 5", 2)
            if plan.inverse == "dls":
                code(f"d2 = P[{oP('damp')}] ** 2")
                for a in range(m):
                    for b in range(a + 1):
                        code.comb(f"S_{a}_{b}", [f'J_{a}_{k} * J_{b}_{k}' for k in range(ne)] + (["d2"] if a == b else []), [])
                S = lambda i, j: f"S_{i}_{j}"  # noqa: E731

                def rhs2():
                    # w2r = nud - (Jd ec + J u2), after ec = J^T w, u2 = Jd^T w
                    for i in range(ne):
                        code(f"ec{i} = {code.sum([f'J_{a}_{i} * w{a}' for a in range(m)])}", 2)
                        code(f"u2{i} = {code.sum([f'Jd_{a}_{i} * w{a}' for a in range(m)])}", 2)
                    for a in range(m):
                        code(f"w2r{a} = nud{a} - ({code.sum([f'Jd_{a}_{i} * ec{i}' for i in range(ne)] + [f'J_{a}_{i} * u2{i}' for i in range(ne)])})", 2)
                    return [f"w2r{a}" for a in range(m)]

                # the second right-hand side depends on the first solution: emit per branch
                cond = _ldl(code, S, m, "sl")
                code(f"if {cond}:")
                _ldl_solve(code, "sl", m, [f"nu{a}" for a in range(m)], [f"w{a}" for a in range(m)], 2)
                b2 = rhs2()
                _ldl_solve(code, "sl", m, b2, [f"w2{a}" for a in range(m)], 2)
                code("else:")
                full = lambda i, j: S(max(i, j), min(i, j))  # noqa: E731
                _lu_solve(code, W, full, m, [f"nu{a}" for a in range(m)], [f"w{a}" for a in range(m)], 2)
                b2 = rhs2()
                _lu_solve(code, W, full, m, b2, [f"w2{a}" for a in range(m)], 2)
                for i in range(ne):
                    code(f"ecd{i} = u2{i} + {code.sum([f'J_{a}_{i} * w2{a}' for a in range(m)])}")
            elif plan.inverse == "exact":
                Jf = lambda i, j: f"J_{i}_{j}"  # noqa: E731
                oJ = W.off("J")   # kept for the error message (rank) of a singular task Jacobian
                for a in range(m):
                    for i in range(ne):
                        code(f"W[{oJ + a * ne + i}] = J_{a}_{i}")
                _lu_solve(code, W, Jf, m, [f"nu{a}" for a in range(m)], [f"ec{a}" for a in range(m)], 1, singular=7,
                          relative=True)
                for a in range(m):
                    code(f"w2r{a} = nud{a} - ({code.sum([f'Jd_{a}_{i} * ec{i}' for i in range(ne)])})")
                _lu_solve(code, W, Jf, m, [f"w2r{a}" for a in range(m)], [f"ecd{a}" for a in range(m)], 1, singular=7,
                          relative=True)
            else:  # pinv, derivative as kinematic.inverse_and_derivative
                oJ = W.off("J")
                code(f"Jm = W[{oJ}:{oJ + m * ne}].reshape(({m}, {ne}))")
                for a in range(m):
                    for i in range(ne):
                        code(f"Jm[{a}, {i}] = J_{a}_{i}")
                code("Pm = np.linalg.pinv(Jm, rcond=1e-10)")
                for i in range(ne):
                    for a in range(m):
                        code(f"Pm_{i}_{a} = Pm[{i}, {a}]")
                for i in range(ne):
                    code(f"ec{i} = {code.sum([f'Pm_{i}_{a} * nu{a}' for a in range(m)])}")
                for a in range(m):
                    code(f"w{a} = nu{a} - ({code.sum([f'J_{a}_{i} * ec{i}' for i in range(ne)])})")   # (I - J P) nu
                    code(f"w2{a} = {code.sum([f'Jd_{a}_{i} * ec{i}' for i in range(ne)])}")           # Jd P nu
                for i in range(ne):
                    code(f"t2{i} = {code.sum([f'Jd_{a}_{i} * w{a}' for a in range(m)])}")             # Jd^T r
                for a in range(m):
                    code(f"bb{a} = {code.sum([f'Pm_{i}_{a} * ec{i}' for i in range(ne)])}")          # P^T P nu
                    code(f"tt{a} = {code.sum([f'Pm_{i}_{a} * t2{i}' for i in range(ne)])}")          # P^T Jd^T r
                for i in range(ne):
                    code(f"cc{i} = {code.sum([f'Jd_{a}_{i} * bb{a}' for a in range(m)])}")            # Jd^T P^T P nu
                for a in range(m):
                    code(f"jc{a} = {code.sum([f'J_{a}_{i} * cc{i}' for i in range(ne)])}")
                for i in range(ne):
                    code(f"ecd{i} = {code.sum([f'Pm_{i}_{a} * (-w2{a} + tt{a} - jc{a} + nud{a})' for a in range(m)])}"
                         f" + cc{i}")
        for i in range(ne):
            code(f"err{i} = e{i} - ec{i}")
        k1 = oP("K1")
        if plan.kind == "adaptive":
            ns = plan.n_set
            gi = oP("Gi")
            code.extend(_reg_lines(plan, nq, ne))
            for i in range(ne):
                code(f"tb{i} = ({code.sum([f'Y_{i}_{j} * z{j}' for j in range(ns)])}) - "
                     f"({code.sum([f'P[{k1 + i * ne + j}] * err{j}' for j in range(ne)])})")
            code(f"if P[{oP('adapt')}] != 0.0:")
            for j in range(ns):
                code(f"g{j} = {code.sum([f'Y_{i}_{j} * err{i}' for i in range(ne)])}", 2)
            if any(plan.robust):
                _robust_lines(code, plan, P)
            else:
                for j in range(ns):
                    code(f"zd{j} = -({code.sum([f'P[{gi + j * ns + k}] * g{k}' for k in range(ns)])})", 2)
            code("else:")
            for j in range(ns):
                code(f"zd{j} = 0.0", 2)
        else:
            for i in range(ne):
                code(f"va{i} = ec{i}")
                code(f"aa{i} = ecd{i}")
            code.extend(_invdyn_lines(plan, nq, ne, oP("pc")))
            for i in range(ne):
                code(f"tb{i} = tau{i} - ({code.sum([f'P[{k1 + i * ne + j}] * err{j}' for j in range(ne)])})")
    else:
        n = ne
        kp, kz, ki, wc = oP("Kp"), oP("Kz"), oP("Ki"), oP("Wc")
        code("zeta0 = x[1]")
        for i in range(1, n):
            code(f"zeta{i} = x[{i + 1}]")
        code("s = math.sin(x[2])")
        code("if abs(s) < 1e-6:")
        code("W[0] = x[2]", 2)
        code("return 2", 2)
        code("c = math.cos(x[2])")
        # vw = solve(Wc[:2, :2], eta[:2]) with partial pivoting
        code(f"a00 = P[{wc}]")
        code(f"a01 = P[{wc + 1}]")
        code(f"a10 = P[{wc + n}]")
        code(f"a11 = P[{wc + n + 1}]")
        code("s0 = e0")
        code("s1 = e1")
        code("if abs(a10) > abs(a00):")
        code("a00, a01, a10, a11 = a10, a11, a00, a01", 2)
        code("s0, s1 = s1, s0", 2)
        code("if a00 == 0.0:")
        code("return 3", 2)
        code("l10 = a10 / a00")
        code("u11 = a11 - l10 * a01")
        code("if u11 == 0.0:")
        code("return 3", 2)
        code("vw1 = (s1 - l10 * s0) / u11")
        code("vw0 = (s0 - a01 * vw1) / a00")
        code("zdot0 = vw0 * s")
        code("zdot1 = vw1")
        for i in range(2, n):
            code(f"zdot{i} = e{i}")
        code("pd00 = -c / s ** 2 * zdot1")
        code("is_ = 1.0 / s")
        rz, rzv, rza = 13, 13 + n, 13 + 2 * n
        for i in range(n):
            code(f"er{i} = zeta{i} - ref{rz + i}")
            code(f"edot{i} = zdot{i} - ref{rzv + i}")
        for i in range(n):
            kze = code.sum([f"P[{kz + i * n + j}] * er{j}" for j in range(n)])
            code(f"kze{i} = {kze}")
            code(f"zr1_{i} = ref{rzv + i} - kze{i}")
            code(f"zr2_{i} = ref{rza + i} - ({code.sum([f'P[{kz + i * n + j}] * edot{j}' for j in range(n)])})")
            code(f"r{i} = edot{i} + kze{i}")
        # L[i, j] = Wc[i, j] * Pm[j, j] (Pm = diag(1/s, 1, ...)); L_dot[i, 0] = Wc[i, 0] * pd00
        for i in range(n):
            for j in range(n):
                if i < 2 and j < 2:
                    code(f"L_{i}_{j} = P[{wc + i * n + j}]" + (" * is_" if j == 0 else ""))
                else:   # blockdiag(base 2x2, identity), checked in make_plan
                    code(f"L_{i}_{j} = {'1.0' if i == j else '0.0'}")
        for i in range(n):
            code(f"va{i} = {code.sum([f'L_{i}_{j} * zr1_{j}' for j in range(n)])}")
            code(f"aa{i} = {code.sum([f'L_{i}_{j} * zr2_{j}' for j in range(n)] + ([f'P[{wc + i * n}] * pd00 * zr1_0'] if i < 2 else []))}")
        code.extend(_invdyn_lines(plan, nq, ne, oP("pc")))
        for j in range(n):
            phi = code.sum([f"L_{i}_{j} * tau{i}" for i in range(n)])
            kpr = code.sum([f"P[{kp + j * n + k}] * r{k}" for k in range(n)])
            kiz = (" - (" + code.sum([f"P[{ki + j * n + k}] * z{k}" for k in range(n)]) + ")") if nz else ""
            code(f"u{j} = ({phi}) - ({kpr}){kiz}")
        # tau_bar = solve(L^T, u): L^T = blockdiag(base 2x2, I) (Wc's structure, checked in make_plan)
        code("b00 = L_0_0")
        code("b01 = L_1_0")
        code("b10 = L_0_1")
        code("b11 = L_1_1")
        code("s0 = u0")
        code("s1 = u1")
        code("if abs(b10) > abs(b00):")
        code("b00, b01, b10, b11 = b10, b11, b00, b01", 2)
        code("s0, s1 = s1, s0", 2)
        code("if b00 == 0.0:")
        code("return 3", 2)
        code("l10 = b10 / b00")
        code("u11 = b11 - l10 * b01")
        code("if u11 == 0.0:")
        code("return 3", 2)
        code("tb1 = (s1 - l10 * s0) / u11")
        code("tb0 = (s0 - b01 * tb1) / b00")
        for i in range(2, n):
            code(f"tb{i} = u{i}")
        for i in range(n):
            code(f"ec{i} = 0.0")
            code(f"ecd{i} = 0.0")
        for j in range(nz):
            code(f"zd{j} = r{j}")
        oz = W.off("zeta")
        for i in range(n):
            code(f"W[{oz + i}] = zeta{i}")
    for name in ("ec", "ecd", "tb"):
        o = W.off(name)
        for i in range(ne):
            code(f"W[{o + i}] = {name}{i}")
    o = W.off("zd")
    for j in range(nz):
        code(f"W[{o + j}] = zd{j}")
    code("return 0")
    return code.text()


def _trig_store(code: _Code, nq: int, W: Layout) -> None:
    ot = W.off("trig")
    for k in range(2, nq):
        code(f"sq{k} = math.sin(x[{k}])")
        code(f"cq{k} = math.cos(x[{k}])")
        code(f"W[{ot + k}] = sq{k}")
        code(f"W[{ot + nq + k}] = cq{k}")


def _texpr(expr: str) -> str:
    """Python source of an expression of t as mobman.reference and mobman.sim.effects evaluate
    it (parsed by mobman.expr, printed by sympy; no user text reaches the source)."""
    from sympy.printing.pycode import PythonCodePrinter

    from mobman import expr as _expr

    pr = PythonCodePrinter({"fully_qualified_modules": True, "inline": True, "allow_unknown_functions": False})
    return "float(" + pr.doprint(_expr.parse(expr, "disturbance.torque")) + ")"


def _measure_source(plan: Plan, P: Layout, W: Layout) -> str:
    """``measure(t, x, P, W)``: Effects.measure, x with the sensor noise on q and eta (a sum of
    sinusoids per channel, tables in P) into W["xm"], and sin/cos of its coordinates into W."""
    nq, ne, nz = plan.nq, plan.ne, plan.nz
    comps = plan.effects[1]
    ox, ow, oph, oa, ot = W.off("xm"), P.off("nw"), P.off("nph"), P.off("namp"), W.off("trig")
    code = _Code()
    code.lines += ["@njit(cache=True, error_model='numpy', fastmath=_FM)", "def measure(t, x, P, W):",
                   '    """What the sensors report: the measured state (a view of W), its sin/cos into W."""']
    code(f"xm = W[{ox}:{ox + nq + ne + nz}]")
    code(f"for i in range({nq + ne}):")
    code("acc = 0.0", 2)
    code(f"for k in range({comps}):", 2)
    code(f"acc += P[{oa} + i] * math.sin(P[{ow} + i * {comps} + k] * t + P[{oph} + i * {comps} + k])", 3)
    code("xm[i] = x[i] + acc", 2)
    for j in range(nz):
        code(f"xm[{nq + ne + j}] = x[{nq + ne + j}]")
    for k in range(2, nq):
        code(f"W[{ot + k}] = math.sin(xm[{k}])")
        code(f"W[{ot + nq + k}] = math.cos(xm[{k}])")
    code("return xm")
    return code.text()


def _control_call(code: _Code, plan: Plan) -> None:
    """st = the controller on the state, or on the measured state with sensor noise."""
    if plan.effects and plan.effects[1]:
        code("xm = measure(t, x, P, W)")
        code("st = control(t, xm, P, W)")
    else:
        code("st = control(t, x, P, W)")


def _actuate_lines(code: _Code, plan: Plan, P: Layout, W: Layout) -> None:
    """rv = tau_bar reaching the plant - bias, as closed_loop_rhs with effects: actuator torques
    solve(H^T B, tau_bar), saturated, plus the disturbance, mapped back by H^T B."""
    ne = plan.ne
    dist, _, sat = plan.effects
    otv, ord_, otb = P.off("tovw"), P.off("rd"), W.off("tb")
    code(f"hh00 = cq2 * P[{otv}]")
    code(f"hh01 = cq2 * P[{otv + 1}]")
    code(f"hh10 = sq2 * P[{otv}]")
    code(f"hh11 = sq2 * P[{otv + 1}]")
    code(f"hh20 = P[{otv + 2}]")
    code(f"hh21 = P[{otv + 3}]")
    code(f"bb00 = cq2 / P[{ord_}]")
    code(f"bb10 = sq2 / P[{ord_}]")
    code(f"bb20 = P[{ord_ + 1}] / P[{ord_}]")
    code("ha00 = hh00 * bb00 + hh10 * bb10 + hh20 * bb20")
    code("ha01 = hh00 * bb00 + hh10 * bb10 - hh20 * bb20")
    code("ha10 = hh01 * bb00 + hh11 * bb10 + hh21 * bb20")
    code("ha11 = hh01 * bb00 + hh11 * bb10 - hh21 * bb20")
    # solve the base block with partial pivoting (np.linalg.solve on the block-diagonal H^T B)
    code("p00, p01, p10, p11 = ha00, ha01, ha10, ha11")
    code(f"s0 = W[{otb}]")
    code(f"s1 = W[{otb + 1}]")
    code("if abs(p10) > abs(p00):")
    code("p00, p01, p10, p11 = p10, p11, p00, p01", 2)
    code("s0, s1 = s1, s0", 2)
    code("l10 = p10 / p00")
    code("u11 = p11 - l10 * p01")
    code("ta1 = (s1 - l10 * s0) / u11")
    code("ta0 = (s0 - p01 * ta1) / p00")
    for i in range(2, ne):
        code(f"ta{i} = W[{otb + i}]")
    if sat:
        os_ = P.off("sat")
        for i in range(ne):
            code(f"ta{i} = min(max(ta{i}, -P[{os_ + i}]), P[{os_ + i}])")
    for i, d in enumerate(dist):
        code(f"ta{i} = ta{i} + {_texpr(d)}")
    code("rv0 = ha00 * ta0 + ha01 * ta1 - bias0")
    code("rv1 = ha10 * ta0 + ha11 * ta1 - bias1")
    for i in range(2, ne):
        code(f"rv{i} = ta{i} - bias{i}")


def _rhs_source(plan: Plan, P: Layout, W: Layout) -> str:
    nq, ne, nz = plan.nq, plan.ne, plan.nz
    nx = nq + ne + nz
    tv = P.off("tovw")
    code = _Code()
    code.lines += ["@njit(cache=True, error_model='numpy', fastmath=_FM)", "def rhs(t, x, P, W, out):",
                   '    """Closed-loop right-hand side into out; status 0 ok, 1 diverged (W[0:3] = t, index, value)."""']
    code(f"bound = P[{P.off('bound')}]")
    code(f"for i in range({nx}):")
    code("v = x[i]", 2)
    code("if not math.isfinite(v) or abs(v) > bound:", 2)
    code("W[0] = t", 3)
    code("W[1] = i", 3)
    code("W[2] = v", 3)
    code("return 1", 3)
    _trig_store(code, nq, W)
    _control_call(code, plan)
    code("if st != 0:")
    code("return st", 2)
    for i in range(ne):
        code(f"e{i} = x[{nq + i}]")
    code.extend(_dyn_lines(plan, nq, ne, P.off("pp")))
    otb = W.off("tb")
    if plan.effects:
        _actuate_lines(code, plan, P, W)
    else:
        for i in range(ne):
            code(f"rv{i} = W[{otb + i}] - bias{i}")
    Mb = lambda i, j: f"Mb_{i}_{j}"  # noqa: E731
    _spd_solve(code, W, Mb, ne, "ml", [(lambda: [f"rv{i}" for i in range(ne)], [f"ed{i}" for i in range(ne)])])
    code(f"out[0] = cq2 * P[{tv}] * e0 + cq2 * P[{tv + 1}] * e1")
    code(f"out[1] = sq2 * P[{tv}] * e0 + sq2 * P[{tv + 1}] * e1")
    code(f"out[2] = P[{tv + 2}] * e0 + P[{tv + 3}] * e1")
    for i in range(2, ne):
        code(f"out[{i + 1}] = e{i}")
    for i in range(ne):
        code(f"out[{nq + i}] = ed{i}")
    ozd = W.off("zd")
    for j in range(nz):
        code(f"out[{nq + ne + j}] = W[{ozd + j}]")
    code("return 0")
    n_p, n_w = P.size, W.size
    code.lines += ["", "", "@njit(cache=True)", "def rhs_packed(t, x, B):",
                   '    """rhs with P, W and out packed in one array B (fewer arguments: cheaper from Python)."""',
                   f"    return rhs(t, x, B[0:{n_p}], B[{n_p}:{n_p + n_w}], B[{n_p + n_w}:{n_p + n_w + nx}])"]
    return code.text()


def _output_source(plan: Plan, W: Layout) -> str:
    ne, nz, nq = plan.ne, plan.nzeta, plan.nq
    o_ee = 3 * ne + nz
    oR = W.off("R")
    code = _Code()
    code.lines += ["@njit(cache=True, error_model='numpy', fastmath=_FM)", "def output(t, x, P, W, o):",
                   '    """One row of the result: controller outputs, plant EE, reference (see kernels.assemble)."""']
    _trig_store(code, nq, W)
    _control_call(code, plan)
    code("if st == 0:")
    for name, base in (("ec", 0), ("ecd", ne), ("tb", 2 * ne)):
        for i in range(ne):
            code(f"o[{base + i}] = W[{W.off(name) + i}]", 2)
    for i in range(nz):
        code(f"o[{3 * ne + i}] = W[{W.off('zeta') + i}]", 2)
    code.extend(_ee_lines(plan, nq, o_ee))
    for i in range(3):
        code(f"o[{o_ee + i}] = eeo{i}")
    code(f"o[{o_ee + 3}] = W[{oR}]")
    code(f"o[{o_ee + 4}] = W[{oR + 1}]")
    for i in range(3):
        code(f"o[{o_ee + 5 + i}] = W[{oR + 4 + i}]")
    for i in range(nz):
        code(f"o[{o_ee + 8 + i}] = W[{oR + 13 + i}]")
    code("return st")
    code.lines += ["", "", "def _rhs_c(t, x, P, W, out):", "    return rhs(t, x, P, W, out)", "", "",
                   "def _output_c(t, x, P, W, o):", "    return output(t, x, P, W, o)", "", "",
                   "def make_cfuncs():",
                   '    """First-class (cfunc) versions of rhs and output for the kernels; cached by numba."""',
                   "    from numba import cfunc",
                   "    from mobman.fast.kernels import RHS_SIG",
                   "    return cfunc(RHS_SIG, cache=True)(_rhs_c), cfunc(RHS_SIG, cache=True)(_output_c)"]
    return code.text()


_HEADER = """\"\"\"Generated by mobman.fast (version {version}): compiled closed loop, plan {key}.

kind {kind}, plant {plant_key}, controller model {ctrl_key}. Do not edit; regenerated
when anything it depends on changes (the file name is a hash of all of it).
\"\"\"
import math
import numpy as np
from numba import njit
from math import sin, cos, tan, exp, log, sqrt, asin, acos, atan, sinh, cosh, tanh

from mobman.fast.kernels import jacobi_svd, lu_factor, lu_solve

# re-association, contraction (FMA), no signed zeros, reciprocals; never "no NaN / no inf":
# the divergence checks and the LDL pivot tests must see non-finite values
_FM = {{"reassoc", "contract", "nsz", "arcp"}}
"""


def generate_source(plan: Plan) -> str:
    """The full source of a plan's module."""
    P, W = layouts(plan)
    consts = [f"NQ = {plan.nq}", f"NE = {plan.ne}", f"NZ = {plan.nz}", f"NX = {plan.nq + plan.ne + plan.nz}",
              f"NZETA = {plan.nzeta}", f"N_OUT = {3 * plan.ne + 2 * plan.nzeta + 8}",
              f"LAYOUT_JSON = {json.dumps({'P': P.to_dict(), 'W': W.to_dict()})!r}"]
    parts = [_HEADER.format(version=FAST_VERSION, key=plan.key, kind=plan.kind, plant_key=plan.plant_key,
                            ctrl_key=plan.ctrl_key),
             "\n".join(consts) + "\n",
             *([_priority_source(plan, P, W)] if plan.kin == "priority" else []),
             *([_measure_source(plan, P, W)] if plan.effects and plan.effects[1] else []),
             _control_source(plan, P, W), _rhs_source(plan, P, W), _output_source(plan, W)]
    return "\n\n".join(parts)


# ------------------------------------------------------------------ load
def load_loop(plan: Plan):
    """The compiled module of ``plan``: from this process, from disk, or generated now."""
    key = plan.key
    with _LOCK:
        mod = _LOADED.get(key)
        if mod is not None:
            return mod
        path = fast_cache_dir() / f"loop_{key}" / "loop.py"
        if not path.exists():
            t0 = time.perf_counter()
            atomic_write_text(path, generate_source(plan))
            log.info("generated fast loop %s in %.2f s", key, time.perf_counter() - t0)
        name = f"mobman_fast_loop_{key}"
        if not _cfuncs_cached(path):
            compile_in_child(path, name)
        mod = codegen.load_module(path, name)
        _LOADED[key] = mod
        return mod


def _cfuncs_cached(path: Path) -> bool:
    """True if numba's cache beside the loop module ``path`` holds both first-class functions."""
    cache = path.parent / "__pycache__"
    return all(any(cache.glob(f"{path.stem}.{name}-*.nbi")) for name in ("_rhs_c", "_output_c"))


def compile_in_child(path: Path, name: str) -> bool:
    """Compile the loop module at ``path`` (imported as ``name``, as this process will: numba's
    cache records the module's name) into numba's on-disk cache in a child process.

    numba's machine code for these functions differs in the last bits between a process
    that compiled it and one that loaded it from the cache (measured: the improved
    controller's case1-z1 run takes 90,398 right-hand-side evaluations with freshly
    compiled code, 90,410 with the cached code of the same source; with the callees cached
    but the first-class functions compiled afresh, 90,206), and an adaptive integrator turns
    that into another step sequence. Compiling in a throw-away child means every process,
    the first one included, runs the same cached code: a run gives the same numbers whether
    its loop was compiled today or loaded.

    Returns
    -------
    bool
        False if the child failed (this process then compiles in-process, as before).
    """
    import subprocess
    import sys

    # a plain subprocess, not multiprocessing: Dask workers are daemonic and may not fork children
    code = ("import sys; from pathlib import Path; from mobman.model import codegen; "
            "codegen.load_module(Path(sys.argv[1]), sys.argv[2]).make_cfuncs()")
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", code, str(path), name], capture_output=True, text=True)
    if proc.returncode != 0:
        log.warning("fast path: compiling %s in a child process failed (%s); compiling here",
                    path.parent.name, (proc.stderr.strip().splitlines() or ["?"])[-1])
        return False
    log.info("compiled fast loop %s in a child process in %.1f s", path.parent.name, time.perf_counter() - t0)
    return True
