"""Figures of an identification: estimates against truth, and a validation run's torque prediction."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from mobman._io import atomic_write_bytes

__all__ = ["plot_estimates", "plot_validation"]


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120)
    atomic_write_bytes(path, buf.getvalue())
    return path


def plot_estimates(result: Any, true: np.ndarray | None, path: str | Path) -> Path:
    """Bar chart of each minimal parameter: estimate with 3 standard errors, and the truth if known.

    Parameters
    ----------
    result : IdentificationResult
    true : (n_min,) ndarray or None
    path : path
        PNG file to write.

    Returns
    -------
    Path
    """
    n = len(result.names)
    fig = Figure(figsize=(max(6.0, 0.55 * n + 2), 4.2), layout="constrained")
    ax = fig.add_subplot()
    x = np.arange(n)
    ax.errorbar(x, result.estimate, yerr=3 * result.std_error, fmt="o", color="C0", capsize=3,
                label="estimate +- 3 std. errors")
    if true is not None:
        ax.plot(x, true, "x", color="C3", ms=8, label="truth")
    ax.set_xticks(x, [nm if len(nm) <= 18 else nm[:16] + ".." for nm in result.names], rotation=60, ha="right",
                  fontsize=8)
    ax.set_ylabel("minimal parameter (SI)")
    ax.axhline(0, color="0.8", lw=0.8)
    ax.legend(fontsize=8)
    ax.set_title(f"identified minimal parameters (condition number {result.condition_number:.3g})", fontsize=10)
    return _save(fig, Path(path))


def plot_validation(validation: dict, path: str | Path) -> Path:
    """Measured and predicted filtered reduced torques of a validation run, one panel per equation.

    Parameters
    ----------
    validation : dict
        :func:`mobman.identify.validate`'s result.
    path : path
        PNG file to write.

    Returns
    -------
    Path
    """
    t, meas, pred = validation["t"], validation["measured"], validation["predicted"]
    ne = meas.shape[1]
    fig = Figure(figsize=(8, 1.8 * ne + 0.6), layout="constrained")
    axes = fig.subplots(ne, 1, sharex=True, squeeze=False)[:, 0]
    for i, ax in enumerate(axes):
        ax.plot(t, meas[:, i], color="k", lw=1.0, label="measured (filtered)")
        ax.plot(t, pred[:, i], color="C1", lw=1.0, ls="--", label="predicted")
        ax.set_ylabel(f"tau_bar[{i}]", fontsize=8)
        rel = validation["rms_error"][i] / max(validation["rms_torque"][i], 1e-300)
        ax.text(0.01, 0.85, f"RMS error {100 * rel:.2f} % of RMS", transform=ax.transAxes, fontsize=8)
    axes[0].legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(f"validation: torque prediction, RMS error {100 * validation['relative_rms_error']:.2f} % "
                 "of the RMS torque", fontsize=10)
    return _save(fig, Path(path))
