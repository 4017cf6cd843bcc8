"""``mobman report``, ``mobman view``, ``mobman animate``, ``mobman compare``, ``mobman export csv|mat|parquet``.

Bad arguments (a folder without a run, an unknown scenario, a malformed override) are one
line on stderr and exit code 2, like argparse's own errors.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from mobman.cli.common import number_arg
from mobman.cli.run import set_option

__all__ = ["add_view_commands"]


_positive = number_arg(float, lambda v: v > 0, "a positive number", "positive")
_dpi = number_arg(int, lambda v: 20 <= v <= 400, "an integer in [20, 400]", "dpi")


def _run_dir(arg: str) -> Path:
    from mobman.cli.common import CLIError

    path = Path(arg)
    if not path.is_dir():
        raise CLIError(f"run folder not found: {arg}")
    if not (path / "result.npz").is_file() or not (path / "metadata.json").is_file():
        raise CLIError(f"{arg}: not a run folder (no result.npz and metadata.json; write one with `mobman run`)")
    return path


# ---------------------------------------------------------------------------- report
def _cmd_report(args: argparse.Namespace) -> int:
    from mobman.viz.report import write_report

    folder = _run_dir(args.dir)
    path = write_report(folder, output=args.output, animation=not args.no_animation, fps=args.fps,
                        quiet=args.quiet, urdf=_urdf(args), max_triangles=args.max_triangles)
    if not args.quiet:
        print(f"wrote {path}")
    return 0


def _urdf(args: argparse.Namespace) -> Path | None:
    from mobman.cli import CLIError

    if getattr(args, "urdf", None) is None:
        return None
    if not Path(args.urdf).is_file():
        raise CLIError(f"--urdf: no such file {args.urdf}")
    return Path(args.urdf)


_triangles = number_arg(int, lambda v: v >= 1000, "an integer of at least 1000", "triangles")


def _size(text: str) -> tuple[int, int]:
    w, _, h = text.lower().partition("x")
    try:
        size = (int(w), int(h))
    except ValueError:
        size = (0, 0)
    if not all(64 <= v <= 3840 and v % 2 == 0 for v in size):
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, even numbers in [64, 3840], got {text!r}")
    return size


# ---------------------------------------------------------------------------- view
def _cmd_view(args: argparse.Namespace) -> int:
    import webbrowser

    from mobman.viz.serve import ReportServer

    folder = _run_dir(args.dir)
    urdf = _urdf(args)
    try:
        server = ReportServer(folder, port=args.port, urdf=urdf)
    except (OSError, ValueError) as exc:
        from mobman.cli import CLIError

        raise CLIError(f"--port {args.port}: {getattr(exc, 'strerror', None) or exc}") from None
    with server:
        print(f"serving {folder} at {server.url} (Ctrl-C to stop)", flush=True)
        if not args.no_browser:
            webbrowser.open(server.url)
        try:
            server.serve(args.serve_for)
        except KeyboardInterrupt:
            pass
    return 0


# ---------------------------------------------------------------------------- animate
def _cmd_animate(args: argparse.Namespace) -> int:
    from mobman.sim import SimResult
    from mobman.viz.animate import animate

    from mobman.viz.animate import FORMATS

    folder = _run_dir(args.dir)
    suffix = Path(args.output).suffix.lstrip(".").lower() if args.output else ""
    fmt = args.format or (suffix if suffix in FORMATS else "gif")
    if args.output and suffix != fmt:
        from mobman.cli.common import CLIError

        raise CLIError(f"--output {args.output}: expected a .{fmt} file for format {fmt}")
    out = Path(args.output) if args.output else folder / f"animation.{fmt}"
    result = SimResult.load(folder)
    renderer = args.renderer
    if renderer == "auto":
        from mobman.viz.animate3d import can_animate_3d

        renderer = "3d" if can_animate_3d() else "2d"
    if renderer == "3d":
        from mobman.viz.animate3d import animate_3d

        animate_3d(result, out, fmt=fmt, fps=args.fps, speed=args.speed, size=args.size or (1024, 576),
                   max_frames=args.max_frames, urdf=_urdf(args), quiet=args.quiet)
    else:
        animate(result, out, fmt=fmt, fps=args.fps, speed=args.speed, dpi=args.dpi,
                max_frames=args.max_frames, quiet=args.quiet)
    if not args.quiet:
        print(f"wrote {out}")
    return 0


# ---------------------------------------------------------------------------- compare
def _cmd_compare(args: argparse.Namespace) -> int:
    from mobman.cli.common import CLIError
    from mobman.metrics.compare import M4_PREAMBLE, ItemSpec, compare, m4_items, parse_item, resolve
    from mobman.progress import progress_bar
    from mobman.scenarios import load_scenario

    if not args.items and not args.m4:
        raise CLIError("compare: give at least one run folder or scenario, or --m4")
    specs: list[ItemSpec] = []
    try:
        for text in args.items:
            spec = parse_item(text)
            is_run = Path(spec.target).is_dir()
            if is_run and not (Path(spec.target) / "result.npz").is_file():
                raise ValueError(f"item {text!r}: a folder without result.npz (not a run folder)")
            if is_run and (spec.overrides or spec.controller != "seed"):
                raise ValueError(f"item {text!r}: overrides apply to scenarios, not to saved runs")
            if not is_run:
                scn = load_scenario(spec.target)  # fail early on unknown names and bad overrides
                scn.with_overrides({**dict(args.set_all or []), **spec.overrides})
                ref = scn.config.reference
                if spec.controller == "improved" and all(getattr(ref, f"ee_{r}") is None for r in "xyz"):
                    raise ValueError(f"item {text!r}: scenario {scn.name!r} has no end-effector reference "
                                     "(the improved controller tracks one)")
            specs.append(spec)
            if args.set and not is_run:
                variant = ItemSpec(spec.target, {**spec.overrides, **dict(args.set)}, controller=spec.controller)
                scn.with_overrides({**dict(args.set_all or []), **variant.overrides})
                specs.append(variant)
        if args.m4:
            specs += m4_items(args.m4_base)
    except ValueError as exc:
        raise CLIError(str(exc).strip().splitlines()[0]) from None
    if args.set and all(Path(s.target).is_dir() for s in specs):
        raise CLIError("--set: applies to scenarios; every item here is a saved run")
    labels: dict[str, int] = {}
    for s in specs:  # unique labels
        name = s.name()
        labels[name] = labels.get(name, 0) + 1
        if labels[name] > 1:
            s.label = f"{name} #{labels[name]}"
    out = Path(args.out or ("out/m4" if args.m4 and not args.items else "out/compare"))
    common = dict(args.set_all or [])
    n = len(specs)
    items = []
    for i, spec in enumerate(specs, 1):
        def bar(label: str, t_final: float, i=i):
            return progress_bar(t_final, f"[{i}/{n}] {label}", unit="s", quiet=args.quiet)
        items.append(resolve(spec, out / "runs", common=common, progress=bar))
    title = "ERRATA M4: computed torque against adaptive control on the chapter-5 robot" if args.m4 \
        else "Comparison"
    paths = compare(items, out, formats=("png", "pdf") if args.pdf else ("png",), title=title,
                    preamble=M4_PREAMBLE if args.m4 else "")
    if not args.quiet:
        print(paths["markdown"].read_text().split("\n\nSources:")[0].split("\n\n")[-1])
        print(f"wrote {paths['markdown']}, {paths['csv']} and {len(paths['figures'])} figures")
    return 0 if all(it.result.success for it in items) else 3


# ---------------------------------------------------------------------------- export
def _cmd_export_data(args: argparse.Namespace) -> int:
    from mobman.sim.result import FORMATS, export
    from mobman.sim import SimResult

    folder = _run_dir(args.dir)
    out = Path(args.output) if args.output else folder / f"result{FORMATS[args.export_command]}"
    export(SimResult.load(folder), args.export_command, out)
    if not args.quiet:
        print(f"wrote {out}")
    return 0


def _export_subparsers(sub):
    """The sub-parsers of the existing ``export`` command (None if there is none)."""
    export = sub.choices.get("export")
    if export is None:
        return None
    for action in export._actions:  # argparse keeps sub-parser actions only here
        if isinstance(action, argparse._SubParsersAction):
            return action
    return None


def add_view_commands(sub) -> None:
    """Register ``report``, ``view``, ``animate``, ``compare`` and ``export csv|mat|parquet`` on the CLI's sub-parsers."""
    rep = sub.add_parser("report", help="write a self-contained HTML report of a run folder",
                         description="Write DIR/report.html: an interactive 3D view of the run (the URDF's "
                                     "meshes, or shapes from the robot description), thesis claims beside this "
                                     "run's values (seed cases), metrics, every figure (linked with the 3D "
                                     "view's timeline) and the scenario, all embedded; it opens in any browser "
                                     "with no server and no network.")
    rep.add_argument("dir", help="run folder written by `mobman run`")
    rep.add_argument("-o", "--output", help="report file (default DIR/report.html)")
    rep.add_argument("--no-animation", action="store_true",
                     help="leave the 3D view and the animation out: a light page of tables and figures, no script")
    rep.add_argument("--fps", type=_positive, default=30.0,
                     help="frames per second of simulated time in the 3D view (default 30)")
    rep.add_argument("--urdf", help="the robot's URDF, if it is not where its import found it (its meshes are drawn)")
    rep.add_argument("--max-triangles", type=_triangles, default=120_000,
                     help="triangle budget of the robot's meshes in the 3D view (default 120000)")
    rep.add_argument("--quiet", action="store_true", help="print nothing, no progress bar")
    rep.set_defaults(func=_cmd_report)

    view = sub.add_parser("view", help="open a run's report, 3D view first, in a browser (served locally)",
                          description="Serve DIR's report page on http://127.0.0.1:PORT/ (this machine only) and "
                                      "open it in the default browser; the page is rebuilt when the run folder "
                                      "is written again. Ctrl-C stops.")
    view.add_argument("dir", help="run folder written by `mobman run`")
    view.add_argument("--port", type=int, default=0, help="TCP port (default 0: a free one, printed)")
    view.add_argument("--no-browser", action="store_true", help="only serve; print the address")
    view.add_argument("--urdf", help="the robot's URDF, if it is not where its import found it")
    view.add_argument("--serve-for", type=_positive, default=None, metavar="SECONDS",
                      help="stop after this many seconds (default: until Ctrl-C)")
    view.set_defaults(func=_cmd_view)

    ani = sub.add_parser("animate", help="animate a run folder (GIF or MP4)",
                         description="3d: filmed from the report's 3D view (the URDF's meshes or shapes from "
                                     "the robot description) in headless Chromium with software GL. 2d: top view "
                                     "(base footprint with heading and wheels, arm projection, end-effector path "
                                     "against the reference) and a 3D plot, with matplotlib.")
    ani.add_argument("dir", help="run folder written by `mobman run`")
    ani.add_argument("--format", choices=("gif", "mp4"), default=None,
                     help="gif (Pillow) or mp4 (imageio-ffmpeg); default: from --output, else gif")
    ani.add_argument("--fps", type=_positive, default=20.0, help="frames per second of video (default 20)")
    ani.add_argument("--speed", type=_positive, default=1.0,
                     help="simulated seconds per second of video (default 1: real time)")
    ani.add_argument("--renderer", choices=("auto", "3d", "2d"), default="auto",
                     help="3d (needs chromium), 2d (matplotlib); auto: 3d when chromium is installed")
    ani.add_argument("--size", type=_size, default=None, metavar="WxH",
                     help="3d: frame size in pixels (default 1024x576)")
    ani.add_argument("--dpi", type=_dpi, default=80, help="2d: resolution; 80 gives 800 x 400 pixels (default)")
    ani.add_argument("--urdf", help="3d: the robot's URDF, if it is not where its import found it")
    ani.add_argument("--max-frames", type=lambda s: int(_positive(s)), default=None,
                     help="cap on the number of frames (plays faster)")
    ani.add_argument("-o", "--output", help="output file (default DIR/animation.FORMAT)")
    ani.add_argument("--quiet", action="store_true", help="print nothing, no progress bar")
    ani.set_defaults(func=_cmd_animate)

    cmp_ = sub.add_parser(
        "compare", help="overlay runs or scenarios and tabulate their metrics",
        description="Compare run folders and scenarios. A scenario item may carry its own overrides: "
                    "case1@controller.K1=250@sim.t_final=5, and @improved runs the scenario's improved "
                    "controller ([improved] table). --set KEY=VALUE adds, for each scenario item, a "
                    "variant with those overrides (so `compare case1 --set controller.K1=250` compares the "
                    "two); --set-all KEY=VALUE applies to every scenario run. Writes comparison.md, "
                    "comparison.csv, comparison.json and overlay figures into --out.")
    cmp_.add_argument("items", nargs="*", metavar="RUN_OR_SCENARIO",
                      help="run folder, scenario name or TOML file, optionally with @KEY=VALUE overrides")
    cmp_.add_argument("--set", action="append", type=set_option, metavar="KEY=VALUE",
                      help="overrides of a variant run of each scenario item (repeatable)")
    cmp_.add_argument("--set-all", action="append", type=set_option, metavar="KEY=VALUE",
                      help="overrides applied to every scenario run, e.g. sim.t_final=2 (repeatable)")
    cmp_.add_argument("--m4", action="store_true",
                      help="add the ERRATA M4 comparison: computed-torque and adaptive torque levels on the "
                           "chapter-5 robot and case 1's reference, exact and 30%% mismatched parameters")
    cmp_.add_argument("--m4-base", default="case1", help="seed case whose robot and reference --m4 uses (case1)")
    cmp_.add_argument("--out", help="output folder (default out/compare, or out/m4 with --m4 alone)")
    cmp_.add_argument("--pdf", action="store_true", help="also write PDF figures")
    cmp_.add_argument("--quiet", action="store_true", help="print nothing, no progress bars")
    cmp_.set_defaults(func=_cmd_compare)

    esub = _export_subparsers(sub)
    if esub is not None:
        from mobman.sim.result import FORMATS

        helps = {"csv": "write a run's arrays as CSV (one row per sample)",
                 "mat": "write a run as a MATLAB .mat file (scipy.io.savemat)",
                 "parquet": "write a run's arrays as Parquet (needs pyarrow)"}
        for fmt in FORMATS:
            p = esub.add_parser(fmt, help=helps[fmt])
            p.add_argument("dir", help="run folder written by `mobman run`")
            p.add_argument("-o", "--output", help=f"output file (default DIR/result{FORMATS[fmt]})")
            p.add_argument("--quiet", action="store_true", help="print nothing")
            p.set_defaults(func=_cmd_export_data)
