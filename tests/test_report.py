"""The HTML report (self-contained, rendered in headless Chromium), the animation and their CLI."""

from __future__ import annotations

import re
import shutil
import subprocess
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from mobman.cli import main
from mobman.runner import run_scenario
from mobman.scenarios import load_scenario
from mobman.sim import SimResult
from mobman.viz.animate import animate, frame_times
from mobman.viz.claims import CLAIMS, measure_claims
from mobman.viz.report import REPORT_NAME, write_report

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def one_line_error(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, f"expected one line on stderr, got:\n{err}"
    assert lines[0].startswith("mobman: error:"), lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """case1 for 1 s, with its figures."""
    folder = tmp_path_factory.mktemp("report_run")
    run_scenario(load_scenario("case1").with_overrides({"sim.t_final": 1.0}), folder)
    return folder


@pytest.fixture(scope="module")
def report(run_dir):
    path = write_report(run_dir, fps=5)
    return path, path.read_text()


def test_report_is_one_self_contained_file(run_dir, report):
    path, text = report
    assert path == run_dir / REPORT_NAME
    # the scripts (the scene's JSON, three.js, the viewer) are inline: no src, nothing fetched
    tags = re.findall(r"<script[^>]*>", text, flags=re.IGNORECASE)
    assert tags == ['<script type="application/json" id="mobman-scene">', "<script>", "<script>"], tags
    outside = re.sub(r"<script[^>]*>.*?</script>", "", text, flags=re.DOTALL | re.IGNORECASE)
    assert "<link" not in outside.lower() and "@import" not in outside
    assert not re.search(r"https?://", outside), "no links to anywhere"
    assert not re.search(r"url\(", outside)
    assert not re.search(r"\bfetch\(|XMLHttpRequest|importScripts|\bimport\(", text)
    srcs = re.findall(r'\b(?:src|href)="([^"]*)"', outside)
    assert srcs and all(s.startswith("data:") for s in srcs), [s[:40] for s in srcs if not s.startswith("data:")]


def test_report_has_every_figure_and_the_3d_view(run_dir, report):
    _, text = report
    pngs = sorted(p.stem for p in run_dir.glob("*.png"))
    assert len(pngs) == 11
    for stem in pngs:
        assert f'id="fig-{stem}"' in text
    assert text.count('src="data:image/png;base64,') == len(pngs)
    # the 3D view comes first; no GIF unless the folder has one (mobman animate)
    assert text.index('id="viewer"') < text.index('id="metrics"') < text.index('id="figures"')
    assert 'src="data:image/gif;base64,' not in text
    # the time plots carry their axes for the link with the 3D view; the paths do not
    assert text.count("data-time-axes=") == len(pngs) - 2
    assert 'id="fig-xy_path"><img' in text


def test_report_has_scenario_metrics_and_claims(report):
    _, text = report
    for needle in ("Scenario", "Robot", "thesis_5dof", "Reference (expressions of t)", "0.1 + 0.05*sin(t)",
                   "Controller and gains", "damping", "Integrator", "RK45", "Metrics", "end-effector error",
                   "torque peak", "Thesis claims beside this run (case1)", "around 2 seconds",
                   "n/a (run ends at 1 s, before 2 s)", "Reference check: <b>infeasible</b>",
                   "workspace boundary"):
        assert needle in text, needle
    # a shortened run says that it is not the seed case
    assert re.search(r"differs from the seed case case1 in\s*<code>sim.t_final</code>", text)


def test_claims_cover_the_seed_cases():
    assert set(CLAIMS) == {"case1", "case1-z1", "case2", "case3", "mbc"}
    names = set(load_scenario(n).name for n in CLAIMS)
    assert names == set(CLAIMS)


def test_claims_measured_on_a_run(run_dir):
    import json

    result = SimResult.load(run_dir)
    metrics = json.loads((run_dir / "metrics.json").read_text())
    rows = dict((q, m) for q, _, m in measure_claims(result, metrics))
    assert rows["EE error max after 2 s"].startswith("n/a")
    assert rows["EE error at the end"].endswith("at t = 1 s")
    final = result.ee[-1]
    assert f"{final[0]:.3f}" in rows["final EE position"]
    result.metadata["scenario"] = "my-own-case"
    assert measure_claims(result, metrics) == []


def test_report_without_figures_or_metrics_renders_them(run_dir, tmp_path):
    for name in ("result.npz", "metadata.json"):
        shutil.copy(run_dir / name, tmp_path / name)
    path = write_report(tmp_path, animation=False, output=tmp_path / "r.html")
    text = path.read_text()
    assert text.count('src="data:image/png;base64,') == 11
    assert "3D view and animation left out" in text


def _screenshot(html: Path, png: Path, height: int) -> None:
    subprocess.run(["bash", str(ROOT / "scripts" / "screenshot_report.sh"), str(html.parent), str(png),
                    f"1280,{height}"], check=True, capture_output=True, timeout=120)


@pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium not installed (Debian: apt-get install -y chromium)")
def test_report_renders_in_headless_chromium(report, tmp_path):
    """Rendered 1280 pixels wide, every figure is decoded and lies in the first 4000 pixels."""
    from PIL import Image

    path, _ = report
    shot = tmp_path / "report.png"
    _screenshot(path, shot, 6000)   # a window taller than the page: the lower part must stay empty of plots
    img = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    assert img.shape == (6000, 1280, 3)
    top = img[:4000]
    # matplotlib's C0 blue and C3 red drawn in the embedded figures: the images decoded
    blue = np.all(np.abs(top - [31, 119, 180]) < 30, axis=2)
    red = np.all(np.abs(top - [214, 39, 40]) < 30, axis=2).sum()
    assert blue.sum() > 1000 and red > 500, (blue.sum(), red)
    # the last row with plot-blue pixels (the lowest figure; the scenario tables below have
    # none) is above 4000: a 1280 x 4000 screenshot shows every figure
    rows = np.flatnonzero(np.all(np.abs(img - [31, 119, 180]) < 30, axis=2).any(axis=1))
    assert rows.max() < 4000, rows.max()
    # and the figures are spread over the page, not one broken strip: below the 3D view, the
    # claims and the metrics (the first 1000 pixels and more), plot-blue rows over three rows
    # of figures (about 300 pixels each)
    figs = rows[rows >= 1000]
    assert len(figs) and figs.max() - figs.min() > 700, (figs.min(), figs.max()) if len(figs) else rows
    Image.fromarray(top.astype(np.uint8)).save(tmp_path / "report-1280x4000.png")


# ------------------------------------------------------------------ animation
def test_frame_times():
    t = np.linspace(0, 10, 1001)

    class R:
        pass

    res = R()
    res.t = t
    assert len(frame_times(res, 10)) == 101
    assert len(frame_times(res, 10, speed=2)) == 51
    assert len(frame_times(res, 10, max_frames=20)) == 20
    with pytest.raises(ValueError, match="fps"):
        frame_times(res, 0)


def test_animate_gif_and_mp4(run_dir, tmp_path):
    from PIL import Image

    result = SimResult.load(run_dir)
    gif = animate(result, tmp_path / "a.gif", fps=5, dpi=40, quiet=True)
    with Image.open(gif) as im:
        assert im.n_frames == 6 and im.size == (400, 200)
    mp4 = animate(result, tmp_path / "a.mp4", fps=5, dpi=40, quiet=True)
    head = mp4.read_bytes()[:12]
    assert head[4:8] == b"ftyp"
    assert not list(tmp_path.glob(".*tmp*"))


# ------------------------------------------------------------------ CLI
def test_cli_report(run_dir, tmp_path, capsys):
    out = tmp_path / "r.html"
    assert main(["report", str(run_dir), "-o", str(out), "--no-animation"]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {out}"
    assert out.read_text().count("data:image/png") == 11


def test_cli_animate(run_dir, tmp_path, capsys):
    out = tmp_path / "x.mp4"
    assert main(["animate", str(run_dir), "-o", str(out), "--fps", "4", "--dpi", "40", "--quiet"]) == 0
    assert out.is_file() and capsys.readouterr().out == ""


def case1_short_toml(path: Path, t_final: float) -> Path:
    text = (resources.files("mobman.scenarios") / "case1.toml").read_text()
    assert "t_final = 10.0" in text
    path.write_text(text.replace("t_final = 10.0", f"t_final = {t_final}"))
    return path


def test_cli_run_with_report(tmp_path):
    toml = case1_short_toml(tmp_path / "short.toml", 0.3)
    out = tmp_path / "o"
    assert main(["run", str(toml), "--out", str(out), "--report", "--quiet"]) == 0
    text = (out / REPORT_NAME).read_text()
    assert 'id="viewer"' in text and text.count("data:image/png") == 11


@pytest.mark.parametrize("argv,needle", [
    (["report", "{missing}"], "not found"),
    (["report", "{empty}"], "not a run folder"),
    (["animate", "{missing}"], "not found"),
    (["animate", "{empty}"], "not a run folder"),
    (["animate", "{run}", "-o", "{tmp}/x.avi"], ".gif"),
    (["animate", "{run}", "--format", "mp4", "-o", "{tmp}/x.gif"], ".mp4"),
])
def test_cli_bad_arguments_return_2(argv, needle, run_dir, tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    subst = {"missing": str(tmp_path / "missing"), "empty": str(tmp_path / "empty"), "run": str(run_dir),
             "tmp": str(tmp_path)}
    assert main([a.format(**subst) for a in argv]) == 2
    assert needle in one_line_error(capsys.readouterr().err)


@pytest.mark.parametrize("argv,needle", [
    (["report"], "dir"),
    (["report", ".", "--fps", "0"], "--fps"),
    (["report", ".", "--bogus"], "--bogus"),
    (["animate", ".", "--format", "avi"], "avi"),
    (["animate", ".", "--fps", "-3"], "--fps"),
    (["animate", ".", "--speed", "abc"], "--speed"),
    (["animate", ".", "--dpi", "5"], "--dpi"),
    (["run", "case1", "--report", "--bogus"], "--bogus"),
])
def test_cli_bad_arguments_exit_2(argv, needle, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert needle in one_line_error(capsys.readouterr().err)


def test_cli_run_unknown_scenario_exit_2(capsys, tmp_path):
    assert main(["run", "no_such_case", "--out", str(tmp_path / "o")]) == 2
    assert "no_such_case" in one_line_error(capsys.readouterr().err)
