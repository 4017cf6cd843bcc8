"""The controller interface: what a controller sees and what it returns."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from mobman.reference import RefSample

__all__ = ["ControlOutput", "Controller", "as_gain_matrix"]


@dataclass(frozen=True)
class ControlOutput:
    """One evaluation of a controller.

    Attributes
    ----------
    tau_bar : (n_eta,) ndarray
        Reduced input H^T B tau requested from the plant.
    z_dot : (n_z,) ndarray
        Derivative of the controller's internal state (estimates, integrals).
    eta_c, eta_c_dot : (n_eta,) ndarray
        Commanded velocity and its derivative (zeros without a kinematic level).
    zeta, zeta_d : ndarray
        Joint-space tracking coordinates, actual and desired (empty if unused).
    """

    tau_bar: np.ndarray
    z_dot: np.ndarray
    eta_c: np.ndarray
    eta_c_dot: np.ndarray
    zeta: np.ndarray
    zeta_d: np.ndarray


class Controller(Protocol):
    """A controller sees time, the measured state (q, eta), its own internal state z and
    the reference, never the plant's parameters."""

    n_state: int

    def initial_state(self) -> np.ndarray:
        """Initial internal state z(0)."""

    def __call__(self, t: float, q: np.ndarray, eta: np.ndarray, z: np.ndarray,
                 ref: RefSample) -> ControlOutput:
        """Evaluate the control law."""

    def describe(self) -> dict:
        """Gains and options, JSON-ready, for metadata."""


def as_gain_matrix(value, n: int, name: str, *, positive_definite: bool = True) -> np.ndarray:
    """A gain as an (n, n) matrix from a scalar, a diagonal (n,) or a full (n, n).

    Raises
    ------
    ValueError
        If the shape is wrong, a value is not finite, or the matrix is not symmetric
        positive definite (when required); the message names ``name``.
    """
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        mat = float(arr) * np.eye(n)
    elif arr.shape == (n,):
        mat = np.diag(arr)
    elif arr.shape == (n, n):
        mat = arr.copy()
    else:
        raise ValueError(f"{name}: expected a scalar, ({n},) or ({n}, {n}), got shape {arr.shape}")
    if not np.all(np.isfinite(mat)):
        raise ValueError(f"{name}: expected finite values, got {mat.tolist()}")
    if positive_definite:
        if np.max(np.abs(mat - mat.T)) > 1e-12 * max(1.0, np.abs(mat).max()):
            raise ValueError(f"{name}: expected a symmetric matrix")
        eig = np.linalg.eigvalsh(mat)
        if eig[0] <= 0:
            raise ValueError(f"{name}: expected a positive definite gain, got eigenvalues "
                             f"{np.round(eig, 6).tolist()}")
    return mat
