"""The pieces of a sampled run that :class:`mobman.sim.sampled.SampledLoop` composes on the
Python path: the ideal plant advanced by RK4 between samples (:class:`OdePlant`) and the Python
controller as a sampler (:class:`PythonSampler`); :class:`PlantStop`, what a plant raises when
it cannot advance. :mod:`mobman.sim.sampled` re-exports them."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mobman.numerics.status import Diverged, state_name
from mobman.plants.ode import check_state, ode_rhs

__all__ = ["PlantStop", "OdePlant", "PythonSampler"]


class PlantStop(Exception):
    """A plant could not advance: a singular matrix, a budget; ``what`` says which
    (``message``: the run's whole message, when the plant words it itself)."""

    def __init__(self, t: float, what: str, message: str | None = None) -> None:
        super().__init__(message or f"failed at t = {t:.6g} s: {what}")
        self.t = t
        self.what = what



class OdePlant:
    """The ideal plant (the reduced dynamics as an ODE) between samples, on the Python path:
    ``substeps`` RK4 steps per control period of q_dot = H eta,
    Mbar eta_dot = H^T B (tau + d(t)) - Cbar eta - Gbar (:func:`mobman.plants.ode.ode_rhs`).

    Parameters
    ----------
    model : Model
        The plant's model.
    p : ndarray
        Its true standard parameters.
    step : float
        Largest RK4 step, s (the control period / substeps).
    bound : float
        The divergence bound.
    effects : Effects or None
        Its disturbance reaches the plant.
    max_nfev : int
        Budget of right-hand-side evaluations.
    """

    def __init__(self, model: Any, p: np.ndarray, *, step: float, bound: float, effects: Any, max_nfev: int) -> None:
        self.model, self.p, self.step, self.bound = model, np.asarray(p, dtype=float), float(step), float(bound)
        self.nq, self.ne = model.nq, model.n_eta
        self.dist = effects.disturbance if effects is not None and effects.disturbance is not None else None
        self.max_nfev = int(max_nfev)
        self.evaluations = 0
        self._tau = np.zeros(self.ne)
        self._x = np.zeros(self.nq + self.ne)
        self._work = np.zeros(self.ne * (self.ne + 2) + 4)
        self._W = np.zeros(3)
        self._names = lambda i: state_name(i, self.nq, self.ne)

    def reset(self, q0: np.ndarray, eta0: np.ndarray) -> None:
        """Put the plant at (q0, eta0) (standing on the ground, for an engine); evaluations from 0."""
        self._x = np.concatenate([q0, eta0]).astype(float)

    def reading(self) -> np.ndarray:
        """What the sensors read now, [q, eta] (the controller's measurement before noise)."""
        return self._x

    def state(self) -> np.ndarray:
        """The plant's state now, [q, eta] (what the result records)."""
        return self._x

    def hold(self, tau: np.ndarray) -> None:
        """Hold the actuator torques tau (n_eta,) until the next call."""
        self._tau = np.array(tau, dtype=float)

    def record(self, k: int) -> None:
        """Record what the plant keeps beyond its state for output sample k (nothing here)."""
        pass

    def _f(self, t: float, x: np.ndarray) -> np.ndarray:
        if self.evaluations >= self.max_nfev:
            raise PlantStop(t, f"{self.max_nfev:,} right-hand-side evaluations (max_nfev) reached")
        self.evaluations += 1
        if not check_state(float(t), x, self.bound, self._W):
            raise Diverged(float(self._W[0]), f"{self._names(int(self._W[1]))} = {self._W[2]:.6g}")
        m = self.model
        nq, ne = self.nq, self.ne
        q, eta = x[:nq], x[nq:]
        mbar, cbar, gbar = m.reduced_dynamics(q, eta, self.p)
        applied = self._tau if self.dist is None else self._tau + self.dist(t)
        out = np.empty(nq + ne)
        code = ode_rhs(m.constraint_basis(q), np.ascontiguousarray(eta), mbar,
                       np.ascontiguousarray(cbar @ eta + gbar, dtype=float),
                       np.ascontiguousarray(m.reduced_input_map(q) @ applied, dtype=float), np.zeros(0), out,
                       self._work)
        if code != 0:
            raise PlantStop(t, "singular matrix in the plant (numpy.linalg.LinAlgError: Singular matrix)")
        return out

    def advance(self, t0: float, t1: float) -> None:
        """Advance from t0 to t1 s with the held torques; raises Diverged or PlantStop."""
        n = max(1, int(math.ceil((t1 - t0) / self.step * (1 - 1e-9))))
        h = (t1 - t0) / n
        x, t = self._x, t0
        for _ in range(n):
            k1 = self._f(t, x)
            k2 = self._f(t + h / 2, x + h / 2 * k1)
            k3 = self._f(t + h / 2, x + h / 2 * k2)
            k4 = self._f(t + h, x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            t += h
        if not check_state(float(t1), x, self.bound, self._W):
            raise Diverged(float(t1), f"{self._names(int(self._W[1]))} = {self._W[2]:.6g}")
        self._x = x


class PythonSampler:
    """The Python controller object as a sampler: ``controller(t, q, eta, z, reference(t))``
    on the (noisy) measurement, its reduced input turned into held actuator torques by
    :func:`mobman.sim.effects.actuator_command` at the measured state.

    Parameters
    ----------
    model : Model
        The robot's model (geometry: H^T B at the measured state).
    controller : Controller
    reference : Reference
    effects : Effects or None
        Its noise and saturation apply here.
    """

    def __init__(self, model: Any, controller: Any, reference: Any, effects: Any) -> None:
        from mobman.sim.effects import actuator_command

        self.model, self.controller, self.reference, self.effects = model, controller, reference, effects
        self._command = actuator_command
        self.nq, self.ne = model.nq, model.n_eta
        ne = self.ne
        self._sat = (np.full(ne, np.inf) if effects is None or effects.saturation is None
                     else np.asarray(effects.saturation, dtype=float))
        self._work = np.zeros(ne * ne + ne)
        self.nzeta = -1

    def __call__(self, t: float, xm: np.ndarray, u: np.ndarray) -> None:
        from mobman.numerics import status as st

        nq, ne = self.nq, self.ne
        q, eta, z = xm[:nq], xm[nq:nq + ne], xm[nq + ne:]
        if self.effects is not None:
            q, eta = self.effects.measure(t, q, eta)
        out = self.controller(t, q, eta, z, self.reference(t))
        tau = np.zeros(ne)
        code = self._command(np.ascontiguousarray(self.model.reduced_input_map(q), dtype=float),
                             np.ascontiguousarray(out.tau_bar, dtype=float), self._sat, tau, self._work)
        if code != st.OK:
            raise st.error_of(code)
        nz = z.size
        u[:ne] = tau
        u[ne:ne + nz] = out.z_dot
        u[ne + nz:2 * ne + nz] = out.eta_c
        u[2 * ne + nz:3 * ne + nz] = out.eta_c_dot
        k = u.size - (3 * ne + nz)
        if k:
            u[3 * ne + nz:3 * ne + nz + k // 2] = out.zeta
            u[3 * ne + nz + k // 2:] = out.zeta_d
