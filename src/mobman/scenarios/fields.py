"""Field paths in scenario data: one parser, one getter, one setter, one ``KEY=VALUE`` reader.

A field is a dotted scenario key with optional indices: ``controller.K1``, ``sim.t_final``,
``initial.q[2]``, ``disturbance.torque[0]``, ``noise.seed``. For a preset robot,
``robot.NAME`` is short for ``robot.overrides.NAME`` (``robot.m2``). Every place that
changes a scenario by field uses this module: :meth:`mobman.scenarios.Scenario.with_overrides`,
``mobman run --set``, ``mobman compare`` (``--set``, ``--set-all``, ``case1@KEY=VALUE``) and
``mobman sweep`` (``--grid``, ``--sample``, ``--set``).

Values on the command line are TOML values (:func:`parse_value`): ``250`` is an integer,
``2.5`` and ``1e-3`` floats, ``true``/``false`` booleans, ``[1, 2]`` an array,
``{a = 1}`` an inline table, ``"dls"`` or ``'dls'`` a string. Bare text that is not a TOML
value is a string (``dls``, ``RK4``, ``True``), so ``--set controller.inverse=pinv`` needs no
quotes. Text that reads as a number but is not TOML's spelling of one (``.5``, ``1.``,
``05``) is refused rather than silently taken as a string.

Setting values (:func:`set_fields`) works on a deep copy and creates missing intermediate
tables (``noise.seed`` on a scenario without ``[noise]``); indices must exist. A number
put where the scenario holds a string (an expression of t: ``reference.ee_z``,
``disturbance.torque[0]``) becomes the text of that number, a constant expression. The
result is not validated here: the caller validates it once
(:func:`mobman.scenarios.scenario_from_data`, which builds the typed configuration).
"""

from __future__ import annotations

import copy
import math
import re
import sys
from typing import Any, Mapping

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["FieldPath", "FIELD_PATTERN", "ROBOT_KEYS", "parse_path", "resolve", "path_text", "get_field",
           "set_fields", "parse_value", "split_assignment", "parse_assignment"]

#: A path into the scenario data: table keys (str) and array indices (int).
FieldPath = tuple

#: The syntax of a field: dotted keys, each optionally followed by ``[INDEX]``.
FIELD_PATTERN = re.compile(r"[A-Za-z_][\w-]*(\[\d+\])?(\.[A-Za-z_][\w-]*(\[\d+\])?)*")
#: Keys of the [robot] table itself; any other ``robot.NAME`` means ``robot.overrides.NAME``.
ROBOT_KEYS = frozenset({"preset", "overrides", "file", "spec"})
_PART = re.compile(r"([A-Za-z_][\w-]*)(?:\[(\d+)\])?")
_EXAMPLES = "such as controller.K1, robot.m2 or initial.q[2]"
_NUMBER_USAGE = "expected a TOML number such as 0.5, 1.0 or 5"


def parse_path(name: str) -> FieldPath:
    """The path of a field name, by syntax alone: ``"initial.q[2]"`` -> ``("initial", "q", 2)``.

    Parameters
    ----------
    name : str
        A dotted scenario key with optional ``[INDEX]`` parts.

    Returns
    -------
    tuple of str and int

    Raises
    ------
    ValueError
        ``field 'NAME': expected a dotted scenario key such as ..., got ...``.
    """
    if not isinstance(name, str) or not FIELD_PATTERN.fullmatch(name):
        got = f"{name[:60]!r}" if isinstance(name, str) else f"a {type(name).__name__}"
        raise ValueError(f"field {str(name)[:60]!r}: expected a dotted scenario key {_EXAMPLES}, got {got}")
    parts: list = []
    for part in name.split("."):
        m = _PART.fullmatch(part)
        parts.append(m.group(1))
        if m.group(2) is not None:
            parts.append(int(m.group(2)))
    return tuple(parts)


def resolve(data: Mapping[str, Any], name: str) -> FieldPath:
    """The path of field ``name`` in scenario ``data``: :func:`parse_path` plus the preset shortcut
    (``robot.m2`` -> ``("robot", "overrides", "m2")`` when the robot is a preset).

    Raises
    ------
    ValueError
        Bad syntax, or ``robot.NAME`` for a robot that is not a preset.
    """
    path = parse_path(name)
    if len(path) == 2 and path[0] == "robot" and isinstance(path[1], str) and path[1] not in ROBOT_KEYS:
        rob = data.get("robot")
        if not isinstance(rob, Mapping) or "preset" not in rob:
            raise ValueError(f"field {name!r}: robot.NAME is short for robot.overrides.NAME and needs "
                             "a preset robot; give the full path into the robot's table")
        path = ("robot", "overrides", path[1])
    return path


def path_text(path: FieldPath) -> str:
    """``("initial", "q", 2)`` -> ``"initial.q[2]"``."""
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


def get_field(data: Mapping[str, Any], name: str) -> Any:
    """The scenario's value of field ``name``; for ``robot.NAME`` of a preset robot that does not
    override it, the preset's default.

    Raises
    ------
    ValueError
        ``field 'NAME': the scenario has no ...``.
    """
    path = resolve(data, name)
    node: Any = data
    for i, p in enumerate(path):
        if isinstance(p, str) and isinstance(node, Mapping) and p in node:
            node = node[p]
        elif isinstance(p, int) and isinstance(node, list) and p < len(node):
            node = node[p]
        else:
            if path[:2] == ("robot", "overrides") and len(path) == 3 and i >= 1:
                from mobman import robots

                value = robots.preset_defaults(data["robot"]["preset"]).get(path[2])
                if value is not None:
                    return value
            raise ValueError(f"field {name!r}: the scenario has no {path_text(path[:i + 1])}")
    return node


def set_fields(data: Mapping[str, Any], values: Mapping[str, Any]) -> dict:
    """A deep copy of scenario ``data`` with ``values`` (field name -> value) set, in order.

    Missing intermediate tables are created; array indices must exist. A number set where
    the scenario holds a string (an expression of t) becomes the text of that number
    (``1.2`` -> ``"1.2"``, a constant expression). numpy scalars become Python numbers.
    ``None`` removes a table's key (its default applies again).
    The result is not validated.

    Raises
    ------
    ValueError
        ``field 'NAME': ...`` (bad syntax, an index out of range, a path through a value
        that is not a table or an array).
    """
    out = copy.deepcopy(dict(data))
    for name, value in values.items():
        path = resolve(out, str(name))
        node: Any = out
        for i, p in enumerate(path[:-1]):
            try:
                if not isinstance(node, (dict, list)):
                    raise TypeError
                child = node[p]
            except KeyError:
                if not (isinstance(p, str) and isinstance(path[i + 1], str)):
                    raise ValueError(f"field {name!r}: the scenario has no {path_text(path[:i + 1])}") from None
                child = node[p] = {}
            except (IndexError, TypeError):
                raise ValueError(f"field {name!r}: the scenario has no {path_text(path[:i + 1])}") from None
            node = child
        last = path[-1]
        if isinstance(last, int):
            if not isinstance(node, list):
                raise ValueError(f"field {name!r}: {path_text(path[:-1])} is not an array")
            if last >= len(node):
                raise ValueError(f"field {name!r}: index {last} out of range")
            old = node[last]
        else:
            if not isinstance(node, dict):
                raise ValueError(f"field {name!r}: {path_text(path[:-1])} is not a table")
            old = node.get(last)
            if value is None:   # None removes the key (TOML has no null): the default applies again
                node.pop(last, None)
                continue
        if isinstance(old, str) and isinstance(value, (int, float, np.integer, np.floating)) \
                and not isinstance(value, (bool, np.bool_)):
            value = repr(float(value))
        elif isinstance(value, np.generic):
            value = value.item()
        node[last] = value
    return out


def _number_like(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def parse_value(text: str) -> Any:
    """A command-line value as TOML reads it: ``250`` -> 250, ``0.3`` -> 0.3, ``true`` -> True,
    ``[1, 2.5]`` -> [1, 2.5], ``{a = 1}`` -> {"a": 1}, ``"dls"`` -> "dls"; bare text that is
    not a TOML value is that text (``dls`` -> "dls", ``True`` -> "True").

    Raises
    ------
    ValueError
        For text that reads as a number but is not TOML's spelling of one (``.5``, ``1.``,
        ``05``): ``value '.5': expected a TOML number such as 0.5, 1.0 or 5, got '.5'``.
    """
    t = text.strip()
    try:
        return tomllib.loads(f"v = {t}")["v"]
    except tomllib.TOMLDecodeError:
        pass
    if _number_like(t) and math.isfinite(float(t)):
        raise ValueError(f"value {t[:60]!r}: {_NUMBER_USAGE}, got {t[:60]!r}")
    return t


def split_assignment(text: str, what: str, usage: str) -> tuple[str, str]:
    """``"KEY=REST"`` -> ``("KEY", "REST")``, both stripped, split at the first ``=``.

    Parameters
    ----------
    text : str
    what : str
        What the text is, for the message (``--set``, ``grid``).
    usage : str
        The expected form, for the message (``KEY=VALUE``).

    Raises
    ------
    ValueError
        ``WHAT 'TEXT': expected USAGE, got ...`` when there is no ``=``, no key or no value.
    """
    key, sep, rest = text.partition("=")
    key, rest = key.strip(), rest.strip()
    if not sep or not key or not rest:
        got = "no '='" if not sep else ("no key" if not key else "no value")
        raise ValueError(f"{what} {text[:80]!r}: expected {usage}, got {got}")
    return key, rest


def parse_assignment(text: str, what: str = "override") -> tuple[str, Any]:
    """``"controller.K1=250"`` -> ``("controller.K1", 250)``; the value by :func:`parse_value`.

    Keys are checked for syntax only (``a..b`` is refused; an unknown key is the scenario
    validation's to report, with the allowed keys).

    Raises
    ------
    ValueError
        ``override 'TEXT': expected KEY=VALUE ...``, one line.
    """
    usage = "KEY=VALUE with a dotted key, e.g. controller.K1=250 or initial.q[2]=0.5"
    key, value = split_assignment(text, what, usage)
    if not FIELD_PATTERN.fullmatch(key):
        raise ValueError(f"{what} {text[:80]!r}: expected {usage}, got the key {key[:60]!r}")
    try:
        return key, parse_value(value)
    except ValueError:
        raise ValueError(f"{what} {text[:80]!r}: {_NUMBER_USAGE}, got {value[:60]!r}") from None
