"""Value specs that several tables of the typed scenario configuration share.

:mod:`mobman.scenarios.config` and :mod:`mobman.scenarios.world` build their fields from
these (:mod:`mobman.scenarios.schema` has the building blocks).
"""

from __future__ import annotations

from typing import Union

from mobman.scenarios import schema as S

__all__ = ["Gain", "Expression"]

_REAL = S.number()
_NONNEG = S.number(lo=0)
_GAIN = S.either(_REAL, S.array(_REAL, min_len=1), S.matrix(_REAL),
                 what="a number, an array of numbers or a matrix (array of arrays) of numbers")
_KGAIN = S.either(_NONNEG, S.array(_NONNEG, min_len=1),
                  what="a non-negative number or an array of them (one per end-effector row)")
_PSET = S.string(choices=("standard", "minimal", "thesis6", "thesis8"))
_POS = S.number(gt=0)
_ADAPTATION = S.string(choices=("gradient", "composite"))
_POS_ARRAY = S.either(S.number(gt=0), S.array(S.number(gt=0), min_len=1),
                      what="a positive number or an array of them")

Gain = Union[float, tuple[float, ...], tuple[tuple[float, ...], ...]]
"""A gain: a number, one number per row, or a matrix (rows)."""

_EXPR = S.expression()
Expression = Union[str, float]
"""An expression of t (a string) or a number."""
