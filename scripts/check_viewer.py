"""Measure a report's 3D view in headless Chromium against issue 25's "What it must show".

    python scripts/check_viewer.py REPORT.html|URL [--t1 4] [--screenshot OUT.png] [--full OUT.png]

Prints one JSON object: the file's size, the time until ``window.mobman.viewer.ready``
resolved (from the start of the page's load, in a browser whose GPU process is already up,
as in a browser already open), ``stats()`` (meshes, triangles), the share of the canvas
that differs from its background at t = 0, the share that changed between ``setTime(0)``
and ``setTime(T1)``, the console errors and every request to anywhere but the file itself.
``--screenshot`` saves the 3D view at t = ``--at`` (default 0; the docs' screenshots),
``--full`` the page's first 1280 x 2400 pixels.
"""

from __future__ import annotations

import argparse
import io
import json
import sys
import time
from pathlib import Path

import numpy as np

from mobman.viz.browser import HeadlessPage

BACKGROUND = np.array([238, 241, 245])      # the view's clear colour, #eef1f5
WARM_UP = ("data:text/html,<canvas id=c></canvas>"
           "<script>document.getElementById('c').getContext('webgl2').clear(0)</script>")


def _png(data: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB")).astype(int)


def measure(report: Path | str, t1: float, screenshot: Path | None = None, full: Path | None = None,
            at: float = 0.0) -> dict:
    """The figures of one report (see the module's docstring)."""
    with HeadlessPage(width=1280, height=900) as page:
        page.goto(WARM_UP)
        page.errors.clear()
        page.requests.clear()
        wall = time.monotonic()
        page.goto(report)
        stats = page.evaluate("window.mobman.viewer.ready")
        wall = time.monotonic() - wall
        box = page.element_box("#viewer canvas")
        page.evaluate("window.mobman.viewer.setTime(0)")
        shot0 = page.screenshot(box)
        page.evaluate(f"window.mobman.viewer.setTime({float(t1)!r})")
        a, b = _png(shot0), _png(page.screenshot(box))
        if screenshot is not None:
            page.evaluate(f"window.mobman.viewer.setTime({float(at)!r})")
            screenshot.write_bytes(page.screenshot(box))
        if full is not None:
            page.evaluate(f"window.mobman.viewer.setTime({float(at)!r})")
            full.write_bytes(page.screenshot({"x": 0, "y": 0, "width": 1280, "height": 2400}))
        own = ("file:", "data:", "blob:", "about:") + ((str(report),) if isinstance(report, str) else ())
        outside = [u[:100] for u in page.requests if not u.startswith(own)]
        size = report.stat().st_size if isinstance(report, Path) else None
        return {"file": str(report), "bytes": size, "MiB": None if size is None else round(size / 2**20, 2),
                "ready_ms_since_load": round(stats["ms"]["ready"]), "ready_wall_s": round(wall, 2),
                "meshes": stats["meshes"], "triangles": stats["triangles"], "kind": stats["kind"],
                "frames": stats["frames"], "gl": stats.get("gl"),
                "canvas_px": [int(box["width"]), int(box["height"])],
                "drawn_share": round(float((np.abs(a - BACKGROUND).sum(axis=2) > 40).mean()), 4),
                "colours": int(len(np.unique(a.reshape(-1, 3), axis=0))),
                "moved_share": round(float((np.abs(a - b).sum(axis=2) > 40).mean()), 4),
                "console_errors": list(page.errors), "requests_elsewhere": outside}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("report", help="a report file, or the http://127.0.0.1:PORT/ of `mobman view`")
    p.add_argument("--t1", type=float, default=4.0, help="the second time of the motion check (default 4)")
    p.add_argument("--screenshot", type=Path, help="save the 3D view at t = --at as PNG")
    p.add_argument("--at", type=float, default=0.0, help="the screenshots' time (default 0)")
    p.add_argument("--full", type=Path, help="save the page's first 1280 x 2400 pixels as PNG")
    args = p.parse_args(argv)
    report = args.report if args.report.startswith("http://") else Path(args.report)
    if isinstance(report, Path) and not report.is_file():
        print(f"check_viewer.py: error: report: no such file {args.report}", file=sys.stderr)
        return 2
    print(json.dumps(measure(report, args.t1, args.screenshot, args.full, args.at), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
