"""Kinematic backstepping velocity controller (thesis Eq. 3.20) with DLS inverse (Eq. 3.22).

eta_c = Delta^+(q) nu, where the task stacks any selection of rows: the base velocity
(x_dot, y_dot) = H[0:2] eta and end-effector coordinates p_EE = (x, y, z) with
Jacobian (d p_EE/dq) H. Following the consistent reading of ERRATA C3, base rows command
the desired base velocity (feedforward), end-effector rows command
p_dot_d + K (p_d - p). The exact derivative eta_c_dot = d(Delta^+)/dt nu + Delta^+ nu_dot
uses the closed-form derivative of the chosen inverse (not the square-matrix identity of
the thesis's MATLAB code, ERRATA C5).
"""

from __future__ import annotations

import numpy as np

from mobman.control import defaults
from mobman.model import Model
from mobman.reference import RefSample

__all__ = ["BacksteppingKinematic", "TASK_ROWS", "inverse_and_derivative"]

TASK_ROWS = ("x_dot", "y_dot", "x", "y", "z")
INVERSES = ("exact", "pinv", "dls")


def inverse_and_derivative(J: np.ndarray, J_dot: np.ndarray, method: str, damping: float = 0.0
                           ) -> tuple[np.ndarray, np.ndarray]:
    """A generalized inverse of J and its exact time derivative.

    Parameters
    ----------
    J, J_dot : (m, n) ndarray
        Matrix and its time derivative.
    method : {"exact", "pinv", "dls"}
        Exact inverse (square J), Moore-Penrose pseudo-inverse (derivative valid where
        the rank is locally constant), or damped least squares J^T (J J^T + k^2 I)^-1.
    damping : float
        k of the DLS inverse.

    Returns
    -------
    Jinv, Jinv_dot : (n, m) ndarray
    """
    m, n = J.shape
    if method == "exact":
        if m != n:
            raise ValueError(f"inverse: 'exact' needs a square task Jacobian, got {m}x{n}")
        try:
            inv = np.linalg.inv(J)
        except np.linalg.LinAlgError:
            raise ValueError("inverse: 'exact' inverse of a singular task Jacobian (rank "
                             f"{np.linalg.matrix_rank(J)} < {m}); use 'dls' or 'pinv'") from None
        return inv, -inv @ J_dot @ inv
    if method == "dls":
        S = J @ J.T + damping ** 2 * np.eye(m)
        Si = np.linalg.inv(S)
        A = J.T @ Si
        S_dot = J_dot @ J.T + J @ J_dot.T
        return A, J_dot.T @ Si - A @ S_dot @ Si
    if method == "pinv":
        P = np.linalg.pinv(J, rcond=1e-10)
        Pd = (-P @ J_dot @ P + P @ P.T @ J_dot.T @ (np.eye(m) - J @ P)
              + (np.eye(n) - P @ J) @ J_dot.T @ P.T @ P)
        return P, Pd
    raise ValueError(f"inverse: expected one of {', '.join(INVERSES)}, got {method!r}")


class BacksteppingKinematic:
    """Velocity-level controller eta_c = Delta^+ (xi_d + K e).

    Parameters
    ----------
    model : Model
        The controller's model (geometry only is used).
    rows : sequence of str
        Task rows, a selection of ``TASK_ROWS`` in that order.
    inverse : {"exact", "pinv", "dls"}
    damping : float
        DLS damping k (Eq. 3.22).
    gain : float or (n_ee_rows,) array
        K of the end-effector rows.
    """

    def __init__(self, model: Model, *, rows=defaults.ROWS, inverse: str = defaults.INVERSE, damping: float = defaults.DAMPING,
                 gain=defaults.K) -> None:
        rows = tuple(rows)
        bad = [r for r in rows if r not in TASK_ROWS]
        if bad or len(set(rows)) != len(rows) or not rows:
            raise ValueError(f"rows: expected distinct entries of {TASK_ROWS}, got {list(rows)}")
        if ("x_dot" in rows) != ("y_dot" in rows):
            raise ValueError("rows: x_dot and y_dot must be used together")
        if inverse not in INVERSES:
            raise ValueError(f"inverse: expected one of {', '.join(INVERSES)}, got {inverse!r}")
        if not np.isfinite(damping) or damping < 0:
            raise ValueError(f"damping: expected a non-negative number, got {damping}")
        self.model = model
        self.rows = tuple(r for r in TASK_ROWS if r in rows)
        self.inverse = inverse
        self.damping = float(damping)
        self.base_rows = [i for i, r in enumerate(("x_dot", "y_dot")) if r in self.rows]
        self.ee_rows = [i for i, r in enumerate(("x", "y", "z")) if r in self.rows]
        g = np.asarray(gain, dtype=float)
        if g.ndim == 0:
            g = np.full(len(self.ee_rows), float(g))
        if g.shape != (len(self.ee_rows),) or not np.all(np.isfinite(g)) or np.any(g < 0):
            raise ValueError(f"gain: expected a non-negative scalar or {len(self.ee_rows)} of them (one per "
                             f"end-effector row), got {np.asarray(gain).tolist()}")
        self.gain = g

    def describe(self) -> dict:
        """Options, JSON-ready."""
        return {"rows": list(self.rows), "inverse": self.inverse, "damping": self.damping,
                "K": self.gain.tolist()}

    def task(self, q: np.ndarray, eta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Task Jacobian Delta (rows x n_eta) and its time derivative along eta."""
        m = self.model
        h = m.constraint_basis(q)
        hd = m.constraint_basis_dot(q, eta)
        blocks, dblocks = [], []
        if self.base_rows:
            blocks.append(h[:2])
            dblocks.append(hd[:2])
        if self.ee_rows:
            blocks.append(m.task_jacobian(q)[self.ee_rows])
            dblocks.append(m.task_jacobian_dot(q, eta)[self.ee_rows])
        return np.vstack(blocks), np.vstack(dblocks)

    def command(self, q: np.ndarray, eta: np.ndarray, ref: RefSample, t: float | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
        """Commanded velocity eta_c and its exact time derivative eta_c_dot (``t`` unused)."""
        J, J_dot = self.task(q, eta)
        nu, nu_dot = [], []
        if self.base_rows:
            nu.append(ref.base_vel)
            nu_dot.append(ref.base_acc)
        if self.ee_rows:
            r = self.ee_rows
            p = self.model.ee_position(q)[r]
            p_dot = (self.model.task_jacobian(q) @ eta)[r]
            nu.append(ref.ee_vel[r] + self.gain * (ref.ee[r] - p))
            nu_dot.append(ref.ee_acc[r] + self.gain * (ref.ee_vel[r] - p_dot))
        nu_v, nu_d = np.concatenate(nu), np.concatenate(nu_dot)
        if not np.all(np.isfinite(nu_v)):
            raise ValueError(f"reference: the task rows {list(self.rows)} need a reference for each row")
        inv, inv_dot = inverse_and_derivative(J, J_dot, self.inverse, self.damping)
        return inv @ nu_v, inv_dot @ nu_v + inv @ nu_d
