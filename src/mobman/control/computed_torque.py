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

import math

import numpy as np

from mobman.numerics import status as st
from mobman.control import defaults
from mobman.control.base import ControlOutput, as_gain_matrix
from mobman.numerics.jit import jit
from mobman.numerics.linalg import matrix_view, solve
from mobman.model import Model
from mobman.reference import RefSample

__all__ = ["ComputedTorqueController", "ZetaKinematic", "computed_torque_output", "computed_torque_reference"]

_EMPTY = np.zeros(0)


# ---------------------------------------------------------------- the law (compiled, called from both paths)
@jit
def computed_torque_reference(q: np.ndarray, eta: np.ndarray, R: np.ndarray, Wm: np.ndarray, Kz: np.ndarray,
                              zeta: np.ndarray, r: np.ndarray, v: np.ndarray, a: np.ndarray,
                              work: np.ndarray) -> int:
    """First half of Eq. 4.5: the tracking errors and where the model is evaluated.

    zeta = [y, theta_b, theta_1..], zeta_dot from eta = W L0 zeta_dot (L0 = diag(1/sin
    theta_b, 1, ..)), e = zeta - zeta_d, r = e_dot + K_zeta e,
    zeta_r_dot = zeta_d_dot - K_zeta e; the model is then evaluated at
    v = L zeta_r_dot, a = L zeta_r_ddot + L_dot zeta_r_dot with L = W L0.

    Parameters
    ----------
    q, eta : ndarray
        The (measured) state.
    R : ndarray
        The packed reference sample (zeta rows after the first 13 entries).
    Wm : (n, n) ndarray
        The map of [v, omega, joint rates] to eta (the wheel map, or the identity).
    Kz : (n, n) ndarray
    zeta, r, v, a : (n,) ndarray
        Output (zeta, r and the model's evaluation point).
    work : (>= n * n + 4 n,) ndarray

    Returns
    -------
    int
        OK, ZETA_SINGULAR (sin theta_b = 0) or SINGULAR (W singular).
    """
    n = eta.shape[0]
    s = math.sin(q[2])
    if abs(s) < 1e-6:
        return st.ZETA_SINGULAR
    c = math.cos(q[2])
    vw = work[:n]
    zd = work[n:2 * n]
    e = work[2 * n:3 * n]
    ed = work[3 * n:4 * n]
    scratch = work[4 * n:]
    if solve(Wm, eta, vw, scratch, 0.0) != 0:     # [v, omega, joint rates]
        return st.SINGULAR
    zeta[0] = q[1]
    for i in range(1, n):
        zeta[i] = q[i + 1]
    zd[0] = vw[0] * s
    for i in range(1, n):
        zd[i] = vw[i]
    for i in range(n):
        e[i] = zeta[i] - R[13 + i]
        ed[i] = zd[i] - R[13 + n + i]
    # zeta_r_dot (into zd's place after use), zeta_r_ddot and r
    for i in range(n):
        ke = 0.0
        ked = 0.0
        for j in range(n):
            ke += Kz[i, j] * e[j]
            ked += Kz[i, j] * ed[j]
        r[i] = ed[i] + ke
        vw[i] = R[13 + n + i] - ke          # zeta_r_dot
        zd[i] = R[13 + 2 * n + i] - ked     # zeta_r_ddot
    # L = W diag(1/s, 1, ..), L_dot = W diag(-c/s^2 theta_b_dot, 0, ..), theta_b_dot = zeta_dot[1]
    ld = -c / (s * s) * (ed[1] + R[13 + n + 1])
    for i in range(n):
        acc_v = Wm[i, 0] * vw[0] / s
        acc_a = Wm[i, 0] * (zd[0] / s + ld * vw[0])
        for j in range(1, n):
            acc_v += Wm[i, j] * vw[j]
            acc_a += Wm[i, j] * zd[j]
        v[i] = acc_v
        a[i] = acc_a
    return st.OK


@jit
def computed_torque_output(q: np.ndarray, Wm: np.ndarray, tau_model: np.ndarray, r: np.ndarray,
                           z: np.ndarray, Kp: np.ndarray, Ki: np.ndarray, integral: bool,
                           tau_bar: np.ndarray, work: np.ndarray) -> int:
    """Second half of Eq. 4.5: L^T tau_bar = L^T tau_model - Kp r - Ki z, solved for tau_bar.

    Model compensation enters with a plus sign (ERRATA M2).

    Parameters
    ----------
    q : ndarray
    Wm : (n, n) ndarray
    tau_model : (n,) ndarray
        The model's Mbar a + Cbar v + Gbar at the point of :func:`computed_torque_reference`.
    r, z : (n,) ndarray
        The filtered error and the integral of r (read when ``integral``).
    Kp, Ki : (n, n) ndarray
    tau_bar : (n,) ndarray
        Output.
    work : (>= n * n + 3 n,) ndarray

    Returns
    -------
    int
        OK or SINGULAR.
    """
    n = r.shape[0]
    s = math.sin(q[2])
    u = work[:n]
    Lt = matrix_view(work[n:], n, n)
    scratch = work[n + n * n:]
    for i in range(n):
        for j in range(n):
            Lt[i, j] = Wm[j, i] / s if i == 0 else Wm[j, i]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += Lt[i, j] * tau_model[j] - Kp[i, j] * r[j]
            if integral:
                acc -= Ki[i, j] * z[j]
        u[i] = acc
    if solve(Lt, u, tau_bar, scratch, 0.0) != 0:
        return st.SINGULAR
    return st.OK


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
        self._W = np.eye(n)
        self._W[:2, :2] = np.linalg.inv(model.to_vw)     # eta's base block from (v, omega)

    def initial_state(self) -> np.ndarray:
        """Integral of r, zero."""
        return np.zeros(self.n_state)

    def describe(self) -> dict:
        """Gains and options, JSON-ready."""
        return {"kind": "computed_torque", "Kp": self.Kp.tolist(), "Kzeta": self.Kzeta.tolist(),
                "Ki": self.Ki.tolist(), "zeta": "[y, theta_b, theta_1..theta_n]"}

    @property
    def base_map(self) -> np.ndarray:
        """W: eta = W [v, omega, joint rates] (the wheel map on the base block, or the identity)."""
        return self._W.copy()

    def law_inputs(self) -> dict[str, np.ndarray]:
        """The run-time inputs of the compiled law (gains, map, the model's parameters), by name."""
        return {"pc": self.model.parameter_vector(), "Kp": self.Kp, "Kz": self.Kzeta, "Ki": self.Ki, "Wc": self._W,
                "integral": np.array([float(self.n_state > 0)])}

    @staticmethod
    def zeta_of(q: np.ndarray) -> np.ndarray:
        """zeta = [y, theta_b, theta_1..theta_n] of a configuration."""
        return np.concatenate([[q[1]], q[2:]])

    def __call__(self, t: float, q: np.ndarray, eta: np.ndarray, z: np.ndarray, ref: RefSample) -> ControlOutput:
        n = self.model.n_eta
        if ref.zeta.shape != (n,):
            raise ValueError(f"reference.zeta: expected {n} expressions, got {ref.zeta.shape[0]}")
        q = np.ascontiguousarray(q, dtype=float)
        eta = np.ascontiguousarray(eta, dtype=float)
        zeta, r, v, a = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
        work = np.zeros(2 * n * n + 6 * n)
        code = computed_torque_reference(q, eta, ref.packed(), self._W, self.Kzeta, zeta, r, v, a, work)
        if code == st.OK:
            mbar, cbar, gbar = self.model.reduced_dynamics(q, eta)
            tau_model = np.ascontiguousarray(mbar @ a + cbar @ v + gbar, dtype=float)
            tau_bar = np.zeros(n)
            code = computed_torque_output(q, self._W, tau_model, r, np.ascontiguousarray(z, dtype=float), self.Kp,
                                          self.Ki, self.n_state > 0, tau_bar, work)
        if code != st.OK:
            raise st.error_of(code, theta_b=float(q[2]))
        z_dot = r if self.n_state else np.zeros(0)
        zeros = np.zeros(n)
        return ControlOutput(tau_bar, z_dot, zeros, zeros, zeta, ref.zeta)


class ZetaKinematic:
    """A kinematic level on zeta = [y, theta_b, theta_1..]: eta_c = v, eta_c_dot = a of Eq. 4.5.

    The first half of the computed-torque law (:func:`computed_torque_reference`) as a
    kinematic level for the adaptive torque level: eta_c = L zeta_r_dot is the reference
    velocity and eta_c_dot = L zeta_r_ddot + L_dot zeta_r_dot its exact time derivative, so
    that eta - eta_c = L r (r = e_dot + K_zeta e). With
    :class:`~mobman.control.AdaptiveController` this is Slotine and Li's adaptive law on a
    joint-space reference: the reference of an exciting trajectory
    (:func:`mobman.identify.excite.exciting_trajectory`), for any robot.

    Parameters
    ----------
    model : Model
        The controller's model (only its geometry: the map of (v, omega) to eta).
    Kzeta : float or array
        Gain K_zeta (n_eta, n_eta), positive definite.
    """

    def __init__(self, model: Model, *, Kzeta: float | np.ndarray = defaults.KZETA) -> None:
        n = model.n_eta
        self.model = model
        self.Kzeta = as_gain_matrix(Kzeta, n, "controller.Kzeta")
        self._W = np.eye(n)
        self._W[:2, :2] = np.linalg.inv(model.to_vw)

    def describe(self) -> dict:
        """Options, JSON-ready."""
        return {"kinematic": "zeta", "Kzeta": self.Kzeta.tolist(), "zeta": "[y, theta_b, theta_1..theta_n]"}

    def law_inputs(self) -> dict[str, np.ndarray]:
        """The run-time inputs of the law (the gain and the base map), by name."""
        return {"Kz": self.Kzeta, "Wc": self._W}

    def command(self, q: np.ndarray, eta: np.ndarray, ref: RefSample, t: float | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
        """eta_c (= v) and eta_c_dot (= a) at the measured state (``t`` unused).

        Raises
        ------
        ValueError
            If the reference has no zeta of n_eta entries, or at sin(theta_b) = 0.
        """
        n = self.model.n_eta
        if ref.zeta.shape != (n,):
            raise ValueError(f"reference.zeta: expected {n} expressions, got {ref.zeta.shape[0]}")
        zeta, r, v, a = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
        work = np.zeros(2 * n * n + 6 * n)
        code = computed_torque_reference(np.ascontiguousarray(q, dtype=float), np.ascontiguousarray(eta, dtype=float),
                                         ref.packed(), self._W, self.Kzeta, zeta, r, v, a, work)
        if code != st.OK:
            raise st.error_of(code, theta_b=float(q[2]))
        return v, a
