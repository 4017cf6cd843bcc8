"""The checks of scenario values: each says what it expected and what came, with the field path.

A scenario file is data from somebody else (a colleague, a paper's supplement), so its
content is checked completely before anything is built or run, and every problem is
reported at once with its field path (``controller.K1: expected a number or a matrix of
numbers, got a table``). Booleans and strings are not numbers; sizes are bounded.

A :class:`Spec` checks one value and returns it in its typed form (a float, an int, a
tuple for an array, a :class:`FrozenTable` for an open table of numbers); the fields of
the typed configuration (:mod:`mobman.scenarios.config`) each carry one. :class:`Table`
is the base of the configuration's dataclasses: it checks every field when a table is made
(by keyword or from a mapping, unknown and missing keys included) and reports every problem
at once. The tables themselves, their keys and the rules that join fields (``robot``:
exactly one of preset, file or spec) are the configuration's.
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, fields, replace
from typing import Any, ClassVar, Mapping, Sequence

__all__ = ["Spec", "FrozenTable", "MAX_LIST", "NAME_PATTERN", "is_number", "type_name", "fail", "number",
           "boolean", "string", "array", "matrix", "either", "expression", "numbers_table", "anything", "Table",
           "option", "required"]

from mobman.scenarios.specs import (MAX_LIST, NAME_PATTERN, FrozenTable, Spec, anything, array, boolean,  # noqa: F401
                                    either, expression, fail, is_number, matrix, number, numbers_table, option,
                                    required, string, type_name)


def _plain(value: Any) -> Any:
    """A typed value as TOML-ready data: tables as dicts, tuples as lists."""
    if hasattr(value, "to_dict"):      # a Table, a FrozenTable, a RobotSpec
        return value.to_dict()
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    return value


@dataclass(frozen=True, kw_only=True)
class Table:
    """A scenario table: checks and types its fields at construction, every problem at once.

    Subclasses declare fields with a :class:`~mobman.scenarios.schema.Spec` in their metadata;
    a field without a default is a required key. ``PATH`` is where the table sits in a
    scenario (messages name ``PATH.key``); ``WHAT`` is what a wrong value was expected to be.

    Raises
    ------
    ValueError
        On construction with invalid values: every problem, each with its field path.
    """

    PATH: ClassVar[str] = ""
    WHAT: ClassVar[str] = "a table"

    def __post_init__(self) -> None:
        errors: list[str] = []
        self._normalize(self.PATH, errors)
        if errors:
            raise ValueError(_join(errors))

    def _normalize(self, path: str, errors: list[str]) -> None:
        pre = f"{path}." if path else ""
        for f in fields(self):
            value = getattr(self, f.name)
            if value is not None:
                object.__setattr__(self, f.name, f.metadata["spec"].check(value, pre + f.name, errors))
        self._check(path, errors)

    def _check(self, path: str, errors: list[str]) -> None:
        """Rules that join fields (override in a table that has them)."""

    @classmethod
    def build(cls, data: Any, path: str, errors: list[str]) -> Any:
        """The table from ``data`` (a mapping, or an instance, returned as it is), problems appended.

        Parameters
        ----------
        data : mapping or Table
        path : str
            The table's field path, for the messages.
        errors : list of str
            Where every problem goes, as ``field.path: message``.

        Returns
        -------
        Table or None
            None when ``data`` is not a table at all.
        """
        if isinstance(data, cls):
            return data
        if not isinstance(data, Mapping):
            fail(errors, path, cls.WHAT, data)
            return None
        pre = f"{path}." if path else ""
        known = {f.name: f for f in fields(cls)}
        for f in known.values():
            if f.default is MISSING and f.name not in data:
                errors.append(f"{pre}{f.name}: missing")
        obj = cls.__new__(cls)
        for f in known.values():
            object.__setattr__(obj, f.name, None if f.default is MISSING else f.default)
        for key, value in data.items():
            if key not in known:
                errors.append(f"{pre}{key}: unknown key (allowed: {', '.join(sorted(known))})")
            else:
                object.__setattr__(obj, key, value)
        obj._normalize(path, errors)
        return obj

    @classmethod
    def as_field(cls) -> Spec:
        """The :class:`~mobman.scenarios.schema.Spec` of this table as a field of another.

        Returns
        -------
        Spec
        """
        return Spec(cls.build, cls.WHAT)

    @classmethod
    def from_dict(cls, data: Any) -> Any:
        """The table from a mapping (the parsed TOML), at ``PATH``.

        Parameters
        ----------
        data : mapping

        Returns
        -------
        Table

        Raises
        ------
        ValueError
            Every problem at once, each ``field.path: expected X, got Y``, on one line.
        """
        errors: list[str] = []
        obj = cls.build(data, cls.PATH, errors)
        if errors:
            raise ValueError(_join(errors))
        return obj

    def to_dict(self) -> dict[str, Any]:
        """The table as plain TOML-ready data (fields at None left out).

        Returns
        -------
        dict
        """
        return {f.name: _plain(getattr(self, f.name)) for f in fields(self) if getattr(self, f.name) is not None}

    def replace(self, **changes: Any) -> Any:
        """A copy with some fields changed (validated again).

        Returns
        -------
        Table
        """
        return replace(self, **changes)


def _join(errors: Sequence[str]) -> str:
    from mobman.robots.spec import join_errors

    return join_errors(errors)
