"""The docs' screenshots of ``mobman view`` and of the time plots linked with the 3D view.

    python scripts/viewer_screenshots.py RUN_DIR OUT_DIR [--at SECONDS]

Serves RUN_DIR as ``mobman view`` does (:class:`mobman.viz.serve.ReportServer`), opens it
in headless Chromium and writes ``OUT_DIR/view-served.png`` (the page's first screen, the
3D view at t = --at) and ``OUT_DIR/view-plots.png`` (the first figures, whose orange cursors
stand at the robot's time). The 3D view alone: scripts/check_viewer.py --screenshot.
"""

from __future__ import annotations

import argparse
import io
import sys
import threading
from pathlib import Path

from mobman.viz.browser import HeadlessPage
from mobman.viz.serve import ReportServer


def _save(png: bytes, path: Path, width: int) -> None:
    from PIL import Image

    im = Image.open(io.BytesIO(png)).convert("RGB")
    im.resize((width, round(im.height * width / im.width)), Image.LANCZOS).save(path, optimize=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path)
    p.add_argument("out", type=Path)
    p.add_argument("--at", type=float, default=3.0)
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    with ReportServer(args.run) as server, HeadlessPage(width=1280, height=1000) as page:
        threading.Thread(target=server.serve, kwargs={"duration": 120}, daemon=True).start()
        page.goto(server.url)
        page.evaluate("window.mobman.viewer.ready")
        page.evaluate(f"window.mobman.viewer.setTime({args.at!r})")
        _save(page.screenshot({"x": 0, "y": 0, "width": 1280, "height": 1000}), args.out / "view-served.png", 960)
        box = page.element_box("#figures")
        _save(page.screenshot({"x": box["x"], "y": box["y"], "width": 1240, "height": 720}),
              args.out / "view-plots.png", 960)
        if page.errors:
            print(f"viewer_screenshots.py: error: the page said {page.errors[0][:200]}", file=sys.stderr)
            return 1
        server.httpd.shutdown()
    print(f"wrote {args.out / 'view-served.png'} and {args.out / 'view-plots.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
