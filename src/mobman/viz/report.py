"""One self-contained HTML report of a run folder.

:func:`write_report` reads what ``mobman run`` wrote into a folder (``result.npz``,
``metadata.json``, ``metrics.json``, the figures) and writes ``report.html`` beside it:
first an interactive 3D view of the run (the robot's URDF meshes, or shapes from its
description; :mod:`mobman.viz.viewer`), then the thesis's claims beside the values this run
measured (for the seed's cases), the metrics, every figure (the time plots linked with the
3D view's timeline) and the scenario (robot, reference, initial state, gains, integrator).
Images are ``data:`` URIs and the scripts (three.js and the viewer) are inline: the page
loads nothing from elsewhere, so it opens in any browser with no server and no network,
and can be mailed as one file.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import json
import math
import tempfile
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from mobman._io import atomic_write_text
from mobman.sim.result import SimResult
from mobman.viz.figure_axes import read_time_axes
from mobman.viz.scene import DEFAULT_FPS, DEFAULT_MAX_TRIANGLES, build_scene
from mobman.viz.viewer import VIEWER_CSS, viewer_section

__all__ = ["write_report", "render_report", "FIGURE_ORDER", "REPORT_NAME"]

#: File name of the report inside the run folder.
REPORT_NAME = "report.html"

#: Figure names (file stems) in the order the report shows them; others follow by name.
FIGURE_ORDER = ("xy_path", "path_3d", "ee_x", "ee_y", "ee_z", "ee_error", "base_velocity", "eta", "eta_error",
                "p_hat", "torques", "joint_positions", "tracking_error", "joint_velocities")

_CAPTIONS = {
    "xy_path": "End-effector and base paths in the XY plane",
    "path_3d": "End-effector path in 3D",
    "ee_x": "End-effector x against its reference",
    "ee_y": "End-effector y against its reference",
    "ee_z": "End-effector z against its reference",
    "ee_error": "End-effector tracking error",
    "base_velocity": "Base velocity against its reference",
    "eta": "Velocities eta and the kinematic level's command eta_c",
    "eta_error": "Velocity tracking error eta - eta_c",
    "p_hat": "Parameter estimates",
    "torques": "Actuator torques",
    "joint_positions": "Tracking coordinates zeta against zeta_d",
    "tracking_error": "Tracking error zeta - zeta_d",
    "joint_velocities": "Velocities eta",
}

_CSS = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; margin: 0; color: #1d2125;
       background: #fafafa; }
main { max-width: 1240px; margin: 0 auto; padding: 16px 20px 40px; }
h1 { font-size: 1.6em; margin: 0.4em 0 0.1em; }
h2 { font-size: 1.25em; margin-top: 1.6em; border-bottom: 1px solid #ccd; padding-bottom: 0.2em; }
h3 { font-size: 1.05em; margin: 1.1em 0 0.4em; }
.sub { color: #555; margin: 0 0 0.8em; }
.status-success { color: #17692b; font-weight: 600; }
.status-diverged, .status-failed { color: #a11; font-weight: 600; }
table { border-collapse: collapse; margin: 0.4em 0 0.8em; background: #fff; font-size: 0.92em; }
th, td { border: 1px solid #d6d8dc; padding: 4px 8px; text-align: left; vertical-align: top; }
th { background: #eef0f4; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
code, pre { font-family: "SFMono-Regular", Menlo, Consolas, monospace; font-size: 0.9em; }
pre { background: #fff; border: 1px solid #d6d8dc; padding: 8px; overflow-x: auto; }
.grid { display: grid; grid-template-columns: repeat(auto-fill, minmax(380px, 1fr)); gap: 14px; }
figure { margin: 0; background: #fff; border: 1px solid #d6d8dc; padding: 6px; }
figure img { width: 100%; height: auto; display: block; }
figcaption { font-size: 0.88em; color: #444; padding: 4px 2px 0; }
.anim img { max-width: 100%; height: auto; }
.note { background: #fff8e1; border: 1px solid #f0d98c; padding: 6px 10px; }
.cols { display: flex; flex-wrap: wrap; gap: 24px; }
footer { margin-top: 2em; color: #666; font-size: 0.85em; }
"""


def _e(x: Any) -> str:
    return html.escape(str(x), quote=True)


def _num(x: Any, digits: int = 4) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return str(x)
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    try:
        v = float(x)
    except (TypeError, ValueError):
        return _e(x)
    if not math.isfinite(v):
        return "-"
    return f"{v:.{digits}g}"


def _compact(x: Any) -> str:
    """A gain or vector in a short form: a scalar, a diagonal, or the full nesting."""
    a = np.asarray(x) if isinstance(x, (list, tuple)) else None
    if a is not None and a.dtype.kind in "if":
        if a.ndim == 2 and a.shape[0] == a.shape[1] and np.allclose(a, np.diag(np.diag(a))):
            d = np.diag(a)
            return f"{_num(d[0])} I ({a.shape[0]}x{a.shape[0]})" if np.allclose(d, d[0]) else \
                "diag(" + ", ".join(_num(v) for v in d) + ")"
        if a.ndim == 1:
            return "[" + ", ".join(_num(v) for v in a) + "]"
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(_compact(v) for v in x) + "]"
    if isinstance(x, dict):
        return ", ".join(f"{k} = {_compact(v)}" for k, v in x.items())
    if isinstance(x, float):
        return _num(x, 6)
    return str(x)


def _table(header: Iterable[str], rows: Iterable[Iterable[Any]], numeric: Iterable[int] = ()) -> str:
    numeric = set(numeric)
    out = ["<table>", "<tr>" + "".join(f"<th>{_e(h)}</th>" for h in header) + "</tr>"]
    for row in rows:
        cells = []
        for j, c in enumerate(row):
            cls = ' class="num"' if j in numeric else ""
            cells.append(f"<td{cls}>{c if isinstance(c, _Raw) else _e(c)}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


class _Raw(str):
    """Already escaped HTML."""


def _data_uri(data: bytes, mime: str) -> str:
    return f"data:{mime};base64," + base64.b64encode(data).decode("ascii")


# ----------------------------------------------------------------------------- sections
def _scenario_section(result: SimResult) -> str:
    meta = result.metadata or {}
    data = meta.get("scenario_data") or {}
    parts = ["<h2 id=\"scenario\">Scenario</h2>"]
    summary = data.get("summary")
    if summary:
        parts.append(f"<p>{_e(summary)}</p>")
    robot = meta.get("robot") or {}
    cols = []
    if robot:
        base = robot.get("base", {})
        rows = [("robot", robot.get("name", "-")), ("velocities (eta)", meta.get("velocities", "-")),
                ("wheel radius R [m]", _num(base.get("wheel_radius"))),
                ("half track D [m]", _num(base.get("half_track"))),
                ("base mass [kg]", _num(base.get("mass"))), ("base yaw inertia [kg m^2]", _num(base.get("yaw_inertia"))),
                ("base CoM [m]", _compact(base.get("com", []))),
                ("wheel spin inertia [kg m^2]", _num(base.get("wheel_inertia"))),
                ("mount xyz [m] / rpy [rad]", f"{_compact(robot.get('mount_xyz', []))} / "
                                              f"{_compact(robot.get('mount_rpy', []))}"),
                ("end effector in last link [m]", _compact(robot.get("ee_xyz", []))),
                ("gravity [m/s^2]", _num(robot.get("gravity")))]
        cols.append("<div><h3>Robot</h3>" + _table(("quantity", "value"), rows) + "</div>")
        links = robot.get("links", [])
        if links:
            lrows = [(ln.get("name", f"link{i + 1}"), _num(ln.get("mass")), _compact(ln.get("com", [])),
                      _compact(ln.get("inertia", [])), _compact(ln.get("origin_xyz", [])),
                      _compact(ln.get("origin_rpy", [])), _compact(ln.get("axis", [])),
                      str(ln.get("joint", "revolute")))
                     for i, ln in enumerate(links)]
            cols.append("<div><h3>Links</h3>" + _table(("link", "mass [kg]", "CoM [m]", "inertia [kg m^2]",
                                                        "origin xyz [m]", "origin rpy [rad]", "axis", "joint"), lrows)
                        + "</div>")
    parts.append('<div class="cols">' + "".join(cols) + "</div>")
    cols = []
    ref = data.get("reference") or {}
    if ref:
        rrows = [(k, _Raw(f"<code>{_e(_compact(v) if not isinstance(v, str) else v)}</code>"))
                 for k, v in ref.items()]
        cols.append("<div><h3>Reference (expressions of t)</h3>" + _table(("coordinate", "desired"), rrows) + "</div>")
    init = data.get("initial") or {}
    if init:
        irows = [("q(0) = [x, y, theta_b, theta_1..]", _compact(init.get("q", []))),
                 ("eta(0)", _compact(init.get("eta", [])))]
        cols.append("<div><h3>Initial state</h3>" + _table(("", "value"), irows) + "</div>")
    parts.append('<div class="cols">' + "".join(cols) + "</div>")
    cols = []
    improved = meta.get("controller_choice") == "improved"
    ctrl = (data.get("improved") if improved else data.get("controller")) or {}
    as_run = meta.get("controller") or {}
    if ctrl or as_run:
        crow = [(k, _compact(v)) for k, v in ctrl.items()]
        shown = set(ctrl)
        crow += [(f"{k} (as run)", _compact(v)) for k, v in as_run.items()
                 if k not in shown and k != "kind" and v not in (None, False, 0.0, [], "")]
        head = "Controller and gains" + (" (improved: the [improved] table)" if improved else "")
        cols.append(f"<div><h3>{_e(head)}</h3>" + _table(("gain / option", "value"), crow) + "</div>")
    integ = meta.get("integrator") or {}
    if integ:
        grows = [(k, _compact(v) if v is not None else "-") for k, v in integ.items()]
        grows.append(("t_final [s]", _num(meta.get("t_final"))))
        cols.append("<div><h3>Integrator</h3>" + _table(("setting", "value"), grows) + "</div>")
    effects = meta.get("effects") or {}
    if effects:
        cols.append("<div><h3>Disturbance, noise, actuators</h3>" +
                    _table(("effect", "setting"), [(k, _compact(v)) for k, v in effects.items()]) + "</div>")
    parts.append('<div class="cols">' + "".join(cols) + "</div>")
    if data:
        try:
            import tomli_w

            text = tomli_w.dumps(_plain(data))
        except (TypeError, ValueError):
            text = json.dumps(data, indent=2, default=str)
        parts.append("<details><summary>Scenario file as run (TOML)</summary><pre>" + _e(text) + "</pre></details>")
    return "\n".join(parts)


def _plain(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items() if v is not None}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


def _seed_differences(result: SimResult) -> list[str]:
    """Dotted keys in which the run's scenario differs from the built-in of the same name."""
    from mobman.scenarios import load_scenario

    meta = result.metadata or {}
    name, data = meta.get("scenario"), meta.get("scenario_data")
    if not name or not isinstance(data, dict):
        return []
    try:
        seed = json.loads(json.dumps(load_scenario(str(name)).data))
    except ValueError:
        return []
    data = json.loads(json.dumps(data, default=str))
    ignore = {"summary"} | ({"improved"} if meta.get("controller_choice", "seed") == "seed" else set())
    for d in (seed, data):
        for k in ignore:
            d.pop(k, None)
    out: list[str] = []

    def walk(a: Any, b: Any, prefix: str) -> None:
        if isinstance(a, dict) and isinstance(b, dict):
            for k in sorted(set(a) | set(b)):
                walk(a.get(k), b.get(k), f"{prefix}{k}.")
        elif a != b:
            out.append(prefix.rstrip("."))

    walk(seed, data, "")
    return out


def _claims_section(result: SimResult, metrics: dict) -> str:
    from mobman.viz.claims import measure_claims

    rows = measure_claims(result, metrics)
    if not rows:
        return ""
    name = (result.metadata or {}).get("scenario")
    parts = [f"<h2 id=\"claims\">Thesis claims beside this run ({_e(name)})</h2>",
             "<p>What the thesis reports for this case (figure or section numbers of the thesis), and the "
             "same quantity measured on this run. Errors are Euclidean norms over the referenced "
             "components. docs/reproduction.md explains every difference.</p>"]
    diffs = _seed_differences(result)
    if diffs:
        parts.append(f"<p class=\"note\">This run differs from the seed case {_e(name)} in "
                     f"<code>{_e(', '.join(diffs))}</code>; the thesis's claims are about the seed case.</p>")
    parts.append(_table(("quantity", "thesis", "this run"), rows))
    return "\n".join(parts)


def _summary_rows(label: str, s: dict | None, unit: str, times: list[str]) -> list[list[str]]:
    if not s:
        return [[label, unit, "-", "-"] + ["-"] * len(times)]
    ma = s.get("max_after") or {}
    return [[label, unit, _num(s.get("final")), _num(s.get("rms"))] + [_num(ma.get(t)) for t in times]]


def _verdict_line(verdict: Any) -> str:
    """The verdict in one paragraph: the result in bold, its tolerance and window, its reasons."""
    if not isinstance(verdict, dict):
        return ""
    from mobman.metrics.verdict import describe_reason

    cls = "" if verdict.get("result") == "tracking" else ' class="note"'
    reasons = "".join(f"<li>{_e(describe_reason(r))}</li>" for r in verdict.get("reasons") or []
                      if isinstance(r, dict))
    return (f"<p{cls}>Verdict: <b>{_e(verdict.get('result'))}</b> (EE error within {_num(verdict.get('ee_tol'))} m "
            f"after {_num(verdict.get('after'))} s, inside the robot's limits)"
            + (f"</p><ul>{reasons}</ul>" if reasons else "</p>"))


def _metrics_section(metrics: dict) -> str:
    keys = [("ee_error", "end-effector error |p_EE - p_EE,d|", "m"),
            ("base_velocity_error", "base velocity error", "m/s"),
            ("eta_error", "velocity error |eta - eta_c|", "rad/s, m/s"),
            ("zeta_error", "joint-space error |zeta - zeta_d|", "m, rad")]
    times: list[str] = []
    for k, _, _ in keys:
        for t in ((metrics.get(k) or {}).get("max_after") or {}):
            if t not in times:
                times.append(t)
    times.sort(key=float)
    rows = []
    for k, label, unit in keys:
        if metrics.get(k) is not None:
            rows += _summary_rows(label, metrics.get(k), unit, times)
    header = ["error", "unit", "final", "RMS"] + [f"max after {t} s" for t in times]
    parts = ["<h2 id=\"metrics\">Metrics</h2>", _verdict_line(metrics.get("verdict")), '<div class="cols"><div>',
             _table(header, rows, numeric=range(2, len(header))), "</div><div>"]
    tq = metrics.get("torque") or {}
    other = [("torque peak [N m]", _num(tq.get("peak"))),
             ("torque peak per actuator [N m]", _compact(tq.get("peak_per_actuator", []))),
             ("torque total variation [N m]", _num(tq.get("total_variation"))),
             ("status", metrics.get("status", "-")), ("message", metrics.get("message", "-")),
             ("time reached [s]", _num(metrics.get("t_final"))), ("samples", _num(metrics.get("n_samples"))),
             ("right-hand side evaluations", _num(metrics.get("nfev"))),
             ("integration wall time [s]", _num(metrics.get("wall_time"))),
             ("model build [s]", _num(metrics.get("model_build_s")))]
    parts.append(_table(("quantity", "value"), other))
    parts.append("</div></div>")
    check = metrics.get("reference_check")
    if isinstance(check, dict) and check.get("status"):
        warn = "".join(f"<li>{_e(w)}</li>" for w in check.get("warnings") or [])
        cls = "" if check["status"] == "feasible" else ' class="note"'
        parts.append(f"<p{cls}>Reference check: <b>{_e(check['status'])}</b>"
                     + (f"</p><ul>{warn}</ul>" if warn else "</p>"))
    return "\n".join(parts)


def _figure_files(folder: Path) -> list[Path]:
    files = {p.stem: p for p in folder.glob("*.png") if not p.name.startswith(".")}
    ordered = [files.pop(n) for n in FIGURE_ORDER if n in files]
    return ordered + [files[k] for k in sorted(files)]


def _figures_section(figures: list[tuple[str, bytes]], axes: dict[str, list] | None = None) -> str:
    parts = ["<h2 id=\"figures\">Figures</h2>", '<div class="grid">']
    for name, data in figures:
        cap = _CAPTIONS.get(name, name.replace("_", " "))
        ax = (axes or {}).get(name)
        link = f" data-time-axes=\"{_e(json.dumps(ax))}\"" if ax else ""
        parts.append(f'<figure id="fig-{_e(name)}"{link}><img alt="{_e(cap)}" src="{_data_uri(data, "image/png")}">'
                     f"<figcaption>{_e(cap)} (<code>{_e(name)}.png</code>)</figcaption></figure>")
    parts.append("</div>")
    return "\n".join(parts)


def _animation_section(gif: bytes | None, note: str) -> str:
    if gif is None:
        return f"<p class=\"note\">{_e(note)}</p>" if note else ""
    return ("<h2 id=\"animation\">Animation (animation.gif)</h2>"
            "<p>Top view: base footprint with its wheels and heading (orange), the arm projected on the ground, "
            "the end-effector path (blue) against the reference (red, dashed), the base path (green). "
            "Right: the same in 3D.</p>"
            f'<div class="anim"><img alt="animation of the run" src="{_data_uri(gif, "image/gif")}"></div>'
            + (f"<p>{_e(note)}</p>" if note else ""))


# ----------------------------------------------------------------------------- entry points
def render_report(result: SimResult, metrics: dict, figures: list[tuple[str, bytes]],
                  animation: bytes | None = None, *, animation_note: str = "", title: str | None = None,
                  viewer: str = "", time_axes: dict[str, list] | None = None) -> str:
    """The report as one HTML string.

    Parameters
    ----------
    result : SimResult
    metrics : dict
        :func:`mobman.metrics.compute_metrics` of the run.
    figures : list of (str, bytes)
        (name, PNG bytes) in the order shown.
    animation : bytes, optional
        A GIF to embed.
    animation_note : str
        Said where the 3D view and animation would be (why they are left out).
    title : str, optional
        The page's title.
    viewer : str
        The 3D view's HTML (:func:`mobman.viz.viewer.viewer_section`), shown first.
    time_axes : dict, optional
        Per figure name, its time axes (:mod:`mobman.viz.figure_axes`), linked with the 3D view.
    """
    from mobman import __version__

    meta = result.metadata or {}
    name = meta.get("scenario", "run")
    title = title or f"mobman report: {name}"
    status = str(result.status)
    ctrl = meta.get("controller") or {}
    choice = " (--controller improved)" if meta.get("controller_choice") == "improved" else ""
    sub = [f"controller {ctrl.get('kind', '-')}{choice}", f"robot {(meta.get('robot') or {}).get('name', '-')}",
           f"{len(result.t)} samples to t = {_num(result.t[-1] if len(result.t) else None)} s"]
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    versions = meta.get("versions") or {}
    body = [f"<h1>{_e(title)}</h1>",
            f"<p class=\"sub\">Status: <span class=\"status-{_e(status)}\">{_e(status)}</span> "
            f"({_e(result.message)}); {_e('; '.join(sub))}.</p>",
            "<p class=\"sub\">Contents: " + ("3D view, " if viewer else "")
            + "thesis claims (seed cases), metrics, figures, scenario.</p>",
            viewer,
            _animation_section(animation, animation_note),
            _claims_section(result, metrics),
            _metrics_section(metrics),
            _figures_section(figures, time_axes if viewer else None),
            _scenario_section(result),
            f"<footer>Written by mobman {_e(__version__)} on {_e(now)}. "
            + _e(", ".join(f"{k} {v}" for k, v in versions.items())) + "</footer>"]
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
            f"<title>{_e(title)}</title>\n<style>{_CSS}{VIEWER_CSS if viewer else ''}</style>\n</head>\n<body>\n<main>\n"
            + "\n".join(b for b in body if b) + "\n</main>\n</body>\n</html>\n")


def write_report(folder: str | Path, *, output: str | Path | None = None, animation: bool = True,
                 fps: float = DEFAULT_FPS, max_frames: int | None = None, quiet: bool = True,
                 urdf: str | Path | None = None, max_triangles: int = DEFAULT_MAX_TRIANGLES) -> Path:
    """Write the self-contained HTML report of a run folder.

    Parameters
    ----------
    folder : str or Path
        A folder written by ``mobman run`` (or :func:`mobman.runner.run_scenario`).
    output : str or Path, optional
        Report file (default ``folder/report.html``).
    animation : bool
        Show the run in motion: the interactive 3D view (and ``folder/animation.gif`` if
        there is one). False: a light report of tables and figures, without scripts.
    fps : float
        Frames per second of simulated time in the 3D view (positive).
    max_frames : int, optional
        Cap on the 3D view's frames (fewer frames per second for a long run).
    quiet : bool
        No progress output.
    urdf : str or Path, optional
        The robot's URDF, if it is not where its import found it (its meshes are drawn).
    max_triangles : int
        Triangle budget of the robot's meshes in the 3D view.

    Returns
    -------
    Path
        The report written.

    Raises
    ------
    FileNotFoundError
        ``folder`` has no result.
    """
    from mobman.metrics import compute_metrics

    folder = Path(folder)
    if not (folder / "result.npz").is_file() or not (folder / "metadata.json").is_file():
        raise FileNotFoundError(f"{folder}: no run here (expected result.npz and metadata.json; "
                                "write one with `mobman run`)")
    result = SimResult.load(folder)
    mfile = folder / "metrics.json"
    metrics = json.loads(mfile.read_text()) if mfile.is_file() else compute_metrics(result)
    if not isinstance(metrics.get("verdict"), dict):   # a run folder written before verdicts
        from mobman.metrics.verdict import verdict_of

        metrics["verdict"] = verdict_of(result).to_dict()
    files = _figure_files(folder)
    if not files:
        from mobman.viz.plots import plot_result

        with tempfile.TemporaryDirectory() as tmp:
            plot_result(result, tmp, formats=("png",))
            figures = [(p.stem, p.read_bytes()) for p in _figure_files(Path(tmp))]
            axes = read_time_axes(Path(tmp))
    else:
        figures = [(p.stem, p.read_bytes()) for p in files]
        axes = read_time_axes(folder)
    gif, note, viewer = None, "", ""
    if animation:
        existing = folder / "animation.gif"
        if existing.is_file():
            gif = existing.read_bytes()
        if max_frames is not None and len(result.t) and result.t[-1] > result.t[0]:
            fps = min(fps, max(1, max_frames - 1) / float(result.t[-1] - result.t[0]))
        try:
            viewer = viewer_section(build_scene(result, urdf=urdf, fps=fps, max_triangles=max_triangles))
        except (ValueError, KeyError) as exc:
            note = f"No 3D view: {exc}"
    else:
        note = "3D view and animation left out (--no-animation)."
    text = render_report(result, metrics, figures, gif, animation_note=note, viewer=viewer,
                         time_axes=axes)
    out = Path(output) if output is not None else folder / REPORT_NAME
    atomic_write_text(out, text)
    return out
