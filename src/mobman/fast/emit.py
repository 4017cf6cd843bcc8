"""Emit symengine expressions as straight-line, numba-compilable Python.

Like :func:`mobman.model.codegen.generate_function` (same common-subexpression
elimination and dependency-ordered emission of the frame definitions), but

- a block is emitted into a larger function: its inputs are bound to source strings
  (``x[3]``, ``P[12]``, a local name), its outputs assigned to given local names, and
  every other name is prefixed so that blocks do not collide;
- numbers are printed exactly (``repr`` of the double), not with symengine's 15 digits.
"""

from __future__ import annotations

from typing import Callable, Mapping, Sequence

import symengine as se


from mobman.model import codegen

__all__ = ["emit_block", "print_expr", "MATH_FUNCTIONS"]

MATH_FUNCTIONS = ("sin", "cos", "tan", "exp", "log", "sqrt", "asin", "acos", "atan", "sinh", "cosh", "tanh")


def _num(e) -> str:
    if e.is_Integer:
        return repr(float(int(e)))
    if e.is_Rational:
        return repr(int(e.p) / int(e.q))
    return repr(float(e))


def print_expr(e, name: Callable[[se.Symbol], str] = lambda s: s.name) -> str:
    """Python source of a symengine expression; floats printed exactly, symbols via ``name``."""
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
            raise ValueError(f"fast path: cannot print function {fname!r}")
        return f"{fname}({', '.join(_print(a, name)[0] for a in e.args)})", 3
    raise ValueError(f"fast path: cannot print {type(e).__name__}: {e}")


def _wrap(ps: tuple[str, int], need: int) -> str:
    s, prec = ps
    return s if prec >= need else f"({s})"


def emit_block(bindings: Mapping, defs: Sequence, outputs: Sequence[tuple[str, object]], prefix: str,
               indent: str = "    ") -> list[str]:
    """Lines computing ``outputs`` (target name, expression) from the bound inputs.

    Parameters
    ----------
    bindings : mapping Symbol -> str
        Source text of each input symbol (an array entry or a local name).
    defs : sequence of (Symbol, expr)
        Intermediate definitions, emitted as needed, in dependency order.
    outputs : sequence of (str, expr)
        Targets and their expressions.
    prefix : str
        Prefix of every other name (definitions and common subexpressions).
    """
    with codegen.recursion_limit():
        return _emit_block(bindings, defs, outputs, prefix, indent)


def _emit_block(bindings: Mapping, defs: Sequence, outputs: Sequence[tuple[str, object]], prefix: str,
                indent: str) -> list[str]:
    flat = [se.sympify(e) for _, e in outputs]
    items, out_exprs = codegen.cse_with_definitions(defs, flat)

    def name(s) -> str:
        b = bindings.get(s)
        return b if b is not None else prefix + s.name

    body: list[str] = []
    roots = []
    for e in out_exprs:
        roots.extend(s for s in e.free_symbols if s in items)
    emitted: set = set()
    codegen._topo_emit(items, roots, emitted, body, lambda ex: print_expr(ex, name))
    # codegen writes "    sym = expr" with the plain symbol name: rename the target
    lines = []
    for line in body:
        lhs, rhs = line.strip().split(" = ", 1)
        lines.append(f"{indent}{prefix}{lhs} = {rhs}")
    for (target, _), e in zip(outputs, out_exprs):
        lines.append(f"{indent}{target} = {print_expr(e, name) if e != 0 else '0.0'}")
    unbound = set()
    for e in list(items.values()) + out_exprs:
        unbound.update(s for s in e.free_symbols if s not in items and s not in bindings)
    if unbound:
        raise ValueError(f"fast path: unbound symbols {sorted(map(str, unbound))[:8]}")
    return lines
