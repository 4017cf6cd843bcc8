"""Summary figures of a sweep: metric distributions, and the metric over a one- or two-axis grid."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from mobman._io import atomic_write_bytes

__all__ = ["plot_sweep"]

_DPI = 120


def _save(fig: Figure, path: Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=_DPI)
    atomic_write_bytes(path, buf.getvalue())
    return path


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)


def _log_axis(x: np.ndarray) -> bool:
    x = x[np.isfinite(x)]
    return x.size > 1 and np.all(x > 0) and x.max() / x.min() > 100


def plot_sweep(table: Any, spec: Any, out_dir: str | Path, *, metric: str) -> list[Path]:
    """Write the summary figures of a sweep table into ``out_dir``.

    - ``fig_distributions.png``: histograms of the summary metrics over the successful runs
      (log-spaced bins when a metric spans more than two decades);
    - with one grid axis, ``fig_grid_<metric>.png``: median and 5-95 % band of ``metric``
      against the axis; with two or more numeric axes, ``fig_heatmap_<metric>.png``: the
      median of ``metric`` over the first two axes;
    - ``fig_status.png`` when some runs did not succeed: their share per grid point.

    Parameters
    ----------
    table : pandas.DataFrame
        As returned by :func:`mobman.sweep.run_sweep`.
    spec : SweepSpec
    out_dir : path
    metric : str
        Column shown over the grid.

    Returns
    -------
    list of Path
    """
    from mobman.sweep.table import SUMMARY_METRICS

    out = Path(out_dir)
    written = []
    ok = table[table["status"] == "success"]
    cols = [c for c in dict.fromkeys([metric, *SUMMARY_METRICS])
            if c in table.columns and table[c].dtype.kind == "f" and np.isfinite(ok[c].to_numpy(float)).any()]
    if cols:
        n = len(cols)
        nc = min(3, n)
        nr = -(-n // nc)
        fig = Figure(figsize=(4.0 * nc, 3.0 * nr), layout="constrained")
        FigureCanvasAgg(fig)
        axes = np.atleast_1d(fig.subplots(nr, nc, squeeze=False)).ravel()
        for ax, c in zip(axes, cols):
            x = ok[c].to_numpy(float)
            x = x[np.isfinite(x)]
            if _log_axis(x):
                bins = np.geomspace(x.min(), x.max(), 30)
                ax.set_xscale("log")
            else:
                bins = 30
                ax.ticklabel_format(axis="x", style="sci", scilimits=(-2, 3))
            ax.hist(x, bins=bins, color="C0", alpha=0.8)
            ax.tick_params(axis="x", labelsize=8)
            ax.axvline(np.median(x), color="C3", ls="--", lw=1.2, label=f"median {np.median(x):.3g}")
            ax.set_xlabel(c)
            ax.set_ylabel("runs")
            ax.legend(fontsize=8)
        for ax in axes[n:]:
            ax.set_visible(False)
        fig.suptitle(f"{spec.scenario} ({spec.controller}): {len(ok)} of {len(table)} runs succeeded")
        written.append(_save(fig, out / "fig_distributions.png"))
    axes_f = [a.field for a in spec.grid if all(isinstance(v, (int, float)) for v in a.values)]
    if metric in table.columns and table[metric].dtype.kind == "f" and axes_f:
        if len(axes_f) == 1 or len(spec.grid) == 1:
            f = axes_f[0]
            g = table.assign(_m=table[metric].where(table["status"] == "success")).groupby(f)["_m"]
            xs = np.array(sorted(table[f].unique()), dtype=float)
            med = g.median().reindex(xs).to_numpy(float)
            lo = g.quantile(0.05).reindex(xs).to_numpy(float)
            hi = g.quantile(0.95).reindex(xs).to_numpy(float)
            fig = Figure(figsize=(6.4, 4.2), layout="constrained")
            FigureCanvasAgg(fig)
            ax = fig.subplots()
            ax.plot(xs, med, "o-", color="C0", label="median")
            if spec.samples:
                ax.fill_between(xs, lo, hi, color="C0", alpha=0.25, label="5-95 %")
            if _log_axis(med):
                ax.set_yscale("log")
            ax.set_xlabel(f)
            ax.set_ylabel(metric)
            ax.legend()
            ax.grid(alpha=0.3)
            written.append(_save(fig, out / f"fig_grid_{_safe(metric)}.png"))
        else:
            fx, fy = axes_f[0], axes_f[1]
            piv = (table.assign(_m=table[metric].where(table["status"] == "success"))
                   .pivot_table(index=fy, columns=fx, values="_m", aggfunc="median", dropna=False))
            z = piv.to_numpy(float)
            fig = Figure(figsize=(6.8, 5.0), layout="constrained")
            FigureCanvasAgg(fig)
            ax = fig.subplots()
            zz = np.log10(z) if _log_axis(z.ravel()) else z
            im = ax.imshow(zz, origin="lower", aspect="auto", cmap="viridis")
            ax.set_xticks(range(piv.shape[1]), [f"{v:.3g}" for v in piv.columns], rotation=45)
            ax.set_yticks(range(piv.shape[0]), [f"{v:.3g}" for v in piv.index])
            ax.set_xlabel(fx)
            ax.set_ylabel(fy)
            cb = fig.colorbar(im, ax=ax)
            cb.set_label(("log10 " if zz is not z else "") + f"median {metric}")
            for i in range(z.shape[0]):
                for j in range(z.shape[1]):
                    if np.isfinite(z[i, j]) and z.size <= 100:
                        ax.text(j, i, f"{z[i, j]:.2g}", ha="center", va="center", fontsize=7, color="w")
            written.append(_save(fig, out / f"fig_heatmap_{_safe(metric)}.png"))
    bad = table["status"] != "success"
    if bad.any():
        share = bad.groupby(table["grid_index"]).mean()
        fig = Figure(figsize=(6.4, 3.6), layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.subplots()
        ax.bar(share.index, share.to_numpy(), color="C3")
        ax.set_xlabel("grid point")
        ax.set_ylabel("share of runs not successful")
        ax.set_ylim(0, 1)
        written.append(_save(fig, out / "fig_status.png"))
    return written
