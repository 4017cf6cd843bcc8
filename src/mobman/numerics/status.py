"""Status codes of the control laws, the plant and the compiled integrators, as named values.

A compiled function cannot raise, so every law, the plant and the integrators return one
of these codes (0: fine). :func:`error_of` turns a law's code into the exception the
Python path raises, with the same words on both paths.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np

__all__ = ["Diverged", "state_name", "Status", "OK", "DIVERGED", "ZETA_SINGULAR", "SINGULAR", "STEP_TOO_SMALL", "REF_MISSING",
           "EXACT_SINGULAR", "REF_EE_MISSING", "MAX_NFEV", "MIN_STEP", "LAW_FAILED", "error_of",
           "numeric_failure"]


class Diverged(Exception):
    """Raised inside the closed loop's right-hand side when the state leaves sane bounds."""

    def __init__(self, t: float, what: str) -> None:
        super().__init__(f"diverged at t = {t:.6g} s: {what}")
        self.t = t
        self.what = what


def state_name(i: int, nq: int, ne: int) -> str:
    """The name of entry i of the closed-loop state x = [q, eta, z] (``eta[1]``)."""
    part = 0 if i < nq else (1 if i < nq + ne else 2)
    return f"{('q', 'eta', 'z')[part]}[{i - (0, nq, nq + ne)[part]}]"


class Status(IntEnum):
    """What stopped a law, a right-hand-side call or an integrator (``info[1]`` of the kernels)."""

    OK = 0                #: running, paused or done
    DIVERGED = 1          #: a state entry non-finite or beyond the bound
    ZETA_SINGULAR = 2     #: computed torque: the zeta map is singular (sin theta_b = 0)
    SINGULAR = 3          #: a singular matrix in the controller or the plant
    STEP_TOO_SMALL = 4    #: RK45: a step below 10 spacings of t (scipy's own limit)
    REF_MISSING = 5       #: a task row without a reference
    EXACT_SINGULAR = 7    #: the 'exact' inverse of a singular task Jacobian
    REF_EE_MISSING = 8    #: end-effector rows without end-effector references
    MAX_NFEV = 9          #: the budget of right-hand-side evaluations (max_nfev) is used up
    MIN_STEP = 10         #: an accepted step below the smallest step (min_step)
    LAW_FAILED = 11       #: a user's compiled law returned a non-zero status of its own


# plain ints for compiled code (numba freezes module globals as constants)
OK = int(Status.OK)
DIVERGED = int(Status.DIVERGED)
ZETA_SINGULAR = int(Status.ZETA_SINGULAR)
SINGULAR = int(Status.SINGULAR)
STEP_TOO_SMALL = int(Status.STEP_TOO_SMALL)
REF_MISSING = int(Status.REF_MISSING)
EXACT_SINGULAR = int(Status.EXACT_SINGULAR)
REF_EE_MISSING = int(Status.REF_EE_MISSING)
MAX_NFEV = int(Status.MAX_NFEV)
MIN_STEP = int(Status.MIN_STEP)
LAW_FAILED = int(Status.LAW_FAILED)


def error_of(status: int, *, rows: tuple[str, ...] = (), theta_b: float = float("nan"),
             J: np.ndarray | None = None) -> Exception:
    """The exception the Python path raises for a law's non-zero status.

    Parameters
    ----------
    status : int
        A :class:`Status` value other than OK and DIVERGED.
    rows : tuple of str
        The kinematic level's task rows (named in the reference messages).
    theta_b : float
        The base heading (named in the zeta-map message).
    J : ndarray, optional
        The task Jacobian (its rank is named in the 'exact' inverse message).

    Returns
    -------
    Exception
        ValueError for what a controller cannot do at a state, LinAlgError for a singular
        matrix (simulate() ends the run as failed for both).
    """
    st = Status(int(status))
    if st is Status.ZETA_SINGULAR:
        return ValueError(f"computed torque: zeta map singular at theta_b = {theta_b:.6g} (sin theta_b = 0)")
    if st is Status.SINGULAR:
        return np.linalg.LinAlgError("Singular matrix")
    if st is Status.REF_MISSING:
        return ValueError(f"reference: the task rows {list(rows)} need a reference for each row")
    if st is Status.REF_EE_MISSING:
        return ValueError(f"reference: the task rows {list(rows)} need ee references")
    if st is Status.EXACT_SINGULAR:
        m = 0 if J is None else J.shape[0]
        rank = "?" if J is None else int(np.linalg.matrix_rank(J))
        return ValueError(f"inverse: 'exact' inverse of a singular task Jacobian (rank {rank} < {m}); "
                          "use 'dls' or 'pinv'")
    if st is Status.LAW_FAILED:
        return ValueError("controller: the compiled law returned a failure status")
    return RuntimeError(f"law: unexpected status {st.name}")


def numeric_failure(exc: BaseException) -> str:
    """What a LinAlgError or ArithmeticError raised in the closed loop means, one phrase
    naming the exception (the message of a failed run).

    Parameters
    ----------
    exc : BaseException
        A :class:`numpy.linalg.LinAlgError` or an :class:`ArithmeticError`.

    Returns
    -------
    str
    """
    name = type(exc).__name__
    if isinstance(exc, np.linalg.LinAlgError):
        what = "singular matrix" if "singular" in str(exc).lower() else "linear algebra failure"
        return f"{what} in the controller or plant (numpy.linalg.LinAlgError: {exc})"
    what = {"ZeroDivisionError": "division by zero", "OverflowError": "overflow",
            "FloatingPointError": "floating-point error"}.get(name, "arithmetic error")
    return f"{what} in the closed loop ({name}: {exc})"
