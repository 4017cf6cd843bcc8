"""``mobman run`` and ``mobman list``."""

from __future__ import annotations

import argparse
import json
from typing import Any, Callable

from mobman.cli.common import number_arg

__all__ = ["add_run_commands", "arg_type", "set_option"]


def arg_type(parse: Callable[[str], Any]) -> Callable[[str], Any]:
    """An argparse type from a parser that raises ValueError: its message becomes argparse's
    one-line error (``mobman: error: argument --set: ...``, exit code 2)."""
    def typed(text: str) -> Any:
        try:
            return parse(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    typed.__name__ = parse.__name__
    return typed


def set_option(text: str) -> tuple[str, Any]:
    """The argparse type of ``--set KEY=VALUE`` (run, compare, sweep): ``(field, value)`` by
    :func:`mobman.scenarios.fields.parse_assignment`."""
    from mobman.scenarios.fields import parse_assignment

    return arg_type(parse_assignment)(text)


def _cmd_list(args: argparse.Namespace) -> int:
    from mobman.scenarios import list_scenarios

    scenarios = list_scenarios()
    width = max(map(len, scenarios), default=0)
    for name, summary in scenarios.items():
        print(f"{name:{width}s} {summary}")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from mobman.cli.common import CLIError
    from mobman.progress import progress_bar
    from mobman.runner import run_scenario
    from mobman.scenarios import load_scenario

    try:
        scn = load_scenario(args.scenario)
        overrides = dict(args.set or [])
        if args.max_wall_time is not None:
            overrides["sim.max_wall_time"] = args.max_wall_time
        if args.plant is not None:
            overrides["plant.engine"] = args.plant
        if overrides:
            scn = scn.with_overrides(overrides)
    except ValueError as exc:  # unknown name, missing file, invalid content: a bad argument
        raise CLIError(str(exc).strip().splitlines()[0]) from None
    formats = ("png", "pdf") if args.pdf else ("png",)
    out = args.out or f"out/{scn.name}"
    t_final = float(scn.data.get("sim", {}).get("t_final", 1.0))
    if args.view:
        return _run_with_view(args, scn, out, formats, t_final)
    with progress_bar(t_final, f"run {scn.name}", unit="s", quiet=args.quiet) as bar:
        result, metrics = run_scenario(scn, out, controller=args.controller, formats=formats, progress=bar.to)
    return _summary(args, result, metrics, out)


def _summary(args: argparse.Namespace, result: Any, metrics: dict, out: str) -> int:
    """Print the run's one-line JSON summary (write the report if asked); the exit code."""
    from mobman.metrics.verdict import describe_reason

    ee = metrics.get("ee_error") or {}
    verdict = metrics.get("verdict") or {}
    summary = {"status": result.status, "verdict": verdict.get("result"),
               "reasons": [describe_reason(r) for r in verdict.get("reasons", [])],
               "message": result.message, "ee_error_final": ee.get("final"),
               "wall_time_s": round(result.wall_time, 3), "nfev": result.nfev, "out": out}
    if args.report:
        from mobman.viz.report import write_report

        summary["report"] = str(write_report(out, quiet=args.quiet))
    if not args.quiet:
        print(json.dumps(summary), flush=True)
    if not result.success:
        return 3
    return 3 if args.strict and verdict.get("result") != "tracking" else 0


_port = number_arg(int, lambda v: 0 <= v <= 65535, "an integer in [0, 65535]", "port")
_seconds = number_arg(float, lambda v: v >= 0, "a number of seconds >= 0", "seconds")


def browser_available() -> bool:
    """Whether ``mobman run --view`` should open a browser.

    Returns
    -------
    bool
        True if :mod:`webbrowser` has a browser to open, and it is not a text browser that
        would take the terminal: on Linux and the BSDs only with a display (``$DISPLAY``,
        ``$WAYLAND_DISPLAY``) or ``$BROWSER`` set. Headless CI: False.
    """
    import os
    import sys
    import webbrowser

    if sys.platform.startswith(("linux", "freebsd", "openbsd", "netbsd")) and not (
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY") or os.environ.get("BROWSER")):
        return False
    try:
        webbrowser.get()
    except webbrowser.Error:
        return False
    return True


def _run_with_view(args: argparse.Namespace, scn: Any, out: str, formats: tuple[str, ...], t_final: float) -> int:
    """``mobman run --view``: the run served live (:mod:`mobman.viz.live`), then its report."""
    import sys
    import threading
    import webbrowser

    from mobman.cli.common import CLIError
    from mobman.progress import progress_bar
    from mobman.runner import run_scenario
    from mobman.viz.live import LiveFeed
    from mobman.viz.serve import ReportServer

    def announce(feed: LiveFeed) -> None:
        print(f"live view of {scn.name} at {server.url} (Ctrl-C stops it after the run)", file=sys.stderr,
              flush=True)
        if not args.no_browser and browser_available():
            webbrowser.open(server.url)

    with progress_bar(t_final, f"run {scn.name}", unit="s", quiet=args.quiet) as bar:
        feed = LiveFeed(progress=bar.to, on_begin=announce)
        try:
            server = ReportServer(out, port=args.port, live=feed)
        except OSError as exc:
            raise CLIError(f"--port {args.port}: {exc.strerror or exc}") from None
        with server:
            server.start()
            try:
                result, metrics = run_scenario(scn, out, controller=args.controller, formats=formats, live=feed)
                bar.close()
                code = _summary(args, result, metrics, out)
            except BaseException as exc:
                feed.finish(error=str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__)
                raise
            feed.finish()
            if not feed.started:    # the run stopped before it began: nothing to show
                return code
            print(f"run finished: its report at {server.url} (Ctrl-C to stop)", file=sys.stderr, flush=True)
            try:
                threading.Event().wait(args.serve_for)
            except KeyboardInterrupt:
                pass
    return code


def add_run_commands(sub) -> None:
    """Register ``run`` and ``list`` on the CLI's sub-parsers."""
    run = sub.add_parser("run", help="run a scenario (built-in name or TOML path)",
                         description="Run a scenario and write result.npz, metadata.json, metrics.json and the "
                                     "figures into its folder. Exit code 3 if the run diverged or failed.")
    run.add_argument("scenario", help="scenario name (see `mobman list`) or path to a scenario TOML file")
    run.add_argument("--out", help="output folder (default out/NAME)")
    run.add_argument("--controller", choices=("seed", "improved"), default="seed",
                     help="seed: the thesis's controller as specified (default)")
    run.add_argument("--set", action="append", type=set_option, metavar="KEY=VALUE",
                     help="override a scenario field before the run, e.g. sim.t_final=5, controller.K1=250 or "
                          "initial.q[2]=0.3 (TOML values; repeatable)")
    run.add_argument("--plant", choices=("ode", "mujoco", "kinematic"),
                     help="the plant: the ideal ODE plant, MuJoCo (contact, slip) or the kinematic plant "
                          "(velocity commands integrated exactly); sets plant.engine; the controller is then "
                          "sampled, at sim.control_rate or every MuJoCo step")
    run.add_argument("--pdf", action="store_true", help="also write PDF figures")
    run.add_argument("--report", action="store_true", help="also write the HTML report (report.html)")
    run.add_argument("--quiet", action="store_true", help="print nothing on success, no progress bar")
    run.add_argument("--strict", action="store_true",
                     help="exit 3 unless the verdict is 'tracking' (the [verdict] table's ee_tol and after; "
                          "e.g. --set verdict.ee_tol=0.002)")
    run.add_argument("--view", action="store_true",
                     help="follow the run in a live 3D view: serve it on http://127.0.0.1:PORT/ (this machine "
                          "only; the address is printed on stderr, and opened in a browser if there is one), "
                          "the robot moving as the run computes; after the run, its report, until Ctrl-C")
    run.add_argument("--port", type=_port, default=0, help="with --view: TCP port (default 0: a free one)")
    run.add_argument("--no-browser", action="store_true", help="with --view: only print the address")
    run.add_argument("--serve-for", type=_seconds, default=None, metavar="SECONDS",
                     help="with --view: stop serving this many seconds after the run (default: at Ctrl-C)")
    run.add_argument("--max-wall-time", type=float, metavar="SECONDS",
                     help="stop the integration after this wall time (status failed, exit 3; "
                          "the scenario's sim.max_wall_time otherwise, default no limit)")
    run.set_defaults(func=_cmd_run)
    lst = sub.add_parser("list", help="list the built-in scenarios")
    lst.set_defaults(func=_cmd_list)
