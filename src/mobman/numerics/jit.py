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

Use it for your own compiled law too (``from mobman.numerics.jit import jit``), or give ``numba.njit``
both flags yourself.

numba keys a function's cache by its own file's content only, so a law whose module is
unchanged kept its cached code, with the old helpers of :mod:`mobman.numerics.linalg` inlined, after
linalg changed (seen in a working tree; after an upgrade that leaves the old cache files
beside the package it would run old code). Importing this module puts locators in front
of numba's that, for the modules of :data:`LIBRARY` only, stamp the cache with the digest of
all of them: a change to any invalidates every one.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path
from typing import Any, Callable

from numba import njit
from numba.core import caching

__all__ = ["FLAGS", "LIBRARY", "jit", "library_digest", "cache_dir_of"]

LIBRARY: tuple[str, ...] = ("numerics/jit.py", "numerics/linalg.py", "numerics/status.py",
                            "control/kinematic.py", "control/priority.py", "control/priority_law.py",
                            "control/damping.py", "control/laws.py", "control/computed_torque.py",
                            "fast/kernels.py", "sim/integrators/core.py", "sim/integrators/steps.py",
                            "sim/integrators/tableaus.py", "sim/integrators/runge_kutta.py",
                            "sim/integrators/rosenbrock.py", "sim/effects.py", "plants/ode.py", "plants/mujoco.py",
                            "control/wholebody.py")
"""The package's files with compiled functions, and what they call (paths inside the package)."""

_ROOT = Path(__file__).resolve().parents[1]          # the package folder, mobman/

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


@functools.lru_cache(maxsize=None)
def library_digest() -> str:
    """The digest of the sources of :data:`LIBRARY`: the source stamp of their numba caches.

    Returns
    -------
    str
    """
    h = hashlib.sha256()
    for rel in LIBRARY:
        h.update(rel.encode() + b"\0" + (_ROOT / rel).read_bytes() + b"\0")
    return h.hexdigest()


def _in_library(py_file: str) -> bool:
    try:
        rel = Path(py_file).resolve().relative_to(_ROOT).as_posix()
    except ValueError:
        return False
    return rel in LIBRARY


def _library_locator(base: type) -> type:
    """``base`` (one of numba's file-backed locators), for the library's files only, with the
    library's digest as the source stamp."""

    class Locator(base):
        @classmethod
        def from_function(cls, py_func, py_file):
            return super().from_function(py_func, py_file) if _in_library(py_file) else None

        def get_source_stamp(self):
            return "mobman-library-" + library_digest()

    Locator.__name__ = Locator.__qualname__ = f"MobmanLibrary{base.__name__}"
    return Locator


def _locator_classes() -> list | None:
    """numba's list of cache locators, tried in order (None if this numba has none we know)."""
    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)   # numba >= 0.59, older
    return getattr(impl, "_locator_classes", None)


def cache_dir_of(py_file: Path) -> Path:
    """Where numba caches the functions of ``py_file``: the first of its locators that applies
    (``NUMBA_CACHE_DIR`` when set, else ``__pycache__`` beside the file when writable, else the
    user-wide cache).

    Parameters
    ----------
    py_file : Path

    Returns
    -------
    Path
    """
    for cls in _locator_classes() or ():
        loc = cls.from_function(cache_dir_of, str(py_file))
        if loc is not None:
            return Path(loc.get_cache_path())
    return Path(py_file).parent / "__pycache__"


def _install_locators() -> None:
    classes = _locator_classes()
    if classes is None or any(c.__name__.startswith("MobmanLibrary") for c in classes):
        return
    bases = [c for c in (getattr(caching, n, None) or getattr(caching, "_" + n, None)
                         for n in ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator"))
             if c is not None]
    classes[:0] = [_library_locator(b) for b in bases]


_install_locators()
