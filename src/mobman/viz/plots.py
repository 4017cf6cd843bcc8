"""Standard figure sets of a closed-loop run.

:func:`plot_case` writes the task-space figures (thesis chapter 5: end-effector and base
tracking, kinematic-level velocity tracking, parameter estimates, torques),
:func:`plot_mbc` the joint-space figures of the model-based controller (chapter 4), and
:func:`plot_result` picks the set that fits a result.

Figures are built on :class:`matplotlib.figure.Figure` with an Agg canvas, never through
``pyplot``, so plotting keeps no global state and needs no display. Every file is
rendered into memory first and then written atomically.
"""

from __future__ import annotations

import io
import math
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the "3d" projection on old matplotlib)

from mobman._io import atomic_write_bytes
from mobman.sim.result import SimResult

__all__ = ["plot_case", "plot_mbc", "plot_result", "is_model_based", "DPI"]

#: Resolution of raster output [dots per inch].
DPI = 120

_SUPPORTED = ("png", "pdf", "svg")
_ACTUAL = dict(color="C0", lw=1.6)
_DESIRED = dict(color="C3", lw=1.4, ls="--")
#: Longest parameter name drawn in a legend; longer ones make the legend p1, p2, ...
_LABEL_MAX = 24


# --------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------

def is_model_based(result: SimResult) -> bool:
    """True if ``result`` comes from the model-based controller.

    That is: joint-space tracking coordinates are present (``zeta`` has width > 0) and
    there is no kinematic level (``eta_c`` is all zero).
    """
    zeta = np.asarray(result.zeta)
    return zeta.ndim == 2 and zeta.shape[1] > 0 and not np.any(np.asarray(result.eta_c))


def _figure(nrows: int = 1, ncols: int = 1, *, size: tuple[float, float] | None = None,
            sharex: bool = True) -> tuple[Figure, np.ndarray]:
    """A new figure with an Agg canvas and a grid of axes (always a 2-D array)."""
    if size is None:
        size = (6.4 if ncols == 1 else 10.0, max(3.6, 2.3 * nrows + 0.8) if nrows > 1 else 4.2)
    fig = Figure(figsize=size, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, sharex=sharex, squeeze=False)
    return fig, axes


def _grid_shape(n: int) -> tuple[int, int]:
    """(rows, columns) for ``n`` component subplots."""
    ncols = 1 if n <= 3 else 2
    return max(1, math.ceil(n / ncols)), ncols


def _run_label(result: SimResult) -> str:
    """Short description of the run for figure titles ("" if the metadata has none)."""
    meta = result.metadata or {}
    parts = []
    for key in ("scenario", "controller"):
        val = meta.get(key)
        if isinstance(val, dict):
            val = val.get("name")
        if isinstance(val, str) and val:
            parts.append(val)
    if result.status != "success":
        parts.append(result.status)
    return " / ".join(parts)


def _title(fig: Figure, text: str, result: SimResult) -> None:
    label = _run_label(result)
    fig.suptitle(f"{text} ({label})" if label else text)


def _finish(ax: Any, *, xlabel: str | None = "t [s]", ylabel: str | None = None,
            legend: bool = True) -> None:
    if xlabel:
        ax.set_xlabel(xlabel)
    if ylabel:
        ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.4)
    if legend and ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize="small")


def _note(ax: Any, text: str) -> None:
    """Write ``text`` in the middle of an axes that has no data."""
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, fontsize=12,
            color="0.35")


def _hide_unused(axes: np.ndarray, n: int) -> None:
    flat = axes.ravel()
    for ax in flat[n:]:
        ax.set_visible(False)
    # with shared x, the hidden bottom axes would take the tick labels along
    ncols = axes.shape[1]
    for k in range(max(0, n - ncols), n):
        flat[k].xaxis.set_tick_params(labelbottom=True)


def _has(a: np.ndarray) -> bool:
    return bool(np.isfinite(np.asarray(a, dtype=float)).any())


def _save(fig: Figure, out_dir: Path, name: str, formats: Sequence[str], prefix: str) -> list[Path]:
    """Render ``fig`` in each format and write ``out_dir/prefix+name.fmt`` atomically."""
    paths = []
    for fmt in formats:
        buf = io.BytesIO()
        fig.savefig(buf, format=fmt, dpi=DPI)
        path = out_dir / f"{prefix}{name}.{fmt}"
        atomic_write_bytes(path, buf.getvalue())
        paths.append(path)
    return paths


def _check_formats(formats: Sequence[str] | str) -> tuple[str, ...]:
    if isinstance(formats, str):
        formats = (formats,)
    out = tuple(dict.fromkeys(f.lower().lstrip(".") for f in formats))
    bad = [f for f in out if f not in _SUPPORTED]
    if bad or not out:
        raise ValueError(f"formats: expected some of {', '.join(_SUPPORTED)}, got {list(formats)!r}")
    return out


def _names(meta: dict[str, Any], key: str, default: list[str]) -> list[str]:
    val = meta.get(key)
    if isinstance(val, (list, tuple)) and len(val) == len(default):
        return [str(v) for v in val]
    return default


def _eta_labels(result: SimResult) -> list[tuple[str, str]]:
    """(name, unit) of each eta component."""
    n = np.asarray(result.eta).shape[1]
    meta = result.metadata or {}
    if meta.get("velocities") == "vw":
        base = [("v", "m/s"), (r"\omega", "rad/s")]
    else:
        base = [(r"\dot\theta_R", "rad/s"), (r"\dot\theta_L", "rad/s")]
    labels = (base + [(rf"\dot\theta_{{{i}}}", "rad/s") for i in range(1, n - 1)])[:n]
    labels += [(rf"\eta_{{{i + 1}}}", "-") for i in range(len(labels), n)]
    return labels


def _tau_labels(n: int) -> list[str]:
    base = [r"$\tau_R$", r"$\tau_L$"] + [rf"$\tau_{{{i}}}$" for i in range(1, max(1, n - 1))]
    return (base + [rf"$\tau_{{{i + 1}}}$" for i in range(len(base), n)])[:n]


def _zeta_labels(k: int) -> list[tuple[str, str]]:
    base = [("y", "m"), (r"\theta_b", "rad")] + [(rf"\theta_{{{i}}}", "rad") for i in range(1, max(1, k - 1))]
    return (base + [(rf"\zeta_{{{i + 1}}}", "-") for i in range(len(base), k)])[:k]


# --------------------------------------------------------------------------------------
# individual figures
# --------------------------------------------------------------------------------------

def _fig_ee_component(result: SimResult, i: int) -> Figure:
    axis = "xyz"[i]
    fig, axes = _figure()
    ax = axes[0, 0]
    t = result.t
    ax.plot(t, result.ee[:, i], label=f"actual ${axis}_{{EE}}$", **_ACTUAL)
    if _has(result.ee_d[:, i]):
        ax.plot(t, result.ee_d[:, i], label=f"desired ${axis}_{{EE,d}}$", **_DESIRED)
    _finish(ax, ylabel=f"${axis}_{{EE}}$ [m]")
    _title(fig, f"End-effector position, {axis} component", result)
    return fig


def _fig_ee_error(result: SimResult) -> Figure:
    fig, axes = _figure()
    ax = axes[0, 0]
    err = result.ee - result.ee_d
    drawn = False
    for i, axis in enumerate("xyz"):
        if _has(err[:, i]):
            ax.plot(result.t, err[:, i], color=f"C{i}", lw=1.4, label=f"$e_{axis}$")
            drawn = True
    if drawn:
        ax.axhline(0.0, color="k", lw=0.8)
    else:
        _note(ax, "no end-effector reference")
    _finish(ax, ylabel=r"$p_{EE} - p_{EE,d}$ [m]")
    _title(fig, "End-effector tracking error", result)
    return fig


def _fig_xy_path(result: SimResult) -> Figure:
    fig, axes = _figure(sharex=False, size=(6.4, 5.6))
    ax = axes[0, 0]
    ee, ee_d, q = result.ee, result.ee_d, result.q
    ax.plot(ee[:, 0], ee[:, 1], label="end effector (actual)", **_ACTUAL)
    if _has(ee_d[:, 0]) and _has(ee_d[:, 1]):
        ax.plot(ee_d[:, 0], ee_d[:, 1], label="end effector (desired)", **_DESIRED)
    if q.shape[1] >= 2:
        ax.plot(q[:, 0], q[:, 1], color="C2", lw=1.2, ls="--", label="base (axle midpoint)")
    if len(result.t):
        for xy, c in ((ee[:, :2], "C0"), (q[:, :2], "C2")):
            ax.plot(*xy[0], marker="o", ms=7, mfc="none", color=c, ls="none")
            ax.plot(*xy[-1], marker="s", ms=7, color=c, ls="none")
        ax.plot([], [], marker="o", mfc="none", color="k", ls="none", label="start")
        ax.plot([], [], marker="s", color="k", ls="none", label="end")
    ax.set_aspect("equal", adjustable="datalim")
    _finish(ax, xlabel="x [m]", ylabel="y [m]")
    _title(fig, "Paths in the XY plane", result)
    return fig


def _fig_path_3d(result: SimResult) -> Figure:
    fig = Figure(figsize=(6.4, 5.6), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    ee, ee_d = result.ee, result.ee_d
    ax.plot(ee[:, 0], ee[:, 1], ee[:, 2], label="actual", **_ACTUAL)
    if _has(ee_d[:, 0]) and _has(ee_d[:, 1]):
        # without a z reference, the desired path is drawn in the plane of the actual start
        z_d = ee_d[:, 2] if _has(ee_d[:, 2]) else np.full(len(ee_d), ee[0, 2] if len(ee) else 0.0)
        label = "desired" if _has(ee_d[:, 2]) else "desired (x, y only)"
        ax.plot(ee_d[:, 0], ee_d[:, 1], z_d, label=label, **_DESIRED)
    if len(ee):
        ax.scatter(*ee[0], marker="o", color="C0", s=30, label="start")
        ax.scatter(*ee[-1], marker="s", color="C0", s=30, label="end")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(loc="best", fontsize="small")
    _title(fig, "End-effector path", result)
    return fig


def _fig_base_velocity(result: SimResult) -> Figure:
    fig, axes = _figure(2, 1)
    for i, (ax, name) in enumerate(zip(axes[:, 0], (r"\dot x", r"\dot y"))):
        ax.plot(result.t, result.base_vel[:, i], label=f"actual ${name}$", **_ACTUAL)
        if _has(result.base_vel_d[:, i]):
            ax.plot(result.t, result.base_vel_d[:, i], label=f"desired ${name}_d$", **_DESIRED)
        _finish(ax, xlabel="t [s]" if i == 1 else None, ylabel=f"${name}$ [m/s]")
    _title(fig, "Base velocity (axle midpoint)", result)
    return fig


def _fig_components(result: SimResult, actual: np.ndarray, desired: np.ndarray | None,
                    labels: list[tuple[str, str]], title: str, *, desired_name: str = "d",
                    empty: str = "no data") -> Figure:
    """One subplot per component: actual (solid) and, if given, desired (dashed)."""
    n = actual.shape[1]
    rows, cols = _grid_shape(max(n, 1))
    fig, axes = _figure(rows, cols)
    if n == 0:
        _note(axes[0, 0], empty)
        _finish(axes[0, 0])
    for j in range(n):
        ax = axes.ravel()[j]
        name, unit = labels[j]
        ax.plot(result.t, actual[:, j], label=f"${name}$", **_ACTUAL)
        if desired is not None and _has(desired[:, j]):
            ax.plot(result.t, desired[:, j], label=f"${name}$ ({desired_name})", **_DESIRED)
        last_row = j >= n - cols
        _finish(ax, xlabel="t [s]" if last_row else None, ylabel=f"${name}$ [{unit}]")
    _hide_unused(axes, max(n, 1))
    _title(fig, title, result)
    return fig


def _fig_lines(result: SimResult, data: np.ndarray, labels: list[str], title: str, ylabel: str,
               *, empty: str = "no data", zero_line: bool = True) -> Figure:
    """All columns of ``data`` against time in one axes."""
    fig, axes = _figure()
    ax = axes[0, 0]
    drawn = False
    for j in range(data.shape[1]):
        if _has(data[:, j]):
            ax.plot(result.t, data[:, j], color=f"C{j % 10}", lw=1.3, label=labels[j])
            drawn = True
    if not drawn:
        _note(ax, empty)
    elif zero_line:
        ax.axhline(0.0, color="k", lw=0.8)
    _finish(ax, ylabel=ylabel)
    if drawn and data.shape[1] > 6:
        ax.legend(loc="best", fontsize="x-small" if data.shape[1] <= 16 else "xx-small",
                  ncol=2 if data.shape[1] <= 16 else 3)
    _title(fig, title, result)
    return fig


def _fig_torques(result: SimResult) -> Figure:
    tau = np.asarray(result.tau, dtype=float)
    return _fig_lines(result, tau, _tau_labels(tau.shape[1]), "Actuator torques",
                      r"$\tau$ [N m]", empty="no torques")


def _fig_p_hat(result: SimResult) -> Figure:
    p = np.asarray(result.p_hat, dtype=float)
    known = (result.metadata or {}).get("parameter_names")
    if isinstance(known, (list, tuple)) and 0 < len(known) < p.shape[1]:
        p = p[:, :len(known)]   # the estimates; the rest of the controller's state (filters, gains) is not drawn
    n = p.shape[1]
    names = _names(result.metadata or {}, "parameter_names", [f"p{j + 1}" for j in range(n)])
    # plain text: parameter names such as "m_b" or "Ixx1" are not mathtext
    labels = [str(s).replace("$", "") for s in names]
    numbered = any(len(s) > _LABEL_MAX for s in labels)
    if numbered:   # a minimal set's combinations (TIAGo's run to 80 characters) would crowd out the axes
        labels = [f"p{j + 1}" for j in range(n)]
    fig = _fig_lines(result, p, labels, "Estimated parameters",
                     r"$\hat p$ [SI units]", empty="no parameter adaptation", zero_line=False)
    legend = fig.axes[0].get_legend()
    if legend is not None:
        legend.set_title(r"$\hat p$ (names: metadata.json parameter_names)" if numbered else r"$\hat p$",
                         prop={"size": "small"} if numbered else None)
    return fig


def _fig_contact(result: SimResult) -> Figure:
    """What a contact plant recorded (:mod:`mobman.plants.mujoco`): slip, the rolling
    constraint's violation, the wheel loads and the base's tilt."""
    ex = result.extras
    t = np.asarray(result.t, dtype=float)
    fig, axes = _figure(2, 2, size=(11, 6.5))
    ax = axes[0, 0]
    slip = np.asarray(ex["slip"], dtype=float).reshape(-1, 4)
    for j, lab in enumerate(("right, longitudinal", "right, lateral", "left, longitudinal", "left, lateral")):
        ax.plot(t, slip[:, j], lw=1, label=lab)
    ax.legend(loc="best", fontsize="x-small")
    _finish(ax, ylabel="slip speed [m/s]")
    ax = axes[0, 1]
    ax.semilogy(t, np.maximum(np.asarray(ex["constraint"], dtype=float), 1e-12), lw=1)
    _finish(ax, ylabel=r"$|A(q)\,\dot q|$ [m/s]")
    ax = axes[1, 0]
    load = np.asarray(ex["wheel_load"], dtype=float).reshape(-1, 2)
    ax.plot(t, load[:, 0], lw=1, label="right")
    ax.plot(t, load[:, 1], lw=1, label="left")
    ax.legend(loc="best", fontsize="x-small")
    _finish(ax, ylabel="wheel load [N]")
    ax = axes[1, 1]
    rp = np.asarray(ex["roll_pitch"], dtype=float).reshape(-1, 2)
    ax.plot(t, rp[:, 0], lw=1, label="roll")
    ax.plot(t, rp[:, 1], lw=1, label="pitch")
    ax.legend(loc="best", fontsize="x-small")
    _finish(ax, ylabel="base tilt [rad]")
    _title(fig, "Contact: slip, rolling constraint, wheel loads, tilt", result)
    return fig


# --------------------------------------------------------------------------------------
# figure sets
# --------------------------------------------------------------------------------------

def plot_case(result: SimResult, out_dir: str | Path, *, formats: Sequence[str] = ("png",),
              prefix: str = "") -> list[Path]:
    """Write the task-space figure set (thesis chapter 5) of a run.

    Parameters
    ----------
    result : SimResult
        The run.
    out_dir : str or Path
        Output folder (created if missing).
    formats : sequence of str
        File formats, any of ``"png"``, ``"pdf"``, ``"svg"``.
    prefix : str
        Prepended to every file name.

    Returns
    -------
    list of Path
        The files written: ``ee_x``, ``ee_y``, ``ee_z``, ``ee_error``, ``xy_path``,
        ``path_3d``, ``base_velocity``, ``eta``, ``eta_error``, ``p_hat`` and ``torques``,
        and ``contact`` for a plant that records slip (MuJoCo), each in every format.
    """
    out_dir = Path(out_dir)
    formats = _check_formats(formats)
    eta = np.asarray(result.eta, dtype=float)
    eta_c = np.asarray(result.eta_c, dtype=float)
    eta_labels = _eta_labels(result)
    builders = {
        "ee_x": lambda: _fig_ee_component(result, 0),
        "ee_y": lambda: _fig_ee_component(result, 1),
        "ee_z": lambda: _fig_ee_component(result, 2),
        "ee_error": lambda: _fig_ee_error(result),
        "xy_path": lambda: _fig_xy_path(result),
        "path_3d": lambda: _fig_path_3d(result),
        "base_velocity": lambda: _fig_base_velocity(result),
        "eta": lambda: _fig_components(result, eta, eta_c, eta_labels,
                                       r"Velocities $\eta$ and commanded $\eta_c$",
                                       desired_name="commanded"),
        "eta_error": lambda: _fig_lines(result, eta - eta_c, [f"${n}$" for n, _ in eta_labels],
                                        r"Velocity tracking error $\eta - \eta_c$",
                                        r"$\eta - \eta_c$ [rad/s, m/s]"),
        "p_hat": lambda: _fig_p_hat(result),
        "torques": lambda: _fig_torques(result),
    }
    if "slip" in getattr(result, "extras", {}):
        builders["contact"] = lambda: _fig_contact(result)
    return _write_all(builders, out_dir, formats, prefix)


def plot_mbc(result: SimResult, out_dir: str | Path, *, formats: Sequence[str] = ("png",),
             prefix: str = "") -> list[Path]:
    """Write the joint-space figure set (thesis chapter 4) of a model-based run.

    Parameters
    ----------
    result : SimResult
        The run; ``zeta``/``zeta_d`` are the tracking coordinates
        [y, theta_b, theta_1..theta_n].
    out_dir : str or Path
        Output folder (created if missing).
    formats : sequence of str
        File formats, any of ``"png"``, ``"pdf"``, ``"svg"``.
    prefix : str
        Prepended to every file name.

    Returns
    -------
    list of Path
        The files written: ``joint_positions``, ``tracking_error``, ``torques`` and
        ``joint_velocities``, each in every format.
    """
    out_dir = Path(out_dir)
    formats = _check_formats(formats)
    zeta = np.asarray(result.zeta, dtype=float)
    zeta_d = np.asarray(result.zeta_d, dtype=float)
    zl = _zeta_labels(zeta.shape[1])
    eta = np.asarray(result.eta, dtype=float)
    builders = {
        "joint_positions": lambda: _fig_components(result, zeta, zeta_d, zl,
                                                   r"Tracking coordinates $\zeta$ and reference $\zeta_d$",
                                                   desired_name="desired", empty="no tracking coordinates"),
        "tracking_error": lambda: _fig_lines(result, zeta - zeta_d, [f"${n}$ [{u}]" for n, u in zl],
                                             r"Tracking error $\zeta - \zeta_d$",
                                             r"$\zeta - \zeta_d$ [m, rad]",
                                             empty="no tracking coordinates"),
        "torques": lambda: _fig_torques(result),
        "joint_velocities": lambda: _fig_components(result, eta, None, _eta_labels(result),
                                                    r"Velocities $\eta$"),
    }
    return _write_all(builders, out_dir, formats, prefix)


def plot_result(result: SimResult, out_dir: str | Path, formats: Sequence[str] = ("png",), *,
                prefix: str = "") -> list[Path]:
    """Write the figure set that fits ``result``.

    :func:`plot_mbc` for a model-based run (see :func:`is_model_based`), else
    :func:`plot_case`. Returns the files written.
    """
    plot = plot_mbc if is_model_based(result) else plot_case
    with warnings.catch_warnings():   # flat or one-sample data (a run that stopped at once): no noise
        warnings.filterwarnings("ignore", category=UserWarning, module="matplotlib")
        return plot(result, out_dir, formats=formats, prefix=prefix)


def _write_all(builders: dict[str, Any], out_dir: Path, formats: tuple[str, ...],
               prefix: str) -> list[Path]:
    from mobman.viz.figure_axes import time_axes, write_time_axes

    paths: list[Path] = []
    axes: dict[str, list[list[float]]] = {}
    for name, build in builders.items():
        fig = build()
        try:
            paths += _save(fig, out_dir, name, formats, prefix)
            axes[name] = time_axes(fig, name)   # the layout of the saved files (for the report's links)
        finally:
            fig.clear()
    write_time_axes(out_dir, axes, prefix)
    return paths
