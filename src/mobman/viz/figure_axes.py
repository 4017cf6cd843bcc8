"""Where the time axes lie in the saved figures, so the report can link them with the 3D view.

:func:`time_axes` reads, from a figure just saved, each visible 2D axes of a time plot as
``[x0, x1, y0, y1, t_min, t_max]``: its box in fractions of the image (y from the top) and
its time limits. :mod:`mobman.viz.plots` writes them for a figure set into
``figure_axes.json`` beside the figures; the report puts them on each ``<figure>`` as
``data-time-axes``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from mobman._io import atomic_write_text

__all__ = ["time_axes", "write_time_axes", "read_time_axes", "AXES_FILE", "NOT_TIME"]

#: The file beside the figures.
AXES_FILE = "figure_axes.json"

#: Figures whose horizontal axis is not time.
NOT_TIME = frozenset({"xy_path", "path_3d"})


def time_axes(fig: Any, name: str) -> list[list[float]]:
    """The time axes of a drawn figure (empty for a figure in :data:`NOT_TIME`).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        Drawn (saved) already, so that its layout is final; saved without ``bbox_inches``.
    name : str
        The figure's name (file stem).

    Returns
    -------
    list of [x0, x1, y0, y1, t_min, t_max]
    """
    if name in NOT_TIME:
        return []
    out = []
    for ax in fig.get_axes():
        if not ax.get_visible() or getattr(ax, "name", "") != "rectilinear":
            continue
        box = ax.get_position()
        lo, hi = ax.get_xlim()
        if not hi > lo:
            continue
        out.append([round(float(v), 5) for v in (box.x0, box.x1, 1.0 - box.y1, 1.0 - box.y0, lo, hi)])
    return out


def write_time_axes(folder: Path, axes: dict[str, list[list[float]]], prefix: str = "") -> Path:
    """Write ``folder/prefix + figure_axes.json`` atomically."""
    path = Path(folder) / f"{prefix}{AXES_FILE}"
    atomic_write_text(path, json.dumps(axes, indent=1))
    return path


def read_time_axes(folder: Path) -> dict[str, list[list[float]]]:
    """The figures' time axes written beside them (empty if none, or unreadable)."""
    path = Path(folder) / AXES_FILE
    try:
        data = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}
    except (OSError, ValueError):
        return {}
    if not isinstance(data, dict):
        return {}
    good = {}
    for k, v in data.items():
        if isinstance(v, list) and all(isinstance(a, list) and len(a) == 6 and
                                       all(isinstance(x, (int, float)) for x in a) for a in v):
            good[str(k)] = v
    return good
