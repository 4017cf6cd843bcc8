"""The identification report: estimates against truth, the fit, a validation run's torque prediction.

:func:`write_report` writes ``report.md`` and its figures (``estimates.png``,
``validation.png``) into the output folder of ``mobman identify``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mobman._io import atomic_write_text

__all__ = ["add_noise", "write_report"]


def add_noise(data: Any, q_std: float, eta_std: float, tau_rel: float, seed: int = 0) -> Any:
    """Simulated measurement noise on identification data (for studies on simulated runs).

    Parameters
    ----------
    data : IdentificationData
    q_std, eta_std : float
        Standard deviations of white noise on q and eta.
    tau_rel : float
        Standard deviation on each torque channel as a fraction of that channel's RMS.
    seed : int

    Returns
    -------
    IdentificationData
        The same record with noise, ``source`` noting it.

    Raises
    ------
    ValueError
        For a negative or non-finite level.
    """
    for name, v in (("q_std", q_std), ("eta_std", eta_std), ("tau_rel", tau_rel)):
        if not (np.isfinite(v) and v >= 0):
            raise ValueError(f"{name}: expected a non-negative number, got {v!r}")
    rng = np.random.default_rng(seed)
    tau_std = tau_rel * np.sqrt(np.mean(data.tau ** 2, axis=0))
    return type(data)(data.t, data.q + q_std * rng.standard_normal(data.q.shape),
                      data.eta + eta_std * rng.standard_normal(data.eta.shape),
                      data.tau + tau_std * rng.standard_normal(data.tau.shape), velocities=data.velocities,
                      robot=data.robot,
                      source=f"{data.source} + noise (q {q_std:g}, eta {eta_std:g}, tau {100 * tau_rel:g} %, "
                             f"seed {seed})")


def _table(result: Any, true: np.ndarray | None) -> list[str]:
    head = "| parameter | estimate | std. error |" + (" truth | error / ‖p‖ | error / std. error |" if true is not None
                                                     else "")
    rows = [head, "|" + "---|" * (head.count("|") - 1)]
    norm = float(np.linalg.norm(true)) if true is not None else 1.0
    for i, name in enumerate(result.names):
        e, s = result.estimate[i], result.std_error[i]
        row = f"| `{name}` | {e:.6g} | {s:.2e} |"
        if true is not None:
            d = e - true[i]
            row += f" {true[i]:.6g} | {abs(d) / norm:.2e} | {abs(d) / s if s > 0 else float('inf'):.2f} |"
        rows.append(row)
    return rows


def write_report(out_dir: str | Path, result: Any, true: np.ndarray | None = None,
                 validation: dict | None = None, validation_source: str = "") -> Path:
    """Write ``report.md`` (with ``estimates.png`` and, given a validation, ``validation.png``).

    Parameters
    ----------
    out_dir : path
        The output folder (it exists).
    result : IdentificationResult
    true : (n_min,) ndarray, optional
        The true minimal parameters (a simulated run of a known robot).
    validation : dict, optional
        :func:`mobman.identify.validate`'s result on another run.
    validation_source : str
        Where the validation data came from.

    Returns
    -------
    Path
        The report file.
    """
    from mobman.viz.identify_plots import plot_estimates, plot_validation

    out = Path(out_dir)
    plot_estimates(result, true, out / "estimates.png")
    info = result.info
    lines = ["# Identification report", "",
             (f"Robot `{info.get('robot')}` ({info.get('velocities')} velocities), data `{info.get('source')}`: "
              f"{info.get('samples')} samples at {info.get('sampling_hz', 0):.4g} Hz, {info.get('rows_used')} "
              f"equations used. Method: {info.get('method')}; filter {info['filter']['kind']}, order "
              f"{info['filter']['order']}, cut-off {info['filter']['cutoff_hz']:.3g} Hz."), "",
             f"Condition number of the weighted, column-scaled stacked regressor: {result.condition_number:.4g}.", ""]
    if true is not None:
        err = np.abs(result.estimate - true) / np.linalg.norm(true)
        z = np.abs(result.estimate - true) / np.where(result.std_error > 0, result.std_error, np.inf)
        lines += [(f"Largest error {err.max():.3e} of ‖p_true‖ (`{result.names[int(err.argmax())]}`); "
                   f"{int(np.sum(z <= 3))} of {z.size} parameters within 3 standard errors."), ""]
    lines += ["## Estimates", "", *_table(result, true), "", "![estimates](estimates.png)", "", "## Fit", "",
              "| equation | residual RMS | torque RMS | ratio |", "|---|---|---|---|"]
    for i, (r, s) in enumerate(zip(result.residual_rms, result.torque_rms)):
        lines.append(f"| {i} | {r:.4g} | {s:.4g} | {r / s if s > 0 else float('nan'):.2e} |")
    lines.append("")
    fit = info.get("standard_fit")
    if fit:
        lines += [("Physically consistent standard estimate (positive masses, positive-definite inertias about "
                   f"the CoM, {fit.get('solver', '')}): {fit.get('message', '')}; its minimal image differs from the "
                   f"estimate by {fit.get('misfit_relative', float('nan')):.2e} (relative)."), ""]
    lines += ["## Validation", ""]
    if validation is None:
        lines += ["No validation run given (`mobman identify ... --validate RUN`).", ""]
    else:
        plot_validation(validation, out / "validation.png")
        lines += [(f"Torque predicted by the identified parameters on `{validation_source}` (filtered as the fit, "
                   f"{validation['t'].size} samples): RMS error {100 * validation['relative_rms_error']:.3f} % of the "
                   "RMS torque."), "", "| equation | RMS error | RMS torque | ratio |", "|---|---|---|---|"]
        for i, (r, s) in enumerate(zip(validation["rms_error"], validation["rms_torque"])):
            lines.append(f"| {i} | {r:.4g} | {s:.4g} | {r / s if s > 0 else float('nan'):.2e} |")
        lines += ["", "![validation](validation.png)", ""]
    path = out / "report.md"
    atomic_write_text(path, "\n".join(lines))
    return path
