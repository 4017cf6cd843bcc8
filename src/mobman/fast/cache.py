"""What names the compiled loops' cache: its folder, its version and the digest of its sources.

The generated loop modules and their pieces live under ``<cache>/fast/``
(:func:`fast_cache_dir`); their file names carry :data:`FAST_VERSION`, the digest of every
source the generated code depends on (:func:`sources_digest`) and the versions of the
libraries that generate and compile it (:func:`versions`). The planner
(:mod:`mobman.fast.loopgen`), the generated source (:mod:`mobman.fast.glue`) and the
registry of a user's laws (:mod:`mobman.control.user`) read them from here.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
from pathlib import Path

from mobman.numerics.jit import library_digest
from mobman.model import codegen

__all__ = ["FAST_VERSION", "fast_cache_dir", "sources_digest", "versions"]

FAST_VERSION = "3"

#: The modules whose source the compiled loops contain besides the library's compiled
#: functions (:data:`mobman.numerics.jit.LIBRARY`, in the digest too): the model pieces and the glue.
_SOURCES = ("mobman.fast.glue", "mobman.fast.glue_model", "mobman.fast.emit", "mobman.fast.pieces", "mobman.fast.loopgen",
            "mobman.fast.cache", "mobman.fast.layout",
            "mobman.model.derive", "mobman.model.dynamics", "mobman.model.codegen")


def fast_cache_dir() -> Path:
    """Folder of the generated loop modules and pieces."""
    return codegen.cache_dir() / "fast"


@functools.lru_cache(maxsize=None)
def sources_digest() -> str:
    """Hash of every source the generated code depends on: numba's cache does not see a
    change in a called module, so a changed law must change the loop's file name."""
    parts = [Path(importlib.import_module(name).__file__).read_text() for name in _SOURCES]
    return hashlib.sha256("\x00".join([*parts, library_digest()]).encode()).hexdigest()[:16]


@functools.lru_cache(maxsize=None)
def versions() -> str:
    """Versions of the libraries the generated code depends on."""
    import numba
    import symengine
    import sympy

    return f"numba {numba.__version__} symengine {symengine.__version__} sympy {sympy.__version__}"
