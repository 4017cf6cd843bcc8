"""Closed-loop simulation."""
from mobman.sim.result import SimResult as SimResult
from mobman.sim.simulate import simulate as simulate, INTEGRATORS as INTEGRATORS

__all__ = ["SimResult", "simulate", "INTEGRATORS"]
