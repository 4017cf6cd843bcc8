"""The kinematic plant: the velocity command carried out exactly, the base rolling, no dynamics.

``[plant] engine = "kinematic"`` (``--plant kinematic``). The state is [q, eta]; eta is the
command itself. Between two commands the setpoint is eta_c + (t - t_k) eta_c_dot (held when
eta_c_dot = 0), and q follows q_dot = H(q) eta exactly:

- the arm joints: q_i(t) = q_i + c_i tau + c_dot_i tau^2 / 2 (exact);
- the base, rolling without slip at (v, omega) = S eta: theta(tau) = theta + omega tau + alpha
  tau^2 / 2 and (x, y) the integral of v (cos theta, sin theta): in closed form (an arc) for a
  held command; with a ramp, by 8-point Gauss-Legendre quadrature on pieces of at most
  :data:`PIECE` s (its error is below round-off there: the integrand is entire and each piece
  turns the base by at most a few milliradians).

It is the plant of a kinematic-level controller's own analysis (RTB's holistic controller
integrates q += q_dot dt), so a comparison there is like for like; the dynamic plants (``ode``,
``mujoco``) carry out the same commands through the velocity interface's servo
(:mod:`mobman.sim.interface`). It takes no torques: its controller sends velocities
(``[interface] command = "velocity"``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mobman.numerics.status import Diverged

__all__ = ["KinematicPlant", "GRID", "PIECE", "grid_for"]

GRID = 1e-4
"""The plant's default time grid, s: control periods and output steps are whole multiples of it."""
PIECE = 1e-3
"""The longest quadrature piece of a ramped base command, s."""
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)


def grid_for(control_rate: float | None, dt: float | None) -> float:
    """The coarsest grid that holds both the control period and the output step: the larger of the
    two when it is a whole multiple of the smaller, else :data:`GRID`.

    Parameters
    ----------
    control_rate : float or None
        Hz.
    dt : float or None
        The output step, s.

    Returns
    -------
    float
    """
    if control_rate is None or dt is None:
        return GRID
    a, b = sorted((1.0 / float(control_rate), float(dt)))
    n = b / a
    return a if abs(n - round(n)) <= 1e-9 * n else GRID


class KinematicPlant:
    """The kinematic plant (module docstring); :class:`~mobman.sim.sampled.SampledPlant`'s protocol
    with ``command`` in place of ``hold``.

    Parameters
    ----------
    model : Model
        The robot's model (H(q) and the base map).
    bound : float
        Largest magnitude of a state entry before the run counts as diverged.
    timestep : float
        The grid the run's control periods and output steps are whole multiples of, s (it
        integrates exactly whatever the step: :func:`grid_for` gives the coarsest for a run).
    """

    engine = "kinematic"
    integrator = "exact"

    def __init__(self, model: Any, *, bound: float = 1e6, timestep: float = GRID) -> None:
        if not (isinstance(timestep, (int, float)) and math.isfinite(timestep) and timestep > 0):
            raise ValueError(f"plant.timestep: expected a positive number (s), got {timestep!r}")
        self.timestep = float(timestep)
        self.model, self.robot = model, model.robot
        self.nq, self.ne = model.nq, model.n_eta
        self.bound = float(bound)
        self.S = np.asarray(model.to_vw, dtype=float)          # (v, omega) = S eta[:2]
        self.evaluations = 0
        self._x = np.zeros(self.nq + self.ne)
        self._c = np.zeros(self.ne)
        self._cd = np.zeros(self.ne)
        self._tc = 0.0

    @property
    def velocities(self) -> str:
        """The model's form of the base velocities."""
        return self.model.velocities

    def describe(self) -> dict:
        """JSON-ready description."""
        return {"engine": "kinematic", "integrator": "exact (arcs; Gauss-Legendre 8 on ramps)", "grid": GRID}

    def set_disturbance(self, disturbance: Any) -> None:
        """Refuse torque disturbances (the kinematic plant has no dynamics)."""
        if disturbance is not None:
            raise ValueError("disturbance: the kinematic plant takes no torques; expected none")

    def reset(self, q0: np.ndarray, eta0: np.ndarray) -> None:
        """Put the robot at q0 moving with eta0 (the standing command)."""
        self._x[:self.nq] = np.asarray(q0, dtype=float)
        self._x[self.nq:] = np.asarray(eta0, dtype=float)
        self._c = self._x[self.nq:].copy()
        self._cd = np.zeros(self.ne)
        self._tc = 0.0
        self.evaluations = 0

    def reading(self) -> np.ndarray:
        """[q, eta] now (exact: no sensor model of its own)."""
        return self._x

    state = reading

    def hold(self, tau: np.ndarray) -> None:
        """Not used: the kinematic plant takes velocity commands."""
        raise ValueError("plant.engine: 'kinematic' carries out velocity commands; expected "
                         "[interface] command = 'velocity'")

    def command(self, t: float, eta_c: np.ndarray, eta_c_dot: np.ndarray) -> None:
        """The controller's command at t: the setpoint eta_c and its rate eta_c_dot."""
        self._c = np.array(eta_c, dtype=float)
        self._cd = np.array(eta_c_dot, dtype=float)
        self._tc = float(t)

    def record(self, k: int) -> None:
        """Nothing beyond the state to record."""

    def recorded(self, n: int) -> dict[str, np.ndarray]:
        """No extra arrays."""
        return {}

    def advance(self, t0: float, t1: float) -> None:
        """Advance from t0 to t1 s exactly (module docstring); raises Diverged past the bound."""
        nq = self.nq
        x = self._x
        a, b = t0 - self._tc, t1 - self._tc                    # times since the command
        h = t1 - t0
        c, cd = self._c, self._cd
        e0 = c + a * cd
        # arm: exact quadratic
        x[3:nq] += h * e0[2:] + 0.5 * (b * b - a * a) * cd[2:]
        # base
        v0, w0 = self.S @ e0[:2]
        av, aw = self.S @ cd[:2]
        th = x[2]
        if av == 0.0 and aw == 0.0:
            dth = w0 * h
            if abs(dth) < 1e-6:                                # the series of the arc's chord
                f = h * (1.0 - dth * dth / 6.0)
                g = h * (dth / 2.0 - dth ** 3 / 24.0)
            else:
                f = math.sin(dth) / w0
                g = (1.0 - math.cos(dth)) / w0
            ct, st = math.cos(th), math.sin(th)
            x[0] += v0 * (ct * f - st * g)
            x[1] += v0 * (st * f + ct * g)
            x[2] = th + dth
        else:
            n = max(1, int(math.ceil(h / PIECE)))
            dx = dy = 0.0
            for i in range(n):
                s0, s1 = h * i / n, h * (i + 1) / n
                s = 0.5 * (s1 - s0) * _GL_X + 0.5 * (s0 + s1)
                v = v0 + av * s
                ang = th + w0 * s + 0.5 * aw * s * s
                wgt = 0.5 * (s1 - s0) * _GL_W
                dx += float(np.sum(wgt * v * np.cos(ang)))
                dy += float(np.sum(wgt * v * np.sin(ang)))
            x[0] += dx
            x[1] += dy
            x[2] = th + w0 * h + 0.5 * aw * h * h
        x[nq:] = c + b * cd
        self.evaluations += 1
        big = np.max(np.abs(x))
        if not big <= self.bound:
            i = int(np.argmax(~np.isfinite(x) | (np.abs(x) > self.bound)))
            raise Diverged(t1, f"{'q' if i < nq else 'eta'}[{i if i < nq else i - nq}] = {x[i]:.6g}")
