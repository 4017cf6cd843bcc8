"""The run's live samples: how :func:`mobman.sim.simulate` hands its state to a watcher as it goes.

``simulate(..., progress=p)`` calls ``p(t)`` with the simulated time about every 1 % of the
run (for progress bars). A progress object that also has a ``sample`` method gets
``p.sample(t, x)`` at the same points, on every path (the compiled and the Python continuous
paths, every integrator, the sampled loop of the ODE, MuJoCo and kinematic plants): ``t`` the
time of the latest output sample computed, ``x`` its state ``[q, eta, z]`` (a view into the
run's own array: copy what you keep). A plain function (``bar.to``) has no ``sample`` and
nothing changes for it; the paths look the method up once per run (:func:`sample_hook`).

>>> class Watch:                                   # doctest: +SKIP
...     def __call__(self, t): ...
...     def sample(self, t, x): print(t, x[:3])
>>> simulate(..., progress=Watch())                # doctest: +SKIP
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

__all__ = ["sample_hook", "SampleHook"]

#: ``hook(t, x)``: the time of an output sample and its state [q, eta, z] (a view).
SampleHook = Callable[[float, np.ndarray], None]


def sample_hook(progress: Any) -> SampleHook | None:
    """The ``sample`` method of a progress object, or None.

    Parameters
    ----------
    progress : callable or None
        What :func:`mobman.sim.simulate` takes as ``progress``.

    Returns
    -------
    callable or None
        ``progress.sample`` when ``progress`` has one (``sample(t, x)``), else None.

    Raises
    ------
    ValueError
        ``progress.sample`` exists but is not callable.
    """
    if progress is None:
        return None
    hook = getattr(progress, "sample", None)
    if hook is not None and not callable(hook):
        raise ValueError(f"progress.sample: expected a callable sample(t, x), got {type(hook).__name__}")
    return hook
