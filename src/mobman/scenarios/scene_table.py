"""The [scene] table: what stands in the robot's world (part of :mod:`mobman.scenarios.config`,
which re-exports it).

.. code-block:: toml

    [[scene.obstacles]]
    shape = "box"                 # "sphere", "box" or "cylinder"
    position = [1.2, 0.0, 0.4]    # the shape's centre in the world, m
    size = [0.4, 0.8, 0.8]        # sphere: radius; box: [lx, ly, lz]; cylinder: [radius, length]
    rpy = [0.0, 0.0, 0.3]         # optional, rad
    name = "table"                # optional

Each entry is an :class:`mobman.model.obstacles.Obstacle`, checked with its field path
(``scene.obstacles[2].size: expected a positive radius, got -1``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from mobman.model.obstacles import MAX_OBSTACLES, Obstacle, check_obstacle
from mobman.scenarios import schema as S
from mobman.scenarios.schema import Table, option as _opt

__all__ = ["SceneConfig"]


def _obstacles(value: Any, path: str, errors: list[str]) -> Any:
    if not isinstance(value, (list, tuple)):
        return S.fail(errors, path, "an array of obstacle tables ([[scene.obstacles]])", value)
    if len(value) > MAX_OBSTACLES:
        errors.append(f"{path}: expected at most {MAX_OBSTACLES} obstacles, got {len(value)}")
        return tuple(value)
    return tuple(check_obstacle(v, f"{path}[{i}]", errors) for i, v in enumerate(value))


@dataclass(frozen=True, kw_only=True)
class SceneConfig(Table):
    """[scene]: the world around the robot.

    Parameters
    ----------
    obstacles : tuple of Obstacle
        ``[[scene.obstacles]]`` entries (at most 64); none by default.
    """

    PATH: ClassVar[str] = "scene"
    obstacles: tuple[Obstacle, ...] = _opt(S.Spec(_obstacles, "an array of obstacle tables"), ())
