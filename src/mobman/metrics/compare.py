"""Compare runs: overlays of the key signals and a metrics table (Markdown and CSV).

An item is a run folder (written by ``mobman run``) or a scenario (built-in name or TOML
path) with optional overrides, written ``case1@controller.K1=250@sim.t_final=5``.
Scenarios are run first (into ``OUT/runs/``). :func:`m4_items` builds the comparison that
ERRATA M4 asks for: the thesis ran its model-based controller (chapter 4) and its adaptive
controller (chapter 5) on different robots with different references; here both kinds of
torque level run on the chapter-5 robot and case 1's reference, with exact parameters
and with parameters 30 % off.
"""

from __future__ import annotations

import csv
import io
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from mobman._io import atomic_write_bytes, atomic_write_text
from mobman.runner import CONTROLLER_CHOICES
from mobman.scenarios.fields import parse_assignment, parse_value  # noqa: F401  (re-exported)
from mobman.sim.result import SimResult

__all__ = ["Item", "ItemSpec", "parse_assignment", "parse_item", "resolve", "compare", "metrics_rows",
           "rows_to_markdown", "rows_to_csv", "plot_overlays", "m4_items", "M4_MISMATCH", "M4_PREAMBLE", "COLUMNS"]

#: Relative parameter error of the M4 comparison's mismatched runs.
M4_MISMATCH = 0.3


@dataclass
class ItemSpec:
    """What to compare: a run folder, or a scenario and overrides, under a label."""

    target: str
    overrides: dict[str, Any] = field(default_factory=dict)
    label: str | None = None
    scenario: Any = None            # a ready Scenario (used instead of target when given)
    note: str = ""
    controller: str = "seed"        # "seed" or "improved" (run_scenario's controller choice)

    def name(self) -> str:
        """The label, or one made of the target and the overrides."""
        if self.label:
            return self.label
        base = Path(self.target).name if Path(self.target).is_dir() else Path(self.target).stem \
            if self.target.endswith(".toml") else self.target
        if self.controller != "seed":
            base += f" ({self.controller})"
        if not self.overrides:
            return base
        return base + " [" + ", ".join(f"{k}={_short(v)}" for k, v in self.overrides.items()) + "]"


@dataclass
class Item:
    """A run taking part in a comparison."""

    label: str
    result: SimResult
    metrics: dict[str, Any]
    source: str
    folder: Path | None = None
    note: str = ""


def _short(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, list):
        return "[" + ",".join(_short(x) for x in v) + "]"
    return str(v)


# ------------------------------------------------------------------------ parsing
def parse_item(text: str) -> ItemSpec:
    """``"case1@controller.K1=250@sim.t_final=5"`` -> ItemSpec (a plain name or folder has no ``@``).

    ``@improved`` (or ``@seed``) picks the controller of the scenario's [improved] table
    (or its [controller] table, the default), as ``mobman run --controller`` does.
    """
    if not text or text.startswith("@"):
        raise ValueError(f"item {text!r}: expected a run folder or a scenario, optionally followed by @KEY=VALUE")
    if Path(text).exists():
        return ItemSpec(text)
    target, *assignments = text.split("@")
    controller = "seed"
    overrides = {}
    for a in assignments:
        if a in CONTROLLER_CHOICES:
            controller = a
        else:
            key, value = parse_assignment(a)
            overrides[key] = value
    return ItemSpec(target, overrides, controller=controller)


# ------------------------------------------------------------------------ running
def _slug(text: str) -> str:
    s = re.sub(r"[^0-9A-Za-z._=-]+", "_", text).strip("_")
    return s[:80] or "run"


def resolve(spec: ItemSpec, runs_dir: Path | None, *, common: dict[str, Any] | None = None,
            progress: Callable[[str, float], Any] | None = None) -> Item:
    """Load a run folder, or run a scenario (with ``common`` and its own overrides) into ``runs_dir``.

    ``progress(label, t_final)`` may return a callback for simulate's ``progress``.
    """
    from mobman.metrics.performance import compute_metrics

    label = spec.name()
    path = Path(spec.target)
    if spec.scenario is None and path.is_dir():
        if not (path / "result.npz").is_file():
            raise ValueError(f"item {spec.target!r}: a folder without result.npz (not a run folder)")
        if spec.overrides or spec.controller != "seed":
            raise ValueError(f"item {spec.target!r}: overrides apply to scenarios, not to saved runs")
        result = SimResult.load(path)
        mfile = path / "metrics.json"
        metrics = json.loads(mfile.read_text()) if mfile.is_file() else compute_metrics(result)
        if not isinstance(metrics.get("verdict"), dict):   # a run folder written before verdicts
            from mobman.metrics.verdict import verdict_of

            metrics["verdict"] = verdict_of(result).to_dict()
        return Item(label, result, metrics, f"run folder {path}", path, spec.note)
    from mobman.runner import run_scenario
    from mobman.scenarios import load_scenario

    scn = spec.scenario if spec.scenario is not None else load_scenario(spec.target)
    overrides = {**(common or {}), **spec.overrides}
    if overrides:
        scn = scn.with_overrides(overrides)
    folder = None if runs_dir is None else Path(runs_dir) / _slug(label)
    t_final = float(scn.data.get("sim", {}).get("t_final", 1.0))
    cb = progress(label, t_final) if progress is not None else None
    try:
        result, metrics = run_scenario(scn, folder, controller=spec.controller, figures=False,
                                       progress=getattr(cb, "to", cb))
    finally:
        if hasattr(cb, "close"):
            cb.close()
    src = f"scenario {scn.name}" + (" with the improved controller" if spec.controller == "improved" else "") + (f" with {', '.join(f'{k}={_short(v)}' for k, v in overrides.items())}"
                                    if overrides else "")
    return Item(label, result, metrics, src, folder, spec.note)


# ------------------------------------------------------------------------ table
#: Columns of the metrics table: (header, function of (Item) -> value).
def _get(d: dict | None, *keys: str) -> Any:
    for k in keys:
        if not isinstance(d, dict):
            return None
        d = d.get(k)
    return d


def _reason_kinds(reasons: Any) -> str:
    """``"lost; chattering (right wheel)"``: a verdict's reasons by kind (and what they concern)."""
    out = []
    for r in reasons or []:
        if isinstance(r, dict):
            out.append(str(r.get("kind")) + (f" ({r['name']})" if r.get("name") else ""))
    return "; ".join(dict.fromkeys(out))


COLUMNS: list[tuple[str, Callable[[Item], Any]]] = [
    ("run", lambda it: it.label),
    ("controller", lambda it: _get(it.result.metadata, "controller", "kind")),
    ("status", lambda it: it.result.status),
    ("verdict", lambda it: _get(it.metrics, "verdict", "result")),
    ("verdict reasons", lambda it: _reason_kinds(_get(it.metrics, "verdict", "reasons"))),
    ("EE err max after 2 s [m]", lambda it: _get(it.metrics, "ee_error", "max_after", "2")),
    ("EE err max after 5 s [m]", lambda it: _get(it.metrics, "ee_error", "max_after", "5")),
    ("EE err final [m]", lambda it: _get(it.metrics, "ee_error", "final")),
    ("EE err RMS [m]", lambda it: _get(it.metrics, "ee_error", "rms")),
    ("base vel err max after 5 s [m/s]", lambda it: _get(it.metrics, "base_velocity_error", "max_after", "5")),
    ("eta err max after 2 s", lambda it: _get(it.metrics, "eta_error", "max_after", "2")),
    ("eta err final", lambda it: _get(it.metrics, "eta_error", "final")),
    ("zeta err final", lambda it: _get(it.metrics, "zeta_error", "final")),
    ("torque peak [N m]", lambda it: _get(it.metrics, "torque", "peak")),
    ("torque TV [N m]", lambda it: _get(it.metrics, "torque", "total_variation")),
    ("wall time [s]", lambda it: it.result.wall_time),
]


#: Columns left out of the Markdown table (they stay in the CSV): wall times depend on the machine and load.
MARKDOWN_SKIP = ("wall time [s]",)


def metrics_rows(items: Sequence[Item]) -> tuple[list[str], list[list[Any]]]:
    """Header and rows of the metrics table; columns that are empty for every item are left out."""
    values = [[f(it) for _, f in COLUMNS] for it in items]
    keep = [j for j, (h, _) in enumerate(COLUMNS)
            if j == 0 or any(v[j] not in (None, "") for v in values)]
    return [COLUMNS[j][0] for j in keep], [[v[j] for j in keep] for v in values]


def _cell(x: Any) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        if not np.isfinite(x):
            return "-"
        return f"{x:.3g}" if abs(x) >= 1e-3 or x == 0 else f"{x:.2e}"
    return str(x)


def rows_to_markdown(header: list[str], rows: list[list[Any]]) -> str:
    """A Markdown table."""
    esc = [h.replace("|", "\\|") for h in header]
    lines = ["| " + " | ".join(esc) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for r in rows:
        lines.append("| " + " | ".join(_cell(c).replace("|", "\\|") for c in r) + " |")
    return "\n".join(lines) + "\n"


def rows_to_csv(header: list[str], rows: list[list[Any]]) -> str:
    """CSV text (full precision, empty cells for missing values)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        w.writerow(["" if c is None else (repr(c) if isinstance(c, float) else c) for c in r])
    return buf.getvalue()


# ------------------------------------------------------------------------ figures
def _norm(a: np.ndarray, d: np.ndarray) -> np.ndarray | None:
    from mobman.metrics.errors import error_norm

    return error_norm(a, d)


def plot_overlays(items: Sequence[Item], out_dir: str | Path, *, formats: Sequence[str] = ("png",),
                  prefix: str = "compare_") -> list[Path]:
    """Overlay figures: EE error (linear and log), EE path, base velocity error, velocity error, torques."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    out_dir = Path(out_dir)
    paths: list[Path] = []
    styles = ["-", "--", "-.", ":"]

    def style(i: int) -> dict:
        return dict(color=f"C{i % 10}", ls=styles[(i // 10) % 4], lw=1.5)

    def save(fig: Figure, name: str) -> None:
        for fmt in formats:
            buf = io.BytesIO()
            fig.savefig(buf, format=fmt, dpi=120)
            p = out_dir / f"{prefix}{name}.{fmt}"
            atomic_write_bytes(p, buf.getvalue())
            paths.append(p)
        fig.clear()

    def new(nrows: int = 1, ncols: int = 1, size=(7.5, 4.4)):
        fig = Figure(figsize=size, dpi=120, layout="constrained")
        FigureCanvasAgg(fig)
        return fig, fig.subplots(nrows, ncols, squeeze=False)

    def signal_fig(name: str, title: str, ylabel: str, get: Callable[[Item], np.ndarray | None]) -> None:
        series = [(i, it, get(it)) for i, it in enumerate(items)]
        series = [(i, it, s) for i, it, s in series if s is not None and np.isfinite(s).any()]
        if not series:
            return
        fig, axes = new(1, 2, size=(11.0, 4.2))
        for i, it, s in series:
            axes[0, 0].plot(it.result.t, s, label=it.label, **style(i))
            pos = np.where(s > 0, s, np.nan)
            axes[0, 1].semilogy(it.result.t, pos, **style(i))
        for ax, yl in zip(axes[0], (ylabel, ylabel + " (log)")):
            ax.set_xlabel("t [s]")
            ax.set_ylabel(yl)
            ax.grid(True, alpha=0.4)
        axes[0, 0].legend(fontsize="x-small", loc="best")
        fig.suptitle(title)
        save(fig, name)

    signal_fig("ee_error", "End-effector error |p_EE - p_EE,d|", "[m]",
               lambda it: _norm(it.result.ee, it.result.ee_d))
    signal_fig("base_velocity_error", "Base velocity error", "[m/s]",
               lambda it: _norm(it.result.base_vel, it.result.base_vel_d))
    signal_fig("eta_error", "Velocity error |eta - eta_c| (kinematic-level runs)", "[rad/s, m/s]",
               lambda it: None if not np.any(it.result.eta_c) else _norm(it.result.eta, it.result.eta_c))
    signal_fig("zeta_error", "Joint-space error |zeta - zeta_d| (model-based runs)", "[m, rad]",
               lambda it: _norm(it.result.zeta, it.result.zeta_d) if np.asarray(it.result.zeta).shape[1] else None)

    # EE paths in the plane
    fig, axes = new(size=(6.8, 6.0))
    ax = axes[0, 0]
    drawn_refs: list[np.ndarray] = []
    for i, it in enumerate(items):
        ee, ee_d = it.result.ee, it.result.ee_d
        ax.plot(ee[:, 0], ee[:, 1], label=it.label, **style(i))
        ok = np.isfinite(ee_d[:, :2]).all(axis=1)
        if ok.any() and not any(r.shape == ee_d[ok, :2].shape and np.allclose(r, ee_d[ok, :2]) for r in drawn_refs):
            ax.plot(ee_d[ok, 0], ee_d[ok, 1], color="k", lw=1.0, ls="--",
                    label="reference" if not drawn_refs else f"reference ({it.label})")
            drawn_refs.append(ee_d[ok, :2])
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.4)
    ax.legend(fontsize="x-small", loc="best")
    fig.suptitle("End-effector paths in the XY plane")
    save(fig, "xy_path")

    # torques, one panel per actuator
    width = max(np.asarray(it.result.tau).shape[1] for it in items)
    if width:
        ncols = 2 if width > 1 else 1
        nrows = int(np.ceil(width / ncols))
        fig, axes = new(nrows, ncols, size=(11.0, 2.6 * nrows + 0.8))
        names = ["tau_R", "tau_L"] + [f"tau_{j}" for j in range(1, width - 1)]
        for j in range(nrows * ncols):
            ax = axes.ravel()[j]
            if j >= width:
                ax.set_visible(False)
                continue
            for i, it in enumerate(items):
                tau = np.asarray(it.result.tau)
                if tau.shape[1] > j:
                    ax.plot(it.result.t, tau[:, j], label=it.label, **style(i))
            ax.set_ylabel(f"{names[j]} [N m]")
            ax.set_xlabel("t [s]")
            ax.grid(True, alpha=0.4)
        axes[0, 0].legend(fontsize="x-small", loc="best")
        fig.suptitle("Actuator torques")
        save(fig, "torques")
    return paths


# ------------------------------------------------------------------------ comparison
def compare(items: Sequence[Item], out_dir: str | Path, *, formats: Sequence[str] = ("png",),
            title: str = "Comparison", preamble: str = "") -> dict[str, Path]:
    """Write ``comparison.md``, ``comparison.csv``, ``comparison.json`` and the overlay figures.

    Returns
    -------
    dict
        "markdown", "csv", "json" -> path, and "figures" -> list of paths.
    """
    if not items:
        raise ValueError("compare: nothing to compare")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    header, rows = metrics_rows(items)
    keep = [j for j, h in enumerate(header) if h not in MARKDOWN_SKIP]
    md = [f"# {title}\n"]
    if preamble:
        md.append(preamble.strip() + "\n")
    md.append(rows_to_markdown([header[j] for j in keep], [[r[j] for j in keep] for r in rows]))
    md.append("\nSources:\n")
    md += [f"- {it.label}: {it.source}" + (f" ({it.note})" if it.note else "") for it in items]
    md.append("\nThe verdict is mobman.metrics.verdict's (tracking: completed, EE error after `after` within `ee_tol`, "
              "inside the joint ranges, no chattering at a limit, within the velocity and effort limits; "
              "see the user guide, 'Verdicts'); its figures are in comparison.json.\n")
    md.append("Errors are Euclidean norms; `max after T` is the largest error over t >= T; eta errors are in "
              "rad/s (wheel and joint rates); TV is the total variation of the torques; wall times are in "
              "comparison.csv.\n")
    paths = {"markdown": out / "comparison.md", "csv": out / "comparison.csv", "json": out / "comparison.json"}
    atomic_write_text(paths["markdown"], "\n".join(md))
    atomic_write_text(paths["csv"], rows_to_csv(header, rows))
    atomic_write_text(paths["json"], json.dumps(
        [{"label": it.label, "source": it.source, "note": it.note, "metrics": it.metrics} for it in items],
        indent=2))
    figs = plot_overlays(items, out, formats=formats)
    return {**paths, "figures": figs}


# ------------------------------------------------------------------------ ERRATA M4
def m4_items(base: str = "case1", mismatch: float = M4_MISMATCH) -> list[ItemSpec]:
    """The ERRATA M4 comparison on the chapter-5 robot and the reference of ``base``.

    The chapter-4 computed-torque controller (:class:`~mobman.control.ComputedTorqueController`)
    tracks joint-space coordinates zeta = [y, theta_b, theta_1, theta_2] and has no way to
    take case 1's end-effector reference. Its model-based counterpart on that reference is
    :class:`~mobman.control.KnownParameterController`: the same backstepping kinematic
    level as the adaptive controller and a computed-torque level with the model's
    parameters, exact or off by ``mismatch``. The adaptive controller runs with its seed
    start (p_hat(0) = 0), started at the exact parameters, and started ``mismatch`` off.
    Two more rows run the chapter-4 law itself on the chapter-5 robot with the chapter-4
    zeta reference (scenario ``mbc-5dof``), exact and mismatched, so that it is seen on
    this robot too.
    """
    from mobman.model import Model
    from mobman.scenarios import load_scenario, scenario_from_data

    seed = load_scenario(base)
    data = json.loads(json.dumps(seed.data))
    data.pop("improved", None)
    ctrl = data["controller"]
    if ctrl.get("kind") != "backstepping_adaptive":
        raise ValueError(f"m4: scenario {base!r} must use the adaptive controller, not {ctrl.get('kind')!r}")
    plant = Model(seed.robot(), velocities=data.get("model", {}).get("velocities", "wheels"))
    p_true = plant.parameter_vector(ctrl.get("parameter_set", "minimal"))
    pct = f"{100 * mismatch:g} %"
    specs = [ItemSpec(base, label="adaptive, p_hat(0) = 0", note="estimated from zero (seed)")]
    for p0, label, note in ((p_true, "adaptive, p_hat(0) exact", "estimates start at the true values"),
                            (p_true * (1 + mismatch), f"adaptive, p_hat(0) +{pct}",
                             f"estimates start {pct} too large")):
        specs.append(ItemSpec(base, {"controller.p_hat0": [float(v) for v in p0]}, label=label, note=note))
    known = {k: v for k, v in ctrl.items() if k in ("rows", "inverse", "damping", "K", "K1")}
    for mm, label, note in ((0.0, "model-based (known parameters), exact", "exact model"),
                            (mismatch, f"model-based (known parameters), +{pct}", f"every parameter {pct} too large")):
        d = json.loads(json.dumps(data))
        d["name"] = f"{base}-known"
        d["summary"] = f"{base} with the known-parameter (computed-torque) torque level"
        d["controller"] = {"kind": "backstepping_known", **known, "mismatch": mm}
        specs.append(ItemSpec(base, label=label, note=note, scenario=scenario_from_data(d, f"<{d['name']}>")))
    for mm, label, note in ((0.0, "chapter-4 computed torque on mbc-5dof, exact", "zeta reference, exact model"),
                            (mismatch, f"chapter-4 computed torque on mbc-5dof, +{pct}",
                             f"zeta reference, every parameter {pct} too large")):
        specs.append(ItemSpec("mbc-5dof", {"controller.mismatch": mm} if mm else {}, label=label, note=note))
    return specs


M4_PREAMBLE = """\
ERRATA M4: the thesis ran its model-based controller (chapter 4) and its adaptive controller
(chapter 5) on different robots with different references. Here both kinds of torque level run
on the chapter-5 robot (Table 5.2) and case 1's reference. The chapter-4 computed-torque law
(ComputedTorqueController) tracks joint coordinates zeta = [y, theta_b, theta_1, theta_2] and
cannot take case 1's end-effector reference, so on case 1 its model-based counterpart is the
known-parameter controller (KnownParameterController, Eq. 3.31): the same backstepping
kinematic level as the adaptive controller (DLS, k = 1.01, K = 2.6) and the torque
Mbar eta_c_dot + Cbar eta_c + Gbar - K1 (eta - eta_c) computed with the model's parameters,
exact or mismatched. The adaptive law computes Y p_hat - K1 (eta - eta_c) = the same torque
with estimates p_hat in place of the parameters: the two differ only in where the
parameters come from. The last two rows run the chapter-4 law itself on the chapter-5 robot
with the chapter-4 zeta reference (scenario mbc-5dof); their error is in zeta and is not
comparable with the end-effector rows."""
