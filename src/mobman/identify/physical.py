"""A physically consistent estimate of the standard inertial parameters from a minimal one.

Each link's ten parameters are written through the log-Cholesky factor of its 4x4
pseudo-inertia (positive mass, positive-definite inertia about the CoM and the triangle
inequalities hold by construction), the base's five through its log-mass, CoM, log yaw
inertia and the square root of the wheel spin inertia; ``scipy.optimize.least_squares``
fits them so that their image in the minimal set matches the estimate in the metric of
the weighted regressor (docs/theory.md, section 10).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["physical_parameters"]


def _upper_chol(j: np.ndarray) -> np.ndarray:
    """Upper-triangular U with U U^T = j (j symmetric positive definite; jittered if not)."""
    p = np.eye(j.shape[0])[::-1]
    jj = p @ j @ p
    scale = max(float(np.trace(j)), 1e-9)
    for jitter in (0.0, 1e-9, 1e-6, 1e-3):
        try:
            low = np.linalg.cholesky(jj + jitter * scale * np.eye(j.shape[0]))
            return p @ low @ p
        except np.linalg.LinAlgError:
            continue
    return np.sqrt(scale) * np.eye(j.shape[0])  # pragma: no cover - only for nonsensical nominal values


_TRIU = np.triu_indices(4)


def _link_phi(pi10: np.ndarray) -> np.ndarray:
    m, h = pi10[0], pi10[1:4]
    io = np.array([[pi10[4], pi10[5], pi10[6]], [pi10[5], pi10[7], pi10[8]], [pi10[6], pi10[8], pi10[9]]])
    sigma = 0.5 * np.trace(io) * np.eye(3) - io
    jm = np.zeros((4, 4))
    jm[:3, :3], jm[:3, 3], jm[3, :3], jm[3, 3] = sigma, h, h, m
    u = _upper_chol(jm)
    d = np.diag(u).copy()
    u[np.diag_indices(4)] = np.log(np.maximum(d, 1e-12))
    return u[_TRIU]


def _link_pi(phi10: np.ndarray) -> np.ndarray:
    u = np.zeros((4, 4), dtype=phi10.dtype)
    u[_TRIU] = phi10
    u[np.diag_indices(4)] = np.exp(np.diag(u))
    jm = u @ u.T                        # pseudo-inertia, positive definite by construction
    sigma, h, m = jm[:3, :3], jm[:3, 3], jm[3, 3]
    io = np.trace(sigma) * np.eye(3) - sigma
    return np.array([m, *h, io[0, 0], io[0, 1], io[0, 2], io[1, 1], io[1, 2], io[2, 2]], dtype=phi10.dtype)


def _base_phi(pi5: np.ndarray) -> np.ndarray:
    m = max(pi5[0], 1e-12)
    cx, cy = pi5[1] / m, pi5[2] / m
    iyaw = max(pi5[3] - m * (cx * cx + cy * cy), 1e-12)
    return np.array([np.log(m), cx, cy, np.log(iyaw), np.sqrt(max(pi5[4], 0.0))])


def _base_pi(phi5: np.ndarray) -> np.ndarray:
    m, cx, cy = np.exp(phi5[0]), phi5[1], phi5[2]
    return np.array([m, m * cx, m * cy, np.exp(phi5[3]) + m * (cx * cx + cy * cy), phi5[4] ** 2],
                    dtype=phi5.dtype)


def _to_pi(phi: np.ndarray, n_links: int) -> np.ndarray:
    return np.concatenate([_base_pi(phi[:5])] + [_link_pi(phi[5 + 10 * i:15 + 10 * i]) for i in range(n_links)])


def _to_phi(pi: np.ndarray, n_links: int) -> np.ndarray:
    return np.concatenate([_base_phi(pi[:5])] + [_link_phi(pi[5 + 10 * i:15 + 10 * i]) for i in range(n_links)])


def physical_parameters(model: Any, estimate: np.ndarray, r_factor: np.ndarray, *,
                        regularization: float = 1e-5) -> tuple[np.ndarray, dict]:
    """A physically consistent standard parameter vector whose minimal image fits the data.

    Each link is parametrized by the log-Cholesky factor of its 4x4 pseudo-inertia
    J = [[Sigma, h], [h^T, m]] (Sigma the second moment about the link-frame origin),
    J = U U^T with U upper triangular and exp on its diagonal, so every value of the 10
    free numbers is a realizable rigid body: m > 0, inertia about the CoM positive definite
    and satisfying the triangle inequalities. The base has log-mass, free CoM (x, y),
    log-yaw inertia about the CoM and Iw = w^2 >= 0. ``scipy.optimize.least_squares``
    minimizes ||R (T pi(phi) - theta_hat)||^2 + (rho sigma_min(R))^2 ||phi - phi_0||^2, where R is the
    triangular factor of the weighted stacked regressor (so the first term equals the
    weighted data misfit up to a constant) and phi_0 the nominal robot's values; the small
    second term only fixes the directions the data do not determine.

    Parameters
    ----------
    model : Model
        Geometry, the minimal set T and the nominal standard parameters.
    estimate : (n_min,) ndarray
        Minimal-parameter estimate theta_hat.
    r_factor : (n_min, n_min) ndarray
        Upper-triangular factor R of the weighted stacked regressor.
    regularization : float
        rho.

    Returns
    -------
    pi : (n_p,) ndarray
        Standard parameters, ``Model.parameter_vector()`` order.
    info : dict
        Solver status, cost and the mapped-back misfit.
    """
    from scipy.optimize import least_squares

    nl = model.robot.n_links
    t_map = model.parameter_set("minimal").T
    phi0 = _to_phi(model.parameter_vector(), nl)
    rnorm = float(np.linalg.norm(r_factor, 2))
    smin = float(np.linalg.svd(r_factor, compute_uv=False).min())
    rho = float(regularization) * smin        # relative to the least-determined identified direction
    scale_r = r_factor / max(rnorm, 1e-300)   # well-scaled residuals; the optimum does not change

    def fun(phi: np.ndarray) -> np.ndarray:
        th = t_map @ _to_pi(phi, nl)
        return np.concatenate([scale_r @ (th - estimate), (rho / max(rnorm, 1e-300)) * (phi - phi0)])

    n_phi = phi0.size
    reg_j = (rho / max(rnorm, 1e-300)) * np.eye(n_phi)

    def jac(phi: np.ndarray) -> np.ndarray:  # complex-step derivative of the smooth map: exact to round-off
        step = 1e-30
        dpi = np.empty((model.n_p, n_phi))
        for j in range(n_phi):
            z = phi.astype(complex)
            z[j] += 1j * step
            dpi[:, j] = _to_pi(z, nl).imag / step
        return np.vstack([scale_r @ t_map @ dpi, reg_j])

    sol = least_squares(fun, phi0, jac=jac, method="trf", x_scale="jac", xtol=1e-15, ftol=1e-15, gtol=None,
                        max_nfev=300)
    pi = _to_pi(sol.x, nl)
    mapped = t_map @ pi
    info = {"solver": "scipy.optimize.least_squares (trf, complex-step Jacobian), log-Cholesky pseudo-inertia",
            "status": int(sol.status), "message": str(sol.message), "nfev": int(sol.nfev),
            "mapped_minimal": mapped.tolist(),
            "misfit_relative": float(np.linalg.norm(mapped - estimate) / max(np.linalg.norm(estimate), 1e-300))}
    return pi, info
