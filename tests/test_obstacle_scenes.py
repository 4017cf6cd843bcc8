"""The obstacle scenes of issue 24 (whole_body_qp with velocity dampers), against independent truth.

- ``tiago-shelf`` on the kinematic plant reaches its goal inside the shelf (final EE error
  <= 1 cm, the EE recomputed with Pinocchio from the URDF) and keeps every distance >= 0,
  recomputed with coal on the shapes of Pinocchio's own URDF loading
  (benchmarks/obstacle_scenes.py's ``PinocchioRobot``).
- A reach that must go around an obstacle: the Panda on its base reaches 1 m straight ahead
  with a ball on the straight line. With the ball the hand swerves and keeps clear of it; with
  the ball removed the same run goes through where it was (a negative distance): the
  obstacle changed the path.

Both need example-robot-data (skipped without it, with the reason).
"""

from __future__ import annotations

import sys
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("coal")
pytest.importorskip("pinocchio")
try:
    metadata.distribution("example-robot-data")
except metadata.PackageNotFoundError:
    pytest.skip("example-robot-data is not installed (pip install 'mobman[robots]'): the scenes' robots need "
                "its URDFs", allow_module_level=True)

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from obstacle_scenes import EE_TOL, PinocchioRobot, scene_data  # noqa: E402

from mobman.runner import run_scenario  # noqa: E402
from mobman.scenarios import list_scenarios, scenario_from_data  # noqa: E402


def test_scenes_are_built_in():
    names = list_scenarios()
    assert "tiago-shelf" in names and "panda-shelf" in names


def test_tiago_shelf_reaches_clear_of_the_obstacles():
    data = scene_data("tiago-shelf")
    data["plant"] = {"engine": "kinematic"}
    data["sim"]["t_final"] = 10.0                       # it reaches in about 6.5 s
    result, metrics = run_scenario(scenario_from_data(data, "<tiago-shelf>"), None, figures=False)
    truth = PinocchioRobot("tiago")
    goal = np.array([float(data["reference"][k]) for k in ("ee_x", "ee_y", "ee_z")])
    p = truth.ee(result.q[-1:])[0]
    np.testing.assert_allclose(p, result.ee[-1], atol=1e-9)          # mobman's EE = Pinocchio's
    assert np.linalg.norm(p - goal) <= EE_TOL
    d = truth.min_distances(result.q, data["scene"]["obstacles"])
    assert min(d) >= 0, d
    own = [o["min_distance"] for o in metrics["obstacles"]]
    np.testing.assert_allclose(d, own, atol=1e-6)                    # metrics.json agrees
    lo, hi = truth.lower, truth.upper
    assert np.all(result.q[:, 3:] >= lo - 1e-9) and np.all(result.q[:, 3:] <= hi + 1e-9)


def _around(obstacles: list[dict]) -> tuple[float, float]:
    """The Panda reaching 1 m ahead (final EE error, min distance to the ball), with ``obstacles``."""
    data = scene_data("panda-shelf")
    data.pop("verdict", None)
    data["sim"]["t_final"] = 6.0
    data["reference"] = {"ee_x": "1.6", "ee_y": "0.0", "ee_z": "0.9"}   # from (0.62, 0, 0.9): straight ahead
    data["controller"]["self_collision"] = False
    data["plant"] = {"engine": "kinematic"}
    data["scene"] = {"obstacles": obstacles}
    result, _ = run_scenario(scenario_from_data(data, "<around>"), None, figures=False)
    truth = PinocchioRobot("panda_base")
    e = float(np.linalg.norm(truth.ee(result.q[-1:])[0] - np.array([1.6, 0.0, 0.9])))
    return e, truth.min_distances(result.q, [BALL])[0]


BALL = {"shape": "sphere", "position": [1.1, 0.04, 0.9], "size": 0.12, "name": "ball"}


def test_a_reach_that_must_go_around_an_obstacle():
    e, d = _around([BALL])
    assert e <= EE_TOL and d >= 0, (e, d)
    e_free, d_free = _around([])
    assert e_free <= EE_TOL
    assert d_free < -0.05, d_free          # without the ball's damper the hand goes through it
