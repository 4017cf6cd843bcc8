"""The typed [verdict] table: the thresholds of a run's verdict (part of
:mod:`mobman.scenarios.config`, which re-exports it; the rule is :mod:`mobman.verdict`'s)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from mobman.metrics import verdict as V
from mobman.scenarios import schema as S
from mobman.scenarios.schema import Table, option as _opt

__all__ = ["VerdictConfig"]


@dataclass(frozen=True, kw_only=True)
class VerdictConfig(Table):
    """[verdict]: when a run counts as tracking (:func:`mobman.verdict.verdict_of`).

    Parameters
    ----------
    ee_tol : float
        End-effector tolerance [m], > 0 (default :data:`mobman.verdict.EE_TOL`, 0.01).
    after : float, optional
        Start of the judged window [s], >= 0; None: min(5 s, t_final / 2). A run whose
        t_final is shorter is "inconclusive".
    zeta_tol : float
        Tolerance on |zeta - zeta_d| of a run without an end-effector reference, > 0.
    chatter_rate : float
        Sign switches of a torque at its limit within 1 s that make chattering, > 0.
    saturation_band : float
        Share of a limit within which a torque is at the limit, in [0, 1).
    range_tol : float
        How far a joint may pass its range [rad or m], >= 0.
    limit_tol : float
        Relative excess over a velocity or effort limit that is tolerated, >= 0.
    """

    PATH: ClassVar[str] = "verdict"
    ee_tol: float = _opt(S.number(gt=0), V.EE_TOL)
    after: float | None = _opt(S.number(lo=0))
    zeta_tol: float = _opt(S.number(gt=0), V.ZETA_TOL)
    chatter_rate: float = _opt(S.number(gt=0), V.CHATTER_RATE)
    saturation_band: float = _opt(S.number(lo=0, hi=0.5), V.SATURATION_BAND)
    range_tol: float = _opt(S.number(lo=0), V.RANGE_TOL)
    limit_tol: float = _opt(S.number(lo=0), V.LIMIT_TOL)
