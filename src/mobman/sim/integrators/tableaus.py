"""The coefficients of the adaptive integrators, as data.

Each method is its tableau plus what differs (scipy's ``_ivp/rk.py``: ``RungeKutta`` with
``A``, ``B``, ``C``, ``E`` and ``P`` as class data). The step-size control, the error norm,
the grid sampling from the dense output, the restarts and the budget are written once, in
:mod:`mobman.sim.integrators.core`.

- RK45: the Dormand-Prince 5(4) pair (J. R. Dormand, P. J. Prince, "A family of embedded
  Runge-Kutta formulae", J. Comput. Appl. Math. 6, 1980) with Shampine's free 4th-order
  interpolant (L. F. Shampine, "Some practical Runge-Kutta formulas", Math. Comp. 46, 1986),
  written as scipy's RK45 uses them (``E = b_hat - b`` with the FSAL stage appended, ``P``
  the interpolant's coefficients by power of the step fraction), so that the kernel steps as
  scipy does; tests/test_fast.py checks them bit for bit against scipy's.
- ROS34PW2 (Rang and Angermann, BIT 45, 2005): a Rosenbrock-W method of order 3 with an
  embedded method of order 2, 4 stages, L-stable, stiffly accurate (:func:`ros34pw2`), in
  the transformed form the kernel uses; its dense output is the cubic Hermite interpolant of
  (y, f) at both ends of a step (no coefficients).

:data:`ERROR_EXPONENT` is ``1 / (order of the error estimate + 1)``: the exponent of the
step-size factor ``0.9 err^-e`` and of scipy's initial-step formula.
"""

from __future__ import annotations

import numpy as np

__all__ = ["RK_C", "RK_A", "RK_B", "RK_E", "RK_P", "ros34pw2", "RW_A", "RW_C", "RW_M", "RW_E", "RW_AI", "RW_GI",
           "RW_G", "ERROR_EXPONENT"]

#: The exponent of the step-size factor, by method (1 / (error estimator order + 1)).
ERROR_EXPONENT = {"RK45": 1 / 5, "ROS34PW2": 1 / 3}

RK_C = np.array([0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1], dtype=np.float64)
RK_A = np.array([
    [0, 0, 0, 0, 0],
    [1 / 5, 0, 0, 0, 0],
    [3 / 40, 9 / 40, 0, 0, 0],
    [44 / 45, -56 / 15, 32 / 9, 0, 0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656]], dtype=np.float64)
RK_B = np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84], dtype=np.float64)
RK_E = np.array([-71 / 57600, 0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40], dtype=np.float64)
RK_P = np.array([
    [1, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
    [0, 0, 0, 0],
    [0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
    [0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
    [0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
    [0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
    [0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423]], dtype=np.float64)


def ros34pw2() -> dict[str, np.ndarray]:
    """ROS34PW2's coefficients, as published and in the transformed form the kernel uses.

    Published form (Rang and Angermann 2005, Table 4.3), stage i:
    ``(I - h g J) k_i = h f(t + alpha_i h, y + sum_j alpha_ij k_j) + h J sum_j gamma_ij k_j
    + h^2 gamma_i f_t``, ``y1 = y + sum_i b_i k_i``; with ``u = Gamma k`` (Gamma = gamma_ij,
    diagonal g) it reads ``(I / (h g) - J) u_i = f(t + alpha_i h, y + sum_j a_ij u_j)
    + sum_j c_ij u_j / h + h gamma_i f_t`` with ``a = alpha Gamma^-1``, ``c = diag(1/g) -
    Gamma^-1``, ``y1 = y + sum_i m_i u_i``, ``m = b Gamma^-1``.

    Returns
    -------
    dict
        ``alpha``, ``Gamma`` (4, 4), ``b``, ``bhat`` (4,) (published); ``a``, ``c`` (4, 4),
        ``m``, ``e`` (= m - mhat), ``alpha_i``, ``gamma_i`` (4,) and ``g`` (transformed).
    """
    g = 0.43586652150845900
    alpha = np.array([[0.0, 0.0, 0.0, 0.0],
                      [0.87173304301691801, 0.0, 0.0, 0.0],
                      [0.84457060015369423, -0.11299064236484185, 0.0, 0.0],
                      [0.0, 0.0, 1.0, 0.0]])
    gam = np.array([[g, 0.0, 0.0, 0.0],
                    [-0.87173304301691801, g, 0.0, 0.0],
                    [-0.90338057013044082, 0.054180672388095326, g, 0.0],
                    [0.24212380706095346, -1.2232505839045147, 0.54526025533510214, g]])
    b = np.array([0.24212380706095346, -1.2232505839045147, 1.54526025533510214, g])
    bhat = np.array([0.37810903145819369, -0.096042292212423178, 0.5, 0.21793326075422950])
    gi = np.linalg.inv(gam)
    m = b @ gi
    mhat = bhat @ gi
    return {"alpha": alpha, "Gamma": gam, "b": b, "bhat": bhat, "a": alpha @ gi, "c": np.diag(1.0 / np.diag(gam)) - gi,
            "m": m, "e": m - mhat, "alpha_i": alpha.sum(axis=1), "gamma_i": gam.sum(axis=1), "g": np.array([g])}


_T = ros34pw2()
RW_A = np.ascontiguousarray(_T["a"])
RW_C = np.ascontiguousarray(_T["c"])
RW_M = np.ascontiguousarray(_T["m"])
RW_E = np.ascontiguousarray(_T["e"])
RW_AI = np.ascontiguousarray(_T["alpha_i"])
RW_GI = np.ascontiguousarray(_T["gamma_i"])
RW_G = float(_T["g"][0])
