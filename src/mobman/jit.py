"""numba's ``njit`` for compiled library code, with every flag a callee would inherit set.

numba compiles a function that leaves ``fastmath`` or ``error_model`` unset with the flags of
the caller that first needs it, and caches that code under the same key as its own: a law first
compiled inside the generated loop (``fastmath`` with contraction, ``error_model="numpy"``)
gets fused multiply-adds; first compiled from Python, it gets none. Every later process then
runs whichever came first (measured: ``linalg.lu_factor`` and ``lu_solve`` with and without
``vfmadd``, 4e-13 relative apart; the ROS34PW2 run of case1-z1 4e-7 apart after 0.1 s). With
both flags set here, a function's machine code no longer depends on who compiled it first:
IEEE arithmetic (no contraction, no reassociation) and numpy's error model (a division by
zero gives inf or nan, as in the compiled loop), from Python and inside the loop alike.

Use it for your own compiled law too (``from mobman.jit import jit``), or give ``numba.njit``
both flags yourself.
"""

from __future__ import annotations

from typing import Any, Callable

from numba import njit

__all__ = ["FLAGS", "jit"]

FLAGS: dict[str, Any] = {"cache": True, "fastmath": False, "error_model": "numpy"}
"""The flags of every compiled function of the library (cached on disk; see the module docstring)."""


def jit(fn: Callable | None = None, **options: Any) -> Any:
    """``numba.njit`` with :data:`FLAGS` (``options`` add to or replace them).

    Parameters
    ----------
    fn : callable, optional
        The function; without it, a decorator (``@jit(inline="always")``).
    **options
        More ``njit`` options.

    Returns
    -------
    numba dispatcher or decorator
    """
    flags = {**FLAGS, **options}
    if fn is None:
        return lambda f: njit(**flags)(f)
    return njit(**flags)(fn)
