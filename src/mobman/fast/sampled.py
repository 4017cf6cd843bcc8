"""The compiled pieces of a sampled-data run (:mod:`mobman.sim.sampled`): the controller of the
loop's glue (``sample``) and the ideal plant between samples (``plant_rhs`` advanced by the
compiled RK4 kernel), sharing the loop's run-time inputs P and work array W.

Registered in :mod:`mobman.sim.backends` as ``"fast.sampled"``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["sampled_parts", "CompiledSampler", "CompiledOdePlant"]


class CompiledSampler:
    """``sampler(t, xm, u)`` calling the loop's compiled ``sample`` (the same laws as the
    continuous loop), raising what the Python controller would raise for a non-zero status.

    Parameters
    ----------
    loop : FastLoop
    """

    def __init__(self, loop: Any) -> None:
        self.loop = loop
        self._f = loop.module.sample
        self.P, self.W = loop.P, loop.work()

    def __call__(self, t: float, xm: np.ndarray, u: np.ndarray) -> None:
        s = self._f(t, xm, self.P, self.W, u)
        if s:
            from mobman.fast.loop import _raise

            _raise(self.loop, s, self.W[0], self.W[1], self.W[2], self.W, xm)


class CompiledOdePlant:
    """The ideal plant between samples, compiled: the glue's ``plant_rhs`` (the torques the
    sampler left in W's hold slot, the disturbance) advanced by the RK4 kernel, at most
    ``step`` s a step.

    Parameters
    ----------
    sampler : CompiledSampler
        Its P and W are the plant's too.
    step : float
    bound : float
    max_nfev : int
    """

    def __init__(self, sampler: CompiledSampler, *, step: float, bound: float, max_nfev: int) -> None:
        from mobman.fast import kernels as kn

        loop = sampler.loop
        mod = loop.module
        if not hasattr(mod, "_mobman_sampled_cfuncs"):
            mod._mobman_sampled_cfuncs = mod.make_sampled_cfuncs()
        self._rhs = mod._mobman_sampled_cfuncs[1]
        self._rk4 = kn.rk4_run
        self.loop, self.P, self.W = loop, sampler.P, sampler.W
        self.nq, self.ne = loop.plan.nq, loop.plan.ne
        self.nz = loop.plan.nz
        self.step, self.bound, self.max_nfev = float(step), float(bound), float(max_nfev)
        self.info = np.zeros(kn.N_INFO)
        self._seg = np.zeros((2, loop.nx))
        self._grid = np.zeros(2)
        off, _ = loop._Wlay["slots"]["hold"]
        self._hold = slice(off, off + self.ne)

    @property
    def evaluations(self) -> int:
        """Right-hand-side evaluations so far."""
        return int(self.info[0])

    def reset(self, q0: np.ndarray, eta0: np.ndarray) -> None:
        """Put the plant at (q0, eta0) (standing on the ground, for an engine); evaluations from 0."""
        self._seg[0, :self.nq + self.ne] = np.concatenate([q0, eta0])
        self._seg[0, self.nq + self.ne:] = 0.0

    def reading(self) -> np.ndarray:
        """What the sensors read now, [q, eta] (the controller's measurement before noise)."""
        return self._seg[0, :self.nq + self.ne]

    state = reading

    def hold(self, tau: np.ndarray) -> None:
        """Hold the actuator torques tau (n_eta,) until the next call."""
        self.W[self._hold] = tau

    def record(self, k: int) -> None:
        """Record what the plant keeps beyond its state for output sample k (nothing here)."""
        pass

    def advance(self, t0: float, t1: float) -> None:
        """Advance from t0 to t1 s with the held torques; raises Diverged or PlantStop."""
        from mobman.fast.loop import _stop_message
        from mobman.sim.sampled import PlantStop
        from mobman.numerics.status import Diverged

        n = max(1, int(math.ceil((t1 - t0) / self.step * (1 - 1e-9))))
        g = self._grid
        g[0], g[1] = t0, t1
        done = self._rk4(self._rhs, g, 0, 1, n, self.bound, self.P, self.W, self._seg, self.info, self.max_nfev)
        if self.info[1] != 0 or done != 2:
            msg = _stop_message(self.loop, self.info, self.W, method="RK4", max_nfev=int(self.max_nfev))
            if msg.startswith("diverged"):
                err = Diverged(float(self.info[2]), msg.split(": ", 1)[1])
                raise err
            raise PlantStop(float(self.info[5]), msg, message=msg)
        self._seg[0] = self._seg[1]


def sampled_parts(model: Any, controller: Any, reference: Any, a: dict, *, effects: Any, ode_plant: bool,
                  step: float, require: bool = False
                  ) -> tuple[CompiledSampler, CompiledOdePlant | None, int] | None:
    """The compiled sampler (and ideal plant) of a run, or None where the compiled path does
    not apply (an unsupported controller: the Python path runs it).

    Parameters
    ----------
    model : Model
        The plant's model (the ideal plant's; an engine plant's nominal model).
    controller, reference : Any
    a : dict
        The checked arguments of :func:`mobman.sim.simulate`.
    effects : Effects or None
    ode_plant : bool
        Also the compiled ideal plant.
    step : float
        Its largest RK4 step, s.
    require : bool
        Raise a ValueError naming the reason instead of returning None.

    Returns
    -------
    tuple or None
        (sampler, plant or None, size of zeta).
    """
    import os

    from mobman.fast.loop import get_loop

    def no(reason: str) -> None:
        if require:
            raise ValueError(f"fast path: {reason}")
        return None

    if os.environ.get("MOBMAN_FAST", "1") == "0":
        return no("disabled by MOBMAN_FAST=0")
    if effects is not None and not effects.active:
        effects = None
    loop = get_loop(model, controller, reference, plant_params=a["p_plant"], bound=a["bound"], effects=effects,
                    continuous=False)
    if loop is None:
        return no(f"unsupported combination {type(model).__name__}, {type(controller).__name__}, "
                  f"{type(reference).__name__}")
    if a["x0"].size != loop.nx:
        return no("controller state size")
    sampler = CompiledSampler(loop)
    plant = (CompiledOdePlant(sampler, step=step, bound=a["bound"], max_nfev=a["max_nfev"]) if ode_plant
             else None)
    return sampler, plant, loop.plan.nzeta
