"""Issue 25: ``mobman view`` (the report served on 127.0.0.1) and the GIF and MP4 filmed from
the 3D view in headless Chromium, on a short thesis-robot run (shapes, no meshes needed)."""

from __future__ import annotations

import os
import urllib.error
import urllib.request

import numpy as np
import pytest

from mobman.cli import main
from mobman.sim import SimResult
from mobman.viz.browser import HeadlessPage, find_chromium
from mobman.viz.serve import ReportServer

needs_chromium = pytest.mark.skipif(find_chromium() is None, reason="headless Chromium not installed "
                                                                    "(Debian: apt-get install -y chromium)")


@pytest.fixture(scope="module")
def thesis_dir(tmp_path_factory):
    from mobman.runner import run_scenario
    from mobman.scenarios import load_scenario

    folder = tmp_path_factory.mktemp("thesis_live")
    run_scenario(load_scenario("case1").with_overrides({"sim.t_final": 1.0}), folder)
    return folder


def _get(url: str) -> tuple[int, bytes]:
    try:
        with urllib.request.urlopen(url, timeout=30) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as exc:
        return exc.code, b""


def test_report_server_serves_the_page_and_nothing_else(thesis_dir):
    import threading

    with ReportServer(thesis_dir) as server:
        assert server.url.startswith("http://127.0.0.1:")
        thread = threading.Thread(target=server.serve, kwargs={"duration": 20}, daemon=True)
        thread.start()
        status, body = _get(server.url)
        assert status == 200 and b'id="viewer"' in body and b"window.mobman" in body
        assert _get(server.url + "../metadata.json")[0] == 404
        assert _get(server.url + "result.npz")[0] == 404
        assert _get(server.url + "favicon.ico")[0] == 204
        # the run written again: the next load rebuilds the page
        npz = thesis_dir / "result.npz"
        st = npz.stat()
        os.utime(npz, (st.st_atime, st.st_mtime + 5))
        assert server._stamp == st.st_mtime
        assert _get(server.url)[0] == 200 and server._stamp == st.st_mtime + 5
        server.httpd.shutdown()
        thread.join(10)


@needs_chromium
def test_served_page_draws_in_headless_chromium(thesis_dir):
    import threading

    with ReportServer(thesis_dir) as server, HeadlessPage(width=1280, height=900) as page:
        thread = threading.Thread(target=server.serve, kwargs={"duration": 60}, daemon=True)
        thread.start()
        page.goto(server.url)
        stats = page.evaluate("window.mobman.viewer.ready")
        assert stats["kind"] == "shapes" and stats["meshes"] >= 3
        assert page.errors == [], page.errors
        server.httpd.shutdown()
        thread.join(10)


@needs_chromium
def test_gif_and_mp4_filmed_from_the_3d_view(thesis_dir, tmp_path):
    from PIL import Image

    from mobman.viz.animate3d import animate_3d

    result = SimResult.load(thesis_dir)
    gif = animate_3d(result, tmp_path / "a.gif", fps=5, size=(320, 180), quiet=True)
    with Image.open(gif) as im:
        assert im.n_frames == 6 and im.size == (320, 180)
        im.seek(0)
        first = np.asarray(im.convert("RGB")).astype(int)
        im.seek(im.n_frames - 1)
        last = np.asarray(im.convert("RGB")).astype(int)
    assert (np.abs(first - [238, 241, 245]).sum(axis=2) > 40).mean() > 0.02     # the robot, the grid
    assert (np.abs(first - last).sum(axis=2) > 40).mean() > 0.002               # it moved
    mp4 = animate_3d(result, tmp_path / "a.mp4", fps=5, size=(320, 192), quiet=True)
    assert mp4.read_bytes()[4:8] == b"ftyp"
    assert not list(tmp_path.glob(".*tmp*"))
    with pytest.raises(ValueError, match="size: expected two even integers"):
        animate_3d(result, tmp_path / "b.gif", size=(321, 180))


@needs_chromium
def test_cli_animate_3d(thesis_dir, tmp_path, capsys):
    from PIL import Image

    out = tmp_path / "x.gif"
    assert main(["animate", str(thesis_dir), "--renderer", "3d", "--size", "256x144", "--fps", "3",
                 "-o", str(out), "--quiet"]) == 0
    assert capsys.readouterr().out == ""
    with Image.open(out) as im:
        assert im.size == (256, 144) and im.n_frames == 4


def test_cli_view_bad_arguments(thesis_dir, tmp_path, capsys):
    def err() -> str:
        lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("mobman: error:"), lines
        return lines[0]

    assert main(["view", str(tmp_path / "missing"), "--no-browser"]) == 2
    assert "run folder not found" in err()
    assert main(["view", str(thesis_dir), "--no-browser", "--port", "70000"]) == 2
    assert "port: expected an integer in [0, 65535], got 70000" in err()
    assert main(["report", str(thesis_dir), "--urdf", str(tmp_path / "no.urdf")]) == 2
    assert "--urdf: no such file" in err()
    for argv, needle in ((["animate", str(thesis_dir), "--size", "100x7"], "--size"),
                         (["report", str(thesis_dir), "--max-triangles", "10"], "--max-triangles")):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2 and needle in err()


def test_cli_view_serves_for_a_while(thesis_dir, capsys):
    assert main(["view", str(thesis_dir), "--no-browser", "--serve-for", "0.5"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"serving {thesis_dir} at http://127.0.0.1:") and "(Ctrl-C to stop)" in out


def test_light_page_is_light(thesis_dir, tmp_path):
    """--no-animation: no script, no 3D view, a fraction of the full report's size."""
    full = tmp_path / "full.html"
    light = tmp_path / "light.html"
    assert main(["report", str(thesis_dir), "-o", str(full), "--quiet"]) == 0
    assert main(["report", str(thesis_dir), "-o", str(light), "--no-animation", "--quiet"]) == 0
    text = light.read_text()
    assert "<script" not in text and text.count("data:image/png") == 11
    assert light.stat().st_size < full.stat().st_size - 400_000      # three.js (490 kB) is left out
