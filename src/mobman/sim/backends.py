"""The back ends that run a checked simulation: a registry, so that sim/ imports none of them.

:func:`mobman.sim.simulate` checks its arguments once and hands them to a registered back
end (:func:`get`) for the run's loop; where none applies (None returned) it makes the Python
path's loop itself, and the one closed-loop driver (:func:`mobman.sim.driver.drive`) runs it. The
compiled back end (:mod:`mobman.fast`) registers itself when imported; :data:`PROVIDERS`
names the module that provides each back end, imported on first use.

``"fast"`` is a callable ``make(plant, controller, reference, checked, *, effects, require) ->
Loop | None`` (:func:`mobman.fast.run.compiled_loop`) where ``checked`` is what
:func:`mobman.sim.arguments.check_arguments` returned and the Loop a
:class:`mobman.sim.driver.Loop`.

``"fast.sampled"`` provides the compiled pieces of a sampled-data run
(:func:`mobman.fast.sampled.sampled_parts`: the controller called once per control period
and the ideal plant between samples), composed into a loop by :func:`mobman.sim.sampled.sampled_loop`.
"""

from __future__ import annotations

import importlib
from typing import Any, Callable

__all__ = ["register", "get", "PROVIDERS"]

Runner = Callable[..., Any]

#: The module providing each back end (imported on first use; it calls :func:`register`).
PROVIDERS = {"fast": "mobman.fast", "fast.sampled": "mobman.fast"}
_BACKENDS: dict[str, Runner] = {}


def register(name: str, runner: Runner) -> None:
    """Register the back end ``name``.

    Parameters
    ----------
    name : str
    runner : callable
        See the module docstring.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"name: expected a non-empty string, got {name!r}")
    if not callable(runner):
        raise ValueError(f"runner: expected a callable, got {type(runner).__name__}")
    _BACKENDS[name] = runner


def get(name: str) -> Runner | None:
    """The back end ``name``, importing its provider on first use; None if there is none
    (the provider cannot be imported, for instance without numba)."""
    if name not in _BACKENDS and name in PROVIDERS:
        try:
            importlib.import_module(PROVIDERS[name])
        except ImportError:   # pragma: no cover (numba is a dependency)
            return None
    return _BACKENDS.get(name)
