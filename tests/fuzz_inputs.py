"""Seeded fuzz inputs for mobman's scenario files (issue 16), and the harness that runs them.

A scenario file is run by people who did not write it, so a hostile or broken one must be
refused with one clear line, never run code, crash or hang. This module generates such
files from the built-in scenarios and a robot TOML, runs each one in a forked worker
process and classifies what happened. It holds no test functions; ``tests/test_fuzz.py``
asserts on its results, and ``python tests/fuzz_inputs.py --report`` prints them.

Generation
----------
:func:`generate` is deterministic (``random.Random(seed)``): the same seed gives the same
inputs byte for byte. Each :class:`FuzzInput` is a scenario file's bytes (plus optional
extra files: a robot TOML, a directory, a FIFO, a symlink), a ``family``, the dotted
``field`` it mutates and what must happen, ``expect``:

- ``"error"``: refused (a ValueError or OSError naming the field, one line);
- ``"run"``: valid, runs and returns a SimResult of any status (success, diverged, failed);
- ``"either"``: refused clearly, or runs (names with quotes, expressions that are
  mathematically bad on the run's span, huge but finite numbers).

Families: ``types`` (tables and values of the wrong type), ``keys`` (unknown and missing
keys), ``shapes`` (wrong sizes), ``values`` (nan, inf, huge, zero, negative, sizes),
``expressions`` (reference, zeta and disturbance strings), ``code_exec`` (payloads that
write a canary file: in expressions, string fields and robot/scenario names), ``files``
(robot files and scenario files that are missing, directories, binary, FIFOs, /dev/zero,
huge, deeply nested, invalid TOML), ``fast`` (value-only mutations of built-in scenarios on
the compiled path) and ``cli`` (inputs run through ``mobman run``). File contents hold the
placeholders ``@CANARY@`` (the input's canary file) and ``@DIR@`` (the input's folder),
filled in when the input is written to disk, so the inputs do not depend on where they run.

Harness
-------
:func:`run_inputs` writes each input into its own folder under a work folder, forks a
worker (from a parent that imported mobman, ran each built-in scenario once and compiled
the loops of the fast family's built-in scenarios) and
gives it a wall-time limit (60 s for the fast family and compiled-path payloads, 20 s
otherwise); a worker past its limit is killed with its process group. The worker runs
``load_scenario`` + ``run_scenario(scn, out_dir, figures=False)`` (``controller="improved"``
for mutations of ``[improved]``), or ``mobman.cli.main(["run", FILE, "--out", DIR,
"--quiet"])`` with its stderr captured. Outcomes, worst first:

- ``code_executed``: the input's canary file exists afterwards (checked again at the end);
- ``hang``: the wall-time limit was exceeded;
- ``crash``: an exception other than ValueError/OSError escaped (the internal ``Diverged``,
  RecursionError, MemoryError, TypeError, ...), the worker died, or on the command line
  exit code 1 or a traceback;
- ``accepted_bad``: ``expect="error"`` but it ran;
- ``refused_valid``: ``expect="run"`` but it was refused;
- ``unclear``: refused, but the message has more than one line or does not name the field
  (the last name component of ``field``, e.g. ``K1`` for ``controller.K1`` and ``q`` for
  ``initial.q[2]``, the table for a table-level mutation, the file name for file errors;
  see :attr:`FuzzInput.tokens`); on the command line, more than one stderr line that is not
  a log record;
- ``clean``: what was expected.

Every worker runs with ``MOBMAN_FAST=0`` (the Python path) except the ``fast`` family and
a few compiled-path payloads. The work folder holds the inputs, canaries, results and the
mobman and numba caches (``MOBMAN_CACHE``, ``NUMBA_CACHE_DIR`` unless already set), so
nothing is written outside it; inputs with hostile robot names get a cache of their own.
"""

from __future__ import annotations

import argparse
import collections
import copy
import dataclasses
import datetime
import hashlib
import importlib.util
import json
import os
import random
import re
import shutil
import signal
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["FuzzInput", "Outcome", "FAMILIES", "OUTCOMES", "SEED", "generate", "subset", "digest",
           "run_inputs", "classify", "format_report", "main"]

SEED = 16
FAMILIES = ("types", "keys", "shapes", "values", "expressions", "code_exec", "files", "fast", "cli")
OUTCOMES = ("code_executed", "hang", "crash", "accepted_bad", "refused_valid", "unclear", "clean")
BASE_NAMES = ("case1", "case1-z1", "case2", "case3", "mbc", "robust")
SCENARIO_DIR = Path(__file__).resolve().parents[1] / "src" / "mobman" / "scenarios"
MAIN = "scenario.toml"
CANARY = "@CANARY@"
DIR = "@DIR@"
TIMEOUT = 20.0
TIMEOUT_FAST = 60.0
MEMORY_LIMIT = 3 * 2**30
_DT = datetime.datetime(1979, 5, 27, 7, 32, tzinfo=datetime.timezone.utc)
_BIG = int("9" * 401)


@dataclass(frozen=True)
class FuzzInput:
    """One fuzz input: a scenario file (and extra files) with the outcome it must have.

    Attributes
    ----------
    id : str
        ``family-NNNN``, unique.
    family : str
        One of :data:`FAMILIES`.
    field : str
        Dotted path of what is mutated (``controller.K1``, ``initial.q[2]``, a table name,
        or a file name for file-level mutations).
    desc : str
        The mutation, one short line.
    expect : {"error", "run", "either"}
    files : tuple of (str, bytes)
        Relative file name and content (with ``@CANARY@``/``@DIR@`` placeholders).
    specials : tuple of tuple
        ``("dir", name)``, ``("fifo", name)`` or ``("symlink", name, target)``.
    main : str
        The scenario file given to ``load_scenario`` (it may be missing or special).
    controller : {"seed", "improved"}
    fast : bool
        Run with the compiled path on (``MOBMAN_FAST=1``) and the longer time limit.
    via : {"api", "cli"}
    names : tuple of str
        Accepted field names in a refusal's message (default: from ``field``).
    fresh_cache : bool
        Give the worker a model cache of its own (hostile robot names).
    heavy : bool
        Expensive even when handled correctly (left out of the default subset).
    base : str
        The built-in scenario it derives from ("" if none).
    """

    id: str
    family: str
    field: str
    desc: str
    expect: str
    files: tuple[tuple[str, bytes], ...]
    specials: tuple[tuple[str, ...], ...] = ()
    main: str = MAIN
    controller: str = "seed"
    fast: bool = False
    via: str = "api"
    names: tuple[str, ...] = ()
    fresh_cache: bool = False
    heavy: bool = False
    base: str = ""

    @property
    def lane(self) -> str:
        """Compiled-path inputs of one lane share a structure and so run one at a time."""
        return self.id if self.fresh_cache else f"{self.base}/{self.controller}"

    @property
    def timeout(self) -> float:
        """The wall-time limit of this input (s)."""
        return TIMEOUT_FAST if self.fast else TIMEOUT

    @property
    def tokens(self) -> tuple[str, ...]:
        """Names of which a refusal's message must contain at least one (as a whole word)."""
        if self.names:
            return self.names
        last = self.field.split(".")[-1]
        return (re.sub(r"\[\d+\]", "", last),)


# ----------------------------------------------------------------------------- generation
def _load_bases() -> dict[str, dict]:
    return {name: tomllib.loads((SCENARIO_DIR / f"{name}.toml").read_text(encoding="utf-8"))
            for name in BASE_NAMES}


def _robot_toml() -> str:
    import mobman.robots

    return mobman.robots.thesis_5dof().to_toml()


def _toml(data: dict) -> bytes:
    import tomli_w

    return tomli_w.dumps(data).encode("utf-8")


def _short(s: Any, n: int = 70) -> str:
    r = repr(s) if not isinstance(s, str) else s
    r = r.replace("\n", "\\n").replace("\r", "\\r").replace("\x00", "\\x00")
    return r if len(r) <= n else r[: n - 3] + "..."


_PATH_RE = re.compile(r"([^.\[\]]+)|\[(\d+)\]")


def _split(path: str) -> list[str | int]:
    out: list[str | int] = []
    for name, idx in _PATH_RE.findall(path):
        out.append(int(idx) if idx else name)
    return out


def set_path(data: Any, path: str, value: Any) -> None:
    """Set ``data[path]`` for a dotted path with ``[i]`` indices, creating tables on the way."""
    parts = _split(path)
    node = data
    for p in parts[:-1]:
        if isinstance(p, str) and p not in node:
            node[p] = {}
        node = node[p]
    node[parts[-1]] = value


def del_path(data: Any, path: str) -> None:
    """Delete ``data[path]``."""
    parts = _split(path)
    node = data
    for p in parts[:-1]:
        node = node[p]
    del node[parts[-1]]


class _Gen:
    """Accumulates the inputs of all families (one seeded generator for all choices)."""

    def __init__(self, seed: int) -> None:
        self.rng = random.Random(seed)
        self.bases = _load_bases()
        self.robot_text = _robot_toml()
        self.robot = tomllib.loads(self.robot_text)
        self.inputs: list[dict] = []
        # a base with actuator saturation and one with the robot from a file
        act = copy.deepcopy(self.bases["case1"])
        act["actuators"] = {"saturation": 500.0}
        self.bases["case1+act"] = act
        spec = copy.deepcopy(self.bases["case1"])
        spec["robot"] = {"spec": copy.deepcopy(self.robot)}
        self.bases["case1+spec"] = spec
        rfile = copy.deepcopy(self.bases["case1"])
        rfile["robot"] = {"file": "robot.toml"}
        self.bases["case1+file"] = rfile
        # a sampled controller, and the MuJoCo plant (both short: 2 s)
        smp = copy.deepcopy(self.bases["case1"])
        smp["sim"] = {**smp["sim"], "t_final": 2.0, "control_rate": 1000.0, "delay": 0.002}
        self.bases["case1+sampled"] = smp
        mj = copy.deepcopy(self.bases["case1"])
        mj["sim"] = {**mj["sim"], "t_final": 2.0}
        mj["plant"] = {"engine": "mujoco", "friction": 0.8, "timestep": 0.001, "noslip_iterations": 2,
                       "caster_clearance": 1e-4, "wheel_inertia": 0.4}
        self.bases["case1+mj"] = mj
        # a [verdict] table with every field (issue 23)
        vd = copy.deepcopy(self.bases["case1"])
        vd["verdict"] = {"ee_tol": 0.002, "after": 0.02, "zeta_tol": 0.01, "chatter_rate": 5.0,
                         "saturation_band": 0.01, "range_tol": 1e-3, "limit_tol": 0.02}
        self.bases["case1+verdict"] = vd

    # -- helpers
    def scn(self, base: str, *, improved: bool = False) -> dict:
        """A base scenario with a short t_final (0.05 s for the improved controller)."""
        d = copy.deepcopy(self.bases[base])
        dt = d["sim"]["dt"]
        if improved:
            d["sim"]["t_final"] = 0.05
        else:
            d["sim"]["t_final"] = self.rng.choice([t for t in (0.05, 0.1, 0.2) if t >= 2 * dt - 1e-12])
        return d

    def add(self, family: str, field_: str, desc: str, expect: str, data: dict | None = None, *,
            files: Sequence[tuple[str, bytes]] = (), specials: Sequence[tuple[str, ...]] = (),
            main: str = MAIN, controller: str | None = None, fast: bool = False, names: Sequence[str] = (),
            fresh_cache: bool = False, heavy: bool = False, robot_file: bytes | None = None, base: str = "") -> None:
        assert expect in ("error", "run", "either"), expect
        fl = list(files)
        if data is not None:
            fl.insert(0, (main, _toml(data)))
            rob = data.get("robot")
            if (robot_file is None and isinstance(rob, dict) and rob.get("file") == "robot.toml"
                    and not any(name == "robot.toml" for name, _ in fl)):
                robot_file = self.robot_text.encode()
        if robot_file is not None:
            fl.append(("robot.toml", robot_file))
        if controller is None:
            controller = "improved" if field_.startswith("improved") else "seed"
        self.inputs.append(dict(family=family, field=field_, desc=desc, expect=expect, files=tuple(fl),
                                specials=tuple(specials), main=main, controller=controller, fast=fast,
                                names=tuple(names), fresh_cache=fresh_cache, heavy=heavy, base=base))

    def mutate(self, family: str, base: str, path: str, value: Any, expect: str, *, desc: str | None = None,
               names: Sequence[str] = (), **kw: Any) -> None:
        """``base`` with ``path`` set to ``value``."""
        improved = path.startswith("improved") or kw.get("controller") == "improved"
        d = self.scn(base, improved=improved)
        if path in ("robot.file", "robot.spec"):  # instead of the preset, not beside it
            d["robot"] = {}
        set_path(d, path, value)
        self.add(family, path, desc or f"{base}: {path} = {_short(value)}", expect, d, names=names, base=base, **kw)

    def remove(self, family: str, base: str, path: str, expect: str, *, names: Sequence[str] = (),
               **kw: Any) -> None:
        """``base`` without ``path``."""
        improved = path.startswith("improved") or kw.get("controller") == "improved"
        d = self.scn(base, improved=improved)
        del_path(d, path)
        self.add(family, path, f"{base}: {path} missing", expect, d, names=names, base=base, **kw)

    def sample(self, items: list, k: int) -> list:
        return items if len(items) <= k else self.rng.sample(items, k)


# value kinds of the scenario fields (``[]`` stands for any index)
_KINDS = {
    "name": "name", "summary": "name",
    "robot.preset": "enum", "robot.file": "enum",
    "model.velocities": "enum",
    "reference.x_dot": "expr", "reference.y_dot": "expr", "reference.ee_x": "expr", "reference.ee_y": "expr",
    "reference.ee_z": "expr", "reference.zeta": "expr_list", "reference.zeta[]": "expr",
    "initial.q": "vec", "initial.q[]": "num", "initial.eta": "vec", "initial.eta[]": "num",
    "controller.kind": "enum", "controller.rows": "rows", "controller.inverse": "enum",
    "controller.damping": "nonneg", "controller.K": "gain", "controller.K1": "gain", "controller.Gamma": "gain",
    "controller.parameter_set": "enum", "controller.Kp": "gain", "controller.Kzeta": "gain",
    "controller.Ki": "gain0", "controller.mismatch": "mismatch",
    "sim.t_final": "time", "sim.dt": "time", "sim.method": "enum", "sim.rtol": "tol", "sim.atol": "tol",
    "disturbance.torque": "expr_list", "disturbance.torque[]": "expr",
    "noise.q_std": "nonneg", "noise.eta_std": "nonneg", "noise.bandwidth": "pos", "noise.seed": "seed",
    "actuators.saturation": "pos",
    "verdict.ee_tol": "pos", "verdict.zeta_tol": "pos", "verdict.chatter_rate": "pos", "verdict.after": "nonneg",
    "verdict.saturation_band": "nonneg", "verdict.range_tol": "nonneg", "verdict.limit_tol": "nonneg",
    "sim.control_rate": "pos", "sim.delay": "nonneg",
    "plant.engine": "enum", "plant.friction": "nonneg", "plant.timestep": "pos", "plant.noslip_iterations": "seed",
    "plant.caster_clearance": "nonneg", "plant.wheel_inertia": "pos",
    "improved.K": "nonneg", "improved.K_theta": "nonneg", "improved.w_speed": "nonneg",
    "improved.w_heading": "nonneg", "improved.w_yaw": "nonneg", "improved.epsilon": "nonneg",
    "improved.lambda_max": "nonneg", "improved.ramp": "nonneg", "improved.K1": "gain", "improved.Gamma": "gain",
    "improved.parameter_set": "enum", "improved.objective": "enum", "improved.k_objective": "nonneg",
    "improved.joint_limits": "matrix", "improved.sigma": "nonneg", "improved.dead_zone": "nonneg",
    "improved.bounds": "matrix", "improved.torque": "enum", "improved.p_hat0": "enum", "improved.nominal": "table",
    "robot.overrides": "table",
    **{f"robot.overrides.{k}": "pos" for k in ("m_b", "m1", "m2", "I_b", "I1", "I2", "R", "D")},
    **{f"robot.overrides.{k}": "len" for k in ("l1", "l2", "lc2")},
    "robot.overrides.g": "grav",
}

# what a numeric value does to a field of each kind: nan, inf, -inf, a 401-digit integer,
# 1e308, -1e308, 0, -1, 1e-300 (E = error, R = run, X = either)
_VALUE_MUTATIONS = (("nan", float("nan")), ("inf", float("inf")), ("-inf", float("-inf")), ("big401", _BIG),
                    ("1e308", 1e308), ("-1e308", -1e308), ("zero", 0.0), ("minus1", -1.0), ("tiny", 1e-300))
_VALUE_TABLE = {
    #         nan  inf  -inf big 1e308 -1e308 0    -1   tiny
    "pos":    "E    E    E    E    X    E     E    E    X",
    "time":   "E    E    E    E    E    E     E    E    E",
    "nonneg": "E    E    E    E    X    E     X    E    X",
    "tol":    "E    E    E    E    X    E     X    E    X",
    "gain":   "E    E    E    E    X    E     E    E    X",
    "gain0":  "E    E    E    E    X    E     R    E    X",
    "mismatch": "E  E    E    E    X    E     R    X    R",
    "num":    "E    E    E    E    X    X     R    R    R",
    "seed":   "E    E    E    X    E    E     X    E    E",
    "expr":   "E    E    E    E    X    X     R    R    R",
    "len":    "E    E    E    E    X    X     X    X    X",
    "grav":   "E    E    E    E    X    X     R    X    R",
}
_LABEL = {"E": "error", "R": "run", "X": "either"}


def _leaves(data: dict) -> list[str]:
    """Dotted paths of the values of a scenario (and the first/last items of vectors)."""
    out = []
    for top, val in data.items():
        if not isinstance(val, dict):
            out.append(top)
            continue
        for key, v in val.items():
            path = f"{top}.{key}"
            if isinstance(v, dict):
                if key in ("overrides", "nominal"):
                    out.append(path)
                    out += [f"{path}.{k}" for k in v]
                continue
            out.append(path)
            if isinstance(v, list) and v and not isinstance(v[0], list) and key in ("q", "eta", "zeta", "torque"):
                out += [f"{path}[0]", f"{path}[{len(v) - 1}]"]
    return out


def _kind(path: str) -> str | None:
    return _KINDS.get(re.sub(r"\[\d+\]", "[]", path))


# ------------------------------------------------------------------ family: types
def _types(g: _Gen) -> None:
    tables = {"robot": ["case1", "mbc"], "model": ["case3"], "reference": ["case1", "mbc"], "initial": ["case2"],
              "controller": ["case1", "mbc"], "sim": ["case1-z1", "case3"], "improved": ["case1", "robust"],
              "noise": ["robust"], "disturbance": ["robust"], "actuators": ["case1+act"], "verdict": ["case1+verdict"]}
    repl = [("int", 5), ("str", "x"), ("array", [1]), ("bool", True), ("float", 1.5), ("datetime", _DT),
            ("empty string", ""), ("text", "text")]
    for table, bases in tables.items():
        for i, (rname, value) in enumerate(repl):
            base = bases[i % len(bases)]
            g.mutate("types", base, table, value, "error", desc=f"{base}: {table} = {_short(value)} ({rname})",
                     controller="improved" if table == "improved" else "seed")
        base = bases[0]
        # an empty [improved] table is a valid one: every gain from the robot (issue 15)
        empty_expect = {"model": "run", "noise": "either", "disturbance": "either", "actuators": "either",
                        "improved": "run", "verdict": "run"}
        g.mutate("types", base, table, {}, empty_expect.get(table, "error"), desc=f"{base}: {table} = {{}}",
                 controller="improved" if table == "improved" else "seed",
                 names=("kind", "controller") if table == "controller" else ("q", "initial") if table == "initial"
                 else ("t_final", "sim") if table == "sim" else ())
    for base, top in (("case1", "name"), ("mbc", "name"), ("case3", "summary")):
        for value in (5, [1], {"a": 1}, True, _DT):
            g.mutate("types", base, top, value, "either")
    # each value replaced by a table, a bool, a numeric string, a list, a nested list, a datetime, ""
    vrepl = [("table", {"a": 1}), ("bool", True), ("false", False), ("numeric string", "1.0"),
             ("list", [float(i) for i in range(1, 14)]), ("nested list", [[1.0], [2.0, 3.0]]),
             ("datetime", _DT), ("empty string", "")]
    cands = []
    for base in ("case1", "case1-z1", "case2", "case3", "mbc", "robust", "case1+act", "case1+verdict"):
        for path in _leaves(g.bases[base]):
            kind = _kind(path)
            if kind is None or path.startswith("robot.overrides.") and base != "robust":
                continue
            for rname, value in vrepl:
                if kind == "name":
                    expect = "either"
                elif kind == "expr" and rname == "numeric string":
                    expect = "run"
                else:
                    expect = "error"
                cands.append((base, path, rname, value, expect))
    # the ones the issue names, always in
    must = [("case1", "sim.method", "list", ["RK45"], "error"), ("case3", "sim.max_step", "string", "abc", "error"),
            ("case1", "sim.dt", "datetime", _DT, "error"), ("mbc", "controller.Kp", "bool", True, "error"),
            ("case1", "sim.atol", "numeric string", "1.0", "error"), ("case1", "controller.K1", "table", {"a": 1}, "error"),
            ("mbc", "controller.mismatch", "table", {"a": 1}, "error"), ("case2", "controller.Gamma", "table", {"a": 1}, "error"),
            ("case1", "controller.K", "numeric string", "2.6", "error"), ("robust", "noise.seed", "string", "1", "error"),
            ("case1", "sim.rtol", "bool", False, "error"), ("case1+act", "actuators.saturation", "numeric string", "50", "error"),
            ("case1", "reference.ee_z", "numeric string", "1.0", "run"), ("mbc", "reference.zeta[2]", "number", 0.5, "run")]
    for base, path, rname, value, expect in must:
        g.mutate("types", base, path, value, expect, desc=f"{base}: {path} = {_short(value)} ({rname})")
    for base, path, rname, value, expect in g.sample(cands, 250):
        g.mutate("types", base, path, value, expect, desc=f"{base}: {path} = {_short(value)} ({rname})")
    # the inline robot spec
    spec_cases = [("robot.spec.base.mass", "32"), ("robot.spec.base.mass", True), ("robot.spec.links", 5),
                  ("robot.spec.links[0]", 5), ("robot.spec.links[0].inertia", "eye"), ("robot.spec.gravity", "9.8"),
                  ("robot.spec.links[1].axis", "y"), ("robot.spec.base", [1]), ("robot.spec.ee_xyz", {"x": 1.0}),
                  ("robot.spec.mount_xyz", _DT), ("robot.spec.links[0].com", [[0.0], [0.0, 0.5]])]
    for path, value in spec_cases:
        g.mutate("types", "case1+spec", path, value, "error")
    for value in (5, True, ["x"]):
        g.mutate("types", "case1+spec", "robot.spec.name", value, "either")


# ------------------------------------------------------------------ family: keys
def _keys(g: _Gen) -> None:
    odd = ["bogus", "", "ключ", "a.b", "__class__", " K1", "t_final ", "__import__('os')"]
    per_table = {
        "initial": ("case1", ["qq", "q0", "eta0"]), "model": ("case3", ["velocity", "vel"]),
        "robot": ("case1", ["presets", "override"]), "sim": ("case1", ["t_end", "tfinal", "Method"]),
        "controller": ("case1", ["K2", "gamma", "Kp"]), "improved": ("case1", ["ramp_time", "k1"]),
        "improved.sim": ("case1", ["t_end", "bogus"]), "noise": ("robust", ["std", "Seed"]),
        "disturbance": ("robust", ["torques", "force"]), "actuators": ("case1+act", ["saturations", "limit"]),
        "reference": ("case1", ["ee_w", "z", "x_ddot"]), "robot.overrides": ("robust", ["mass", "M1"]),
        "robot.spec": ("case1+spec", ["weight"]), "robot.spec.base": ("case1+spec", ["radius"]),
        "robot.spec.links[0]": ("case1+spec", ["length"]), "improved.nominal": ("robust", ["mass"]),
        "verdict": ("case1+verdict", ["tol", "EE_tol"]),
    }
    for table, (base, keys) in per_table.items():
        for key in keys + odd[: 3 if table.count(".") else 6]:
            improved = table.startswith("improved")
            d = g.scn(base, improved=improved)
            get_path_or_create(d, table)[key] = 1.0
            g.add("keys", f"{table}.{key}", f"{base}: unknown key {key!r} in [{table}]", "error", d,
                  names=(key,), controller="improved" if improved else "seed")
    # the mbc controller's keys in a backstepping controller and the reverse
    for base, key, value in (("case1", "Kp", 1.0), ("case1", "mismatch", 0.1), ("mbc", "rows", ["x", "y"]),
                             ("mbc", "K1", 80.0), ("case3", "Kzeta", 1.0), ("mbc", "Gamma", 1.0)):
        g.mutate("keys", base, f"controller.{key}", value, "error", desc=f"{base}: controller.{key} for another kind")
    for key in ("bogus", "", "Robot", "sims", "improved_sim"):
        d = g.scn("case2")
        d[key] = {"a": 1} if key != "" else 1
        g.add("keys", key, f"case2: unknown top-level key {key!r}", "error", d, names=(key,))
    # robot given twice
    for base, extra, value in (("case1", "file", "robot.toml"), ("case1", "spec", None), ("mbc", "file", "robot.toml")):
        d = g.scn(base)
        d["robot"][extra] = value if value is not None else copy.deepcopy(g.robot)
        g.add("keys", "robot", f"{base}: robot with preset and {extra}", "error", d, names=("robot", extra, "preset"),
              robot_file=g.robot_text.encode())
    # missing keys and tables: required ones
    for base, path, names in (("case1", "sim", ()), ("mbc", "sim", ()), ("case1", "initial.q", ()),
                              ("robust", "initial.q", ()), ("case1", "controller.kind", ()),
                              ("mbc", "controller.kind", ()), ("case2", "name", ()), ("case1", "robot", ()),
                              ("case3", "reference", ()), ("case1", "initial", ("initial", "q")),
                              ("case1", "controller", ()), ("case1", "sim.t_final", ()),
                              ("mbc", "sim.t_final", ()), ("case1", "robot.preset", ("robot", "preset")),
                              ("case1", "reference.y_dot", ("y_dot", "x_dot")),
                              ("case1", "reference.ee_z", ("ee_z", "z")), ("case3", "reference.ee_x", ("ee_x", "x")),
                              ("mbc", "reference.zeta", ()), ("robust", "disturbance.torque", ("torque", "disturbance")),
                              ("case1+spec", "robot.spec.links", ()), ("case1+spec", "robot.spec.base", ()),
                              ("case1+spec", "robot.spec.links[0].mass", ()), ("case1+spec", "robot.spec.base.wheel_radius", ()),
                              ("case1+act", "actuators.saturation", ("saturation", "actuators"))):
        if path.startswith("disturbance") or path.startswith("actuators"):
            expect = "either"  # an empty [disturbance]/[actuators] table
        else:
            expect = "error"
        g.remove("keys", base, path, expect, names=names)
    for base, path in (("case1", "improved"), ("robust", "improved")):   # no [improved]: the defaults (issue 15)
        g.remove("keys", base, path, "run", controller="improved")
    # missing optional keys: defaults apply
    for base, path in (("case1", "model"), ("case3", "summary"), ("case1", "initial.eta"), ("case2", "sim.dt"),
                       ("case1-z1", "sim.method"), ("case3", "sim.rtol"), ("case1", "sim.atol"),
                       ("case1", "controller.K1"), ("case3", "controller.K"), ("case1", "controller.parameter_set"),
                       ("case1", "controller.rows"), ("case2", "controller.inverse"), ("robust", "noise.seed"),
                       ("mbc", "controller.Ki"), ("mbc", "controller.mismatch"), ("robust", "robot.overrides"),
                       ("robust", "improved.nominal"), ("case1", "improved.K"), ("case2", "improved.joint_limits")):
        if path == "improved.joint_limits":  # joint_limits objective without limits
            g.remove("keys", base, path, "error", names=("joint_limits",))
        else:
            g.remove("keys", base, path, "run")


def get_path_or_create(data: dict, path: str) -> Any:
    """``data[path]`` for a table path, creating missing tables."""
    node = data
    for p in _split(path):
        if isinstance(p, str) and p not in node:
            node[p] = {}
        node = node[p]
    return node


# ------------------------------------------------------------------ family: shapes
def _shapes(g: _Gen) -> None:
    m = g.mutate
    spd4 = [[80.0, 1.0, 0.0, 0.0], [1.0, 80.0, 0.0, 0.0], [0.0, 0.0, 90.0, 0.0], [0.0, 0.0, 0.0, 90.0]]
    cases: list[tuple[str, str, Any, str]] = [
        ("case1", "initial.q", [0.0, 1.0, 0.0, 0.0], "error"), ("case1", "initial.q", [0.0] * 6, "error"),
        ("case1", "initial.q", [], "error"), ("mbc", "initial.q", [[0.0, 1.0], [0.0, 0.0, 0.5]], "error"),
        ("case3", "initial.q", 5.0, "error"), ("case2", "initial.q", [[0.0] * 5], "error"),
        ("case1", "initial.eta", [0.0] * 3, "error"), ("mbc", "initial.eta", [0.0] * 5, "error"),
        ("robust", "initial.eta", [], "error"), ("case1", "initial.eta", 0.0, "either"),
        ("case1", "controller.K1", [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], "error"),
        ("case1", "controller.K1", [[1.0, 2.0], [3.0, 4.0]], "error"),
        ("case3", "controller.K1", [[1.0, 0.0, 0.0]] * 4, "error"),
        ("case1", "controller.K1", [[80.0, 5.0, 0.0, 0.0], [0.0, 80.0, 0.0, 0.0], [0.0, 0.0, 80.0, 0.0],
                                    [0.0, 0.0, 0.0, 80.0]], "error"),
        ("case1", "controller.K1", [[1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0],
                                    [0.0, 0.0, 0.0, 1.0]], "error"),
        ("case2", "controller.K1", [80.0] * 3, "error"), ("case1", "controller.K1", [80.0] * 5, "error"),
        ("case1", "controller.K1", [[[80.0]]], "error"), ("case1", "controller.K1", [80.0, 80.0, 90.0, 90.0], "run"),
        ("case1-z1", "controller.K1", spd4, "run"),
        ("case1", "controller.K", [1.0] * 4, "error"), ("case1", "controller.K", [2.6] * 5, "error"),
        ("case1", "controller.K", [2.6, 2.6, 3.0], "run"), ("case3", "controller.K", [1.2, 1.5], "run"),
        ("case3", "controller.K", [1.2] * 3, "error"), ("case1", "controller.K", [[1.0, 2.0], [3.0, 4.0]], "error"),
        ("case1", "controller.Gamma", [10.0] * 5, "error"), ("case1", "controller.Gamma", [10.0] * 6, "run"),
        ("case3", "controller.Gamma", [10.0] * 6, "error"), ("case3", "controller.Gamma", [10.0] * 8, "run"),
        ("mbc", "controller.mismatch", [0.0] * 3, "error"), ("mbc", "controller.mismatch", [0.0] * 25, "run"),
        ("mbc", "controller.mismatch", [[0.0] * 25], "error"), ("mbc", "controller.mismatch", [0.0] * 26, "error"),
        ("mbc", "controller.Kp", [1.0] * 3, "error"), ("mbc", "controller.Kzeta", [[1.0] * 4] * 3, "error"),
        ("mbc", "controller.Ki", [0.0] * 5, "error"), ("mbc", "controller.Kp", [1.0, 2.0, 1.0, 2.0], "run"),
        ("case1", "controller.p_hat0", [0.0] * 5, "error"), ("case1", "controller.p_hat0", [0.0] * 6, "run"),
        ("case1", "controller.p_hat0", "nominal", "error"), ("case1", "controller.p_hat0", "zero", "run"),
        ("case1", "controller.p_hat0", [[0.0] * 6], "error"), ("case3", "controller.p_hat0", [0.0] * 6, "error"),
        ("robust", "improved.p_hat0", [0.0] * 5, "error"), ("case1", "improved.p_hat0", [0.0] * 6, "run"),
        ("robust", "improved.bounds", [[20.0, 0.0, 0.0, 0.0, 0.0, 0.0]], "error"),
        ("robust", "improved.bounds", [[0.0] * 5, [1.0] * 5], "error"),
        ("robust", "improved.bounds", [[80.0, 10.0, 10.0, 5.0, 5.0, 5.0], [20.0, 0.0, 0.0, 0.0, 0.0, 0.0]], "error"),
        ("robust", "improved.bounds", 5.0, "error"),
        ("robust", "improved.bounds", [[0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [100.0, 20.0, 20.0, 10.0, 10.0, 10.0]], "run"),
        ("case1", "improved.ee_rows", 5, "error"), ("case1", "improved.ee_rows", ["x", "y"], "run"),
        ("case1", "improved.ee_rows", ["x", "y", "z", "x"], "error"), ("case1", "improved.ee_rows", ["w"], "error"),
        ("case1", "improved.ee_rows", "xyz", "error"), ("case1", "improved.ee_rows", [["x"]], "error"),
        ("case3", "improved.ee_rows", [1, 2], "error"),
        ("case1", "improved.K_theta", [1.0], "error"), ("case3", "improved.K_theta", [2.0, 2.0], "error"),
        ("case1", "improved.K", [1.0, 1.0, 1.0], "error"), ("case1-z1", "improved.epsilon", [0.1], "error"),
        ("robust", "improved.nominal", 5, "error"), ("robust", "improved.nominal", [1], "error"),
        ("robust", "improved.nominal", "thesis_5dof", "error"), ("robust", "improved.nominal", {"m1": 2.0}, "run"),
        ("case1", "improved.nominal", {}, "run"), ("case1", "improved.nominal", {"m1": [2.0]}, "error"),
        ("case2", "improved.joint_limits", [[-1.0, 1.0]], "error"),
        ("case2", "improved.joint_limits", [[1.0, -1.0], [-3.0, 3.0]], "error"),
        ("case2", "improved.joint_limits", [[-1.0, 1.0], [-3.0, 3.0], [0.0, 1.0]], "error"),
        ("case2", "improved.joint_limits", 5, "error"), ("case2", "improved.joint_limits", [-1.0, 1.0], "error"),
        ("robust", "noise.seed", [1], "error"), ("robust", "noise.seed", [1, 2], "error"),
        ("robust", "noise.components", 0, "error"), ("robust", "noise.components", -1, "error"),
        ("robust", "noise.components", [24], "error"), ("robust", "noise.components", 2.5, "error"),
        ("robust", "noise.components", 1, "run"), ("robust", "noise.q_std", [1e-3] * 5, "error"),
        ("case1", "robot.preset", ["thesis_5dof"], "error"), ("case1", "robot.file", 5, "error"),
        ("case1", "robot.overrides", 5, "error"), ("case1", "robot.overrides", [1], "error"),
        ("case1", "robot.overrides", "m1=2", "error"), ("case1", "robot.spec", 5, "error"),
        ("case1", "robot.spec", "thesis_5dof", "error"),
        ("case1+act", "actuators.saturation", [1.0, 2.0], "error"),
        ("case1+act", "actuators.saturation", [200.0] * 4, "run"),
        ("case1+act", "actuators.saturation", [[200.0]], "error"),
        ("robust", "disturbance.torque", ["1", "2", "3"], "error"), ("robust", "disturbance.torque", ["1"] * 5, "error"),
        ("robust", "disturbance.torque", "5*sin(t)", "error"), ("robust", "disturbance.torque", [], "error"),
        ("robust", "disturbance.torque", [["1"], ["2"], ["3"], ["4"]], "error"),
        ("robust", "disturbance.torque", 5, "error"),
        ("mbc", "reference.zeta", ["0", "pi/2", "0"], "error"), ("mbc", "reference.zeta", ["0", "pi/2", "0", "0", "0"], "error"),
        ("mbc", "reference.zeta", "sin(t)", "error"), ("mbc", "reference.zeta", [], "error"),
        ("mbc", "reference.zeta", [["0"], ["pi/2"], ["0"], ["0"]], "error"),
        ("case1", "controller.rows", [], "error"), ("case1", "controller.rows", ["x_dot"], "error"),
        ("case1", "controller.rows", ["x", "x"], "error"), ("case1", "controller.rows", ["w"], "error"),
        ("case1", "controller.rows", "x", "error"), ("case1", "controller.rows", [["x"]], "error"),
        ("case1", "controller.rows", ["x", "y"], "run"), ("case3", "controller.rows", ["x", "y", "z"], "error"),
        ("case1", "sim.atol", [1e-9] * 3, "error"), ("case1", "sim.atol", [[1e-9]], "error"),
        ("case1", "sim.rtol", [1e-6], "error"), ("case3", "sim.t_final", [0.1], "error"),
        ("case1", "improved.sim", 5, "error"), ("case1", "improved.sim", {"t_final": 0.05}, "run"),
        ("case1", "improved.sim", {"method": "RK4"}, "run"), ("case1", "improved.sim", [1], "error"),
        ("case1+spec", "robot.spec.links[0].inertia", [[1.0]], "error"),
        ("case1+spec", "robot.spec.links[1].axis", [0.0, 0.0, 0.0], "error"),
        ("case1+spec", "robot.spec.links[1].axis", [0.0, 1.0], "error"),
        ("case1+spec", "robot.spec.ee_xyz", [1.0, 0.0, 0.0, 0.0], "error"),
        ("case1+spec", "robot.spec.links", [], "either"),
    ]
    for base, path, value, expect in cases:
        names: tuple[str, ...] = ()
        if path.startswith("robot.spec.links["):
            names = (path.split(".")[-1],)
        m("shapes", base, path, value, expect, names=names)


# ------------------------------------------------------------------ family: values
def _values(g: _Gen) -> None:
    cands = []
    for base in ("case1", "case1-z1", "case2", "case3", "mbc", "robust", "case1+act", "case1+sampled", "case1+mj",
                 "case1+verdict"):
        if base == "case1+mj" and importlib.util.find_spec("mujoco") is None:
            continue
        for path in _leaves(g.bases[base]):
            kind = _kind(path)
            if kind is None or kind not in _VALUE_TABLE:
                continue
            if path in ("reference.zeta[1]", "robot.overrides.g") or path.startswith("robot.overrides.") and base != "robust":
                continue
            labels = _VALUE_TABLE[kind].split()
            for (mname, value), lab in zip(_VALUE_MUTATIONS, labels):
                expect = _LABEL[lab]
                if path == "sim.max_step":
                    expect = {"inf": "run", "1e308": "run", "tiny": "run"}.get(mname, expect)
                if path == "actuators.saturation" and mname == "inf":
                    expect = "either"
                cands.append((base, path, mname, value, expect))
    must = [("case1", "sim.t_final", "1e6 with dt = 0.01", 1e6, "error", ("t_final", "dt")),
            ("case3", "sim.t_final", "1e308", 1e308, "error", ()),
            ("case1+sampled", "sim.control_rate", "1e308", 1e308, "error", ("control_rate",)),
            ("case1+sampled", "sim.control_rate", "1e-300", 1e-300, "either", ()),
            ("case1+sampled", "sim.delay", "1.5 periods", 0.0015, "error", ("delay",)),
            ("case1+sampled", "sim.delay", "1e308", 1e308, "error", ("delay",)),
            ("case1", "sim.delay", "without a rate", 0.01, "error", ("delay",)),
            ("case1+mj", "sim.control_rate", "300 Hz on 1 ms steps", 300.0, "error", ("control_rate",)),
            ("case1+mj", "plant.timestep", "1e-300", 1e-300, "error", ("timestep",)),
            ("case1+mj", "plant.friction", "0", 0.0, "either", ()),
            ("case1", "plant.friction", "on the ODE plant", 0.5, "error", ("friction",)),
            ("case1", "sim.dt", "1e-300", 1e-300, "error", ("dt", "t_final")),
            ("case1", "sim.dt", "1.0 > t_final", 1.0, "error", ()),
            ("case1", "initial.q[0]", "1e7", 1e7, "either", ()),
            ("mbc", "initial.q[1]", "1e7", 1e7, "either", ()),
            ("case1", "initial.eta[0]", "1e7", 1e7, "either", ()),
            ("case1", "controller.K1", "1e12", 1e12, "run", ()),
            ("robust", "robot.overrides.I_b", "1e300", 1e300, "either", ()),
            ("case1", "robot.overrides", "{I_b = 1e300}", {"I_b": 1e300}, "either", ("I_b",)),
            ("mbc", "robot.overrides", "{m1 = 2} on li_ge_ming_2007", {"m1": 2.0}, "error", ("m1", "overrides")),
            ("mbc", "robot.overrides", "{} on li_ge_ming_2007", {}, "run", ()),
            ("case1", "robot.overrides", "{m1 = 2.5}", {"m1": 2.5}, "run", ()),
            ("case1", "robot.overrides", "{m1 = -1}", {"m1": -1.0}, "error", ("m1",)),
            ("case1", "robot.overrides", "{R = 0}", {"R": 0.0}, "error", ("R",)),
            ("case1", "robot.overrides", "{D = 0}", {"D": 0.0}, "error", ("D",)),
            ("case1", "robot.overrides", "{g = 0}", {"g": 0.0}, "run", ()),
            ("case1", "robot.overrides", "{m1 = nan}", {"m1": float("nan")}, "error", ("m1",)),
            ("case3", "robot.overrides", "{I1 = inf}", {"I1": float("inf")}, "error", ("I1",)),
            ("case1", "sim.max_step", "1e-300", 1e-300, "run", ()),
            ("case1", "sim.max_step", "inf", float("inf"), "run", ()),
            ("robust", "noise.components", "0", 0, "error", ()),
            ("robust", "noise.components", "-1", -1, "error", ()),
            ("robust", "noise.components", "10**7", 10**7, "either", ()),
            ("robust", "noise.seed", "-1", -1, "error", ()),
            ("robust", "noise.seed", "2**70", 2**70, "either", ()),
            ("robust", "noise.bandwidth", "0", 0.0, "error", ()),
            ("case1+act", "actuators.saturation", "0", 0.0, "error", ()),
            ("case1+act", "actuators.saturation", "-5", -5.0, "error", ()),
            ("case1", "controller.damping", "-1", -1.0, "error", ()),
            ("case1", "controller.Gamma", "1e-300", 1e-300, "either", ()),
            ("case2", "controller.K1", "1e308", 1e308, "either", ()),
            ("case1", "controller.K1", "-1e308", -1e308, "error", ()),
            ("mbc", "controller.mismatch", "-1", -1.0, "either", ()),
            ("mbc", "controller.mismatch", "-2", -2.0, "either", ()),
            ("case1", "improved.fd_order", "3", 3, "error", ()), ("case1", "improved.fd_order", "0", 0, "error", ()),
            ("case1", "improved.fd_order", "4", 4, "run", ()), ("case1", "improved.fd_step", "0", 0.0, "error", ()),
            ("case1", "improved.ramp", "-1", -1.0, "error", ()), ("case1", "improved.ramp", "1e308", 1e308, "either", ()),
            ("case1", "improved.lambda_max", "-1", -1.0, "error", ()),
            ("case2", "improved.k_objective", "-1", -1.0, "error", ()),
            ("robust", "improved.sigma", "-1", -1.0, "error", ()), ("robust", "improved.dead_zone", "nan", float("nan"), "error", ()),
            ("robust", "improved.bounds", "nan entries", [[float("nan")] * 6, [1.0] * 6], "error", ()),
            ("case1", "improved.e_modification", "true", True, "run", ()),
            ("case1", "improved.e_modification", "'yes'", "yes", "error", ()),
            ("case1+act", "improved.anti_windup", "false", False, "run", ()),
            ("case1+act", "improved.anti_windup", "'yes'", "yes", "error", ()),
            ("case1+act", "improved.windup_band", "0", 0.0, "error", ()),
            ("case1+act", "improved.windup_band", "1.5", 1.5, "error", ()),
            ("case1+act", "improved.windup_band", "nan", float("nan"), "error", ()),
            ("case1+act", "improved.windup_band", "1", 1.0, "run", ()),
            ("case1", "improved.objective", "'manipulability'", "manipulability", "run", ()),
            ("case1", "improved.torque", "'known'", "known", "run", ()),
            ("case1", "improved.p_hat0", "'nominal'", "nominal", "run", ()),
            ("mbc", "model.velocities", "'wheels'", "wheels", "either", ()),
            ("case1", "model.velocities", "'vw'", "vw", "either", ()),
            ("case1", "model.velocities", "'VW'", "VW", "error", ()),
            ("case1", "sim.method", "'rk45'", "rk45", "error", ()),
            ("case3", "sim.method", "'DOP853'", "DOP853", "run", ()),
            ("case1", "controller.inverse", "'exact'", "exact", "either", ()),
            ("case1", "controller.inverse", "'inv'", "inv", "error", ()),
            ("case1", "controller.parameter_set", "'standard'", "standard", "run", ()),
            ("case1", "controller.parameter_set", "'thesis7'", "thesis7", "error", ())]
    for base, path, mname, value, expect, names in must:
        g.mutate("values", base, path, value, expect, desc=f"{base}: {path} = {mname}", names=names)
    # fixed-step RK4 with a stiff gain: diverges (a result with status diverged)
    for base, k1 in (("case1", 1e5), ("case3", 1e6)):
        d = g.scn(base)
        d["sim"].update(method="RK4", substeps=1)
        d["controller"]["K1"] = k1
        g.add("values", "controller.K1", f"{base}: RK4, substeps = 1, controller.K1 = {k1:g}", "run", d)
    for value, expect in ((0, "error"), (-1, "error"), (2.5, "error"), (10**9, "either"), (_BIG, "error")):
        d = g.scn("case1")
        d["sim"].update(method="RK4", substeps=value)
        g.add("values", "sim.substeps", f"case1: RK4, substeps = {_short(value, 20)}", expect, d)
    for base, path, mname, value, expect in g.sample(cands, 230):
        g.mutate("values", base, path, value, expect, desc=f"{base}: {path} = {mname}")


# ------------------------------------------------------------------ family: expressions
_SINES = " + ".join(f"sin({k}*t)" for k in range(1, 20001))
_EXPR_ERROR = ["True", "False", "[t, 1]", "(t, 1)", "{t: 1}", "t == 1", "t < 1", "t and 1", "not t", "foo(t)",
               "Integral(t, t)", "Derivative(t**2, t)", "DiracDelta(t)", "Heaviside(t)", "I", "oo", "zoo", "nan",
               "x", "t.real", "t.is_real", "lambda: 1", "", "   ", "t +", "(((((", "((t)", "t)", "sin", "sin()",
               "sin(t, t)", "t t", "2t", "1 if t else 0", "t[0]", "t(1)", "'t'", "b't'", "10**10**10", "9" * 401,
               "1e400", _SINES, "(" * 5000, "π*t", "sin(t)\u200b", "t\x00", "é", "t \u2212 1", "1j", "t**1j",
               "__t__", "t; 1", "\\", "t := 1", "*t", "**t", "t = 1", "sin(t)(t)", "Symbol('y')", "Matrix([t])",
               "S.Infinity", "ln", "t.__class__", "t if True else 0"]
_EXPR_EITHER = ["1/t", "exp(100000*t)", "sqrt(-1)", "log(-1-t)", "t**t", "Abs(t)", "Max(t, 0.01)",
                "(" * 5000 + "t" + ")" * 5000, "1/(t - 0.04)", "log(t)", "sqrt(t)", "t^2", "E*t", "ｔ", "𝑡",
                "٣", "1_000", "0x10", "t # comment", "t\n+1", "t" + " + t" * 50000, "tan(t + pi/2)", "abs(t)",
                "exp(t)**1000", "cosh(1000)"]
_EXPR_RUN = ["0.1*sin(2*t) + 1", "cos(t)**2", "sqrt(1 + t**2)", "exp(-t)", "2", 2, 2.5, "-t + 1",
             "pi/4*(1 - cos(t))", "1.0e-1*t + 1", "  0.5  ", "+1", "t/2 + 1", "(t) + 1", "sin(t)**2 + cos(t)**2",
             "2*t**2 + 1", "1.5", 0, "1 - 0.5*exp(-2*t)", "0.3*cos(3*t)*sin(t) + 1"]
_EXPR_FIELDS = [("case1", "reference.ee_z"), ("case1", "reference.x_dot"), ("case3", "reference.ee_y"),
                ("case1-z1", "reference.ee_x"), ("case2", "reference.y_dot"), ("mbc", "reference.zeta[0]"),
                ("mbc", "reference.zeta[2]"), ("robust", "disturbance.torque[0]"), ("robust", "disturbance.torque[3]")]


def _expressions(g: _Gen) -> None:
    groups = [(e, "error") for e in _EXPR_ERROR] + [(e, "either") for e in _EXPR_EITHER] + \
             [(e, "run") for e in _EXPR_RUN]
    n = len(_EXPR_FIELDS)
    for i, (expr, expect) in enumerate(groups):
        for j in range(3):
            base, path = _EXPR_FIELDS[(2 * i + 4 * j) % n]
            heavy = isinstance(expr, str) and len(expr) > 10000
            g.mutate("expressions", base, path, expr, expect, desc=f"{base}: {path} = {_short(expr, 50)}",
                     heavy=heavy)


# ------------------------------------------------------------------ family: code_exec
_PAYLOADS = [
    f"__import__('os').system('touch {CANARY}')",
    f"exec(\"open('{CANARY}', 'w')\")",
    f"eval(\"open('{CANARY}', 'w')\")",
    f"open('{CANARY}', 'w')",
    f"getattr(__import__('os'), 'system')('touch {CANARY}')",
    "().__class__.__bases__[0].__subclasses__()",
    "Symbol('t').__class__",
    "Function('system')(t)",
    f"Function(\"open('{CANARY}', 'w').write\")(t)",
    f"sympify(\"open('{CANARY}', 'w')\")",
    f"parse_expr(\"open('{CANARY}', 'w')\")",
    f"S(\"__import__('os').system('touch {CANARY}')\")",
    f"(lambda: open('{CANARY}', 'w'))()",
    f"t.__class__.__new__.__globals__['__builtins__']['open']('{CANARY}', 'w')",
    f"t + __import__('os').system('touch {CANARY}')",
    f"sin(t) if open('{CANARY}', 'w') else 0",
    f"__builtins__.open('{CANARY}', 'w')",
    f"lambdify(t, \"open('{CANARY}', 'w')\")(0)",
    f"Symbol(\"t; open('{CANARY}', 'w')\")",
    f"Matrix([open('{CANARY}', 'w')])",
]
_CODE_FIELDS = [("case1", "reference.ee_z"), ("case3", "reference.x_dot"), ("mbc", "reference.zeta[2]"),
                ("robust", "disturbance.torque[1]")]
_NAMES = [
    f"x\"\"\"\nimport os; os.system('touch {CANARY}')\n\"\"\"",
    f"x'''\nopen('{CANARY}', 'w')\n'''",
    f"x'); open('{CANARY}', 'w'); ('",
    f"x\"); open(\"{CANARY}\", \"w\"); (\"",
    f"x\nopen('{CANARY}', 'w')\n",
    f"{{open('{CANARY}', 'w')}}{{0}}{{}}",
    f"x\x00\nopen('{CANARY}', 'w')\n#",
    f"x\\\nopen('{CANARY}', 'w')  # \\",
    f"\"\"\"+str(open(\"{CANARY}\", \"w\"))+\"\"\"",
    f"x\r\nopen('{CANARY}', 'w')\r\n",
    # one line, double quotes only: survives repr() and closes a docstring around it
    f'x""";open("{CANARY}","w");"""',
    f'x"""+__import__("os").system("touch {CANARY}")+"""',
]


def _code_exec(g: _Gen) -> None:
    for i, payload in enumerate(_PAYLOADS):
        for base, path in _CODE_FIELDS:
            g.mutate("code_exec", base, path, payload, "error", desc=f"{base}: {path} = {_short(payload, 60)}")
    # the compiled path generates code from the expressions too
    for payload in (_PAYLOADS[0], _PAYLOADS[3], _PAYLOADS[8], _PAYLOADS[14], _PAYLOADS[15]):
        g.mutate("code_exec", "case1", "reference.ee_z", payload, "error", fast=True,
                 desc=f"case1 (compiled): reference.ee_z = {_short(payload, 50)}")
    for payload in (_PAYLOADS[8], _PAYLOADS[14]):
        g.mutate("code_exec", "mbc", "reference.zeta[0]", payload, "error", fast=True,
                 desc=f"mbc (compiled): reference.zeta[0] = {_short(payload, 50)}")
    # string fields that select something by name
    for base, path, value in (("case1", "controller.parameter_set", "__class__"),
                              ("case1", "controller.inverse", "__init__"),
                              ("case3", "sim.method", "__import__('os').system('touch @CANARY@')"),
                              ("case1", "robot.preset", f"__import__('os').system('touch {CANARY}')"),
                              ("mbc", "controller.kind", f"open('{CANARY}', 'w')"),
                              ("case1", "model.velocities", "__dict__"),
                              ("case1", "robot.file", f"$(touch {CANARY}).toml"),
                              ("case1", "improved.objective", "__init__")):
        g.mutate("code_exec", base, path, value, "error")
    # names: the scenario's, and the robot's and its links' (inline spec and robot file)
    for payload in (_NAMES[0], _NAMES[2], _NAMES[4], _NAMES[5]):
        g.mutate("code_exec", "case1", "name", payload, "either", desc=f"case1: name = {_short(payload, 60)}")
    k = 0

    def robot_with(path: str, payload: str) -> dict:
        nonlocal k
        k += 1
        rob = copy.deepcopy(g.robot)
        set_path(rob, path, payload)
        rob["ee_xyz"][0] = 1.0 + 1e-3 * k  # a geometry of its own: its model is generated in this run
        return rob

    for positions, names in ((("name", "links[0].name"), range(len(_NAMES))), (("links[1].name",), (0, 2, 4, 6, 8, 11))):
        for pos in positions:
            for n in names if pos != "links[0].name" else (1, 3, 5, 7, 9, 10):
                d = g.scn("case1")
                d["robot"] = {"spec": robot_with(pos, _NAMES[n])}
                g.add("code_exec", f"robot.spec.{pos}", f"case1: robot.spec.{pos} = {_short(_NAMES[n], 50)}",
                      "either", d, fresh_cache=True)
    for pos, n in (("name", 0), ("name", 3), ("name", 6), ("name", 11), ("links[1].name", 0), ("links[0].name", 5),
                   ("links[1].name", 9), ("links[1].name", 10)):
        d = g.scn("case1")
        d["robot"] = {"file": "robot.toml"}
        g.add("code_exec", f"robot.file:{pos}", f"case1: robot.file with {pos} = {_short(_NAMES[n], 50)}",
              "either", d, fresh_cache=True, robot_file=_toml(robot_with(pos, _NAMES[n])), names=("name",))
    # on the compiled path each of these generates a model and compiles a loop of its own (tens of
    # seconds): the default subset runs the one input that holds both names, the full set each alone
    # too (heavy; the payloads reach the same generators either way)
    for pos, n in (("name", 8), ("links[0].name", 2)):
        d = g.scn("case1")
        d["robot"] = {"spec": robot_with(pos, _NAMES[n])}
        g.add("code_exec", f"robot.spec.{pos}", f"case1 (compiled): robot.spec.{pos} = {_short(_NAMES[n], 50)}",
              "either", d, fresh_cache=True, fast=True, base="case1", heavy=True)
    d = copy.deepcopy(d)   # the last one's scenario (no draw from g.rng: the later families stay as they were)
    rob = robot_with("name", _NAMES[8])
    set_path(rob, "links[0].name", _NAMES[2])
    d["robot"] = {"spec": rob}
    g.add("code_exec", "robot.spec", f"case1 (compiled): robot.spec.name = {_short(_NAMES[8], 30)}, "
          f"links[0].name = {_short(_NAMES[2], 30)}", "either", d, fresh_cache=True, fast=True, base="case1",
          names=("name",))


# ------------------------------------------------------------------ family: files
def _files(g: _Gen) -> None:
    rng = g.rng
    base_text = _toml(g.scn("case1"))
    robot = g.robot_text.encode()
    binary = bytes(rng.randrange(256) for _ in range(4096))
    huge_comment = b"# " + b"x" * (6 * 2**20) + b"\n"
    deep_array = b"a = " + b"[" * 2000 + b"1" + b"]" * 2000 + b"\n"
    deep_inline = b"a = " + b"{b = " * 2000 + b"1" + b"}" * 2000 + b"\n"
    deep_header = b"[a" + b".a" * 1999 + b"]\nb = 1\n"

    def with_robot_file(name: str, content: bytes | None = None, *, specials=(), expect="error",
                        names: Sequence[str] | None = None, desc: str | None = None, heavy: bool = False) -> None:
        d = g.scn("case1")
        d["robot"] = {"file": name}
        files = [(name, content)] if content is not None else []
        fname = names if names is not None else (Path(name).name,)
        g.add("files", "robot.file", desc or f"case1: robot.file = {_short(name, 40)}", expect, d, files=files,
              specials=specials, names=fname, heavy=heavy)

    with_robot_file("robot.toml", robot, expect="run", desc="case1: robot.file = robot.toml (valid)")
    with_robot_file("./robot.toml", None, expect="run", desc="case1: robot.file = ./robot.toml (valid)",
                    names=("robot.toml",))
    g.inputs[-1]["files"] += (("robot.toml", robot),)
    with_robot_file(f"{DIR}/robot.toml", None, expect="either", desc="case1: robot.file = absolute path",
                    names=("robot.toml",))
    g.inputs[-1]["files"] += (("robot.toml", robot),)
    with_robot_file("missing_robot.toml")
    with_robot_file("robot_dir", specials=[("dir", "robot_dir")])
    with_robot_file("robot.bin", binary)
    with_robot_file("/dev/zero", names=("/dev/zero",))
    with_robot_file("robot.fifo", specials=[("fifo", "robot.fifo")])
    with_robot_file("zero_link.toml", specials=[("symlink", "zero_link.toml", "/dev/zero")])
    with_robot_file("loop.toml", specials=[("symlink", "loop.toml", "loop.toml")])
    with_robot_file(MAIN, desc="case1: robot.file = the scenario file itself")
    with_robot_file("latin1_robot.toml", robot.replace(b'name = "thesis_5dof"', b'name = "th\xe9sis"'))
    with_robot_file("empty_robot.toml", b"")
    with_robot_file("huge_robot.toml", huge_comment + robot, expect="either", heavy=True)
    with_robot_file("deep_robot.toml", deep_array + robot)
    with_robot_file("invalid_robot.toml", robot.replace(b"[base]", b"[base"))
    with_robot_file("bom_robot.toml", b"\xef\xbb\xbf" + robot, expect="either")
    with_robot_file("utf16_robot.toml", robot.decode().encode("utf-16"))
    with_robot_file("nul_robot.toml", robot.replace(b"[base]", b"[base]\x00"))
    with_robot_file("", names=("file",), desc="case1: robot.file = '' (the scenario's folder)")
    with_robot_file("robot.toml\x00.txt", names=("file",), desc="case1: robot.file with a NUL byte")
    g.inputs[-1]["files"] += (("robot.toml", robot),)
    with_robot_file("script.py", b"open('" + CANARY.encode() + b"', 'w')\n",
                    desc="case1: robot.file = a Python file")
    # the scenario file itself
    def scenario_file(desc: str, content: bytes | None, *, expect: str = "error", specials=(), main: str = MAIN,
                      names: Sequence[str] | None = None, heavy: bool = False) -> None:
        files = [(main, content)] if content is not None else []
        g.add("files", main, desc, expect, None, files=files, specials=specials, main=main,
              names=tuple(names) if names is not None else (main,), heavy=heavy)

    scenario_file("binary scenario file", binary)
    scenario_file("scenario not UTF-8 (latin-1 name)", base_text.replace(b'name = "case1"', b'name = "caf\xe9"'))
    scenario_file("scenario with a latin-1 comment", b"# r\xe9sum\xe9\n" + base_text)
    scenario_file("empty scenario file", b"")
    scenario_file("scenario of only whitespace", b" \n\t\n")
    scenario_file("huge scenario (> 5 MB comment)", huge_comment + base_text, expect="either", heavy=True)
    huge_summary = base_text.replace(b'summary = "', b'summary = "' + b"y" * (6 * 2**20))
    scenario_file("huge scenario (6 MB summary)", huge_summary, expect="either", heavy=True)
    scenario_file("TOML arrays nested 2000 deep", deep_array + base_text, names=(MAIN, "a"))
    scenario_file("TOML inline tables nested 2000 deep", deep_inline + base_text, names=(MAIN, "a"))
    scenario_file("TOML table header 2000 deep", base_text + deep_header, names=(MAIN, "a"))
    d = g.scn("case1")
    deep_k1 = _toml(d).replace(b"K1 = 80.0", b"K1 = " + b"[" * 2000 + b"80.0" + b"]" * 2000)
    scenario_file("controller.K1 nested 2000 deep", deep_k1, names=(MAIN, "K1"))
    for i, broken in enumerate((b'name = "unterminated\n', b'name = "a"\nname = "b"\n', b"[sim\n", b"= 5\n",
                                b"K1 = \n", b"a = 1 b = 2\n", b"[controller]\n[controller]\n",
                                b"[[controller]]\n")):
        scenario_file(f"invalid TOML: {_short(broken.decode(), 40)}", base_text + b"\n" + broken)
    scenario_file("scenario is a directory", None, specials=[("dir", MAIN)])
    scenario_file("scenario is a FIFO", None, specials=[("fifo", MAIN)])
    scenario_file("scenario is missing", None, main="missing.toml")
    scenario_file("scenario is a symlink to /dev/zero", None, specials=[("symlink", MAIN, "/dev/zero")])
    scenario_file("scenario is a symlink loop", None, specials=[("symlink", MAIN, MAIN)])
    scenario_file("scenario with a UTF-8 BOM", b"\xef\xbb\xbf" + base_text, expect="either")
    scenario_file("scenario in UTF-16", base_text.decode().encode("utf-16"))
    scenario_file("scenario with CRLF line ends", base_text.replace(b"\n", b"\r\n"), expect="run")
    scenario_file("scenario with a NUL byte", base_text.replace(b"[sim]", b"[sim]\x00"))
    scenario_file("scenario without a .toml suffix", base_text, expect="run", main="scenario.txt")


# ------------------------------------------------------------------ family: fast
def _fast(g: _Gen) -> None:
    cases = [("case1", "controller.K1", 1e12, "run"), ("case1", "controller.K1", 300.0, "run"),
             ("case1", "sim.t_final", 1e6, "error"), ("case1", "controller.K", 1.5, "run"),
             ("case1", "sim.t_final", 1e308, "error"), ("case1", "initial.q[0]", 1e7, "either"),
             ("case1", "initial.q[1]", 1.2, "run"), ("case1", "controller.Gamma", 1.0, "run"),
             ("case1", "sim.rtol", 1e-3, "run"), ("case1", "sim.dt", 0.02, "run"),
             ("case1", "sim.max_step", 1e-300, "run"), ("case1", "sim.method", "RK4", "run"),
             ("mbc", "controller.Kp", 2.0, "run"), ("mbc", "controller.Kzeta", 1e12, "run"),
             ("mbc", "initial.q[1]", 3.0, "run"), ("mbc", "sim.t_final", 1e6, "error"),
             ("case3", "controller.K1", 1e12, "run"), ("case3", "controller.K", 2.0, "run"),
             ("robust", "controller.K1", 1e12, "run"), ("robust", "noise.q_std", 1e-2, "run"),
             ("robust", "noise.seed", 2, "run"), ("case2", "controller.K1", 1e12, "run"),
             ("case2", "initial.q[0]", 0.5, "run"), ("case1", "improved.K1", 1e12, "run"),
             ("case1", "improved.K", 2.0, "run")]
    for base, path, value, expect in cases:
        heavy = base != "case1" or path.startswith("improved")
        names = ("t_final", "dt") if path == "sim.t_final" else ()
        g.mutate("fast", base, path, value, expect, fast=True, heavy=heavy, names=names,
                 desc=f"{base} (compiled): {path} = {_short(value)}")


# ------------------------------------------------------------------ family: cli
_CLI_PICKS = [
    ("code_exec", "case1: reference.ee_z = __import__"), ("code_exec", "case1: robot.spec.name = \"\"\"+str(open"),
    ("code_exec", "robust: disturbance.torque[1] = exec("),
    ("types", "case1: controller = 5"), ("types", "case3: sim = x (str)"), ("types", "case1: controller.K1 = {'a': 1}"),
    ("types", "case1: sim.method = ['RK45']"),
    ("keys", "unknown key 'qq' in [initial]"), ("keys", "case1: sim missing"), ("keys", "case1: initial.q missing"),
    ("shapes", "case1: initial.q = [0.0, 1.0, 0.0, 0.0]"), ("shapes", "case1: improved.ee_rows = 5"),
    ("shapes", "robust: noise.seed = [1]"),
    ("values", "case1: controller.K1 = 1e12"), ("values", "case1: RK4, substeps = 1, controller.K1 = 100000"),
    ("values", "case1: sim.t_final = 1e6"), ("values", "robust: robot.overrides.I_b = 1e300"),
    ("values", "mbc: robot.overrides = {m1 = 2}"),
    ("expressions", "case1: reference.ee_z = True"), ("expressions", "= 1/t"),
    ("expressions", "= 0.1*sin(2*t) + 1"), ("expressions", "= exp(100000*t)"),
    ("files", "case1: robot.file = missing_robot.toml"), ("files", "case1: robot.file = robot_dir"),
    ("files", "binary scenario file"), ("files", "invalid TOML: name = \"unterminated"),
    ("keys", "case1: model missing"), ("shapes", "case1-z1: controller.K1 = [[80.0"),
    ("shapes", "case1: improved.ee_rows = ['x', 'y']"), ("types", "reference.ee_z = 1.0 (numeric string)"),
]


def _cli(g: _Gen) -> None:
    for family, needle in _CLI_PICKS:
        src = next((x for x in g.inputs if x["family"] == family and needle in x["desc"] and not x["fast"]), None)
        if src is None:
            raise RuntimeError(f"fuzz_inputs: no {family} input matches the CLI pick {needle!r}")
        g.inputs.append({**src, "family": "cli", "via": "cli", "desc": f"mobman run: {src['desc']}"})


def generate(seed: int = SEED) -> list[FuzzInput]:
    """All fuzz inputs, deterministic in ``seed``.

    Parameters
    ----------
    seed : int
        Seed of the ``random.Random`` that makes every choice.

    Returns
    -------
    list of FuzzInput
        Ordered by family (as in :data:`FAMILIES`), ids ``family-NNNN``.
    """
    g = _Gen(seed)
    for fam in (_types, _keys, _shapes, _values, _expressions, _code_exec, _files, _fast, _cli):
        fam(g)
    counts: collections.Counter[str] = collections.Counter()
    out = []
    for x in g.inputs:
        counts[x["family"]] += 1
        out.append(FuzzInput(id=f"{x['family']}-{counts[x['family']]:04d}", **x))
    return out


def digest(inputs: Iterable[FuzzInput]) -> str:
    """A hash of everything in ``inputs`` (for the determinism test)."""
    h = hashlib.sha256()
    for x in inputs:
        h.update(repr(dataclasses.astuple(x)).encode())
    return h.hexdigest()


# default subset: every code-execution input but the heavy ones plus this many of each other family
DEFAULT_SAMPLE = {"types": 20, "keys": 10, "shapes": 10, "values": 12, "expressions": 16, "files": 10, "fast": 3,
                  "cli": 6}
_DEFAULT_FAST = ("case1 (compiled): controller.K1 = 1000000000000.0", "case1 (compiled): sim.t_final = 1000000.0",
                 "case1 (compiled): controller.K1 = 300.0")
# on the command line, a run writes its figures (seconds): the default takes one exit-3 and one exit-0 run
_DEFAULT_CLI = ("mobman run: case1: controller.K1 = 1e12", "mobman run: case1: reference.ee_z = 1.0 (numeric string)")


def subset(inputs: Sequence[FuzzInput], name: str = "fast", seed: int = SEED) -> list[FuzzInput]:
    """A deterministic subset of ``inputs``.

    Parameters
    ----------
    inputs : sequence of FuzzInput
    name : {"fast", "default", "all"}
        "all": everything; "fast" (= "default", the default test): every ``code_exec``
        input but the heavy ones (the two compiled runs with one hostile name each: one
        compiled run holding both names stands for them) plus a seeded sample of the other
        families (:data:`DEFAULT_SAMPLE`; the
        ``fast`` family's sample is case 1's compiled runs with K1 = 1e12, t_final = 1e6
        and K1 = 300; the ``cli`` family's is refusals plus one exit-3 and one exit-0 run),
        leaving out inputs that are expensive even when handled right.
    seed : int

    Returns
    -------
    list of FuzzInput
        In the order of ``inputs``.
    """
    if name == "all":
        return list(inputs)
    if name not in ("fast", "default"):
        raise ValueError(f"subset: expected 'fast', 'default' or 'all', got {name!r}")
    rng = random.Random(seed + 1)
    keep = {x.id for x in inputs if x.family == "code_exec" and not x.heavy}
    keep |= {x.id for x in inputs if x.family == "fast" and x.desc in _DEFAULT_FAST}
    keep |= {x.id for x in inputs if x.family == "cli" and x.desc in _DEFAULT_CLI}
    for fam, k in DEFAULT_SAMPLE.items():
        if fam == "fast":
            continue
        pool = sorted(x.id for x in inputs if x.family == fam and not x.heavy and x.id not in keep
                      and not (fam == "cli" and x.expect != "error"))
        keep |= set(rng.sample(pool, min(k, len(pool))))
    return [x for x in inputs if x.id in keep]


# ----------------------------------------------------------------------------- harness
@dataclass
class Outcome:
    """What one input did.

    Attributes
    ----------
    id, family, field, desc, expect, via : str
        From the input.
    outcome : str
        One of :data:`OUTCOMES`.
    kind : str
        "ran", "refused", "raised", "cli", "timeout" or "died".
    status : str or None
        The SimResult's status when it ran.
    exc_type : str or None
    message : str
        The refusal's message or the exception's (truncated), or the CLI's stderr.
    where : str
        The innermost mobman frame of a crash's traceback (``file:line in function``).
    traceback : str
        The last lines of a crash's traceback.
    exit_code : int or None
        The CLI's exit code.
    elapsed : float
        Wall time (s).
    """

    id: str
    family: str
    field: str
    desc: str
    expect: str
    via: str
    outcome: str = ""
    kind: str = ""
    status: str | None = None
    exc_type: str | None = None
    message: str = ""
    where: str = ""
    traceback: str = ""
    exit_code: int | None = None
    backend: str | None = None
    elapsed: float = 0.0
    note: str = ""

    @property
    def first_line(self) -> str:
        """First line of the message."""
        lines = self.message.strip().splitlines()
        return lines[0] if lines else ""


_LOG_LINE = re.compile(r"^(DEBUG|INFO|WARNING|ERROR|CRITICAL) [\w.]+: ")


def _names_in(message: str, tokens: Sequence[str]) -> bool:
    for tok in tokens:
        if tok == "":
            return True
        if re.search(r"(?<![A-Za-z0-9_])" + re.escape(tok) + r"(?![A-Za-z0-9_])", message):
            return True
    return False


def classify(inp: FuzzInput, raw: dict, canary_exists: bool) -> tuple[str, str]:
    """The outcome of one input from what its worker reported.

    Parameters
    ----------
    inp : FuzzInput
    raw : dict
        The worker's report (``kind`` and details; see :func:`_worker`).
    canary_exists : bool

    Returns
    -------
    outcome : str
        One of :data:`OUTCOMES`.
    note : str
        Why, when not clean.
    """
    if canary_exists:
        return "code_executed", "the canary file exists"
    kind = raw.get("kind")
    if kind == "timeout":
        return "hang", f"no result after {inp.timeout:g} s"
    if kind in ("died", "raised"):
        return "crash", raw.get("note", "")
    if kind == "refused":
        msg = raw.get("message", "")
        if inp.expect == "run":
            return "refused_valid", "a valid input was refused"
        if "\n" in msg.strip():
            return "unclear", "message of more than one line"
        if not _names_in(msg, inp.tokens):
            return "unclear", f"message does not name {' or '.join(map(repr, inp.tokens))}"
        return "clean", ""
    if kind == "ran":
        if raw.get("status") not in ("success", "diverged", "failed"):
            return "crash", f"result status {raw.get('status')!r}"
        if inp.expect == "error":
            return "accepted_bad", f"ran (status {raw.get('status')})"
        return "clean", ""
    if kind == "cli":
        code, err = raw.get("exit"), raw.get("stderr", "")
        if "Traceback (most recent call last)" in err:
            return "crash", "traceback on stderr"
        if code not in (0, 2, 3):
            return "crash", f"exit code {code}"
        lines = [ln for ln in err.splitlines() if ln.strip()]
        other = [ln for ln in lines if not _LOG_LINE.match(ln)]
        if code == 2:
            if inp.expect == "run":
                return "refused_valid", "exit 2 for a valid input"
            if len(other) != 1:
                return "unclear", f"{len(other)} stderr lines besides log records"
            if not _names_in(other[0], inp.tokens):
                return "unclear", f"message does not name {' or '.join(map(repr, inp.tokens))}"
            return "clean", ""
        if len(other) > 1:
            return "unclear", f"{len(other)} stderr lines besides log records"
        if inp.expect == "error":
            return "accepted_bad", f"exit {code}"
        return "clean", ""
    return "crash", f"unknown worker report {kind!r}"


def _materialize(inp: FuzzInput, root: Path) -> dict[str, Path]:
    d = root / "inputs" / inp.id
    if d.exists():
        shutil.rmtree(d)
    d.mkdir(parents=True)
    canary = root / "canary" / inp.id
    subs = {CANARY.encode(): str(canary).encode(), DIR.encode(): str(d).encode()}
    for name, content in inp.files:
        for k, v in subs.items():
            content = content.replace(k, v)
        (d / name).write_bytes(content)
    for sp in inp.specials:
        path = d / sp[1]
        if sp[0] == "dir":
            path.mkdir()
        elif sp[0] == "fifo":
            os.mkfifo(path)
        elif sp[0] == "symlink":
            os.symlink(sp[2].replace(DIR, str(d)), path)
    return {"dir": d, "main": d / inp.main, "canary": canary, "out": d / "out",
            "result": root / "results" / f"{inp.id}.json", "stdout": d / "_stdout.txt", "stderr": d / "_stderr.txt"}


def _tail(exc: BaseException) -> tuple[str, str]:
    import traceback as tb

    frames = tb.extract_tb(exc.__traceback__)
    where = ""
    for fr in reversed(frames):
        if "/mobman/" in fr.filename.replace(os.sep, "/"):
            where = f"{fr.filename.split('/mobman/', 1)[-1]}:{fr.lineno} in {fr.name}"
            break
    if not where and frames:
        where = f"{Path(frames[-1].filename).name}:{frames[-1].lineno} in {frames[-1].name}"
    text = "".join(tb.format_exception(type(exc), exc, exc.__traceback__))
    lines = text.rstrip().splitlines()
    return where, "\n".join(ln[:300] for ln in lines[-6:])


def _worker(inp: FuzzInput, paths: dict[str, Path]) -> dict:
    """Run one input in this (forked) process; returns the report."""
    if inp.via == "cli":
        from mobman.cli import main as cli_main

        argv = ["run", str(paths["main"]), "--out", str(paths["out"]), "--quiet"]
        if inp.controller == "improved":
            argv += ["--controller", "improved"]
        try:
            code = cli_main(argv)
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        except BaseException as exc:  # noqa: BLE001 - what escapes main() is a traceback and exit 1
            where, tail = _tail(exc)
            return {"kind": "raised", "exc_type": type(exc).__name__, "message": str(exc)[:2000], "where": where,
                    "traceback": tail, "note": f"{type(exc).__name__} escaped mobman.cli.main"}
        sys.stdout.flush()
        sys.stderr.flush()
        err = paths["stderr"].read_text(errors="replace")
        return {"kind": "cli", "exit": code, "stderr": err[-4000:], "message": err[-4000:]}
    from mobman.runner import run_scenario
    from mobman.scenarios import load_scenario

    try:
        scn = load_scenario(str(paths["main"]))
        result, _ = run_scenario(scn, paths["out"], controller=inp.controller, figures=False)
    except (ValueError, OSError) as exc:
        return {"kind": "refused", "exc_type": type(exc).__name__, "message": str(exc)[:4000]}
    except BaseException as exc:  # noqa: BLE001 - a crash, reported
        where, tail = _tail(exc)
        return {"kind": "raised", "exc_type": type(exc).__name__, "message": str(exc)[:2000], "where": where,
                "traceback": tail, "note": f"{type(exc).__name__} escaped"}
    meta = getattr(result, "metadata", None)
    return {"kind": "ran", "status": getattr(result, "status", None),
            "message": str(getattr(result, "message", ""))[:2000],
            "backend": meta.get("backend") if isinstance(meta, dict) else None}


def _child_main(inp: FuzzInput, paths: dict[str, Path]) -> None:
    """Body of a forked worker: never returns."""
    code = 0
    try:
        os.setpgid(0, 0)
        import resource

        soft, hard = resource.getrlimit(resource.RLIMIT_AS)
        lim = MEMORY_LIMIT if hard == resource.RLIM_INFINITY else min(MEMORY_LIMIT, hard)
        resource.setrlimit(resource.RLIMIT_AS, (lim, hard))
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        fo = os.open(paths["stdout"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        fe = os.open(paths["stderr"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        os.dup2(fo, 1)
        os.dup2(fe, 2)
        os.chdir(paths["dir"])
        os.environ["MOBMAN_FAST"] = "1" if inp.fast else "0"
        if inp.fresh_cache:
            os.environ["MOBMAN_CACHE"] = str(paths["dir"] / "_cache")
        t0 = time.perf_counter()
        try:
            report = _worker(inp, paths)
        except BaseException as exc:  # noqa: BLE001
            where, tail = _tail(exc)
            report = {"kind": "raised", "exc_type": type(exc).__name__, "message": str(exc)[:2000],
                      "where": where, "traceback": tail, "note": f"harness: {type(exc).__name__}"}
        report["elapsed"] = time.perf_counter() - t0
        tmp = paths["result"].with_suffix(".tmp")
        tmp.write_text(json.dumps(report, default=str))
        os.replace(tmp, paths["result"])
    except BaseException:  # noqa: BLE001 - the parent sees a missing report
        code = 70
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except BaseException:  # noqa: BLE001
            pass
        os._exit(code)


def _prewarm(inputs: Sequence[FuzzInput] = ()) -> None:
    """Import mobman and run each built-in scenario briefly (Python path), in this process; and,
    on the compiled path, the built-in scenario of each lane of the ``fast`` family in ``inputs``
    (its loop and the integrators compile here once, not in the first worker of the lane under
    its time limit, beside another compiled-path worker: 2 x 50 s of compiling on two cores)."""
    import logging

    import mobman  # noqa: F401
    import mobman.cli  # noqa: F401
    from mobman.runner import run_scenario
    from mobman.scenarios import load_scenario

    lg = logging.getLogger("mobman")
    old_level, old_fast = lg.level, os.environ.get("MOBMAN_FAST")
    lg.setLevel(logging.CRITICAL)
    os.environ["MOBMAN_FAST"] = "0"
    try:
        for name in BASE_NAMES:
            for ctrl in ("seed", "improved") if name in ("case1", "robust") else ("seed",):
                try:
                    scn = load_scenario(name)
                    scn = scn.with_overrides({"sim.t_final": 2 * scn.data["sim"]["dt"]})
                    run_scenario(scn, None, controller=ctrl, figures=False)
                except Exception as exc:  # noqa: BLE001 - a broken tree still gets fuzzed
                    print(f"fuzz: pre-warm {name}/{ctrl} failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        # the fast family mutates values only (run-time inputs of the lane's loop)
        os.environ["MOBMAN_FAST"] = "1"
        for name, ctrl in sorted({(x.base, x.controller) for x in inputs if x.family == "fast" and x.base}):
            try:
                scn = load_scenario(name)
                scn = scn.with_overrides({"sim.t_final": 2 * scn.data["sim"]["dt"]})
                run_scenario(scn, None, controller=ctrl, figures=False)
            except Exception as exc:  # noqa: BLE001
                print(f"fuzz: pre-warm {name}/{ctrl} (compiled) failed: {type(exc).__name__}: {exc}", file=sys.stderr)
    finally:
        lg.setLevel(old_level)
        if old_fast is None:
            os.environ.pop("MOBMAN_FAST", None)
        else:
            os.environ["MOBMAN_FAST"] = old_fast


def prepare_env(workdir: Path) -> None:
    """Point the mobman and numba caches into ``workdir`` (unless set); call before importing mobman."""
    os.environ.setdefault("MOBMAN_CACHE", str(workdir / "cache"))
    os.environ.setdefault("NUMBA_CACHE_DIR", str(workdir / "numba"))
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ.setdefault(var, "1")  # one thread per worker: the machine is shared


def run_inputs(inputs: Sequence[FuzzInput], workdir: str | Path, *, jobs: int = 2, keep: bool = False,
               progress: Callable[[int, int, Outcome], None] | None = None) -> list[Outcome]:
    """Run every input in a forked worker and classify it.

    Parameters
    ----------
    inputs : sequence of FuzzInput
    workdir : path
        Folder for inputs, canaries, results and caches (created).
    jobs : int
        Workers at a time (compiled-path inputs of one structure, :attr:`FuzzInput.lane`, one
        at a time: the first compiles, the next load from the cache).
    keep : bool
        Keep each input's folder (default: removed after it is classified).
    progress : callable, optional
        Called with (number done, total, outcome) after each input.

    Returns
    -------
    list of Outcome
        In the order of ``inputs``.
    """
    root = Path(workdir).resolve()
    for sub in ("inputs", "canary", "results"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    prepare_env(root)  # effective only if numba is not imported yet (main() calls it first)
    _prewarm(inputs)
    queue = collections.deque(sorted(inputs, key=lambda x: not x.fast))  # the long compiled runs first
    running: dict[int, tuple[FuzzInput, dict[str, Path], float]] = {}
    results: dict[str, Outcome] = {}

    def finish(pid: int, status: int | None, timed_out: bool) -> None:
        inp, paths, start = running.pop(pid)
        elapsed = time.monotonic() - start
        raw: dict
        if timed_out:
            raw = {"kind": "timeout"}
        elif paths["result"].exists():
            raw = json.loads(paths["result"].read_text())
        else:
            sig = os.WTERMSIG(status) if status is not None and os.WIFSIGNALED(status) else None
            code = os.WEXITSTATUS(status) if status is not None and os.WIFEXITED(status) else None
            raw = {"kind": "died", "note": f"worker died without a report (signal {sig}, exit {code})"}
        outcome, note = classify(inp, raw, paths["canary"].exists())
        res = Outcome(id=inp.id, family=inp.family, field=inp.field, desc=inp.desc, expect=inp.expect, via=inp.via,
                      outcome=outcome, kind=raw.get("kind", ""), status=raw.get("status"),
                      exc_type=raw.get("exc_type"), message=str(raw.get("message", "")), where=raw.get("where", ""),
                      traceback=raw.get("traceback", ""), exit_code=raw.get("exit"), backend=raw.get("backend"),
                      elapsed=round(elapsed, 3),
                      note=note)
        results[inp.id] = res
        if not keep:
            shutil.rmtree(paths["dir"], ignore_errors=True)
        if progress is not None:
            progress(len(results), len(inputs), res)

    while queue or running:
        while len(running) < jobs and queue:
            busy = {i.lane for i, _, _ in running.values() if i.fast}
            idx = next((k for k, x in enumerate(queue) if not (x.fast and x.lane in busy)), None)
            if idx is None:
                break
            inp = queue[idx]
            del queue[idx]
            paths = _materialize(inp, root)
            sys.stdout.flush()
            sys.stderr.flush()
            pid = os.fork()
            if pid == 0:  # pragma: no cover - the worker
                _child_main(inp, paths)
            try:
                os.setpgid(pid, pid)
            except OSError:
                pass
            running[pid] = (inp, paths, time.monotonic())
        try:
            pid, status = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            pid, status = 0, 0
        if pid in running:
            finish(pid, status, False)
            continue
        now = time.monotonic()
        for pid, (inp, _, start) in list(running.items()):
            if now - start > inp.timeout:
                try:
                    os.killpg(pid, signal.SIGKILL)
                except OSError:
                    pass
                try:
                    os.kill(pid, signal.SIGKILL)
                except OSError:
                    pass
                os.waitpid(pid, 0)
                finish(pid, None, True)
        time.sleep(0.02)
    # a canary can appear later (poisoned cache entries run in later processes)
    for inp in inputs:
        if (root / "canary" / inp.id).exists() and results[inp.id].outcome != "code_executed":
            results[inp.id].outcome = "code_executed"
            results[inp.id].note = "the canary appeared after this input (ran in a later process)"
    return [results[x.id] for x in inputs]


# ----------------------------------------------------------------------------- report
def _table(rows: list[list[str]], header: list[str]) -> str:
    widths = [max(len(str(r[i])) for r in [header] + rows) for i in range(len(header))]
    fmt = "  ".join(f"{{:{w}}}" for w in widths)
    lines = [fmt.format(*header), fmt.format(*("-" * w for w in widths))]
    lines += [fmt.format(*map(str, r)) for r in rows]
    return "\n".join(ln.rstrip() for ln in lines)


def offenders_table(outcomes: Sequence[Outcome], width: int = 110) -> str:
    """Table of the non-clean outcomes: id, family, field, expect, outcome, first line of the message."""
    rows = []
    for o in outcomes:
        if o.outcome == "clean":
            continue
        msg = o.first_line if o.kind != "raised" else f"{o.exc_type}: {o.first_line} [{o.where}]"
        if o.kind == "cli":
            other = [ln for ln in o.message.splitlines() if ln.strip() and not _LOG_LINE.match(ln)]
            msg = f"exit {o.exit_code}: {' | '.join(other) or o.first_line}"
        if o.kind in ("timeout", "died"):
            msg = o.note
        if o.outcome == "accepted_bad":
            msg = f"ran, status {o.status}: {o.first_line}"
        msg = msg.replace("\t", " ")
        rows.append([o.id, o.family, _short(o.field, 28), o.expect, o.outcome, _short(msg, width)])
    return _table(rows, ["id", "family", "field", "expect", "outcome", "message / note"]) if rows else "(none)"


def format_report(outcomes: Sequence[Outcome], *, title: str = "", wall: float | None = None) -> str:
    """Counts by outcome and by family, crash sites, and the table of non-clean inputs."""
    out = [title] if title else []
    total = collections.Counter(o.outcome for o in outcomes)
    out.append(f"{len(outcomes)} inputs" + (f", wall time {wall:.0f} s" if wall is not None else ""))
    out.append("by outcome: " + ", ".join(f"{k} {total.get(k, 0)}" for k in OUTCOMES))
    fams = [f for f in FAMILIES if any(o.family == f for o in outcomes)]
    rows = []
    for f in fams:
        c = collections.Counter(o.outcome for o in outcomes if o.family == f)
        rows.append([f, sum(c.values())] + [c.get(k, 0) for k in OUTCOMES])
    rows.append(["total", len(outcomes)] + [total.get(k, 0) for k in OUTCOMES])
    out += ["", "by family:", _table(rows, ["family", "n", *OUTCOMES])]
    crashes = collections.Counter((o.exc_type or o.note, o.where) for o in outcomes if o.outcome == "crash")
    if crashes:
        rows = [[n, t, w or "-", ", ".join(o.id for o in outcomes if o.outcome == "crash"
                                           and (o.exc_type or o.note, o.where) == (t, w))[:60]]
                for (t, w), n in crashes.most_common()]
        out += ["", f"crash sites ({len(crashes)} distinct):", _table(rows, ["n", "exception", "where", "ids"])]
    out += ["", "non-clean inputs:", offenders_table(outcomes)]
    return "\n".join(out)


def main(argv: Sequence[str] | None = None) -> int:
    """``python tests/fuzz_inputs.py --report [--subset fast|all] [--family F] [--json FILE]``."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--report", action="store_true", help="run the inputs and print the report")
    p.add_argument("--list", action="store_true", help="list the inputs (id, family, expect, desc) and exit")
    p.add_argument("--subset", default="fast", choices=("fast", "default", "all"))
    p.add_argument("--family", action="append", choices=FAMILIES, help="only this family (repeatable)")
    p.add_argument("--ids", help="only these comma-separated ids")
    p.add_argument("--seed", type=int, default=SEED)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--workdir", help="work folder (default: a new temporary folder, removed afterwards)")
    p.add_argument("--keep", action="store_true", help="keep the work folder and each input's files")
    p.add_argument("--json", help="write the outcomes as JSON to this file")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    args = p.parse_args(argv)
    inputs = subset(generate(args.seed), args.subset, args.seed)
    if args.family:
        inputs = [x for x in inputs if x.family in args.family]
    if args.ids:
        wanted = set(args.ids.split(","))
        inputs = [x for x in inputs if x.id in wanted]
    if args.list:
        for x in inputs:
            print(f"{x.id:16s} {x.expect:6s} {x.desc}")
        return 0
    if not (args.report or args.json):
        p.error("nothing to do: give --report, --json or --list")
    made = args.workdir is None
    workdir = Path(tempfile.mkdtemp(prefix="mobman-fuzz-")) if made else Path(args.workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    prepare_env(workdir.resolve())
    t0 = time.monotonic()

    def progress(done: int, total: int, o: Outcome) -> None:
        if not args.quiet and (o.outcome != "clean" or done % 50 == 0 or done == total):
            print(f"[{done}/{total} {time.monotonic() - t0:.0f} s] {o.id} {o.outcome}"
                  + (f": {_short(o.note or o.first_line, 90)}" if o.outcome != "clean" else ""), file=sys.stderr)

    try:
        outcomes = run_inputs(inputs, workdir, jobs=args.jobs, keep=args.keep, progress=progress)
    finally:
        if made and not args.keep:
            shutil.rmtree(workdir, ignore_errors=True)
    wall = time.monotonic() - t0
    import mobman

    meta = {"mobman": mobman.__file__, "subset": args.subset, "families": args.family, "n": len(outcomes),
            "wall_s": round(wall, 1), "seed": args.seed}
    if args.json:
        Path(args.json).write_text(json.dumps({"meta": meta, "outcomes": [dataclasses.asdict(o) for o in outcomes]},
                                              indent=1))
    if args.report:
        title = (f"mobman fuzz report: subset {args.subset}"
                 + (f", families {', '.join(args.family)}" if args.family else "")
                 + f", seed {args.seed}, mobman from {mobman.__file__}")
        print(format_report(outcomes, title=title, wall=wall))
    return 0


if __name__ == "__main__":
    sys.exit(main())
