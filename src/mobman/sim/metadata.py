"""The metadata of a run: the integrator's settings, the controller, the effects and the caller's.

The same for every driver and back end (the Python path, the compiled path, sampled-data
runs), so that two runs of one scenario describe themselves alike.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["run_metadata"]


def run_metadata(controller: Any, effects: Any, metadata: dict | None, *, method: str, rtol: Any,
                 atol: Any, dt: float, substeps: int, max_step: float, t_final: float,
                 budget: dict | None = None) -> dict:
    """The metadata of a run (integrator, controller, effects, the caller's ``metadata``), the
    same for both backends.

    Parameters
    ----------
    controller : Controller
    effects : Effects or None
    metadata : dict or None
        The caller's extra metadata (merged last).
    method, rtol, atol, dt, substeps, max_step, t_final
        The integrator's settings.
    budget : dict, optional
        ``max_nfev``, ``max_wall_time`` and ``min_step`` of the run, stored under
        ``integrator``.

    Returns
    -------
    dict
    """
    integ = {"method": str(method), "rtol": rtol, "atol": atol, "dt": dt, "substeps": int(substeps),
             "max_step": None if np.isinf(max_step) else max_step, **(budget or {})}
    out = {"integrator": integ, "controller": controller.describe(), "t_final": t_final,
           "effects": effects.describe() if effects is not None else {}, **(metadata or {})}
    if hasattr(controller, "parameter_names"):
        out["parameter_names"] = controller.parameter_names()
    return out
