"""The scenario file's schema: every table, key, type, shape and range, checked at load time.

A scenario file is data from somebody else (a colleague, a paper's supplement), so its
content is checked completely before anything is built or run, and every problem is
reported at once with its field path (``controller.K1: expected a number or a matrix of
numbers, got a table``). Unknown keys are errors everywhere; booleans and strings are
not numbers; sizes are bounded. Checks that need the robot (the length of ``initial.q``,
a gain matrix's size) happen when the scenario is built, still before anything runs.

The schema is a table of :class:`Spec` objects; :func:`check_scenario` walks it.
"""

from __future__ import annotations

import math
import numbers
import re
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

__all__ = ["Spec", "check_scenario", "SCENARIO", "MAX_LIST", "NAME_PATTERN", "is_number"]

MAX_LIST = 64
"""Longest array accepted anywhere in a scenario (coordinates, gains' rows, expressions)."""

NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}")
"""A scenario name: it names the default output folder, so no separators, no leading dot."""


def is_number(value: Any) -> bool:
    """True for a real number that is not a boolean (numpy scalars included)."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _type_name(value: Any) -> str:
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


@dataclass(frozen=True)
class Spec:
    """How one value is checked: ``check(value, path, errors)`` appends messages to ``errors``."""

    check: Callable[[Any, str, list[str]], None]
    what: str = ""


def _fail(errors: list[str], path: str, expected: str, value: Any) -> None:
    errors.append(f"{path}: expected {expected}, got {_type_name(value)}")


def number(*, lo: float | None = None, hi: float | None = None, gt: float | None = None,
           integer: bool = False, allow_inf: bool = False) -> Spec:
    """A real number (not a boolean, not a string) in a range; ``integer`` for whole numbers."""
    parts = ["an integer" if integer else "a number"]
    if gt is not None:
        parts.append(f"> {gt:g}")
    if lo is not None:
        parts.append(f">= {lo:g}")
    if hi is not None:
        parts.append(f"<= {hi:g}")
    what = " ".join(parts)

    def check(value: Any, path: str, errors: list[str]) -> None:
        if not is_number(value):
            return _fail(errors, path, what, value)
        try:
            x = float(value)
        except OverflowError:
            return errors.append(f"{path}: expected {what}, got an integer of {len(str(abs(int(value))))} digits")
        if math.isnan(x) or (math.isinf(x) and not (allow_inf and x > 0)):
            return errors.append(f"{path}: expected a finite {what[2:]}, got {x!r}")
        if integer and not (math.isinf(x) or x.is_integer()):
            return errors.append(f"{path}: expected {what}, got {x!r}")
        if (gt is not None and not x > gt) or (lo is not None and x < lo) or (hi is not None and x > hi):
            return errors.append(f"{path}: expected {what}, got {x!r}")

    return Spec(check, what)


def boolean() -> Spec:
    """true or false."""
    def check(value: Any, path: str, errors: list[str]) -> None:
        if not isinstance(value, bool):
            _fail(errors, path, "true or false", value)

    return Spec(check, "true or false")


def string(*, choices: Sequence[str] | None = None, max_len: int = 1000, pattern: re.Pattern | None = None) -> Spec:
    """A string, one of ``choices`` if given."""
    what = f"one of {', '.join(repr(c) for c in choices)}" if choices else "a string"

    def check(value: Any, path: str, errors: list[str]) -> None:
        if not isinstance(value, str):
            return _fail(errors, path, what, value)
        if choices is not None and value not in choices:
            return errors.append(f"{path}: expected {what}, got {value[:40]!r}")
        if len(value) > max_len:
            return errors.append(f"{path}: expected at most {max_len} characters, got {len(value)}")
        if pattern is not None and not pattern.fullmatch(value):
            errors.append(f"{path}: expected letters, digits, '_', '.' or '-' (not starting with '.', '_' or '-', "
                          f"at most 100), got {value[:40]!r}")

    return Spec(check, what)


def array(item: Spec, *, min_len: int = 0, max_len: int = MAX_LIST, length: int | None = None) -> Spec:
    """An array of items, each checked by ``item``."""
    size = f"{length}" if length is not None else (f"{min_len} to {max_len}" if min_len else f"at most {max_len}")
    what = f"an array of {size} ({item.what})"

    def check(value: Any, path: str, errors: list[str]) -> None:
        if not isinstance(value, (list, tuple)):
            return _fail(errors, path, what, value)
        n = len(value)
        if (length is not None and n != length) or n < min_len or n > max_len:
            return errors.append(f"{path}: expected {what}, got an array of {n}")
        for i, v in enumerate(value):
            item.check(v, f"{path}[{i}]", errors)

    return Spec(check, what)


def either(*options: Spec, what: str) -> Spec:
    """The first option whose check passes; else one message saying ``what`` was expected."""
    def check(value: Any, path: str, errors: list[str]) -> None:
        trials = []
        for opt in options:
            errs: list[str] = []
            opt.check(value, path, errs)
            if not errs:
                return
            trials.append(errs)
        # an option of the value's own kind gives the precise message (a range, an entry)
        mismatch = f"got {_type_name(value)}"
        for errs in trials:
            if not (len(errs) == 1 and errs[0].startswith(f"{path}: expected") and errs[0].endswith(mismatch)):
                errors.extend(errs)
                return
        _fail(errors, path, what, value)

    return Spec(check, what)


def expression() -> Spec:
    """An expression of t in :mod:`mobman.expr`'s language (a string, or a number)."""
    def check(value: Any, path: str, errors: list[str]) -> None:
        from mobman import expr

        try:
            expr.parse(value, path)
        except ValueError as exc:
            errors.append(str(exc))

    return Spec(check, "an expression in t")


@dataclass(frozen=True)
class Table:
    """A table with known keys; unknown keys are errors. ``values`` checks the entries of an
    open table (a preset's overrides) instead."""

    keys: Mapping[str, Spec | "Table"] = field(default_factory=dict)
    required: tuple[str, ...] = ()
    values: Spec | None = None
    what: str = "a table"

    def check(self, value: Any, path: str, errors: list[str]) -> None:
        """Append the problems of ``value`` at ``path`` to ``errors``."""
        if not isinstance(value, Mapping):
            return _fail(errors, path, self.what, value)
        pre = f"{path}." if path else ""
        for k in self.required:
            if k not in value:
                errors.append(f"{pre}{k}: missing")
        for k, v in value.items():
            if not isinstance(k, str):  # pragma: no cover - TOML keys are strings
                errors.append(f"{pre}{k!r}: expected a string key")
                continue
            if self.values is not None:
                self.values.check(v, f"{pre}{k}", errors)
                continue
            spec = self.keys.get(k)
            if spec is None:
                shown = ", ".join(sorted(self.keys))
                errors.append(f"{pre}{k}: unknown key (allowed: {shown})")
                continue
            spec.check(v, f"{pre}{k}", errors)


def matrix(item: Spec, *, max_len: int = MAX_LIST, n_rows: int | None = None) -> Spec:
    """A matrix: an array of rows (arrays of ``item``), all rows of one length (``n_rows`` rows)."""
    rows = array(array(item, min_len=1, max_len=max_len), min_len=1, max_len=max_len, length=n_rows)
    what = f"a matrix ({n_rows or 'an array of'} equally long arrays of {item.what})"

    def check(value: Any, path: str, errors: list[str]) -> None:
        n = len(errors)
        rows.check(value, path, errors)
        if len(errors) == n and len({len(r) for r in value}) > 1:
            errors.append(f"{path}: expected {what}, got rows of lengths {[len(r) for r in value][:8]}")

    return Spec(check, what)


_POS = number(gt=0)
_NONNEG = number(lo=0)
_REAL = number()
_GAIN = either(_REAL, array(_REAL, min_len=1), matrix(_REAL),
               what="a number, an array of numbers or a matrix (array of arrays) of numbers")
_KGAIN = either(_NONNEG, array(_NONNEG, min_len=1),
                what="a non-negative number or an array of them (one per end-effector row)")
_PSET = string(choices=("standard", "minimal", "thesis6", "thesis8"))
_P_HAT0 = either(string(choices=("zero",)), array(_REAL), what="'zero' or an array of numbers")

_SIM = Table(keys={
    "t_final": number(gt=0), "dt": number(gt=0), "method": string(choices=("RK45", "DOP853", "LSODA", "RK4")),
    "rtol": number(gt=0, hi=1), "atol": either(number(gt=0), array(number(gt=0), min_len=1, max_len=4096),
                                               what="a positive number or an array of them"),
    "max_step": number(gt=0, allow_inf=True), "substeps": number(lo=1, hi=100_000, integer=True),
    "max_nfev": number(lo=1, integer=True), "max_wall_time": number(gt=0), "min_step": number(lo=0),
})

_ROBOT = Table(keys={
    "preset": string(max_len=100), "overrides": Table(values=_REAL, what="a table of numbers"),
    "file": string(max_len=4096), "spec": Table(values=Spec(lambda v, p, e: None), what="a robot description table"),
})

_KIN = {"rows": array(string(choices=("x_dot", "y_dot", "x", "y", "z")), min_len=1, max_len=5),
        "inverse": string(choices=("exact", "pinv", "dls")), "damping": _NONNEG, "K": _KGAIN}
_CONTROLLER = {
    "backstepping_adaptive": Table(keys={"kind": string(), **_KIN, "K1": _GAIN, "Gamma": _GAIN,
                                         "parameter_set": _PSET, "p_hat0": _P_HAT0}),
    "backstepping_known": Table(keys={"kind": string(), **_KIN, "K1": _GAIN, "mismatch": _GAIN}),
    "computed_torque": Table(keys={"kind": string(), "Kp": _GAIN, "Kzeta": _GAIN, "Ki": _GAIN, "mismatch": _GAIN}),
}
CONTROLLER_KINDS = tuple(_CONTROLLER)


def _check_controller(value: Any, path: str, errors: list[str]) -> None:
    if not isinstance(value, Mapping):
        return _fail(errors, path, "a table", value)
    kind = value.get("kind")
    if "kind" not in value:
        return errors.append(f"{path}.kind: missing (one of {', '.join(CONTROLLER_KINDS)})")
    if not isinstance(kind, str) or kind not in _CONTROLLER:
        return _fail(errors, f"{path}.kind", f"one of {', '.join(CONTROLLER_KINDS)}", kind)
    sub: list[str] = []
    _CONTROLLER[kind].check(value, path, sub)
    errors += [e.replace("unknown key (", f"unknown key for {kind} (", 1) for e in sub]

_IMPROVED = Table(keys={
    "ee_rows": array(string(choices=("x", "y", "z")), min_len=1, max_len=3),
    **{k: _NONNEG for k in ("K", "K_theta", "w_speed", "w_heading", "w_yaw", "epsilon", "lambda_max",
                            "k_objective", "ramp", "sigma", "dead_zone")},
    "objective": string(choices=("none", "manipulability", "joint_limits")),
    "joint_limits": array(array(_REAL, length=2)),
    "fd_step": _POS, "fd_order": number(integer=True, lo=2, hi=4),
    "K1": _GAIN, "Gamma": _GAIN, "parameter_set": _PSET,
    "p_hat0": either(string(choices=("zero", "nominal")), array(_REAL), what="'zero', 'nominal' or an array of numbers"),
    "e_modification": boolean(), "bounds": matrix(_REAL, n_rows=2),
    "sim": _SIM, "torque": string(choices=("adaptive", "known")),
    "nominal": Table(values=_REAL, what="a table of numbers (the preset's overrides)"),
})

_SIM_TOP = Table(keys=_SIM.keys, required=("t_final",))

SCENARIO = Table(required=("name", "robot", "reference", "initial", "controller", "sim"), keys={
    "name": string(pattern=NAME_PATTERN, max_len=100),
    "summary": string(max_len=2000),
    "robot": _ROBOT,
    "model": Table(keys={"velocities": string(choices=("wheels", "vw"))}),
    "reference": Table(keys={**{k: expression() for k in ("x_dot", "y_dot", "ee_x", "ee_y", "ee_z")},
                             "zeta": array(expression(), min_len=1)}),
    "initial": Table(required=("q",), keys={"q": array(_REAL, min_len=4), "eta": array(_REAL, min_len=3)}),
    "controller": Spec(_check_controller, "a controller table"),
    "sim": _SIM_TOP,
    "disturbance": Table(required=("torque",), keys={"torque": array(expression(), min_len=1)}),
    "noise": Table(keys={"q_std": _NONNEG, "eta_std": _NONNEG, "bandwidth": number(gt=0.1, hi=1e6),
                         "components": number(lo=1, hi=1000, integer=True),
                         "seed": number(lo=0, hi=2**63 - 1, integer=True)}),
    "actuators": Table(required=("saturation",), keys={"saturation": either(
        _POS, array(_POS, min_len=1), what="a positive number or an array of them")}),
    "improved": _IMPROVED,
})
"""The schema of a scenario file (the [controller] table's keys depend on its kind)."""


def _finite(value: Any) -> float | None:
    """``value`` as a finite float, or None (not a number, overflowing, NaN or infinite)."""
    if not is_number(value):
        return None
    try:
        x = float(value)
    except OverflowError:
        return None
    return x if math.isfinite(x) else None


def check_scenario(data: Any, *, max_samples: int | None = None) -> list[str]:
    """Every problem of a scenario's content, each as ``field.path: message``.

    Parameters
    ----------
    data : mapping
        The parsed TOML.
    max_samples : int, optional
        Largest number of output samples (t_final / dt) accepted.

    Returns
    -------
    list of str
        Empty when the content is valid.
    """
    errors: list[str] = []
    if not isinstance(data, Mapping):
        return [f"scenario: expected a table, got {_type_name(data)}"]
    SCENARIO.check(data, "", errors)
    rob = data.get("robot")
    if isinstance(rob, Mapping):
        given = [k for k in ("preset", "file", "spec") if k in rob]
        if len(given) != 1:
            errors.append(f"robot: expected exactly one of preset, file or spec, got "
                          f"{', '.join(given) if given else 'none'}")
        if "overrides" in rob and "preset" not in rob:
            errors.append("robot.overrides: only with robot.preset")
    ref = data.get("reference")
    if isinstance(ref, Mapping):
        if ("x_dot" in ref) != ("y_dot" in ref):
            errors.append("reference.x_dot, reference.y_dot: expected both or neither")
        if not ref:
            errors.append("reference: expected at least one of x_dot/y_dot, ee_x, ee_y, ee_z, zeta")
    for where, sim in (("sim", data.get("sim")),
                       ("improved.sim", (data.get("improved") or {}).get("sim")
                        if isinstance(data.get("improved"), Mapping) else None)):
        if not isinstance(sim, Mapping):
            continue
        base = data.get("sim") if isinstance(data.get("sim"), Mapping) else {}
        merged = {**base, **sim}
        tf, dt = _finite(merged.get("t_final")), _finite(merged.get("dt", 0.01))
        if tf is not None and dt is not None and tf > 0 and dt > 0:
            n = tf / dt
            if dt > tf:
                errors.append(f"{where}.dt: expected at most t_final = {tf:g}, got {dt:g}")
            elif max_samples is not None and n > max_samples:
                errors.append(f"{where}.t_final, {where}.dt: {n:.3g} output samples, at most {max_samples:,} "
                              "(raise dt or shorten t_final)")
    return errors
