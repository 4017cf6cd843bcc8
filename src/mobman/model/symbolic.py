"""Exact symengine constants from floats, shared by the derivation and the recursions.

One place turns a float of a robot description into a symengine number: integers and
round-off zeros become exact integers (so that products with them simplify away), anything
else a ``RealDouble``. The derivation (:mod:`mobman.model.derive`), the recursive dynamics
(:mod:`mobman.model.dynamics`), the numeric model and the compiled path's model pieces all
use it, so the same robot gives the same expressions whoever builds them.
"""

from __future__ import annotations

import numpy as np
import symengine as se

__all__ = ["num", "nummat", "numvec"]


def num(x: float) -> se.Basic:
    """A number as a symengine constant; integers and round-off zeros made exact."""
    x = float(x)
    if abs(x) < 1e-14:
        return se.Integer(0)
    if x == round(x) and abs(x) < 1e6:
        return se.Integer(int(round(x)))
    return se.RealDouble(x)


def nummat(a: np.ndarray) -> se.DenseMatrix:
    """A float matrix (or anything ``np.atleast_2d`` takes) as a symengine matrix of :func:`num`."""
    a = np.atleast_2d(np.asarray(a, dtype=float))
    return se.DenseMatrix(a.shape[0], a.shape[1], [num(v) for v in a.ravel()])


def numvec(a) -> se.DenseMatrix:
    """A float vector as a symengine column of :func:`num`."""
    return se.DenseMatrix([num(v) for v in np.asarray(a, dtype=float).ravel()])
