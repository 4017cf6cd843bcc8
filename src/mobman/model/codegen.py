"""Code generation: symengine expressions to straight-line Python functions, cached on disk.

Each generated function takes flat float arrays (q, velocities, parameters) and fills
numpy arrays; its body is a sequence of scalar assignments after common-subexpression
elimination, using only ``math`` functions, so the same source can later be compiled
(numba) without change. Sources are written atomically to a cache folder keyed by a
hash of the robot description, the velocity form and the generator version, and loaded
from there on the next build.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import symengine as se

from mobman._io import atomic_write_text

__all__ = ["Output", "generate_function", "cse_with_definitions", "cache_dir", "load_module", "GENERATOR_VERSION",
           "header", "recursion_limit"]

GENERATOR_VERSION = "2"


def cache_dir() -> Path:
    """The folder of generated code: ``$MOBMAN_CACHE`` or ``~/.cache/mobman``."""
    root = os.environ.get("MOBMAN_CACHE")
    if root:
        return Path(root)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "mobman"


@dataclass(frozen=True)
class Output:
    """One output array of a generated function: its name, shape and flat expressions."""

    name: str
    shape: tuple[int, ...]
    exprs: Sequence


def _topo_emit(items: dict, roots: list, emitted: set, lines: list, printer: Callable) -> None:
    """Emit assignments for ``roots`` and everything they depend on, dependencies first."""
    for root in roots:
        if root in emitted or root not in items:
            continue
        stack = [(root, False)]
        while stack:
            sym, expanded = stack.pop()
            if sym in emitted:
                continue
            if expanded:
                emitted.add(sym)
                lines.append(f"    {sym} = {printer(items[sym])}")
                continue
            stack.append((sym, True))
            for dep in items[sym].free_symbols:
                if dep in items and dep not in emitted:
                    stack.append((dep, False))


def _printer(expr) -> str:
    return str(expr)


def cse_with_definitions(defs: Sequence, flat: Sequence) -> tuple[dict, list]:
    """Common-subexpression elimination over ``flat`` and the definitions it needs.

    Parameters
    ----------
    defs : sequence of (Symbol, expr)
        Named intermediate definitions (they stay named).
    flat : sequence of expr
        Output expressions.

    Returns
    -------
    items : dict
        Symbol -> reduced expression, for CSE temporaries and the needed definitions;
        emit them in dependency order.
    out_exprs : list
        The reduced output expressions.
    """
    defmap = dict(defs)
    needed: dict = {}
    stack = [s for e in flat for s in e.free_symbols if s in defmap]
    while stack:
        s = stack.pop()
        if s in needed:
            continue
        needed[s] = defmap[s]
        stack.extend(d for d in defmap[s].free_symbols if d in defmap and d not in needed)
    def_syms = list(needed)
    exprs = [needed[s] for s in def_syms] + list(flat)
    nonzero = [i for i, e in enumerate(exprs) if e != 0]
    repl, reduced = se.cse([exprs[i] for i in nonzero]) if nonzero else ([], [])
    red = list(exprs)
    for i, e in zip(nonzero, reduced):
        red[i] = e
    items = {s: e for s, e in repl}
    for s, e in zip(def_syms, red[: len(def_syms)]):
        items[s] = e
    return items, red[len(def_syms):]


def generate_function(name: str, args: Sequence[tuple[str, Sequence]], defs: Sequence,
                      outputs: Sequence[Output], doc: str) -> str:
    """Python source of one function.

    Parameters
    ----------
    name : str
        Function name.
    args : sequence of (str, sequence of Symbol)
        Argument names and the symbols their entries bind, in order.
    defs : sequence of (Symbol, expr)
        Intermediate definitions, each in terms of arguments and earlier definitions.
    outputs : sequence of Output
        The arrays returned, in order.
    doc : str
        Docstring stating the ordering of arguments and outputs.

    Returns
    -------
    str
        Source code defining ``name``.
    """
    flat = [e for out in outputs for e in out.exprs]
    items, out_exprs = cse_with_definitions(defs, flat)

    lines = [f"def {name}({', '.join(a for a, _ in args)}):", f'    """{doc}"""']
    for a, syms in args:
        for i, s in enumerate(syms):
            lines.append(f"    {s} = {a}[{i}]")
    emitted: set = set()
    pos = 0
    roots = []
    for e in out_exprs:
        roots.extend(s for s in e.free_symbols if s in items)
    _topo_emit(items, roots, emitted, lines, _printer)
    for out in outputs:
        size = 1
        for d in out.shape:
            size *= d
        lines.append(f"    {out.name} = np.zeros({out.shape!r})")
        for idx in range(size):
            e = out_exprs[pos + idx]
            if e != 0:
                if len(out.shape) == 1:
                    ix = f"{idx}"
                else:
                    ix = f"{idx // out.shape[1]}, {idx % out.shape[1]}"
                lines.append(f"    {out.name}[{ix}] = {_printer(e)}")
        pos += size
    lines.append(f"    return {', '.join(o.name for o in outputs)}")
    return "\n".join(lines) + "\n"


HEADER = '''"""Generated by mobman (generator version {version}), geometry key {key}, velocities {vel}.

Do not edit: regenerated from the symbolic derivation when the robot changes.
"""
import numpy as np
from math import sin, cos, sqrt

'''


def module_path(key: str, part: str) -> Path:
    """Cache path of one generated part of a model."""
    return cache_dir() / f"model_{key}" / f"{part}.py"


def digest(*parts: str) -> str:
    """A short hash of strings, for cache keys."""
    return hashlib.sha256("\x00".join(parts).encode()).hexdigest()[:20]


def write_module(path: Path, header: str, sources: Sequence[str]) -> None:
    """Write a generated module atomically."""
    atomic_write_text(path, header + "\n\n".join(sources))


def header(key: str, velocities: str) -> str:
    """The header of a generated model module.

    It holds only what the cache key covers (the generator version, the geometry key and
    the velocity form, both made of hex digits and a fixed word): no name or other text
    of the user's reaches a generated file.
    """
    if not all(c in "0123456789abcdef" for c in key) or velocities not in ("wheels", "vw"):
        raise ValueError(f"codegen: invalid cache key {key!r} or velocity form {velocities!r}")
    return HEADER.format(version=GENERATOR_VERSION, key=key, vel=velocities)


@contextlib.contextmanager
def recursion_limit(limit: int = 20000):
    """Raise the interpreter's recursion limit for the duration of the block, then restore it.

    Compiling a generated module with a sum of thousands of terms, or printing one, recurses
    once per term; the limit is raised only while that happens, so that what parses never
    depends on what the process did before.
    """
    old = sys.getrecursionlimit()
    sys.setrecursionlimit(max(old, limit))
    try:
        yield
    finally:
        sys.setrecursionlimit(old)


def load_module(path: Path, name: str):
    """Import a generated module from ``path``.

    A cached file that does not compile or import (cut short, or written by a broken
    generator) is removed, so that the next build generates it again, and the error is
    raised as an ImportError naming the file.
    """
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:  # pragma: no cover
        raise ImportError(f"cannot load generated module {path}")
    mod = importlib.util.module_from_spec(spec)
    try:
        with recursion_limit():
            spec.loader.exec_module(mod)
    except (SyntaxError, RecursionError, MemoryError, NameError, AttributeError, ImportError) as exc:
        try:
            path.unlink()
        except OSError:
            pass
        raise ImportError(f"generated module {path} did not load ({type(exc).__name__}: {exc}); "
                          "it was removed from the cache") from None
    sys.modules.setdefault(name, mod)
    return mod
