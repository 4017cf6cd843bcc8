"""Run a scenario and write everything it produces into a folder."""

from __future__ import annotations

import json
import logging
import platform
import time
from pathlib import Path

import numpy as np

from mobman._io import atomic_write_text
from mobman.scenarios import Scenario
from mobman.sim import SimResult, simulate

__all__ = ["run_scenario", "CONTROLLER_CHOICES"]

log = logging.getLogger(__name__)
CONTROLLER_CHOICES = ("seed", "improved")


def _versions() -> dict[str, str]:
    import matplotlib
    import numpy
    import scipy
    import symengine
    import sympy

    from mobman import __version__

    return {"mobman": __version__, "python": platform.python_version(), "numpy": numpy.__version__,
            "scipy": scipy.__version__, "sympy": sympy.__version__, "symengine": symengine.__version__,
            "matplotlib": matplotlib.__version__}


def run_scenario(scenario: Scenario, out_dir: str | Path | None = None, *, controller: str = "seed",
                 formats: tuple[str, ...] = ("png",), figures: bool = True,
                 progress=None, live=None) -> tuple[SimResult, dict]:
    """Simulate ``scenario``; if ``out_dir`` is given write result, metrics and figures there.

    Parameters
    ----------
    scenario : Scenario
    out_dir : path, optional
    controller : {"seed", "improved"}
        "seed" runs the scenario's controller as the thesis specifies it; "improved" the
        task-priority, robust adaptive controller of the scenario's [improved] table.
    formats : tuple of str
        Figure formats ("png", "pdf").
    figures : bool
        Write figures.
    progress : callable, optional
        Passed to :func:`~mobman.sim.simulate` (called with the simulated time).
    live : LiveFeed, optional
        :class:`mobman.viz.live.LiveFeed`: its ``begin`` is called with the built scenario
        before the run, and it is the run's progress (it passes the time on to ``progress``
        and keeps the samples; ``mobman run --view``). The caller calls its ``finish``.

    Returns
    -------
    result : SimResult
    metrics : dict
    """
    from mobman.metrics import compute_metrics

    if controller not in CONTROLLER_CHOICES:
        raise ValueError(f"controller: expected one of {', '.join(CONTROLLER_CHOICES)}, got {controller!r}")
    from mobman.model.feasibility import check_reference

    t0 = time.perf_counter()
    plant, ctrl, reference, kwargs = scenario.build(controller)
    build_time = time.perf_counter() - t0
    with np.errstate(all="ignore"):   # a far-off reference may overflow in the check: it reports, not warns
        feas = check_reference(getattr(plant, "model", plant), reference, kwargs["q0"], kwargs.get("t_final", 0.0))
    meta = {"scenario": scenario.name, "scenario_data": scenario.data, "robot": plant.robot.to_dict(),
            "velocities": plant.model.velocities if hasattr(plant, "model") else plant.velocities, "controller_choice": controller, "versions": _versions(),
            "model_build_s": build_time}
    if scenario.obstacles:
        meta["obstacles"] = [o.to_dict() for o in scenario.obstacles]
    if live is not None:
        live.begin(meta, getattr(plant, "model", plant), reference, kwargs["q0"], kwargs["t_final"])
        progress = live
    result = simulate(plant, ctrl, reference, metadata=meta, progress=progress, **kwargs)
    metrics = compute_metrics(result)
    metrics["model_build_s"] = build_time
    metrics["reference_check"] = feas
    if scenario.obstacles:
        from mobman.metrics.clearance import obstacle_metrics

        metrics["obstacles"] = obstacle_metrics(plant.robot, scenario.obstacles, result.q)
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        result.save(out)
        atomic_write_text(out / "metrics.json", json.dumps(metrics, indent=2))
        if figures:
            from mobman.viz.plots import plot_result

            plot_result(result, out, formats=formats)
    return result, metrics
