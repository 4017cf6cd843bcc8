"""Issue 25, item 3: ``mobman run SCENARIO --view`` streams the run to a live 3D view while it
computes: the progress object's ``sample(t, x)`` hook (every simulate path), the live feed,
the server's ``/events`` (Server-Sent Events), the CLI flag, a busy port."""

from __future__ import annotations

import json
import re
import socket
import threading
import time
import urllib.request

import numpy as np
import pytest

from mobman.cli import main
from mobman.scenarios import load_scenario
from mobman.sim import SimResult, simulate
from mobman.viz.browser import HeadlessPage, find_chromium
from mobman.viz.live import LiveFeed
from mobman.viz.serve import ReportServer

needs_chromium = pytest.mark.skipif(find_chromium() is None, reason="headless Chromium not installed "
                                                                    "(Debian: apt-get install -y chromium)")


class Watch:
    """A progress object with the sample hook: what it was given."""

    def __init__(self) -> None:
        self.times: list[float] = []
        self.samples: list[tuple[float, np.ndarray]] = []

    def __call__(self, t: float) -> None:
        self.times.append(t)

    def sample(self, t: float, x: np.ndarray) -> None:
        self.samples.append((t, x.copy()))


def _check_samples(watch: Watch, res: SimResult) -> None:
    assert len(watch.samples) >= 10
    ts = [t for t, _ in watch.samples]
    assert all(a < b for a, b in zip(ts, ts[1:]))
    for t, x in watch.samples:      # the state of the result's sample at that time
        k = int(np.argmin(np.abs(res.t - t)))
        assert abs(res.t[k] - t) < 1e-9
        np.testing.assert_allclose(x[:res.q.shape[1]], res.q[k], rtol=0, atol=1e-12)


def _run_in_background(scn, out, feed) -> threading.Thread:
    """run_scenario streaming into ``feed`` on a daemon thread (the feed finished however it ends)."""
    from mobman.runner import run_scenario

    def run():
        try:
            run_scenario(scn, out, figures=False, live=feed)
        finally:
            feed.finish()

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


@pytest.mark.parametrize("method", ["RK45", "ROS34PW2"])
def test_sample_hook_on_the_compiled_path(method):
    scn = load_scenario("case1").with_overrides({"sim.t_final": 1.0, "sim.method": method})
    plant, ctrl, ref, kw = scn.build("seed")
    watch = Watch()
    res = simulate(plant, ctrl, ref, progress=watch, **kw)
    assert res.metadata["backend"] == "fast" and res.success
    _check_samples(watch, res)


def test_sample_hook_on_the_sampled_loop_and_plain_progress_unchanged():
    scn = load_scenario("panda-base-circle").with_overrides({"sim.t_final": 1.0, "plant.engine": "kinematic"})
    plant, ctrl, ref, kw = scn.build("seed")
    watch = Watch()
    res = simulate(plant, ctrl, ref, progress=watch, **kw)
    _check_samples(watch, res)
    plant, ctrl, ref, kw = scn.build("seed")
    seen: list[float] = []        # a plain function: called with t only, as before
    res2 = simulate(plant, ctrl, ref, progress=seen.append, **kw)
    assert seen and all(isinstance(t, float) for t in seen)
    np.testing.assert_array_equal(res.q, res2.q)


def test_a_sample_attribute_that_is_not_callable_is_refused():
    class Bad:
        sample = 3

        def __call__(self, t):
            pass

    scn = load_scenario("case1").with_overrides({"sim.t_final": 0.1})
    plant, ctrl, ref, kw = scn.build("seed")
    with pytest.raises(ValueError, match=r"^progress.sample: expected a callable"):
        simulate(plant, ctrl, ref, progress=Bad(), **kw)


class SlowFeed(LiveFeed):
    """A feed whose run thread waits 15 ms at each kept sample: the stream surely overlaps the run."""

    def sample(self, t: float, x: np.ndarray) -> None:
        n = self.samples()
        super().sample(t, x)
        if self.samples() > n:
            time.sleep(0.015)


def _events(url: str, feed: LiveFeed):
    """(event, data, feed.done when it arrived) of the stream, until "done"."""
    with urllib.request.urlopen(url, timeout=60) as r:
        event = None
        for raw in r:
            line = raw.decode().rstrip("\n")
            if line.startswith("event: "):
                event = line[7:]
            elif line.startswith("data: "):
                yield event, json.loads(line[6:]), feed.done
                if event == "done":
                    return


def _scene_json(html: str) -> dict:
    m = re.search(r'<script type="application/json" id="mobman-scene">(.*?)</script>', html, re.S)
    assert m, "no scene in the page"
    return json.loads(m.group(1))


def test_events_stream_increasing_t_while_the_run_computes_then_the_report(tmp_path):
    from mobman.viz.report import write_report

    scn = load_scenario("panda-base-circle").with_overrides({"sim.t_final": 2.0, "plant.engine": "kinematic"})
    out = tmp_path / "run"
    begun = threading.Event()
    feed = SlowFeed(on_begin=lambda f: begun.set())
    with ReportServer(out, live=feed) as server:
        server.start()
        body = urllib.request.urlopen(server.url, timeout=30).read().decode()   # before the run: a waiting page
        assert "being prepared" in body or "mobman-scene" in body

        thread = _run_in_background(scn, out, feed)
        assert begun.wait(120)
        live = _scene_json(urllib.request.urlopen(server.url, timeout=30).read().decode())
        assert live["live"] == {"events": "/events", "t_final": 2.0} and set(live["paths"]) == {"ee_d"}
        ts, during = [], 0
        for event, data, done in _events(server.url + "events", feed):
            if event == "samples":
                assert data["i0"] == len(ts)
                ts += data["t"]
                during += not done
        thread.join(60)
        assert during >= 3, "no samples arrived while the run computed"
        assert ts[0] == 0.0 and all(a < b for a, b in zip(ts, ts[1:])) and ts[-1] >= 1.9
        assert 50 <= len(ts) <= 110
        # resumes where a reconnecting page left off
        with urllib.request.urlopen(urllib.request.Request(server.url + "events",
                                                           headers={"Last-Event-ID": str(len(ts) - 6)})) as r:
            text = r.read().decode()
        assert '"i0": %d' % (len(ts) - 5) in text and "event: done" in text
        # after the run: the run's report, the scene as `mobman view` would serve it
        served = urllib.request.urlopen(server.url, timeout=120).read().decode()
        report = write_report(out, output=tmp_path / "report.html").read_text()
        assert "live" not in _scene_json(served)
        assert _scene_json(served) == _scene_json(report)


def test_run_view_flag_parses():
    from mobman.cli.main import build_parser

    args = build_parser().parse_args(["run", "case1", "--view", "--port", "8123", "--no-browser",
                                      "--serve-for", "2"])
    assert args.view and args.port == 8123 and args.no_browser and args.serve_for == 2.0
    args = build_parser().parse_args(["run", "case1"])
    assert not args.view and args.port == 0 and args.serve_for is None
    with pytest.raises(SystemExit):
        build_parser().parse_args(["run", "case1", "--view", "--port", "70000"])


def test_busy_port_is_one_line_and_exit_2(tmp_path, capsys):
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen(1)
        port = sock.getsockname()[1]
        code = main(["run", "case1", "--set", "sim.t_final=0.1", "--out", str(tmp_path / "r"), "--view",
                     "--no-browser", "--port", str(port), "--serve-for", "0"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith(f"mobman: error: --port {port}: ") and "in use" in err[0]
    assert not (tmp_path / "r" / "result.npz").exists()


def test_run_view_cli_writes_the_same_outputs(tmp_path, capsys):
    a, b = tmp_path / "plain", tmp_path / "view"
    over = ["--set", "sim.t_final=0.5"]
    assert main(["run", "case1", *over, "--out", str(a)]) in (0, 3)
    capsys.readouterr()
    assert main(["run", "case1", *over, "--out", str(b), "--view", "--no-browser", "--serve-for", "0"]) in (0, 3)
    cap = capsys.readouterr()
    urls = [ln for ln in cap.err.splitlines() if ln.startswith("live view of case1 at http://127.0.0.1:")]
    assert len(urls) == 1
    assert json.loads(cap.out.strip().splitlines()[-1])["out"] == str(b)    # stdout: the run's summary
    ra, rb = SimResult.load(a), SimResult.load(b)
    np.testing.assert_array_equal(ra.q, rb.q)
    np.testing.assert_array_equal(ra.tau, rb.tau)
    assert sorted(p.name for p in a.iterdir()) == sorted(p.name for p in b.iterdir())
    ma, mb = (json.loads((d / "metrics.json").read_text()) for d in (a, b))
    assert ma["ee_error"] == mb["ee_error"]


@needs_chromium
@pytest.mark.slow
def test_live_page_in_headless_chromium(tmp_path):
    scn = load_scenario("panda-base-circle").with_overrides({"sim.t_final": 3.0, "plant.engine": "kinematic"})
    out = tmp_path / "run"

    class Slower(LiveFeed):       # 3 s of run for the page to watch
        def sample(self, t, x):
            n = self.samples()
            super().sample(t, x)
            if self.samples() > n:
                time.sleep(0.03)

    begun = threading.Event()
    feed = Slower(on_begin=lambda f: begun.set(), wall=10.0)
    with ReportServer(out, live=feed) as server, HeadlessPage(width=960, height=700, timeout=60) as page:
        server.start()

        thread = _run_in_background(scn, out, feed)
        assert begun.wait(120)
        page.goto(server.url)
        page.evaluate("window.mobman.viewer.ready")
        assert page.evaluate("window.mobman.viewer.live") is True
        seen = [page.evaluate("window.mobman.viewer.samples()")]
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            time.sleep(0.25)
            n = page.evaluate("window.mobman && window.mobman.viewer.live ? window.mobman.viewer.samples() : -1")
            if n == -1 or feed.done:      # the run ended: the page reloads
                break
            seen.append(n)
        assert max(seen) > min(seen) and len(set(seen)) >= 3, seen
        thread.join(60)
        # the page reloads into the report
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                if page.evaluate("!!(window.mobman && window.mobman.viewer && !window.mobman.viewer.live "
                                 "&& document.querySelector('#mobman-scene') "
                                 "&& !JSON.parse(document.querySelector('#mobman-scene').textContent).live)"):
                    break
            except Exception:    # noqa: BLE001 (the page is reloading)
                pass
            time.sleep(0.5)
        stats = page.evaluate("window.mobman.viewer.ready")
        assert stats["frames"] > 2
        assert page.errors == [], page.errors


@pytest.mark.parametrize("name", ["case1", "tiago-reach"])
def test_live_scene_poser_agrees_with_the_scene(name):
    """The poses of the streamed samples are the scene's: meshes (TIAGo's URDF) or shapes."""
    from mobman.viz.scene import live_scene, pose7

    scn = load_scenario(name)
    plant, ctrl, ref, kw = scn.build("seed")
    meta = {"robot": plant.robot.to_dict(), "velocities": getattr(plant, "velocities", "wheels")}
    q0 = np.asarray(kw["q0"], dtype=float)
    scene, poser = live_scene(meta, q0, ref_t=np.array([0.0, 1.0]), ref_ee=np.zeros((2, 3)))
    if name == "tiago-reach" and scene.kind != "meshes":
        pytest.skip(f"TIAGo's meshes not available: {scene.note}")
    np.testing.assert_allclose(poser(q0[None], np.zeros((1, 2)))[0], pose7(scene.poses[0]), atol=1e-9)
    q1 = q0 + 0.1
    p1 = poser(np.stack([q0, q1]), np.array([[0.0, 0.0], [0.5, -0.5]]))
    assert p1.shape == (2, len(scene.bodies), 7) and not np.allclose(p1[0], p1[1])
