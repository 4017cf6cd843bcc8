"""Desired trajectories, written as expressions of time t and differentiated exactly.

A reference may prescribe the base velocity (x_dot, y_dot), any of the end-effector
coordinates x, y, z, and/or the joint-space coordinates zeta of the model-based
controller. Expressions are written in the small language of :mod:`mobman.expr` (numbers,
``t``, ``pi``, ``+ - * / **`` and ``sin``, ``cos``, ``exp``, ``sqrt`` and friends), e.g.
``"0.1*t - 0.05*cos(t) + 1.05"``, parsed without evaluating Python; their first and second
time derivatives are derived symbolically.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from mobman import expr as _expr

__all__ = ["Reference", "RefSample"]

_KEYS = ("x_dot", "y_dot", "ee_x", "ee_y", "ee_z", "zeta")
_MAX_ZETA = 64


def _compile(text: str, field_name: str):
    return _expr.compile_derivatives(text, f"reference.{field_name}")


@dataclass(frozen=True)
class RefSample:
    """The reference at one time: values, first and second derivatives (NaN where absent)."""

    base_vel: np.ndarray      # (2,)
    base_acc: np.ndarray      # (2,)
    ee: np.ndarray            # (3,)
    ee_vel: np.ndarray
    ee_acc: np.ndarray
    zeta: np.ndarray          # (k,)
    zeta_vel: np.ndarray
    zeta_acc: np.ndarray

    def packed(self) -> np.ndarray:
        """The sample as one array, the layout the compiled laws read:
        [base_vel (2), base_acc (2), ee (3), ee_vel (3), ee_acc (3), zeta, zeta_vel, zeta_acc]."""
        return np.concatenate([self.base_vel, self.base_acc, self.ee, self.ee_vel, self.ee_acc, self.zeta,
                               self.zeta_vel, self.zeta_acc]).astype(float)


@dataclass(frozen=True, kw_only=True)
class Reference:
    """A desired trajectory.

    Parameters
    ----------
    x_dot, y_dot : str, optional
        Desired base velocity of the axle midpoint (both or neither).
    ee_x, ee_y, ee_z : str, optional
        Desired end-effector coordinates.
    zeta : tuple of str, optional
        Desired joint-space coordinates [y, theta_b, theta_1..theta_n] of the
        model-based controller.
    """

    x_dot: str | None = None
    y_dot: str | None = None
    ee_x: str | None = None
    ee_y: str | None = None
    ee_z: str | None = None
    zeta: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if (self.x_dot is None) != (self.y_dot is None):
            raise ValueError("reference: x_dot and y_dot must be given together")
        if self.zeta is not None:
            if isinstance(self.zeta, (str, bytes)) or not isinstance(self.zeta, (list, tuple)):
                raise ValueError(f"reference.zeta: expected an array of expressions, got "
                                 f"{type(self.zeta).__name__}")
            if len(self.zeta) > _MAX_ZETA:
                raise ValueError(f"reference.zeta: expected at most {_MAX_ZETA} expressions, got {len(self.zeta)}")
            object.__setattr__(self, "zeta", tuple(_expr.expression_text(z, f"reference.zeta[{i}]")
                                                   for i, z in enumerate(self.zeta)))
        fns: dict[str, Any] = {}
        for key in ("x_dot", "y_dot", "ee_x", "ee_y", "ee_z"):
            val = getattr(self, key)
            if val is not None:
                val = _expr.expression_text(val, f"reference.{key}")
                object.__setattr__(self, key, val)
                fns[key] = _compile(val, key)
        zf = [_compile(z, f"zeta[{i}]") for i, z in enumerate(self.zeta or ())]
        if not fns and not zf:
            raise ValueError("reference: expected at least one of x_dot/y_dot, ee_x, ee_y, ee_z, zeta")
        object.__setattr__(self, "_fns", fns)
        object.__setattr__(self, "_zf", zf)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "Reference":
        """Build from a TOML table, rejecting unknown keys and values that are not expressions."""
        if not isinstance(data, Mapping):
            raise ValueError(f"reference: expected a table, got {type(data).__name__}")
        unknown = sorted(set(data) - set(_KEYS))
        if unknown:
            raise ValueError(f"reference.{unknown[0]}: unknown key (allowed: {', '.join(_KEYS)})")
        return cls(**dict(data))

    def check_span(self, t_final: float) -> None:
        """Refuse a reference that is not finite and real, with its first two derivatives,
        on [0, t_final].

        Raises
        ------
        ValueError
            Naming the field (e.g. ``reference.ee_z``) and the first offending time.
        """
        # the verdict depends on the text and the span only: checked once per process
        for key in self._fns:  # type: ignore[attr-defined]
            _expr.check_expression_span(getattr(self, key), f"reference.{key}", t_final)
        for i, text in enumerate(self.zeta or ()):
            _expr.check_expression_span(text, f"reference.zeta[{i}]", t_final)

    def to_dict(self) -> dict[str, Any]:
        """The TOML table of this reference."""
        out: dict[str, Any] = {k: getattr(self, k) for k in _KEYS[:5] if getattr(self, k) is not None}
        if self.zeta is not None:
            out["zeta"] = list(self.zeta)
        return out

    @property
    def has_base_velocity(self) -> bool:
        """True if (x_dot, y_dot) is prescribed."""
        return self.x_dot is not None

    @property
    def ee_rows(self) -> tuple[int, ...]:
        """Indices (0, 1, 2 for x, y, z) of the prescribed end-effector coordinates."""
        return tuple(i for i, k in enumerate(("ee_x", "ee_y", "ee_z")) if getattr(self, k) is not None)

    def __call__(self, t: float) -> RefSample:
        """Evaluate the reference and its derivatives at time ``t``."""
        t = float(t)
        nan3 = np.full((3, 3), np.nan)
        for i, key in enumerate(("ee_x", "ee_y", "ee_z")):
            f = self._fns.get(key)  # type: ignore[attr-defined]
            if f is not None:
                nan3[:, i] = f(t)
        base = np.full((2, 2), np.nan)
        if self.has_base_velocity:
            xv = self._fns["x_dot"](t)  # type: ignore[attr-defined]
            yv = self._fns["y_dot"](t)  # type: ignore[attr-defined]
            base[0] = [xv[0], yv[0]]
            base[1] = [xv[1], yv[1]]
        z = np.array([f(t) for f in self._zf], dtype=float).reshape(-1, 3)  # type: ignore[attr-defined]
        return RefSample(base_vel=base[0], base_acc=base[1], ee=nan3[0], ee_vel=nan3[1], ee_acc=nan3[2],
                         zeta=z[:, 0].copy(), zeta_vel=z[:, 1].copy(), zeta_acc=z[:, 2].copy())
