"""Code generation: symengine expressions to straight-line Python functions, cached on disk.

Each generated function takes flat float arrays (q, velocities, parameters) and fills
numpy arrays; its body is a sequence of scalar assignments after common-subexpression
elimination, using only ``math`` functions, so the same source can later be compiled
(numba) without change. Numbers are printed exactly (``repr`` of the double). A sum or
product of more than :data:`MAX_TERMS` terms is accumulated over several statements, so
that no statement is too deep for Python's compiler, whatever the geometry (the
derivation keeps every expression small anyway: see :mod:`mobman.model.derive`).

Sources are compiled before they are written, then written atomically to a cache folder
keyed by a hash of the robot's geometry, the velocity form and the generator version, and
loaded from there on the next build: a build that fails leaves no cache entry behind.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import operator
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import symengine as se

from mobman._io import atomic_write_text

__all__ = ["Output", "generate_function", "cse_with_definitions", "cache_dir", "load_module", "GENERATOR_VERSION",
           "header", "print_expr", "statements", "check_source", "MAX_TERMS", "MATH_FUNCTIONS"]

GENERATOR_VERSION = "3"

MAX_TERMS = 64
"""Most terms of a sum (factors of a product) printed in one statement."""

MATH_FUNCTIONS = ("sin", "cos", "tan", "exp", "log", "sqrt", "asin", "acos", "atan", "sinh", "cosh", "tanh")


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
    """Emit assignments for ``roots`` and everything they depend on, dependencies first.

    ``printer(expr)`` gives the source of an expression; a large sum or product becomes
    several statements (:func:`statements`).
    """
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
                lines.extend(statements(str(sym), items[sym], printer))
                continue
            stack.append((sym, True))
            for dep in items[sym].free_symbols:
                if dep in items and dep not in emitted:
                    stack.append((dep, False))


def statements(target: str, expr, printer: Callable, indent: str = "    ") -> list[str]:
    """Lines assigning ``expr`` to ``target``.

    Parameters
    ----------
    target : str
        Source text of the target (a name or an array entry).
    expr : symengine expression
    printer : callable
        Source text of an expression.
    indent : str

    Returns
    -------
    list of str
        One assignment, or for a sum (product) of more than :data:`MAX_TERMS` terms an
        assignment of the first chunk and augmented assignments of the others.
    """
    args = expr.args if (expr.is_Add or expr.is_Mul) else ()
    if len(args) <= MAX_TERMS:
        return [f"{indent}{target} = {printer(expr)}"]
    op, fold = ("+", operator.add) if expr.is_Add else ("*", operator.mul)
    chunks = [args[i:i + MAX_TERMS] for i in range(0, len(args), MAX_TERMS)]
    lines = [f"{indent}{target} = {printer(functools.reduce(fold, chunks[0]))}"]
    lines += [f"{indent}{target} {op}= ({printer(functools.reduce(fold, c))})" for c in chunks[1:]]
    return lines


def _num(e) -> str:
    if e.is_Integer:
        return repr(float(int(e)))
    if e.is_Rational:
        return repr(int(e.p) / int(e.q))
    return repr(float(e))


def print_expr(e, name: Callable = lambda s: s.name) -> str:
    """Python source of a symengine expression; floats printed exactly, symbols via ``name``.

    Parameters
    ----------
    e : symengine expression
    name : callable
        Source text of a symbol.

    Returns
    -------
    str
    """
    return _print(e, name)[0]


# precedence: 3 atom / function call, 2 power, 1 product, 0 sum
def _print(e, name) -> tuple[str, int]:
    if e.is_Symbol:
        return name(e), 3
    if e.is_Number:
        s = _num(e)
        return (s, 3) if not s.startswith("-") else (f"({s})", 3)
    if e.is_Add:
        parts = [_print(a, name)[0] for a in e.args]
        out = parts[0]
        for p in parts[1:]:
            out += f" - {p[1:]}" if p.startswith("-") and not p.startswith("-(") else f" + {p}"
        return out, 0
    if e.is_Mul:
        num, den = [], []
        sign = False
        for a in e.args:
            if a.is_Number:
                if a == -1:
                    sign = not sign
                    continue
                if a.is_negative:
                    sign = not sign
                    num.append(_num(-a))
                    continue
                num.append(_num(a))
                continue
            if a.is_Pow and a.args[1].is_Number and a.args[1].is_negative:
                den.append(_wrap(_print(a.args[0] ** (-a.args[1]), name), 2))
                continue
            num.append(_wrap(_print(a, name), 1))
        s = "*".join(num) if num else "1.0"
        if den:
            s += "/" + "/".join(den)
        return (f"-{s}" if sign else s), 1
    if e.is_Pow:
        b, x = e.args
        if x.is_Number:
            if x.is_Integer:
                n = int(x)
                bs = _wrap(_print(b, name), 3)
                if n == 2:
                    return f"{bs}*{bs}", 1
                if n > 0:
                    return f"{bs}**{n}", 2
                if n == -1:
                    return f"1.0/{bs}", 1
                return f"1.0/{bs}**{-n}", 1
            if x == se.Rational(1, 2):
                return f"sqrt({_print(b, name)[0]})", 3
            if x == se.Rational(-1, 2):
                return f"1.0/sqrt({_print(b, name)[0]})", 1
        return f"{_wrap(_print(b, name), 3)}**{_wrap(_print(x, name), 3)}", 2
    if e.is_Function:
        fname = type(e).__name__.lower()
        if fname not in MATH_FUNCTIONS:
            raise ValueError(f"codegen: cannot print function {fname!r}")
        return f"{fname}({', '.join(_print(a, name)[0] for a in e.args)})", 3
    raise ValueError(f"codegen: cannot print {type(e).__name__}: {e}")


def _wrap(ps: tuple[str, int], need: int) -> str:
    s, prec = ps
    return s if prec >= need else f"({s})"


def _printer(expr) -> str:
    return print_expr(expr)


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
                lines.extend(statements(f"{out.name}[{ix}]", e, _printer))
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
    """Write a generated module atomically, after checking that it compiles (:func:`check_source`)."""
    text = header + "\n\n".join(sources)
    check_source(text, path)
    atomic_write_text(path, text)


def header(key: str, velocities: str) -> str:
    """The header of a generated model module.

    It holds only what the cache key covers (the generator version, the geometry key and
    the velocity form, both made of hex digits and a fixed word): no name or other text
    of the user's reaches a generated file.
    """
    if not all(c in "0123456789abcdef" for c in key) or velocities not in ("wheels", "vw"):
        raise ValueError(f"codegen: invalid cache key {key!r} or velocity form {velocities!r}")
    return HEADER.format(version=GENERATOR_VERSION, key=key, vel=velocities)


def check_source(source: str, path: Path) -> None:
    """Compile ``source`` (not run it): raise ImportError naming ``path`` if Python cannot.

    Called before a generated module is written, so that what does not compile never
    reaches the cache.
    """
    try:
        compile(source, str(path), "exec")
    except (SyntaxError, RecursionError, MemoryError, ValueError) as exc:
        raise ImportError(f"generated module {path} does not compile ({type(exc).__name__}: {exc}); "
                          "nothing was written to the cache") from None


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
