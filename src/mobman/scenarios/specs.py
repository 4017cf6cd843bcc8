"""The value checks of scenario tables (part of :mod:`mobman.scenarios.schema`, which re-exports
them): each :class:`Spec` checks one value, says what it expected and what came with the field
path, and returns the value in its typed form."""

from __future__ import annotations

import math
import numbers
import re
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator, Mapping, Sequence

import numpy as np

__all__ = ["Spec", "FrozenTable", "MAX_LIST", "NAME_PATTERN", "is_number", "type_name", "fail", "number", "boolean", "string", "array", "matrix", "either", "expression", "numbers_table", "anything", "option", "required"]

MAX_LIST = 64
"""Longest array accepted anywhere in a scenario (coordinates, gains' rows, expressions)."""

NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}")
"""A scenario name: it names the default output folder, so no separators, no leading dot."""


def is_number(value: Any) -> bool:
    """True for a real number that is not a boolean (numpy scalars included).

    Parameters
    ----------
    value : object

    Returns
    -------
    bool
    """
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def type_name(value: Any) -> str:
    """What a value is, for the ``got ...`` part of a message (``a table``, ``a string 'x'``).

    Parameters
    ----------
    value : object

    Returns
    -------
    str
    """
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, (bool, np.bool_)):
        return f"a boolean ({'true' if value else 'false'})"
    if isinstance(value, str):
        return f"a string {value[:40]!r}" + ("..." if len(value) > 40 else "")
    if isinstance(value, (list, tuple)):
        return f"an array of {len(value)}"
    if is_number(value):
        return repr(value)
    return f"a {type(value).__name__}"


class FrozenTable(Mapping):
    """An immutable table of named numbers (a preset's overrides, a nominal robot's).

    Compares equal to any mapping with the same items; its :meth:`to_dict` is a plain dict.

    Parameters
    ----------
    items : mapping or iterable of (key, value)
    """

    __slots__ = ("_items",)

    def __init__(self, items: Mapping[str, Any] | Sequence[tuple[str, Any]] = ()) -> None:
        self._items = dict(items)

    def __getitem__(self, key: str) -> Any:
        return self._items[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __hash__(self) -> int:
        return hash(tuple(sorted(self._items.items())))

    def __repr__(self) -> str:
        return f"FrozenTable({self._items!r})"

    def to_dict(self) -> dict[str, Any]:
        """The items as a plain dict.

        Returns
        -------
        dict
        """
        return dict(self._items)


@dataclass(frozen=True)
class Spec:
    """How one value is checked and typed.

    ``check(value, path, errors)`` appends ``path: expected X, got Y`` messages to
    ``errors`` and returns the value in its typed form (what to keep when it is valid).
    """

    check: Callable[[Any, str, list[str]], Any]
    what: str = ""


def fail(errors: list[str], path: str, expected: str, value: Any) -> Any:
    """Append ``path: expected EXPECTED, got WHAT VALUE IS`` to ``errors``; return ``value``.

    Parameters
    ----------
    errors : list of str
    path : str
        The field path.
    expected : str
    value : object

    Returns
    -------
    object
        ``value``, unchanged.
    """
    errors.append(f"{path}: expected {expected}, got {type_name(value)}")
    return value


def number(*, lo: float | None = None, hi: float | None = None, gt: float | None = None,
           integer: bool = False, allow_inf: bool = False) -> Spec:
    """A real number (not a boolean, not a string) in a range; ``integer`` for whole numbers.

    Parameters
    ----------
    lo, hi : float, optional
        Inclusive bounds.
    gt : float, optional
        Exclusive lower bound.
    integer : bool
        Whole numbers only (typed as int).
    allow_inf : bool
        Accept +inf.

    Returns
    -------
    Spec
        Typing the value as float (int for ``integer``).
    """
    parts = ["an integer" if integer else "a number"]
    if gt is not None:
        parts.append(f"> {gt:g}")
    if lo is not None:
        parts.append(f">= {lo:g}")
    if hi is not None:
        parts.append(f"<= {hi:g}")
    what = " ".join(parts)

    def check(value: Any, path: str, errors: list[str]) -> Any:
        if not is_number(value):
            return fail(errors, path, what, value)
        try:
            x = float(value)
        except OverflowError:
            errors.append(f"{path}: expected {what}, got an integer of {len(str(abs(int(value))))} digits")
            return value
        if math.isnan(x) or (math.isinf(x) and not (allow_inf and x > 0)):
            errors.append(f"{path}: expected a finite {what[2:]}, got {x!r}")
        elif integer and not (math.isinf(x) or x.is_integer()):
            errors.append(f"{path}: expected {what}, got {x!r}")
        elif (gt is not None and not x > gt) or (lo is not None and x < lo) or (hi is not None and x > hi):
            errors.append(f"{path}: expected {what}, got {x!r}")
        elif integer and not math.isinf(x):
            return int(value) if isinstance(value, numbers.Integral) else int(x)
        return x

    return Spec(check, what)


def boolean() -> Spec:
    """true or false.

    Returns
    -------
    Spec
    """
    def check(value: Any, path: str, errors: list[str]) -> Any:
        if not isinstance(value, bool):
            return fail(errors, path, "true or false", value)
        return bool(value)

    return Spec(check, "true or false")


def string(*, choices: Sequence[str] | None = None, max_len: int = 1000, pattern: re.Pattern | None = None) -> Spec:
    """A string, one of ``choices`` if given, at most ``max_len`` characters, matching ``pattern``.

    Parameters
    ----------
    choices : sequence of str, optional
    max_len : int
    pattern : re.Pattern, optional

    Returns
    -------
    Spec
    """
    what = f"one of {', '.join(repr(c) for c in choices)}" if choices else "a string"

    def check(value: Any, path: str, errors: list[str]) -> Any:
        if not isinstance(value, str):
            return fail(errors, path, what, value)
        if choices is not None and value not in choices:
            errors.append(f"{path}: expected {what}, got {value[:40]!r}")
        elif len(value) > max_len:
            errors.append(f"{path}: expected at most {max_len} characters, got {len(value)}")
        elif pattern is not None and not pattern.fullmatch(value):
            errors.append(f"{path}: expected letters, digits, '_', '.' or '-' (not starting with '.', '_' or '-', "
                          f"at most 100), got {value[:40]!r}")
        return str(value)

    return Spec(check, what)


def array(item: Spec, *, min_len: int = 0, max_len: int = MAX_LIST, length: int | None = None) -> Spec:
    """An array of items, each checked by ``item``; typed as a tuple.

    Parameters
    ----------
    item : Spec
    min_len, max_len : int
    length : int, optional
        The one length accepted.

    Returns
    -------
    Spec
    """
    size = f"{length}" if length is not None else (f"{min_len} to {max_len}" if min_len else f"at most {max_len}")
    what = f"an array of {size} ({item.what})"

    def check(value: Any, path: str, errors: list[str]) -> Any:
        if not isinstance(value, (list, tuple)):
            return fail(errors, path, what, value)
        n = len(value)
        if (length is not None and n != length) or n < min_len or n > max_len:
            errors.append(f"{path}: expected {what}, got an array of {n}")
            return tuple(value)
        return tuple(item.check(v, f"{path}[{i}]", errors) for i, v in enumerate(value))

    return Spec(check, what)


def either(*options: Spec, what: str) -> Spec:
    """The first option whose check passes; else one message saying ``what`` was expected.

    Parameters
    ----------
    *options : Spec
    what : str

    Returns
    -------
    Spec
    """
    def check(value: Any, path: str, errors: list[str]) -> Any:
        trials = []
        for opt in options:
            errs: list[str] = []
            typed = opt.check(value, path, errs)
            if not errs:
                return typed
            trials.append(errs)
        # an option of the value's own kind gives the precise message (a range, an entry)
        mismatch = f"got {type_name(value)}"
        for errs in trials:
            if not (len(errs) == 1 and errs[0].startswith(f"{path}: expected") and errs[0].endswith(mismatch)):
                errors.extend(errs)
                return value
        return fail(errors, path, what, value)

    return Spec(check, what)


def expression() -> Spec:
    """An expression of t in :mod:`mobman.expr`'s language (a string, or a number).

    Returns
    -------
    Spec
        Typing a number as float; the text of a string is kept.
    """
    def check(value: Any, path: str, errors: list[str]) -> Any:
        from mobman import expr

        try:
            expr.parse(value, path)
        except ValueError as exc:
            errors.append(str(exc))
            return value
        return float(value) if is_number(value) else value

    return Spec(check, "an expression in t")


def matrix(item: Spec, *, max_len: int = MAX_LIST, n_rows: int | None = None) -> Spec:
    """A matrix: an array of rows (arrays of ``item``), all rows of one length (``n_rows`` rows).

    Parameters
    ----------
    item : Spec
    max_len : int
    n_rows : int, optional

    Returns
    -------
    Spec
        Typing the value as a tuple of tuples.
    """
    rows = array(array(item, min_len=1, max_len=max_len), min_len=1, max_len=max_len, length=n_rows)
    what = f"a matrix ({n_rows or 'an array of'} equally long arrays of {item.what})"

    def check(value: Any, path: str, errors: list[str]) -> Any:
        n = len(errors)
        typed = rows.check(value, path, errors)
        if len(errors) == n and len({len(r) for r in value}) > 1:
            errors.append(f"{path}: expected {what}, got rows of lengths {[len(r) for r in value][:8]}")
        return typed

    return Spec(check, what)


def numbers_table(what: str) -> Spec:
    """An open table of numbers (any keys); typed as a :class:`FrozenTable` of floats.

    Parameters
    ----------
    what : str
        What the table is, for the message (``a table of numbers``).

    Returns
    -------
    Spec
    """
    real = number()

    def check(value: Any, path: str, errors: list[str]) -> Any:
        if not isinstance(value, Mapping):
            return fail(errors, path, what, value)
        return FrozenTable({str(k): real.check(v, f"{path}.{k}", errors) for k, v in value.items()})

    return Spec(check, what)


def anything(what: str) -> Spec:
    """Any value, unchecked (for a value that a later stage checks as a whole).

    Parameters
    ----------
    what : str

    Returns
    -------
    Spec
    """
    return Spec(lambda value, path, errors: value, what)


# ------------------------------------------------------------------------ tables of checked fields
def option(spec: Spec, default: Any = None) -> Any:
    """A :class:`Table` field checked and typed by ``spec``, with a default (None: not given).

    Parameters
    ----------
    spec : Spec
    default : object

    Returns
    -------
    dataclasses.Field
    """
    return field(default=default, metadata={"spec": spec})


def required(spec: Spec) -> Any:
    """A :class:`Table` field checked and typed by ``spec``, without a default: a required key.

    Parameters
    ----------
    spec : Spec

    Returns
    -------
    dataclasses.Field
    """
    return field(metadata={"spec": spec})
