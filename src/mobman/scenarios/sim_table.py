"""The typed [sim] and [improved.sim] tables: simulate()'s options (part of
:mod:`mobman.scenarios.config`, which re-exports them)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from mobman.scenarios import schema as S
from mobman.scenarios.schema import Table, option as _opt, required as _required

__all__ = ["SimOptions", "SimConfig"]


# ------------------------------------------------------------------------ the integrator
def _integrator() -> S.Spec:
    """One of simulate()'s integrators (their table is ``mobman.sim.arguments.INTEGRATORS``)."""
    from mobman.sim.arguments import INTEGRATORS

    return S.string(choices=tuple(INTEGRATORS))


@dataclass(frozen=True, kw_only=True)
class SimOptions(Table):
    """``simulate()``'s options: [improved.sim], which replaces the [sim] values it names.

    Every field left at None takes ``simulate()``'s default (or, in [improved.sim], the [sim] value).

    Parameters
    ----------
    t_final, dt : float, optional
        Span and output step, s.
    method : str, optional
        One of ``mobman.sim.arguments.INTEGRATORS`` (RK45, DOP853, LSODA, RK4, ...).
    rtol : float, optional
    atol : float or tuple of float, optional
    max_step : float, optional
        inf allowed.
    substeps : int, optional
        RK4 steps per output step.
    max_nfev : int, optional
        Right-hand-side evaluation budget.
    max_wall_time : float, optional
        Wall-time budget, s.
    min_step : float, optional
        Smallest step before the run fails.
    control_rate : float, optional
        Sampled-data control: the controller every 1 / control_rate s, zero-order hold (Hz);
        absent: continuous.
    delay : float, optional
        Measurement delay of a sampled controller, s (a whole number of control periods).
    """

    PATH: ClassVar[str] = "improved.sim"
    t_final: float | None = _opt(S.number(gt=0))
    dt: float | None = _opt(S.number(gt=0))
    method: str | None = _opt(S.Spec(lambda v, p, e: _integrator().check(v, p, e), "an integrator's name"))
    rtol: float | None = _opt(S.number(gt=0, hi=1))
    atol: float | tuple[float, ...] | None = _opt(S.either(S.number(gt=0), S.array(S.number(gt=0), min_len=1,
                                                                                   max_len=4096),
                                                           what="a positive number or an array of them"))
    max_step: float | None = _opt(S.number(gt=0, allow_inf=True))
    substeps: int | None = _opt(S.number(lo=1, hi=100_000, integer=True))
    max_nfev: int | None = _opt(S.number(lo=1, integer=True))
    max_wall_time: float | None = _opt(S.number(gt=0))
    min_step: float | None = _opt(S.number(lo=0))
    control_rate: float | None = _opt(S.number(gt=0, hi=1e6))
    delay: float | None = _opt(S.number(lo=0, hi=1e3))


@dataclass(frozen=True, kw_only=True)
class SimConfig(SimOptions):
    """[sim]: the integrator's options, ``t_final`` required (see :class:`SimOptions`)."""

    PATH: ClassVar[str] = "sim"
    t_final: float = _required(S.number(gt=0))
