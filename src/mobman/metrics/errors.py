"""The tracking error of a run: the row-wise norm of actual minus desired over the referenced
components (what the metrics and the verdict both read)."""

from __future__ import annotations

import numpy as np

__all__ = ["error_norm"]


def error_norm(actual: np.ndarray, desired: np.ndarray) -> np.ndarray | None:
    """Row-wise Euclidean norm of ``actual - desired`` over the referenced components.

    Parameters
    ----------
    actual, desired : (N, k) array_like
        Actual and desired signals; NaN in ``desired`` marks a component without a
        reference.

    Returns
    -------
    (N,) ndarray or None
        ``sqrt(sum of finite (actual - desired)_j**2)`` per row, NaN for rows without any
        finite component; ``None`` if no component has a reference at any time (or
        ``k == 0``).
    """
    a = np.asarray(actual, dtype=float)
    d = np.asarray(desired, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    if d.ndim == 1:
        d = d[:, None]
    if a.shape != d.shape:
        raise ValueError(f"actual and desired: shapes differ, {a.shape} vs {d.shape}")
    if a.shape[1] == 0 or not np.isfinite(d).any():
        return None
    diff = a - d
    finite = np.isfinite(diff)
    sq = np.where(finite, diff, 0.0) ** 2
    err = np.sqrt(sq.sum(axis=1))
    err[~finite.any(axis=1)] = np.nan
    return err
