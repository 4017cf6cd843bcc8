"""Issue 25: the report's 3D view (URDF meshes, or shapes), checked in Python and in headless Chromium.

The TIAGo run is a kinematic playback of tiago-reach (the base drives the scenario's curve,
the arm joints swing, 4 s at 100 Hz), so the test is about the viewer and not the
controller: no compiled loop, a few seconds in all.
"""

from __future__ import annotations

import io
import json
import re

import numpy as np
import pytest

from mobman import robots
from mobman.sim import SimResult
from mobman.viz.browser import HeadlessPage, find_chromium
from mobman.viz.report import write_report
from mobman.viz.scene import build_scene, link_frames, primitive_bodies, wheel_angles

CHROMIUM = find_chromium()
needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium not installed "
                                                             "(Debian: apt-get install -y chromium)")


def _has_meshes() -> bool:
    try:
        robots.example_robot_data_file("tiago_description", "robots", "tiago_no_hand.urdf")
        import fast_simplification  # noqa: F401
        import trimesh  # noqa: F401
    except (ModuleNotFoundError, FileNotFoundError, ImportError):
        return False
    return True


needs_meshes = pytest.mark.skipif(not _has_meshes(), reason="needs example-robot-data, trimesh and "
                                                            "fast-simplification (mobman[robots,viz])")


def tiago_playback(t_final: float = 4.0, rate: float = 100.0) -> SimResult:
    """tiago-reach played back kinematically: the reference's base curve, swinging arm joints."""
    from mobman.model import Model
    from mobman.scenarios import load_scenario

    scn = load_scenario("tiago-reach")
    spec = robots.get("tiago")
    model = Model(spec)
    _, _, ref, kw = scn.build()
    t = np.linspace(0.0, t_final, int(round(t_final * rate)) + 1)
    xd, yd = np.full_like(t, 0.1), 0.1 * np.sin(0.2 * t)
    th = np.arctan2(yd, xd)
    q0 = np.asarray(kw["q0"], dtype=float)[3:]
    arm = q0 + 0.35 * np.sin(0.8 * t)[:, None] * np.array([0.2, 1, 0.6, 1, 0.8, 1, 1, 1])
    q = np.column_stack([0.1 * t, 0.5 * (1 - np.cos(0.2 * t)), th, arm])
    v, w = np.hypot(xd, yd), np.gradient(th, t)
    r, d = spec.base.wheel_radius, spec.base.half_track
    eta = np.column_stack([(v + d * w) / r, (v - d * w) / r, np.gradient(arm, t, axis=0)])
    ee = np.array([model.ee_position(qk) for qk in q])
    ee_d = np.array([ref(tk).ee for tk in t])
    n, z = len(t), np.zeros((len(t), eta.shape[1]))
    meta = {"robot": spec.to_dict(), "velocities": "wheels", "scenario": "tiago-reach",
            "scenario_data": json.loads(json.dumps(scn.data, default=str)), "t_final": t_final}
    return SimResult(t=t, q=q, eta=eta, eta_c=eta, eta_c_dot=z, tau=z, tau_bar=z, p_hat=np.zeros((n, 0)), ee=ee,
                     ee_d=ee_d, base_vel=np.column_stack([xd, yd]), base_vel_d=np.column_stack([xd, yd]),
                     zeta=np.zeros((n, 0)), zeta_d=np.zeros((n, 0)), message="kinematic playback",
                     metadata=meta)


@pytest.fixture(scope="module")
def tiago_dir(tmp_path_factory):
    from mobman.viz.plots import plot_result

    folder = tmp_path_factory.mktemp("tiago_playback")
    result = tiago_playback()
    result.save(folder)
    plot_result(result, folder)
    return folder


@pytest.fixture(scope="module")
def thesis_dir(tmp_path_factory):
    from mobman.runner import run_scenario
    from mobman.scenarios import load_scenario

    folder = tmp_path_factory.mktemp("thesis_run")
    run_scenario(load_scenario("case1").with_overrides({"sim.t_final": 1.0}), folder)
    return folder


#: A page with a WebGL context: the browser's GPU process starts once, as in a browser already open.
WARM_UP = ("data:text/html,<canvas id=c></canvas>"
           "<script>document.getElementById('c').getContext('webgl2').clear(0)</script>")


@pytest.fixture(scope="module")
def page():
    if CHROMIUM is None:
        pytest.skip("headless Chromium not installed (Debian: apt-get install -y chromium)")
    with HeadlessPage(width=1280, height=900) as p:
        p.goto(WARM_UP)
        yield p


# ------------------------------------------------------------------ the scene, in Python
@needs_meshes
def test_tiago_scene_has_the_urdfs_meshes_where_the_model_puts_them(tiago_dir):
    from mobman.model import Model

    result = SimResult.load(tiago_dir)
    scene = build_scene(result, fps=30)
    assert scene.kind == "meshes" and scene.note == "meshes from tiago_no_hand.urdf"
    names = [b.name for b in scene.bodies]
    assert {"base_link", "wheel_left_link", "wheel_right_link", "torso_lift_link", "arm_6_link"} <= set(names)
    assert scene.n_meshes >= 25 and 10_000 <= scene.mesh_triangles <= 120_000
    assert len(scene.t) == 121 and scene.poses.shape == (121, len(names), 4, 4)
    # the URDF's forward kinematics (every link, fixed and locked joints included) against the
    # derived model: arm_tool_link's origin is the end effector
    model = Model(robots.get("tiago"))
    q = np.column_stack([np.interp(scene.t, result.t, c) for c in result.q.T])
    tool = scene.poses[:, names.index("arm_tool_link"), :3, 3]
    np.testing.assert_allclose(tool, [model.ee_position(qk) for qk in q], atol=1e-12)
    # the wheels stand on the ground (axle at height R) and turn by the integrated wheel angle
    r = robots.get("tiago").base.wheel_radius
    wl = scene.poses[:, names.index("wheel_left_link")]
    np.testing.assert_allclose(wl[:, 2, 3], r, atol=1e-9)
    ang = wheel_angles(result, scene.t)[:, 1]
    base = scene.poses[:, names.index("base_link")]
    rel = np.einsum("fji,fjk->fik", base[:, :3, :3], wl[:, :3, :3])      # the wheel in the base frame
    turn = np.einsum("ji,fjk->fik", rel[0], rel)                         # its rotation since t = 0
    cos_turned = 0.5 * (np.trace(turn, axis1=1, axis2=2) - 1.0)
    np.testing.assert_allclose(cos_turned, np.cos(ang - ang[0]), atol=1e-6)
    assert ang[-1] > 3.0                                  # 0.4 m of travel on a 9.85 cm wheel: 4 rad


def test_shapes_follow_the_derived_model(three_link_robot):
    """A robot built in Python: its link frames (numpy) against the derived model's joint points."""
    from mobman.model import Model

    model = Model(three_link_robot)
    rng = np.random.default_rng(4)
    q = rng.uniform(-1.5, 1.5, size=(5, model.nq))
    frames = link_frames(three_link_robot, q)
    for k in range(len(q)):
        ee = frames[k, -1] @ np.r_[three_link_robot.ee_xyz, 1.0]
        np.testing.assert_allclose(ee[:3], model.ee_position(q[k]), atol=1e-12)
        np.testing.assert_allclose(frames[k, :, :3, 3], model.joint_points(q[k])[1:-1], atol=1e-12)
    bodies, poses = primitive_bodies(three_link_robot, q, np.zeros((5, 2)))
    assert [b.name for b in bodies] == ["base", "wheel_right", "wheel_left", "shoulder", "upper_arm", "forearm"]
    assert poses.shape == (5, 6, 4, 4)
    np.testing.assert_allclose(poses[:, 2, 1, 3] - q[:, 1], three_link_robot.base.half_track * np.cos(q[:, 2]),
                               atol=1e-12)


def test_thesis_scene_is_shapes_with_a_reason(thesis_dir):
    scene = build_scene(SimResult.load(thesis_dir))
    assert scene.kind == "shapes" and "not imported from a URDF" in scene.note
    assert scene.n_meshes >= 8          # base, 2 x (disc + mark), 2 x (joint + link), the end effector


@needs_meshes
def test_without_the_viz_extra_the_view_falls_back_to_shapes(tiago_dir, monkeypatch):
    import builtins

    real = builtins.__import__

    def no_trimesh(name, *args, **kwargs):
        if name.split(".")[0] in ("trimesh", "fast_simplification"):
            raise ImportError(f"No module named {name!r}")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_trimesh)
    scene = build_scene(SimResult.load(tiago_dir))
    assert scene.kind == "shapes" and 'pip install "mobman[viz]"' in scene.note


@needs_meshes
def test_urdf_not_found_says_so(tiago_dir, tmp_path):
    result = SimResult.load(tiago_dir)
    result.metadata["robot"]["source"] = result.metadata["robot"]["source"].replace(
        "tiago_no_hand.urdf", "no_such_robot.urdf", 1)
    scene = build_scene(result)
    assert scene.kind == "shapes" and "no_such_robot.urdf (the robot's URDF) was not found" in scene.note
    with pytest.raises(FileNotFoundError, match="urdf: no such file"):
        build_scene(result, urdf=tmp_path / "missing.urdf")


@pytest.mark.parametrize("kw,match", [({"fps": 0}, "fps: expected a positive number, got 0"),
                                      ({"max_triangles": 10}, "max_triangles: expected an integer of at least")])
def test_build_scene_checks_its_arguments(thesis_dir, kw, match):
    with pytest.raises(ValueError, match=match):
        build_scene(SimResult.load(thesis_dir), **kw)


def test_light_report_has_no_script(thesis_dir, tmp_path):
    text = write_report(thesis_dir, animation=False, output=tmp_path / "light.html").read_text()
    assert "<script" not in text and 'id="viewer"' not in text
    assert "3D view and animation left out (--no-animation)" in text


# ------------------------------------------------------------------ in the browser
def _png(data: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB")).astype(int)


def _open(page: HeadlessPage, path) -> dict:
    page.errors.clear()
    page.requests.clear()
    page.goto(path)
    return page.evaluate("window.mobman.viewer.ready")


def _offline(page: HeadlessPage) -> list[str]:
    return [u[:80] for u in page.requests if not u.startswith(("file:", "data:", "blob:", "about:"))]


@needs_meshes
@needs_chromium
def test_tiago_report_in_headless_chromium(tiago_dir, page, tmp_path):
    """Issue 25's bullets for a 4 s tiago-reach report: ready within 5 s, at least 10 meshes
    and 10,000 triangles, the canvas drawn, the robot moved between t = 0 and 4 s, no console
    error, at most 25 MB, nothing loaded from elsewhere."""
    path = write_report(tiago_dir, output=tmp_path / "report.html")
    assert path.stat().st_size <= 25 * 2**20, path.stat().st_size
    stats = _open(page, path)
    for _ in range(2):      # the machine is shared: up to two more loads, if other processes had the cores
        if stats["ms"]["ready"] < 5000:      # (unloaded, 0.6 to 2.2 s; 5.3 s at a load average of 8 on 2 cores)
            break
        stats = _open(page, path)
    assert stats["ms"]["ready"] < 5000, stats["ms"]          # since the page began to load
    assert stats["kind"] == "meshes" and stats["meshes"] >= 10 and stats["triangles"] >= 10_000, stats
    box = page.element_box("#viewer canvas")
    assert box["y"] < 400 and box["width"] > 1000            # first on the page
    page.evaluate("window.mobman.viewer.setTime(0)")
    a = _png(page.screenshot(box))
    page.evaluate("window.mobman.viewer.setTime(4)")
    b = _png(page.screenshot(box))
    assert page.evaluate("window.mobman.viewer.time()") == pytest.approx(4.0)
    background = np.array([238, 241, 245])
    drawn = np.abs(a - background).sum(axis=2) > 40
    assert drawn.mean() > 0.03, drawn.mean()                 # the robot and the grid, not a blank canvas
    assert len(np.unique(a.reshape(-1, 3), axis=0)) > 200    # shaded meshes, not one flat colour
    moved = np.abs(a - b).sum(axis=2) > 40
    assert moved.mean() > 0.01, moved.mean()
    assert page.errors == [], page.errors
    assert _offline(page) == []
    from PIL import Image

    Image.fromarray(a.astype(np.uint8)).save(tmp_path / "tiago-t0.png")


@needs_meshes
@needs_chromium
def test_plots_and_robot_move_together(tiago_dir, page, tmp_path):
    """The pointer over a time plot sets the robot's time; the robot's time moves the plots' cursors."""
    path = write_report(tiago_dir, output=tmp_path / "report.html")
    _open(page, path)
    axes = json.loads(page.evaluate("document.getElementById('fig-ee_x').getAttribute('data-time-axes')"))
    x0, x1, y0, y1, tmin, tmax = axes[0]
    page.evaluate("document.getElementById('fig-ee_x').scrollIntoView()")
    r = page.evaluate("(() => { const r = document.querySelector('#fig-ee_x img').getBoundingClientRect();"
                      " return [r.left, r.top, r.width, r.height]; })()")
    fx = x0 + 0.75 * (x1 - x0)
    px, py = r[0] + fx * r[2], r[1] + 0.5 * (y0 + y1) * r[3]
    page.call("Input.dispatchMouseEvent", {"type": "mouseMoved", "x": px, "y": py})
    t = page.evaluate("window.mobman.viewer.time()")
    assert t == pytest.approx(tmin + 0.75 * (tmax - tmin), abs=0.02 * (tmax - tmin))
    page.evaluate("window.mobman.viewer.setTime(1.0)")
    left = page.evaluate("document.querySelector('#fig-ee_x .plot-cursor').style.left")
    f = (1.0 - tmin) / (tmax - tmin)
    assert float(left.rstrip("%")) == pytest.approx(100 * (x0 + f * (x1 - x0)), abs=0.01)
    assert page.errors == [], page.errors


@needs_chromium
def test_thesis_report_draws_its_shapes(thesis_dir, page, tmp_path):
    path = write_report(thesis_dir, output=tmp_path / "report.html")
    text = path.read_text()
    assert re.search(r"thesis_5dof, drawn from shapes from the robot description", text)
    stats = _open(page, path)
    assert stats["kind"] == "shapes" and stats["meshes"] >= 3, stats
    box = page.element_box("#viewer canvas")
    page.evaluate("window.mobman.viewer.setTime(0)")
    a = _png(page.screenshot(box))
    page.evaluate("window.mobman.viewer.setTime(1)")
    b = _png(page.screenshot(box))
    assert (np.abs(a - np.array([238, 241, 245])).sum(axis=2) > 40).mean() > 0.02
    assert (np.abs(a - b).sum(axis=2) > 40).mean() > 0.002
    assert page.errors == [] and _offline(page) == []
