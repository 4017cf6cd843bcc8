"""Emit symengine expressions as straight-line, numba-compilable Python.

Like :func:`mobman.model.codegen.generate_function` (same common-subexpression
elimination and dependency-ordered emission of the frame definitions), but

- a block is emitted into a larger function: its inputs are bound to source strings
  (``x[3]``, ``P[12]``, a local name), its outputs assigned to given local names, and
  every other name is prefixed so that blocks do not collide;
- numbers are printed exactly (``repr`` of the double), as codegen prints them, and a long
  sum is accumulated over several statements (:func:`mobman.model.codegen.statements`).
"""

from __future__ import annotations

from typing import Mapping, Sequence

import symengine as se


from mobman.model import codegen

__all__ = ["emit_block", "print_expr", "MATH_FUNCTIONS"]

print_expr = codegen.print_expr
MATH_FUNCTIONS = codegen.MATH_FUNCTIONS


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
    # codegen writes "    sym = expr" (or "sym += ...") with the plain symbol name: rename the target
    lines = [f"{indent}{prefix}{line.strip()}" for line in body]
    for (target, _), e in zip(outputs, out_exprs):
        if e == 0:
            lines.append(f"{indent}{target} = 0.0")
        else:
            lines.extend(codegen.statements(target, e, lambda ex: print_expr(ex, name), indent))
    unbound = set()
    for e in list(items.values()) + out_exprs:
        unbound.update(s for s in e.free_symbols if s not in items and s not in bindings)
    if unbound:
        raise ValueError(f"fast path: unbound symbols {sorted(map(str, unbound))[:8]}")
    return lines
