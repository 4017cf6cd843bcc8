"""Expressions of time t: a small language, parsed without ever evaluating Python.

References, joint-space references and disturbance torques are written as expressions
of the time ``t`` in seconds, e.g. ``"0.1*t - 0.05*cos(t) + 1.05"``. They come from
scenario files that people share, so they are parsed here into sympy expressions from
Python's syntax tree over a whitelist; nothing of the text is ever evaluated or
interpolated into generated code (the fast path prints the sympy expression).

The language
------------
- numbers: ``2``, ``0.5``, ``1e-3`` (finite, at most 1e100 in magnitude);
- the names ``t`` and ``pi``;
- ``+ - * / **`` and parentheses, unary ``+`` and ``-``;
- the functions of :data:`FUNCTIONS`: ``sin cos tan asin acos atan atan2 sinh cosh tanh
  exp log sqrt`` (``atan2(y, x)`` takes two arguments, the others one).

Limits: :data:`MAX_LENGTH` characters, :data:`MAX_NODES` syntax nodes, :data:`MAX_DEPTH`
levels of nesting. Constant subexpressions are folded in floating point and must stay
finite. :func:`check_span` evaluates an expression and its first two derivatives on a
run's time span and refuses values that are not finite and real.

Anything else (other names, calls, attributes, subscripts, comparisons, strings,
lambdas, ...) is a :class:`ValueError` of one line naming the field and the offending
piece, e.g. ``reference.ee_z: '__import__' is not allowed (names: t, pi; functions:
sin, cos, ...)``.
"""

from __future__ import annotations

import ast
import math
from functools import lru_cache
from typing import Callable, Sequence

import sympy

__all__ = ["T", "FUNCTIONS", "NAMES", "MAX_LENGTH", "MAX_NODES", "MAX_DEPTH", "parse", "derivatives",
           "compile_derivatives", "check_span", "check_expression_span", "expression_text"]

T = sympy.Symbol("t", real=True)
"""The time symbol of every expression."""

FUNCTIONS: dict[str, tuple[Callable, int]] = {
    "sin": (sympy.sin, 1), "cos": (sympy.cos, 1), "tan": (sympy.tan, 1),
    "asin": (sympy.asin, 1), "acos": (sympy.acos, 1), "atan": (sympy.atan, 1), "atan2": (sympy.atan2, 2),
    "sinh": (sympy.sinh, 1), "cosh": (sympy.cosh, 1), "tanh": (sympy.tanh, 1),
    "exp": (sympy.exp, 1), "log": (sympy.log, 1), "sqrt": (sympy.sqrt, 1),
}
"""Allowed functions: name -> (sympy function, number of arguments)."""

NAMES = {"t": T, "pi": sympy.pi}
"""Allowed names."""

MAX_LENGTH = 2000
MAX_NODES = 400
MAX_DEPTH = 40
_MAX_NUMBER = 1e100
_ALLOWED_CHARS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_ .+-*/(),\t")
_HELP = f"names: {', '.join(NAMES)}; functions: {', '.join(FUNCTIONS)}"


def _err(field: str, what: str) -> ValueError:
    return ValueError(f"{field}: {what}")


def _short(text: str, n: int = 40) -> str:
    return text if len(text) <= n else text[: n - 3] + "..."


def expression_text(value: object, field: str) -> str:
    """The expression text of a scenario value: a string, or a number (its repr).

    Raises
    ------
    ValueError
        For booleans and anything that is neither a string nor a finite number.
    """
    if isinstance(value, bool) or not isinstance(value, (str, int, float)):
        raise _err(field, f"expected an expression in t (a string or a number), got {type(value).__name__} "
                          f"{_short(repr(value))}")
    if isinstance(value, str):
        return value
    try:
        x = float(value)
    except OverflowError:
        raise _err(field, "expected a number of magnitude at most 1e100, got an integer of "
                          f"{len(str(abs(value)))} digits") from None
    if not math.isfinite(x) or abs(x) > _MAX_NUMBER:
        raise _err(field, f"expected a finite number of magnitude at most 1e100, got {x!r}")
    return repr(value)


class _Builder:
    def __init__(self, field: str) -> None:
        self.field = field
        self.nodes = 0

    def number(self, x: float | int):
        if isinstance(x, int) and abs(x) <= 10**6:
            return sympy.Integer(x)
        try:
            xf = float(x)
        except OverflowError:
            raise _err(self.field, f"number with {len(str(abs(x)))} digits is too large (at most 1e100)") from None
        if not math.isfinite(xf) or abs(xf) > _MAX_NUMBER:
            raise _err(self.field, f"number {_short(repr(x))} is too large (at most 1e100)")
        return sympy.Float(xf)

    def fold(self, op: str, a, b):
        """a op b, with constants folded in floating point (bounded, finite, real)."""
        if isinstance(a, sympy.Number) and isinstance(b, sympy.Number):
            x, y = float(a), float(b)
            try:
                v = {"+": lambda: x + y, "-": lambda: x - y, "*": lambda: x * y, "/": lambda: x / y,
                     "**": lambda: x ** y}[op]()
            except ZeroDivisionError:
                raise _err(self.field, f"division by zero in the constant {x!r} {op} {y!r}") from None
            except OverflowError:
                raise _err(self.field, f"the constant {x!r} {op} {y!r} overflows") from None
            if isinstance(v, complex):
                raise _err(self.field, f"the constant {x!r} {op} {y!r} is not real")
            if not math.isfinite(v) or abs(v) > _MAX_NUMBER:
                raise _err(self.field, f"the constant {x!r} {op} {y!r} is too large (at most 1e100)")
            if (isinstance(a, sympy.Integer) and isinstance(b, sympy.Integer) and op in "+-*"
                    and abs(v) <= 10**6):
                return sympy.Integer(int(a) + int(b) if op == "+" else int(a) - int(b) if op == "-"
                                     else int(a) * int(b))
            return sympy.Float(v)
        if op == "+":
            return a + b
        if op == "-":
            return a - b
        if op == "*":
            return a * b
        if op == "/":
            if b == 0:
                raise _err(self.field, "division by zero")
            return a / b
        return a ** b

    def build(self, node: ast.AST, depth: int):
        self.nodes += 1
        if self.nodes > MAX_NODES:
            raise _err(self.field, f"expression too large (more than {MAX_NODES} terms and operators)")
        if depth > MAX_DEPTH:
            raise _err(self.field, f"expression nested too deeply (more than {MAX_DEPTH} levels)")
        if isinstance(node, ast.Expression):
            return self.build(node.body, depth)
        if isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise _err(self.field, f"{_short(repr(v))} is not allowed (numbers only)")
            return self.number(v)
        if isinstance(node, ast.Name):
            if node.id in NAMES:
                return NAMES[node.id]
            what = "function, call it with parentheses" if node.id in FUNCTIONS else "not allowed"
            raise _err(self.field, f"{node.id!r} is {what} ({_HELP})")
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.UAdd, ast.USub)):
            v = self.build(node.operand, depth + 1)
            return v if isinstance(node.op, ast.UAdd) else self.fold("*", sympy.Integer(-1), v)
        if isinstance(node, ast.BinOp):
            ops = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}
            op = ops.get(type(node.op))
            if op is None:
                raise _err(self.field, f"operator {type(node.op).__name__} is not allowed (+ - * / ** only)")
            # a chain a + b + c nests on the left: only the right operand counts as a level
            return self.fold(op, self.build(node.left, depth), self.build(node.right, depth + 1))
        if isinstance(node, ast.Call):
            fn = node.func
            if isinstance(fn, ast.Attribute):
                raise _err(self.field, f"attribute access ('.{fn.attr}') is not allowed ({_HELP})")
            if not isinstance(fn, ast.Name) or fn.id not in FUNCTIONS:
                what = f"function {fn.id!r}" if isinstance(fn, ast.Name) else "calling an expression"
                raise _err(self.field, f"{what} is not allowed ({_HELP})")
            if node.keywords:
                raise _err(self.field, f"{fn.id}: keyword arguments are not allowed")
            func, arity = FUNCTIONS[fn.id]
            if len(node.args) != arity or any(isinstance(a, ast.Starred) for a in node.args):
                raise _err(self.field, f"{fn.id}: expected {arity} argument{'s' if arity > 1 else ''}, "
                                       f"got {len(node.args)}")
            return func(*(self.build(a, depth + 1) for a in node.args))
        kind = type(node).__name__
        raise _err(self.field, f"{kind.lower()} is not allowed in an expression "
                               f"(numbers, t, pi, + - * / ** and {', '.join(FUNCTIONS)})")


@lru_cache(maxsize=1024)
def _parse_cached(text: str) -> sympy.Expr:
    return _parse(text, "expression")


def _parse(text: str, field: str) -> sympy.Expr:
    s = text.strip()
    if not s:
        raise _err(field, "expected an expression in t, got an empty string")
    if len(s) > MAX_LENGTH:
        raise _err(field, f"expression of {len(s)} characters, at most {MAX_LENGTH}")
    bad = sorted(set(s) - _ALLOWED_CHARS)
    if bad:
        raise _err(field, f"character {bad[0]!r} is not allowed in an expression in t (in {_short(s)!r})")
    try:
        tree = ast.parse(s, mode="eval")
    except (SyntaxError, ValueError, RecursionError, MemoryError) as exc:
        msg = getattr(exc, "msg", None) or type(exc).__name__
        raise _err(field, f"cannot parse {_short(s)!r}: {msg}") from None
    try:
        e = _Builder(field).build(tree, 0)
    except RecursionError:  # pragma: no cover - MAX_DEPTH stops it first
        raise _err(field, "expression nested too deeply") from None
    if not isinstance(e, sympy.Expr) or e.has(sympy.zoo, sympy.nan, sympy.oo, -sympy.oo):
        raise _err(field, f"{_short(s)!r} is not a finite expression")
    if e.has(sympy.I):
        raise _err(field, f"{_short(s)!r} is not real")
    return e


def parse(text: object, field: str = "expression") -> sympy.Expr:
    """Parse an expression of t (a string, or a number) into a sympy expression.

    Parameters
    ----------
    text : str or number
        The expression, in the language of this module's docstring.
    field : str
        The field path named in errors, e.g. ``"reference.ee_z"``.

    Returns
    -------
    sympy.Expr
        An expression in :data:`T` only.

    Raises
    ------
    ValueError
        One line naming ``field`` and what is wrong.
    """
    s = expression_text(text, field)
    try:
        return _parse_cached(s.strip())
    except ValueError as exc:
        msg = str(exc)
        raise ValueError(field + msg[len("expression"):] if msg.startswith("expression:") else msg) from None


@lru_cache(maxsize=1024)
def _derivatives_cached(text: str, order: int) -> tuple[sympy.Expr, ...]:
    out = [_parse_cached(text)]
    for _ in range(order):
        out.append(sympy.diff(out[-1], T))
    return tuple(out)


def derivatives(text: object, field: str = "expression", order: int = 2) -> list[sympy.Expr]:
    """The parsed expression and its time derivatives up to ``order``.

    Parameters
    ----------
    text : str or number
        The expression.
    field : str
        The field path named in errors.
    order : int
        Highest derivative.

    Returns
    -------
    list of sympy.Expr
        ``order + 1`` expressions (a new list; the expressions are shared, being immutable).

    Raises
    ------
    ValueError
        As :func:`parse`.
    """
    s = expression_text(text, field)
    parse(s, field)   # the checks, with this field's name in an error
    return list(_derivatives_cached(s.strip(), int(order)))


@lru_cache(maxsize=1024)
def _compiled(text: str, order: int) -> Callable[[float], list]:
    return sympy.lambdify(T, list(_derivatives_cached(text, order)), modules="math")


def compile_derivatives(text: object, field: str = "expression", order: int = 2) -> Callable[[float], list]:
    """A function of t returning [value, first derivative, ..., ``order``-th] (math module).

    The function is made once per expression text and order in a process and shared
    (sympy's ``lambdify`` costs milliseconds, the runs of a sweep build the same reference
    again and again); it is a pure function of t, so sharing it changes no result.

    Parameters
    ----------
    text : str or number
        The expression.
    field : str
        The field path named in errors.
    order : int
        Highest derivative.

    Returns
    -------
    callable
        t -> list of ``order + 1`` floats.

    Raises
    ------
    ValueError
        As :func:`parse`.
    """
    s = expression_text(text, field)
    parse(s, field)   # the checks, with this field's name in an error
    return _compiled(s.strip(), int(order))


@lru_cache(maxsize=4096)
def _span_problem(text: str, order: int, t_final: float, samples: int) -> str | None:
    try:
        check_span(_compiled(text, order), "", t_final, samples)
    except ValueError as exc:
        return str(exc)[len(": "):]
    return None


def check_expression_span(text: object, field: str, t_final: float, order: int = 2, samples: int = 401) -> None:
    """:func:`check_span` of the expression ``text`` (its :func:`compile_derivatives` function),
    done once per text, order, span and number of samples in a process.

    The verdict is a function of those four alone, so a sweep whose runs share a reference
    checks it once.

    Parameters
    ----------
    text : str or number
        The expression.
    field : str
        Field path for the error message.
    t_final : float
        End of the run's time span (s).
    order : int
        Highest derivative checked.
    samples : int
        Number of evenly spaced times checked, both ends included.

    Raises
    ------
    ValueError
        As :func:`parse`, or as :func:`check_span`, naming ``field``.
    """
    s = expression_text(text, field)
    parse(s, field)
    problem = _span_problem(s.strip(), int(order), float(t_final), int(samples))
    if problem is not None:
        raise _err(field, problem)


def check_span(fn: Callable[[float], Sequence[float] | float], field: str, t_final: float,
               samples: int = 401) -> None:
    """Evaluate ``fn`` (from :func:`compile_derivatives`) on [0, t_final] and refuse values that
    are not finite and real.

    Parameters
    ----------
    fn : callable
        t -> value or list of values (an expression and its derivatives).
    field : str
        Field path for the error message.
    t_final : float
        End of the run's time span (s).
    samples : int
        Number of evenly spaced times checked, both ends included.

    Raises
    ------
    ValueError
        Naming the field, the first offending time and what went wrong.
    """
    names = ("value", "first derivative", "second derivative", "third derivative")
    n = max(2, int(samples))
    for k in range(n):
        t = t_final * k / (n - 1)
        try:
            vals = fn(t)
        except (ValueError, OverflowError, ZeroDivisionError, TypeError) as exc:
            why = {"ZeroDivisionError": "division by zero", "OverflowError": "overflow"}.get(
                type(exc).__name__, str(exc) or type(exc).__name__)
            raise _err(field, f"cannot be evaluated at t = {t:.6g} s ({why})") from None
        vals = vals if isinstance(vals, (list, tuple)) else [vals]
        for i, v in enumerate(vals):
            if isinstance(v, complex) or not isinstance(v, (int, float)):
                raise _err(field, f"{names[min(i, 3)]} is not real at t = {t:.6g} s")
            if not math.isfinite(v):
                raise _err(field, f"{names[min(i, 3)]} is not finite at t = {t:.6g} s ({v!r})")
