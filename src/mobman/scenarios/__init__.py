"""Scenarios: the typed configuration of a closed-loop case, the seed's cases as TOML, the loader.

A scenario file loads into a :class:`~mobman.scenarios.config.ScenarioConfig` (every
problem reported at once with its field path); :class:`Scenario` holds that configuration
and its source and builds a run from it (:mod:`mobman.scenarios.build`). Fields are set by
path (``controller.K1``, ``initial.q[2]``) through :mod:`mobman.scenarios.fields`.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from mobman._io import parse_toml, read_text_file
from mobman.scenarios.config import CONTROLLER_KINDS, ScenarioConfig

__all__ = ["Scenario", "ScenarioConfig", "load_scenario", "scenario_from_data", "list_scenarios",
           "CONTROLLER_KINDS"]


def _builtin_dir():
    return resources.files("mobman.scenarios")


def list_scenarios() -> dict[str, str]:
    """Built-in scenarios: name -> one-line summary.

    Returns
    -------
    dict of str to str
    """
    out = {}
    for entry in sorted(_builtin_dir().iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".toml"):
            data = tomllib.loads(entry.read_text())
            out[data.get("name", entry.name[:-5])] = data.get("summary", "")
    return out


@dataclass(frozen=True)
class Scenario:
    """A closed-loop case: robot, model form, reference, initial state, controller, integrator.

    Build with :func:`load_scenario` (or :func:`scenario_from_data`).

    Parameters
    ----------
    config : ScenarioConfig
        The checked, typed content.
    source : str
        Where it came from: a file path (``robot.file`` is relative to it) or ``<...>``.
    """

    config: ScenarioConfig
    source: str

    @property
    def name(self) -> str:
        """Scenario name."""
        return self.config.name

    @property
    def data(self) -> dict[str, Any]:
        """The content as plain TOML-ready data (``config.to_dict()``): what field paths address."""
        return self.config.to_dict()

    def with_overrides(self, overrides: Mapping[str, Any]) -> "Scenario":
        """A copy with fields replaced, e.g. ``{"controller.K1": 250, "initial.q[2]": 0.3}``.

        Field names and the rules of setting them are :mod:`mobman.scenarios.fields`'s
        (``robot.m2`` is ``robot.overrides.m2`` for a preset robot; a number where the
        scenario has an expression becomes that constant expression; None removes a key);
        the result is validated once.

        Parameters
        ----------
        overrides : mapping of str to object

        Returns
        -------
        Scenario

        Raises
        ------
        ValueError
            ``field 'NAME': ...`` for a path that does not fit the data, or the validation's
            message for a value it rejects.
        """
        return scenario_from_data(self.data, self.source, overrides)

    @property
    def obstacles(self) -> tuple:
        """The scene's obstacles (``[[scene.obstacles]]``), for a controller and the metrics.

        Returns
        -------
        tuple of Obstacle
            Empty when the scenario has none; :meth:`mobman.model.collision.CollisionModel.build`
            takes them.
        """
        return self.config.obstacles

    def robot(self):
        """The plant's RobotSpec.

        Returns
        -------
        RobotSpec

        Raises
        ------
        ValueError
            Naming ``robot.preset``, ``robot.overrides.*`` or ``robot.file``.
        """
        from mobman.scenarios.build import robot_spec

        return robot_spec(self.config, self.source)

    def build(self, controller: str = "seed"):
        """Plant model, controller, reference and simulate() keyword arguments.

        Parameters
        ----------
        controller : {"seed", "improved"}
            "seed": the [controller] table, as the thesis specifies it; "improved": the
            task-priority kinematic level with the (robust) adaptive torque level of the
            [improved] table.

        Returns
        -------
        plant : Model or MujocoPlant
            The ideal plant's model, or the MuJoCo plant of a [plant] table with
            ``engine = "mujoco"`` (its ``model`` the equivalent mobman model).
        controller
        reference : Reference
        kwargs : dict
            simulate()'s keyword arguments.

        Raises
        ------
        ValueError
            For content that does not fit the robot (the length of ``initial.q``, a gain's
            size, a reference that is not finite on the run's span, ...), naming the field;
            raised before anything runs.
        """
        from mobman.scenarios.build import build_improved, build_seed

        if controller not in ("seed", "improved"):
            raise ValueError(f"controller: expected 'seed' or 'improved', got {controller!r}")
        plant, ctrl, reference, kwargs = (build_seed if controller == "seed" else build_improved)(self.config,
                                                                                                  self.source)
        cfg = self.config.plant
        if cfg is not None and cfg.engine == "kinematic":
            from mobman.plants.kinematic import KinematicPlant, grid_for

            plant = KinematicPlant(plant, bound=kwargs.get("bound", 1e6),
                                   timestep=grid_for(kwargs.get("control_rate"), kwargs.get("dt")))
        if cfg is not None and cfg.engine == "mujoco":
            from mobman.plants.mujoco import MujocoPlant

            try:
                plant = MujocoPlant(plant, options=cfg.mujoco_options(), bound=kwargs.get("bound", 1e6))
            except ValueError as exc:
                raise ValueError(f"plant: {exc}") from None
        return plant, ctrl, reference, kwargs


def _validated(data: Any, source: str) -> Scenario:
    """The one place scenario content is validated: data -> ScenarioConfig -> Scenario."""
    try:
        config = ScenarioConfig.from_dict(data)
    except ValueError as exc:
        raise ValueError(f"scenario {source}: {exc}") from None
    return Scenario(config=config, source=source)


def scenario_from_data(data: Mapping[str, Any], source: str = "<data>",
                       overrides: Mapping[str, Any] | None = None) -> Scenario:
    """A Scenario from scenario content (a parsed TOML table), with ``overrides`` set first.

    Parameters
    ----------
    data : mapping
        The content, as a scenario file holds it.
    source : str
        Where it came from (messages name it; ``robot.file`` is relative to a path).
    overrides : mapping of str to object, optional
        Field path -> value (:func:`mobman.scenarios.fields.set_fields`).

    Returns
    -------
    Scenario
        Validated once, overrides included.

    Raises
    ------
    ValueError
        A path that does not fit, or every problem of the content at once.
    """
    if overrides:
        from mobman.scenarios.fields import set_fields

        data = set_fields(data, overrides)
    return _validated(data, source)


def load_scenario(name_or_path: str | Path, overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Load a built-in scenario by name, or a scenario TOML file by path.

    Parameters
    ----------
    name_or_path : str or path
    overrides : mapping of str to object, optional
        Fields to set (as :meth:`Scenario.with_overrides`) before the one validation.

    Returns
    -------
    Scenario

    Raises
    ------
    ValueError
        Unknown name, unreadable file, or invalid content (every problem named).
    """
    source = str(name_or_path)
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists() or "/" in source or "\\" in source:
        text = read_text_file(path, "scenario")
    else:
        entry = _builtin_dir() / f"{name_or_path}.toml"
        if not entry.is_file():
            raise ValueError(f"scenario: unknown name {str(name_or_path)[:80]!r} "
                             f"(available: {', '.join(list_scenarios())}; or give a .toml path)")
        text = entry.read_text()
        source = f"<builtin {name_or_path}>"
    return scenario_from_data(parse_toml(text, f"scenario {source}"), source, overrides)
