"""The robot's clearance from the scene's obstacles over a run, recomputed from its q array."""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

__all__ = ["obstacle_metrics"]


def obstacle_metrics(robot: Any, obstacles: Sequence[Any], q: Any) -> list[dict[str, Any]]:
    """Each obstacle with the robot's smallest distance to it over the run.

    Parameters
    ----------
    robot : RobotSpec
    obstacles : sequence of Obstacle
    q : (N, nq) array_like
        The run's configurations (``SimResult.q``).

    Returns
    -------
    list of dict
        :meth:`Obstacle.to_dict` plus ``min_distance`` (m; coal's signed distance, negative when
        the robot went into it; None when no sample is finite) and ``geometry`` (where the
        robot's collision shapes came from).
    """
    from mobman.model.collision import CollisionModel

    if not obstacles:
        return []
    cm = CollisionModel.build(robot, None, obstacles, self_collision=False)
    dmin = cm.min_distance_per_obstacle(np.asarray(q, dtype=float))
    return [{**o.to_dict(), "min_distance": float(d) if np.isfinite(d) else None, "geometry": cm.note}
            for o, d in zip(obstacles, dmin)]
