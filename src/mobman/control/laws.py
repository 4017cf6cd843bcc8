"""The adaptive and known-parameter torque laws as compiled kernels, called from both paths
(the Python controllers of :mod:`mobman.control.adaptive` and the generated loops of
:mod:`mobman.fast.glue`).

- :func:`adaptive_torque`, :func:`adaptation_rate`: Eq. 3.34 and its gradient update, with the
  robust options (sigma, e-modification, dead zone, projection);
- :func:`normalised_share`: the normalised update (bounded rate of the estimates);
- :func:`saturation_share`: anti-windup at known actuator limits;
- :func:`command_limit`: the controller's own limit on the actuator torques it commands;
- :func:`composite_rate`: composite (tracking + prediction error) adaptation;
- :func:`known_torque`: Eq. 3.31;
- :func:`configuration_gain`: the velocity gain K1(q) = w Mbar(q) and its inverse.
"""

from __future__ import annotations

import math

import numpy as np

from mobman.numerics.jit import jit
from mobman.numerics.linalg import ldl_factor, ldl_solve, matrix_view, solve, spd_solve
from mobman.numerics.status import SINGULAR

__all__ = ["adaptive_torque", "adaptation_rate", "command_limit", "composite_rate", "composite_sizes",
           "configuration_gain", "known_torque", "normalised_share", "saturation_share"]


@jit(inline="always")
def adaptive_torque(Y: np.ndarray, p_hat: np.ndarray, K1: np.ndarray, e: np.ndarray, tau_bar: np.ndarray) -> None:
    """tau_bar = Y p_hat - K1 e (Eq. 3.34), e = eta - eta_c.

    Parameters
    ----------
    Y : (n_eta, n_p) ndarray
        The regressor at (q, eta, eta_c, eta_c_dot).
    p_hat : (n_p,) ndarray
    K1 : (n_eta, n_eta) ndarray
    e : (n_eta,) ndarray
    tau_bar : (n_eta,) ndarray
        Output.
    """
    ne, n_p = Y.shape
    for i in range(ne):
        acc = 0.0
        for j in range(n_p):
            acc += Y[i, j] * p_hat[j]
        for j in range(ne):
            acc -= K1[i, j] * e[j]
        tau_bar[i] = acc


@jit
def adaptation_rate(Y: np.ndarray, e: np.ndarray, p_hat: np.ndarray, Gamma_inv: np.ndarray, diagonal: bool,
                    dead_zone: float, sigma: float, e_modification: bool, p_hat0: np.ndarray, bounded: bool,
                    lo: np.ndarray, hi: np.ndarray, update: np.ndarray, p_hat_dot: np.ndarray) -> None:
    """p_hat_dot = Gamma^-1 u, u = -Y^T e with the robust options.

    Dead zone: u is scaled by min(1, max(0, |e| / dz - 1)) (no adaptation while |e| <= dz, a
    ramp over [dz, 2 dz]); sigma-modification: u -= sigma (p_hat - p_hat0), scaled by |e|
    with the e-modification; projection: an entry at a bound of the box [lo, hi] does not
    move outward (Gamma diagonal).

    Parameters
    ----------
    Y : (n_eta, n_p) ndarray
    e : (n_eta,) ndarray
    p_hat, p_hat0 : (n_p,) ndarray
    Gamma_inv : (n_p, n_p) ndarray
    diagonal : bool
        Gamma_inv is diagonal: its product with the update is taken entry by entry (n_p
        operations instead of n_p^2; TIAGo's minimal set has 50 parameters).
    dead_zone, sigma : float
        0: off.
    e_modification, bounded : bool
    lo, hi : (n_p,) ndarray
        The box (read only when ``bounded``).
    update : (n_p,) ndarray
        Scratch space.
    p_hat_dot : (n_p,) ndarray
        Output.
    """
    ne, n_p = Y.shape
    for j in range(n_p):
        acc = 0.0
        for i in range(ne):
            acc += Y[i, j] * e[i]
        update[j] = -acc
    norm = 0.0
    if dead_zone > 0.0 or (sigma > 0.0 and e_modification):
        for i in range(ne):
            norm += e[i] * e[i]
        norm = math.sqrt(norm)
    if dead_zone > 0.0:
        f = min(1.0, max(0.0, norm / dead_zone - 1.0))
        for j in range(n_p):
            update[j] *= f
    if sigma > 0.0:
        for j in range(n_p):
            leak = sigma * (p_hat[j] - p_hat0[j])
            update[j] -= leak * norm if e_modification else leak
    if diagonal:
        for j in range(n_p):
            p_hat_dot[j] = Gamma_inv[j, j] * update[j]
    else:
        for j in range(n_p):
            acc = 0.0
            for k in range(n_p):
                acc += Gamma_inv[j, k] * update[k]
            p_hat_dot[j] = acc
    if bounded:
        for j in range(n_p):
            if (p_hat[j] >= hi[j] and p_hat_dot[j] > 0.0) or (p_hat[j] <= lo[j] and p_hat_dot[j] < 0.0):
                p_hat_dot[j] = 0.0


@jit
def normalised_share(Y: np.ndarray, Gamma_inv: np.ndarray, diagonal: bool, K1_inv: np.ndarray, horizon: float,
                     work: np.ndarray) -> float:
    """The share s = 1 / (1 + horizon rho) of the update that keeps the adaptation slower than
    1 / horizon (normalised adaptation, for a sampled or non-stiff loop).

    With eta_e ~ K1^-1 Y p_tilde (the velocity loop settled), the parameter error moves as
    p_tilde_dot = -Gamma^-1 Y^T K1^-1 Y p_tilde: its fastest local rate is the largest
    eigenvalue of K1^-1 Y Gamma^-1 Y^T, at most rho = trace(K1^-1 Y Gamma^-1 Y^T). Scaling
    p_hat_dot by s bounds that rate by 1 / horizon wherever the state excites the estimates
    more than Gamma was designed for, and leaves the law as it is (s -> 1) where it does not.
    Sampled every T, the update p_hat += T p_hat_dot then moves no direction by more than
    T / horizon of its error per sample (docs/theory.md, "Sampled-data design").

    Parameters
    ----------
    Y : (n_eta, n_p) ndarray
    Gamma_inv : (n_p, n_p) ndarray
    diagonal : bool
        Gamma_inv is diagonal.
    K1_inv : (n_eta, n_eta) ndarray
        The inverse of the velocity gain, symmetric positive definite.
    horizon : float
        s; 0 turns the normalisation off (s = 1).
    work : (>= n_p,) ndarray
        Scratch space.

    Returns
    -------
    float
        s in (0, 1].
    """
    if horizon <= 0.0:
        return 1.0
    ne, n_p = Y.shape
    w = work[0:n_p]
    rho = 0.0
    for a in range(ne):
        if diagonal:
            for k in range(n_p):
                w[k] = Y[a, k] * Gamma_inv[k, k]
        else:
            for k in range(n_p):
                acc = 0.0
                for j in range(n_p):
                    acc += Y[a, j] * Gamma_inv[j, k]
                w[k] = acc
        for b in range(ne):
            acc = 0.0
            for k in range(n_p):
                acc += w[k] * Y[b, k]
            rho += K1_inv[b, a] * acc
    return 1.0 / (1.0 + horizon * max(rho, 0.0))


@jit
def saturation_share(HB: np.ndarray, tau_bar: np.ndarray, tau_max: np.ndarray, band: float,
                     work: np.ndarray) -> float:
    """The share f in [0, 1] of the update that the actuator limits leave (anti-windup).

    With tau = solve(H^T B, tau_bar) the commanded actuator torques and
    rho = max_i |tau_i| / tau_max_i, f = smoothstep((1 - rho) / band): 1 while every torque is
    below (1 - band) of its limit, 0 at the limit, C1 in between. Scaling p_hat_dot by f keeps
    Eq. 3.34 (and its V3_dot = -eta_e^T K1 eta_e) wherever the actuators do what the law asks,
    and keeps the estimates from integrating the error that saturation causes.

    Parameters
    ----------
    HB : (n, n) ndarray
        H^T B of the controller's model.
    tau_bar : (n,) ndarray
        The law's reduced input.
    tau_max : (n,) ndarray
        Actuator limits, positive (inf: none).
    band : float
        Width of the transition, a share of the limit in (0, 1].
    work : (>= n * n + 2 n,) ndarray
        Scratch space.

    Returns
    -------
    float
        f; 1 where H^T B is singular (the actuators report that themselves).
    """
    n = tau_bar.shape[0]
    tau = work[0:n]
    if solve(HB, tau_bar, tau, work[n:], 0.0) != 0:
        return 1.0
    rho = 0.0
    for i in range(n):
        rho = max(rho, abs(tau[i]) / tau_max[i])
    s = min(1.0, max(0.0, (1.0 - rho) / band))
    return s * s * (3.0 - 2.0 * s)


@jit
def command_limit(HB: np.ndarray, tau_bar: np.ndarray, tau_max: np.ndarray, work: np.ndarray) -> int:
    """Limit the actuator torques a reduced input commands: tau_bar <- H^T B clip(tau, -tau_max, tau_max).

    With tau = solve(H^T B, tau_bar) the actuator torques the law asks for, a torque past its
    limit is clipped and tau_bar becomes the reduced input of the clipped torques. Where every
    torque is inside its limit, tau_bar is left as it is, bit for bit. The controller's own
    limit (the improved controller's wheel traction, docs/theory.md section 14), applied before
    the actuators' saturation, which then sees torques inside it.

    Parameters
    ----------
    HB : (n, n) ndarray
        H^T B of the controller's model.
    tau_bar : (n,) ndarray
        The law's reduced input; limited in place.
    tau_max : (n,) ndarray
        The limits, positive (inf: none).
    work : (>= n * n + 2 n,) ndarray
        Scratch space.

    Returns
    -------
    int
        0, or SINGULAR where H^T B is singular (tau_bar then left to the actuators, which
        report it themselves).
    """
    n = tau_bar.shape[0]
    tau = work[0:n]
    if solve(HB, tau_bar, tau, work[n:], 0.0) != 0:
        return SINGULAR
    clipped = False
    for i in range(n):
        if abs(tau[i]) > tau_max[i]:
            tau[i] = tau_max[i] if tau[i] > 0.0 else -tau_max[i]
            clipped = True
    if clipped:
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += HB[i, j] * tau[j]
            tau_bar[i] = acc
    return 0


def composite_sizes(n_eta: int, n_p: int) -> tuple[int, int, int, int]:
    """Sizes of the composite law's state blocks: p_hat, tau_f, W_z (n_eta x n_p), Q (n_p x n_p).

    Parameters
    ----------
    n_eta, n_p : int
        Reduced velocities and estimated parameters.

    Returns
    -------
    tuple of int
        (n_p, n_eta, n_eta * n_p, n_p * n_p); z = [p_hat, tau_f, W_z, Q] flattened row-major.
    """
    return n_p, n_eta, n_eta * n_p, n_p * n_p


@jit
def composite_rate(Y: np.ndarray, e: np.ndarray, tau_bar: np.ndarray, Ym: np.ndarray, Yr: np.ndarray,
                   z: np.ndarray, lam: float, kappa: float, work: np.ndarray, z_dot: np.ndarray) -> int:
    """Composite adaptation (Slotine-Li) in the momentum form, with the least-squares gain.

    With the momentum form of the reduced dynamics, tau_bar = d/dt (Y_m p) + Y_r p
    (:meth:`mobman.model.Model.momentum_regressor`), the first-order filter
    f = lam / (s + lam) gives, with no acceleration, the filtered regressor and torque

        W = lam Y_m + W_z,   W_z_dot = lam (Y_r - lam Y_m - W_z),   tau_f_dot = lam (tau_bar - tau_f),

    so that W p = tau_f (exactly from rest, W_z(0) = 0, tau_f(0) = 0; else up to
    lam Mbar(q0) eta0 exp(-lam t)). The update uses the tracking error e = eta - eta_c and
    the prediction error eps = W p_hat - tau_f:

        p_hat_dot = -Q^-1 (Y^T e + kappa W^T eps),   Q_dot = kappa W^T W,   Q(0) = Gamma.

    V = 1/2 e^T Mbar e + 1/2 e_p^T Q e_p (e_p = p_hat - p) then has
    V_dot = -e^T K1 e - kappa/2 |W e_p|^2 <= 0 (d/dt Q = kappa W^T W), and the estimates
    converge to the truth when W is persistently exciting (Q grows in every direction).

    Parameters
    ----------
    Y : (n_eta, n_p) ndarray
        The regressor at (q, eta, eta_c, eta_c_dot) (the tracking term).
    e : (n_eta,) ndarray
        eta - eta_c.
    tau_bar : (n_eta,) ndarray
        The law's reduced torque (what the plant is asked for).
    Ym, Yr : (n_eta, n_p) ndarray
        The momentum-form regressors at the measured (q, eta).
    z : ndarray
        The law's state [p_hat, tau_f, W_z, Q] (:func:`composite_sizes`).
    lam, kappa : float
        Filter bandwidth (1/s) and the weight of the prediction error.
    work : (>= n_eta * n_p + n_eta + 3 n_p + n_p * n_p,) ndarray
        Scratch space.
    z_dot : ndarray
        Output, the derivative of z.

    Returns
    -------
    int
        0, or :data:`mobman.numerics.status.SINGULAR` if Q is singular (numerically).
    """
    ne, n_p = Y.shape
    o_tf, o_wz = n_p, n_p + ne
    o_q = o_wz + ne * n_p
    p_hat = z[0:n_p]
    tau_f = z[o_tf:o_wz]
    Wz = matrix_view(z[o_wz:], ne, n_p)
    Q = matrix_view(z[o_q:], n_p, n_p)
    W = matrix_view(work, ne, n_p)
    eps = work[ne * n_p:ne * n_p + ne]
    u = work[ne * n_p + ne:ne * n_p + ne + n_p]
    sol = work[ne * n_p + ne + n_p:ne * n_p + ne + 2 * n_p]
    scratch = work[ne * n_p + ne + 2 * n_p:]
    for i in range(ne):
        acc = 0.0
        for j in range(n_p):
            w = lam * Ym[i, j] + Wz[i, j]
            W[i, j] = w
            acc += w * p_hat[j]
        eps[i] = acc - tau_f[i]
        z_dot[o_tf + i] = lam * (tau_bar[i] - tau_f[i])
        for j in range(n_p):
            z_dot[o_wz + i * n_p + j] = lam * (Yr[i, j] - lam * Ym[i, j] - Wz[i, j])
    for j in range(n_p):
        acc = 0.0
        for i in range(ne):
            acc += Y[i, j] * e[i] + kappa * W[i, j] * eps[i]
        u[j] = -acc
    for j in range(n_p):
        for k in range(n_p):
            acc = 0.0
            for i in range(ne):
                acc += W[i, j] * W[i, k]
            z_dot[o_q + j * n_p + k] = kappa * acc
    if spd_solve(Q, u, sol, scratch) != 0:
        return SINGULAR
    for j in range(n_p):
        z_dot[j] = sol[j]
    return 0


@jit(inline="always")
def known_torque(tau_model: np.ndarray, K1: np.ndarray, e: np.ndarray, tau_bar: np.ndarray) -> None:
    """tau_bar = (Mbar eta_c_dot + Cbar eta_c + Gbar) - K1 e (Eq. 3.31), the first term given.

    Parameters
    ----------
    tau_model : (n_eta,) ndarray
        The controller model's inverse dynamics at (eta_c, eta_c_dot).
    K1 : (n_eta, n_eta) ndarray
    e : (n_eta,) ndarray
        eta - eta_c.
    tau_bar : (n_eta,) ndarray
        Output.
    """
    ne = e.shape[0]
    for i in range(ne):
        acc = tau_model[i]
        for j in range(ne):
            acc -= K1[i, j] * e[j]
        tau_bar[i] = acc


@jit
def configuration_gain(Mb: np.ndarray, w: float, K1: np.ndarray, K1_inv: np.ndarray, work: np.ndarray) -> int:
    """K1(q) = w sym(Mbar(q)) and its inverse: the velocity loop's gain scheduled on the inertia.

    Every mode of the velocity loop then gets the bandwidth w wherever the robot is (a
    constant K1 = w Mbar(q0) gives a mode whose inertia drops k-fold the bandwidth k w, and a
    sampled loop goes unstable where k w T > 2). It keeps V3_dot = -eta_e^T K1(q) eta_e <= 0:
    the proof needs K1 positive definite, not constant.

    Parameters
    ----------
    Mb : (n, n) ndarray
        Mbar(q) of the controller's model at its nominal parameters.
    w : float
        The bandwidth, 1/s (positive).
    K1, K1_inv : (n, n) ndarray
        Outputs.
    work : (>= n * n + 2 n,) ndarray
        Scratch space.

    Returns
    -------
    int
        0, or 1 if Mbar(q) is not positive definite (K1, K1_inv are then partial).
    """
    n = Mb.shape[0]
    for i in range(n):
        for j in range(n):
            K1[i, j] = 0.5 * w * (Mb[i, j] + Mb[j, i])
    L = matrix_view(work, n, n)
    d = work[n * n:n * n + n]
    col = work[n * n + n:n * n + 2 * n]
    if not ldl_factor(K1, L, d):
        return 1
    for j in range(n):
        for i in range(n):
            col[i] = 0.0
        col[j] = 1.0
        ldl_solve(L, d, col, K1_inv[:, j])
    return 0
