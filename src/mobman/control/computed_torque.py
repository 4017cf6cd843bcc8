"""Model-based control of the thesis's chapter 4 (after Li, Ge and Ming 2007).

The tracking coordinates are zeta = [y, theta_b, theta_1, ..., theta_n]: the base's
lateral position and heading and the arm joints, as in the chapter-4 model where
zeta_1 = y with the base velocity v = y_dot / sin(theta_b) (our heading convention,
theta_b = 0 along x; the paper's heading is ours minus pi/2). eta = L(q) zeta_dot and the
dynamics in zeta are M_L = L^T Mbar L, C_L = L^T (Mbar L_dot + Cbar L), G_L = L^T Gbar.

With e = zeta - zeta_d, zeta_r_dot = zeta_d_dot - K_zeta e and r = e_dot + K_zeta e
(Eq. 4.3), the law is L^T tau_bar = Phi_m - Kp r - Ki int r with
Phi_m = M_L zeta_r_ddot + C_L zeta_r_dot + G_L: model compensation enters with a plus
sign (ERRATA M2; Eq. 4.5 prints -Phi_m). The controller's model carries its own
parameters, exact or mismatched. The map L is singular where sin(theta_b) = 0.
"""

from __future__ import annotations

import numpy as np

from mobman.control import defaults
from mobman.control.base import ControlOutput, as_gain_matrix
from mobman.model import Model
from mobman.reference import RefSample

__all__ = ["ComputedTorqueController"]

_EMPTY = np.zeros(0)


class ComputedTorqueController:
    """Computed-torque (model-based) tracking of zeta = [y, theta_b, theta_1..theta_n].

    Parameters
    ----------
    model : Model
        The controller's model with its own (possibly mismatched) parameters.
    Kp, Kzeta, Ki : float or array
        Gains of Eq. 4.5 (Kp, Kzeta positive definite; Ki positive semi-definite).
    """

    def __init__(self, model: Model, *, Kp=defaults.KP, Kzeta=defaults.KZETA, Ki=defaults.KI) -> None:
        n = model.n_eta
        self.model = model
        self.Kp = as_gain_matrix(Kp, n, "controller.Kp")
        self.Kzeta = as_gain_matrix(Kzeta, n, "controller.Kzeta")
        self.Ki = as_gain_matrix(Ki, n, "controller.Ki", positive_definite=False)
        self.n_state = n if np.any(self.Ki) else 0
        R, D = model.robot.base.wheel_radius, model.robot.base.half_track
        self._W = np.eye(n)
        if model.velocities == "wheels":
            self._W[:2, :2] = [[1 / R, D / R], [1 / R, -D / R]]

    def initial_state(self) -> np.ndarray:
        """Integral of r, zero."""
        return np.zeros(self.n_state)

    def describe(self) -> dict:
        """Gains and options, JSON-ready."""
        return {"kind": "computed_torque", "Kp": self.Kp.tolist(), "Kzeta": self.Kzeta.tolist(),
                "Ki": self.Ki.tolist(), "zeta": "[y, theta_b, theta_1..theta_n]"}

    def _L(self, q: np.ndarray, zeta_dot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s, c = np.sin(q[2]), np.cos(q[2])
        if abs(s) < 1e-6:
            raise ValueError(f"computed torque: zeta map singular at theta_b = {q[2]:.6g} (sin theta_b = 0)")
        n = self.model.n_eta
        P = np.eye(n)
        P[0, 0] = 1.0 / s
        Pd = np.zeros((n, n))
        Pd[0, 0] = -c / s ** 2 * zeta_dot[1]
        return self._W @ P, self._W @ Pd

    @staticmethod
    def zeta_of(q: np.ndarray) -> np.ndarray:
        """zeta = [y, theta_b, theta_1..theta_n] of a configuration."""
        return np.concatenate([[q[1]], q[2:]])

    def __call__(self, t: float, q: np.ndarray, eta: np.ndarray, z: np.ndarray, ref: RefSample) -> ControlOutput:
        n = self.model.n_eta
        if ref.zeta.shape != (n,):
            raise ValueError(f"reference.zeta: expected {n} expressions, got {ref.zeta.shape[0]}")
        zeta = self.zeta_of(q)
        # zeta_dot from eta: y_dot = v sin theta_b, theta_b_dot = omega
        s = np.sin(q[2])
        vw = np.linalg.solve(self._W[:2, :2], eta[:2])
        zeta_dot = np.concatenate([[vw[0] * s, vw[1]], eta[2:]])
        L, L_dot = self._L(q, zeta_dot)
        e = zeta - ref.zeta
        e_dot = zeta_dot - ref.zeta_vel
        zr_dot = ref.zeta_vel - self.Kzeta @ e
        zr_ddot = ref.zeta_acc - self.Kzeta @ e_dot
        r = e_dot + self.Kzeta @ e
        mbar, cbar, gbar = self.model.reduced_dynamics(q, eta)
        phi = L.T @ (mbar @ (L @ zr_ddot + L_dot @ zr_dot) + cbar @ (L @ zr_dot) + gbar)
        u = phi - self.Kp @ r - (self.Ki @ z if self.n_state else 0.0)
        tau_bar = np.linalg.solve(L.T, u)
        z_dot = r if self.n_state else np.zeros(0)
        zeros = np.zeros(n)
        return ControlOutput(tau_bar, z_dot, zeros, zeros, zeta, ref.zeta)
