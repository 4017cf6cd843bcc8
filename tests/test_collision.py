"""Obstacles and distances (model/collision.py) against independent truth.

- TIAGo: every collision shape placed where Pinocchio places it (its own URDF loading,
  ``buildGeomFromUrdf(..., COLLISION)``), and each distance against coal run by the test on
  Pinocchio's shapes (meshes as their convex representation) at Pinocchio's placements.
- Exact sphere-sphere distances (the end effector's sphere and a sphere obstacle), with the
  end effector from the derived Model, and J against -n^T of the Model's ee_jacobian.
- J against central differences of d (TIAGo and the thesis robot).
- Bad input (one line, every problem, field paths), the TOML round trip, ``mobman run`` exit 2.
"""

from __future__ import annotations

import math
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
import tomli_w

coal = pytest.importorskip("coal")

import mobman  # noqa: E402
from mobman.model.collision import CollisionModel, Obstacle  # noqa: E402
from mobman.robots import thesis_5dof  # noqa: E402
from mobman.scenarios.config import ScenarioConfig  # noqa: E402

OBSTACLES = (Obstacle(shape="sphere", position=(0.6, 0.3, 0.8), size=0.1),
             Obstacle(shape="box", position=(0.8, -0.4, 0.5), size=(0.3, 0.3, 1.0), rpy=(0.1, -0.2, 0.3)),
             Obstacle(shape="cylinder", position=(-0.5, 0.4, 0.6), size=(0.15, 1.2), rpy=(0.4, 0.0, 0.0)))


def _tiago_path() -> Path:
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        pytest.skip("example-robot-data is not installed (pip install 'mobman[robots]')")
    for f in dist.files or ():
        if f.parts[-3:] == ("tiago_description", "robots", "tiago_no_hand.urdf"):
            return Path(dist.locate_file(f))
    pytest.skip("example-robot-data has no tiago_description/robots/tiago_no_hand.urdf")


@pytest.fixture(scope="module")
def tiago():
    path = _tiago_path()
    robot = mobman.robots.tiago()
    return path, robot, CollisionModel.build(robot, None, OBSTACLES)


def random_q(robot, rng) -> np.ndarray:
    lim = robot.position_limits()
    q = np.empty(robot.nq)
    q[:2] = rng.uniform(-0.5, 0.5, 2)
    q[2] = rng.uniform(-math.pi, math.pi)
    lo, hi = np.where(np.isfinite(lim[:, 0]), lim[:, 0], -math.pi), np.where(np.isfinite(lim[:, 1]), lim[:, 1], math.pi)
    q[3:] = rng.uniform(lo, hi)
    return q


# ------------------------------------------------------------------ TIAGo against Pinocchio + coal
def test_tiago_against_pinocchio_and_coal(tiago):
    pin = pytest.importorskip("pinocchio")
    path, robot, cm = tiago
    assert "collision" in cm.note and len(cm.shapes) == 26
    model = pin.buildModelFromUrdf(str(path), pin.JointModelPlanar())
    geom = pin.buildGeomFromUrdf(model, str(path), pin.GeometryType.COLLISION, package_dirs=[str(path.parents[4])])
    data, gdata = model.createData(), pin.GeometryData(geom)
    ref_geoms = {}
    for o in geom.geometryObjects:
        g = o.geometry
        if isinstance(g, coal.BVHModelBase):       # a mesh: its convex hull (qhull on Pinocchio's vertices)
            pts = coal.StdVec_Vec3s()
            pts.extend([np.array(v) for v in g.vertices()])
            g = coal.Convex.convexHull(pts, False, None)
        ref_geoms[o.name] = (geom.getGeometryId(o.name), g)
    assert {s.name for s in cm.shapes} == set(ref_geoms)
    obstacles = []
    for o in OBSTACLES:        # the obstacles built here, straight from the numbers above
        shape = {"sphere": lambda s: coal.Sphere(s), "box": lambda s: coal.Box(*s),
                 "cylinder": lambda s: coal.Cylinder(*s)}[o.shape](o.size)
        obstacles.append((shape, coal.Transform3s(pin.rpy.rpyToMatrix(*o.rpy), np.array(o.position))))
    req = coal.DistanceRequest()
    req.gjk_tolerance = 1e-9
    rng = np.random.default_rng(5)
    worst_pose = worst_d = 0.0
    worst_pair = None
    for _ in range(12):
        q = random_q(robot, rng)
        qp = pin.neutral(model)
        qp[:4] = [q[0], q[1], math.cos(q[2]), math.sin(q[2])]
        for name, v in zip(["torso_lift_joint"] + [f"arm_{i}_joint" for i in range(1, 8)], q[3:]):
            qp[model.joints[model.getJointId(name)].idx_q] = v
        pin.updateGeometryPlacements(model, data, geom, gdata, qp)
        poses = cm.shape_poses(q)
        for k, s in enumerate(cm.shapes):
            m = gdata.oMg[ref_geoms[s.name][0]]
            worst_pose = max(worst_pose, np.abs(poses[k, :3, :3] - m.rotation).max(),
                             np.abs(poses[k, :3, 3] - m.translation).max())
        got = cm.evaluate(q, influence=np.inf)
        assert len(got) == len(cm.pairs)
        for i, (a, b) in enumerate(cm.pairs):
            ia, ga = ref_geoms[a]
            ta = coal.Transform3s(gdata.oMg[ia].rotation, gdata.oMg[ia].translation)
            if got.kind[i] >= 0:
                gb, tb = obstacles[got.kind[i]]
            else:
                ib, gb = ref_geoms[b]
                tb = coal.Transform3s(gdata.oMg[ib].rotation, gdata.oMg[ib].translation)
            res = coal.DistanceResult()
            want = coal.distance(ga, ta, gb, tb, req, res)
            if abs(got.d[i] - want) > worst_d:
                worst_d, worst_pair = abs(got.d[i] - want), (a, b, got.d[i], want)
    print(f"\nTIAGo vs Pinocchio + coal: poses {worst_pose:.1e}, distances {worst_d:.1e} m", worst_pair)
    assert worst_pose < 1e-12
    assert worst_d < 1e-6          # GJK (separated) and EPA (penetrating) tolerances


def test_tiago_self_pairs_follow_the_rule(tiago):
    _, robot, cm = tiago
    carrier = {s.name: s.carrier for s in cm.shapes}
    self_pairs = [p for p, k in zip(cm.pairs, cm._kind) if k < 0]
    assert self_pairs and len(cm.pairs) == len(cm.shapes) * len(OBSTACLES) + len(self_pairs)
    for a, b in self_pairs:
        assert abs(carrier[a] - carrier[b]) >= 2, (a, b)
    reasons = {r.split(" (")[0] for _, _, r in cm.skipped}
    assert reasons <= {"parent and child", "in contact at the reference q"}
    assert ("arm_1_link_0", "torso_fixed_column_link_0") not in self_pairs
    assert any({"arm_5_link_0", "base_link_0"} == {a, b} for a, b in self_pairs)
    no_self = CollisionModel.build(robot, None, OBSTACLES, self_collision=False)
    assert len(no_self.pairs) == len(cm.shapes) * len(OBSTACLES) and not no_self.skipped


def test_min_gap_leaves_out_the_self_pairs_that_start_inside_it(tiago):
    """min_gap (the QP passes its safety distance): the self pairs nearer than it at the
    reference q are skipped, named with their distance; the rest of the pairs stay."""
    _, robot, cm = tiago
    gapped = CollisionModel.build(robot, None, OBSTACLES, min_gap=0.03)
    extra = [(a, b) for a, b, r in gapped.skipped if "inside the gap" in r]
    assert ("arm_5_link_0", "arm_tool_link_0") in extra
    assert set(gapped.pairs) == set(cm.pairs) - {p for p in cm.pairs if p in extra or p[::-1] in extra}


def check_gradient(cm, q, h=1e-5, tol=2e-4):
    got = cm.evaluate(q, influence=np.inf)
    fd = np.zeros_like(got.J)
    for k in range(cm.nq):
        e = np.zeros(cm.nq)
        e[k] = h
        fd[:, k] = (cm.evaluate(q + e, influence=np.inf).d - cm.evaluate(q - e, influence=np.inf).d) / (2 * h)
    err = np.abs(fd - got.J).max(axis=1)
    # separated pairs (GJK): tight; penetrating ones (EPA's depth and normal, a polytope's faces): 1e-2
    err = np.where(got.d > 1e-3, err, err * tol / 1e-2)
    assert err.max() < tol, [(got.names[i], err[i], got.d[i]) for i in np.argsort(-err)[:3]]
    return got


def test_tiago_gradient_against_central_differences(tiago):
    _, robot, cm = tiago
    rng = np.random.default_rng(8)
    for _ in range(3):
        got = check_gradient(cm, random_q(robot, rng))
        assert np.all(got.J[got.kind >= 0, 3:].any(axis=1) | (np.abs(got.J[got.kind >= 0]).sum(axis=1) > 0))


def test_tiago_influence_keeps_the_near_pairs(tiago):
    _, robot, cm = tiago
    q = random_q(robot, np.random.default_rng(9))
    every = cm.evaluate(q, influence=np.inf)
    near = cm.evaluate(q, influence=0.3)
    want = [n for n, d in zip(every.names, every.d) if d < 0.3]
    assert list(near.names) == want and np.all(near.d < 0.3)
    np.testing.assert_allclose(near.d, every.d[every.d < 0.3], atol=1e-12)
    np.testing.assert_allclose(near.J, every.J[every.d < 0.3], atol=1e-12)


# ------------------------------------------------------------------ exact: spheres
def test_sphere_sphere_exact_with_the_models_jacobian():
    robot = thesis_5dof()
    model = mobman.Model(robot)
    cm = CollisionModel.build(robot, model, [Obstacle(shape="sphere", position=(1.0, 0.5, 1.5), size=0.2)],
                              self_collision=False)
    ee = next(k for k, s in enumerate(cm.shapes) if s.name.endswith("/ee"))
    r_ee = float(cm.shapes[ee].geometry.radius)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(-1.5, 1.5, robot.nq)
        got = cm.evaluate(q, influence=np.inf)
        i = got.names.index(f"{cm.shapes[ee].name} | obstacle 0")
        c = model.ee_position(q)
        v = np.array([1.0, 0.5, 1.5]) - c
        assert got.d[i] == pytest.approx(np.linalg.norm(v) - r_ee - 0.2, abs=1e-9)
        np.testing.assert_allclose(got.normals[i], v / np.linalg.norm(v), atol=1e-9)
        np.testing.assert_allclose(got.J[i], -(v / np.linalg.norm(v)) @ model.ee_jacobian(q), atol=1e-9)


def test_penetration_is_negative():
    robot = thesis_5dof()
    model = mobman.Model(robot)
    q = np.array([0.0, 1.0, 0.0, 0.0, 1.2])
    c = model.ee_position(q)
    cm = CollisionModel.build(robot, model, [Obstacle(shape="sphere", position=tuple(c + [0.05, 0, 0]), size=0.1)],
                              self_collision=False)
    ee = next(s for s in cm.shapes if s.name.endswith("/ee"))
    got = cm.evaluate(q, influence=0.3)
    i = got.names.index(f"{ee.name} | obstacle 0")
    assert got.d[i] == pytest.approx(0.05 - ee.geometry.radius - 0.1, abs=1e-6)
    check_gradient(cm, q)          # smooth shapes, penetrating


def test_thesis_gradient_and_min_distance():
    robot = thesis_5dof()
    cm = CollisionModel.build(robot, mobman.Model(robot), OBSTACLES)
    assert "robot description" in cm.note
    rng = np.random.default_rng(4)
    Q = np.array([rng.uniform(-1.5, 1.5, robot.nq) for _ in range(15)])
    for q in Q[:4]:
        check_gradient(cm, q)
    dmin = cm.min_distance_per_obstacle(Q)
    want = np.full(len(OBSTACLES), np.inf)
    for q in Q:
        got = cm.evaluate(q, influence=np.inf)
        for k in range(len(OBSTACLES)):
            want[k] = min(want[k], got.d[got.kind == k].min())
    np.testing.assert_allclose(dmin, want, atol=1e-12)
    with pytest.raises(ValueError, match=r"q: expected 5 finite numbers"):
        cm.evaluate(np.zeros(4))


# ------------------------------------------------------------------ input
def test_obstacle_messages():
    with pytest.raises(ValueError) as exc:
        Obstacle(shape="sphere", position=(0, 0, 1), size=-1)
    assert str(exc.value) == "obstacle.size: expected a positive radius, got -1"
    with pytest.raises(ValueError) as exc:
        Obstacle.from_dict({"shape": "cone", "position": [0, 0], "size": 1, "colour": "red"}, "scene.obstacles[2]")
    msg = str(exc.value)
    assert "\n" not in msg
    for needle in ("scene.obstacles[2].colour: unknown key", "scene.obstacles[2].shape: expected one of 'sphere'",
                   "scene.obstacles[2].position: expected 3 finite numbers"):
        assert needle in msg
    with pytest.raises(ValueError, match=r"obstacle.size: expected 3 positive edge lengths \[lx, ly, lz\], got \[1, 2\]"):
        Obstacle(shape="box", position=(0, 0, 0), size=(1, 2))
    with pytest.raises(ValueError, match=r"obstacles\[0\]: expected an Obstacle"):
        CollisionModel.build(thesis_5dof(), None, [{"shape": "sphere"}])


def scenario(obstacles) -> dict:
    from importlib import resources

    import tomllib

    d = tomllib.loads((resources.files("mobman.scenarios") / "case1.toml").read_text())
    d["sim"]["t_final"] = 0.2
    d["scene"] = {"obstacles": obstacles}
    return d


def test_scene_table_round_trip():
    obs = [{"shape": "box", "position": [1.2, 0.0, 0.4], "size": [0.4, 0.8, 0.8], "rpy": [0.0, 0.0, 0.3],
            "name": "table"},
           {"shape": "sphere", "position": [0.0, 2.0, 1.0], "size": 0.2}]
    cfg = ScenarioConfig.from_dict(scenario(obs))
    assert cfg.obstacles[0] == Obstacle(shape="box", position=(1.2, 0, 0.4), size=(0.4, 0.8, 0.8), rpy=(0, 0, 0.3),
                                        name="table")
    again = ScenarioConfig.from_toml(cfg.to_toml())
    assert again == cfg and again.to_toml() == cfg.to_toml()
    assert cfg.to_dict()["scene"]["obstacles"] == obs
    assert ScenarioConfig.from_dict({k: v for k, v in scenario([]).items() if k != "scene"}).obstacles == ()


def test_scene_table_bad_input_one_line():
    bad = [{"shape": "sphere", "position": [0, 0, 1], "size": 0.1},
           {"shape": "torus", "position": [0, 0, 1], "size": 0.1},
           {"shape": "cylinder", "position": [0, 0, 1], "size": [0.1]},
           {"shape": "sphere", "position": [0, 0, 1], "size": -1}]
    with pytest.raises(ValueError) as exc:
        ScenarioConfig.from_dict(scenario(bad))
    msg = str(exc.value)
    assert "\n" not in msg
    assert "scene.obstacles[1].shape: expected one of" in msg
    assert "scene.obstacles[2].size: expected 2 positive numbers [radius, length], got [0.1]" in msg
    assert "scene.obstacles[3].size: expected a positive radius, got -1" in msg
    with pytest.raises(ValueError, match=r"scene.obstacles: expected an array of obstacle tables"):
        ScenarioConfig.from_dict(scenario({"shape": "sphere"}))


def test_cli_run_bad_obstacle_exits_2(tmp_path, capsys):
    from mobman.cli import main

    p = tmp_path / "bad.toml"
    p.write_text(tomli_w.dumps(scenario([{"shape": "sphere", "position": [0, 0, 1], "size": -1}])))
    code = main(["run", str(p), "--out", str(tmp_path / "o"), "--quiet"])
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1, lines
    assert lines[0].startswith("mobman: error: ") and "scene.obstacles[0].size: expected a positive radius" in lines[0]
    assert not (tmp_path / "o").exists()


def test_run_writes_obstacles_to_metadata_and_metrics(tmp_path):
    import json

    from mobman.runner import run_scenario
    from mobman.scenarios import scenario_from_data

    obs = [{"shape": "sphere", "position": [0.5, 1.0, 2.0], "size": 0.1}]
    sc = scenario_from_data(scenario(obs), "<test>")
    result, metrics = run_scenario(sc, tmp_path / "run", figures=False)
    assert result.metadata["obstacles"] == obs
    saved = json.loads((tmp_path / "run" / "metrics.json").read_text())["obstacles"]
    assert saved[0]["shape"] == "sphere" and saved[0]["min_distance"] == metrics["obstacles"][0]["min_distance"]
    cm = CollisionModel.build(thesis_5dof(), None, sc.obstacles, self_collision=False)
    assert saved[0]["min_distance"] == pytest.approx(cm.min_distance_per_obstacle(result.q)[0], abs=1e-12)
    assert 0 < saved[0]["min_distance"] < 1.0
