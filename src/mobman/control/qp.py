"""One dense quadratic program, solved by a maintained solver.

The whole-body controller (:mod:`mobman.control.wholebody`) solves, every control step,

    minimize 1/2 y^T P y + c^T y   subject to   lo <= A y <= hi,   lb <= y <= ub,

with equality rows written as lo = hi. :func:`solve` hands it to one of:

- ``"daqp"`` (the default): DAQP, a dual active-set solver for small dense problems, called
  directly. Measured on the whole-body QP of ``panda-base-circle`` (15 variables, 3
  equality rows, 4 general rows and the bounds; ``python benchmarks/qp_solvers.py``), it
  is the fastest of the four by a factor of 4.6 (10 us a solve against quadprog's 46 us, ProxQP's
  51 us and OSQP's 648 us) and exact to round-off; warm-starting it from the last step's active
  set gained nothing (12 us), so it starts cold;
- ``"proxqp"``, ``"quadprog"``, ``"osqp"``: the same problem through qpsolvers (its overhead
  included), for comparison and as fallbacks.

The solvers are the ``qp`` extra (``pip install "mobman[qp]"``: daqp; ``qpsolvers`` and the
others for the comparison).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["SOLVERS", "QpFailed", "solve", "require"]

SOLVERS = ("daqp", "proxqp", "quadprog", "osqp")
"""The solvers :func:`solve` takes."""
_BIG = 1e20
"""Infinite bounds as the solvers take them."""


class QpFailed(ArithmeticError):
    """The QP has no solution (infeasible) or the solver stopped without one."""


def require(solver: str) -> None:
    """Raise ValueError (one line, with the install command) unless ``solver`` can run here.

    Parameters
    ----------
    solver : str
        One of :data:`SOLVERS`.
    """
    if solver not in SOLVERS:
        raise ValueError(f"controller.solver: expected one of {', '.join(SOLVERS)}, got {solver!r:.60}")
    try:
        if solver == "daqp":
            import daqp  # noqa: F401
        else:
            import qpsolvers
            if solver not in qpsolvers.available_solvers:
                raise ImportError(solver)
    except ImportError:
        raise ValueError(f"controller.solver: {solver!r} is not installed (pip install 'mobman[qp]')") from None


def solve(P: np.ndarray, c: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray, lb: np.ndarray,
          ub: np.ndarray, *, solver: str = "daqp", **options: Any) -> np.ndarray:
    """Solve min 1/2 y^T P y + c^T y s.t. lo <= A y <= hi, lb <= y <= ub.

    Parameters
    ----------
    P : (n, n) ndarray
        Symmetric positive definite.
    c : (n,) ndarray
    A : (m, n) ndarray
        General rows; a row with lo = hi is an equality.
    lo, hi : (m,) ndarray
        Row bounds (+-inf: none).
    lb, ub : (n,) ndarray
        Bounds on y (+-inf: none).
    solver : str
        One of :data:`SOLVERS`.
    **options
        The solver's own settings (e.g. OSQP's ``eps_abs``), passed on.

    Returns
    -------
    y : (n,) ndarray

    Raises
    ------
    QpFailed
        If the solver finds no solution.
    """
    if solver == "daqp":
        import daqp

        n = P.shape[0]
        bu = np.minimum(np.concatenate((ub, hi)), _BIG)
        bl = np.maximum(np.concatenate((lb, lo)), -_BIG)
        sense = np.zeros(bu.size, dtype=np.intc)
        sense[n:][lo == hi] = 5
        x, _, flag, _ = daqp.solve(P, c, A, bu, bl, sense, **options)
        if flag < 1:
            raise QpFailed(f"QP: DAQP exit flag {flag} ({'infeasible' if flag == -1 else 'no solution'})")
        return np.asarray(x, dtype=float)
    import qpsolvers

    eq = lo == hi
    ineq = ~eq
    up = ineq & (hi < math.inf)
    down = ineq & (lo > -math.inf)
    G = np.vstack((A[up], -A[down]))
    h = np.concatenate((hi[up], -lo[down]))
    y = qpsolvers.solve_qp(P, c, G if G.size else None, h if h.size else None,
                           A[eq] if eq.any() else None, hi[eq] if eq.any() else None,
                           np.maximum(lb, -_BIG), np.minimum(ub, _BIG), solver=solver, **options)
    if y is None:
        raise QpFailed(f"QP: {solver} found no solution")
    return np.asarray(y, dtype=float)
