"""The seed's scenarios as TOML data, and the loader that turns a file into a runnable case."""

from __future__ import annotations

import copy
import sys
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["Scenario", "load_scenario", "list_scenarios", "CONTROLLER_KINDS"]

CONTROLLER_KINDS = ("backstepping_adaptive", "backstepping_known", "computed_torque")
_SECTIONS = {"name", "summary", "robot", "model", "reference", "initial", "controller", "sim",
             "disturbance", "noise", "actuators", "improved"}
_CTRL_KEYS = {
    "backstepping_adaptive": {"kind", "rows", "inverse", "damping", "K", "K1", "Gamma", "parameter_set", "p_hat0"},
    "backstepping_known": {"kind", "rows", "inverse", "damping", "K", "K1", "mismatch"},
    "computed_torque": {"kind", "Kp", "Kzeta", "Ki", "mismatch"},
}
_SIM_KEYS = {"t_final", "dt", "method", "rtol", "atol", "max_step", "substeps"}
_IMPROVED_KEYS = {"ee_rows", "K", "K_theta", "w_speed", "w_heading", "w_yaw", "epsilon", "lambda_max",
                  "objective", "k_objective", "joint_limits", "fd_step", "fd_order", "ramp", "K1", "Gamma", "parameter_set",
                  "p_hat0", "sigma", "e_modification", "dead_zone", "bounds", "sim", "torque", "nominal"}


def _builtin_dir():
    return resources.files("mobman.scenarios")


def list_scenarios() -> dict[str, str]:
    """Built-in scenarios: name -> one-line summary."""
    out = {}
    for entry in sorted(_builtin_dir().iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".toml"):
            data = tomllib.loads(entry.read_text())
            out[data.get("name", entry.name[:-5])] = data.get("summary", "")
    return out


@dataclass(frozen=True)
class Scenario:
    """A closed-loop case: robot, model form, reference, initial state, controller, integrator.

    Build with :func:`load_scenario`; ``data`` is the validated TOML content.
    """

    data: Mapping[str, Any]
    source: str

    @property
    def name(self) -> str:
        """Scenario name."""
        return str(self.data["name"])

    def with_overrides(self, overrides: Mapping[str, Any]) -> "Scenario":
        """A copy with dotted keys replaced, e.g. {"controller.K1": 250}."""
        data = copy.deepcopy(dict(self.data))
        for key, value in overrides.items():
            parts = key.split(".")
            node = data
            for p in parts[:-1]:
                if not isinstance(node.get(p), dict):
                    raise ValueError(f"override {key!r}: no table {p!r} in scenario {self.name!r}")
                node = node[p]
            node[parts[-1]] = value
        return _validated(data, self.source)

    def robot(self):
        """The plant's RobotSpec."""
        from mobman import robots
        from mobman.robot import RobotSpec

        r = self.data["robot"]
        if "preset" in r:
            return robots.get(r["preset"], **r.get("overrides", {}))
        if "file" in r:
            return RobotSpec.load(Path(self.source).parent / r["file"])
        return RobotSpec.from_dict(r["spec"])

    def build(self, controller: str = "seed"):
        """Plant model, controller, reference and simulate() keyword arguments.

        Parameters
        ----------
        controller : {"seed", "improved"}
            "seed": the [controller] table, as the thesis specifies it; "improved": the
            task-priority kinematic level with the (robust) adaptive torque level of the
            [improved] table.
        """
        if controller not in ("seed", "improved"):
            raise ValueError(f"controller: expected 'seed' or 'improved', got {controller!r}")
        if controller == "improved":
            return self._build_improved()
        from mobman.control import AdaptiveController, BacksteppingKinematic, ComputedTorqueController
        from mobman.control import KnownParameterController
        from mobman.model import Model
        from mobman.reference import Reference

        robot = self.robot()
        vel = self.data.get("model", {}).get("velocities", "wheels")
        plant = Model(robot, velocities=vel)
        c = dict(self.data["controller"])
        kind = c.pop("kind")
        mismatch = np.asarray(c.pop("mismatch", 0.0), dtype=float)
        if mismatch.ndim and mismatch.shape != (plant.n_p,):
            raise ValueError(f"controller.mismatch: expected a number or {plant.n_p} numbers "
                             f"(standard parameters {', '.join(plant.param_names)}), got {mismatch.size}")
        ctrl_model = plant.with_parameters(plant.parameter_vector() * (1.0 + mismatch))
        if kind in ("backstepping_adaptive", "backstepping_known"):
            kin = BacksteppingKinematic(ctrl_model, rows=c.pop("rows", ("x_dot", "y_dot", "x", "y", "z")),
                                        inverse=c.pop("inverse", "dls"), damping=float(c.pop("damping", 0.0)),
                                        gain=c.pop("K", 1.0))
            if kind == "backstepping_adaptive":
                p0 = _p_hat0(c.pop("p_hat0", None))
                controller = AdaptiveController(ctrl_model, kin, K1=c.pop("K1", 80.0), Gamma=c.pop("Gamma", 10.0),
                                                parameter_set=c.pop("parameter_set", "minimal"), p_hat0=p0)
            else:
                controller = KnownParameterController(ctrl_model, kin, K1=c.pop("K1", 80.0))
        else:
            controller = ComputedTorqueController(ctrl_model, Kp=c.pop("Kp", 1.0), Kzeta=c.pop("Kzeta", 1.0),
                                                  Ki=c.pop("Ki", 0.0))
        reference = Reference.from_dict(self.data["reference"])
        init = self.data["initial"]
        sim = dict(self.data.get("sim", {}))
        from mobman.sim.effects import Effects

        effects = Effects.from_dict(self.data, plant.n_eta)
        kwargs = dict(q0=np.asarray(init["q"], float), eta0=np.asarray(init.get("eta", np.zeros(plant.n_eta)), float),
                      effects=effects if effects.active else None, **sim)
        return plant, controller, reference, kwargs


def _p_hat0(value):
    if isinstance(value, str):
        if value != "zero":
            raise ValueError(f"controller.p_hat0: expected 'zero', 'nominal' (improved only) or a list of "
                             f"numbers, got {value!r}")
        return None
    return value


def _build_improved(self):
    from mobman.control import AdaptiveController
    from mobman.control.priority import TaskPriorityKinematic
    from mobman.model import Model
    from mobman.reference import Reference
    from mobman.sim.effects import Effects

    imp = dict(self.data.get("improved") or {})
    if not imp:
        raise ValueError(f"scenario {self.name!r}: no [improved] table; --controller improved needs one")
    robot = self.robot()
    plant = Model(robot, velocities=self.data.get("model", {}).get("velocities", "wheels"))
    reference = Reference.from_dict(self.data["reference"])
    kin_keys = ("K", "K_theta", "w_speed", "w_heading", "w_yaw", "epsilon", "lambda_max", "objective",
                "k_objective", "joint_limits", "fd_step", "fd_order", "ramp")
    kin_kw = {k: imp[k] for k in kin_keys if k in imp}
    rows = imp.get("ee_rows") or [r for r in ("x", "y", "z") if f"ee_{r}" in self.data["reference"]]
    kin = TaskPriorityKinematic(plant, reference, ee_rows=rows, **kin_kw)
    # the controller's own model: the plant's robot, or a nominal robot (preset overrides)
    ctrl_model = plant
    if imp.get("nominal") is not None:
        rob = self.data["robot"]
        if "preset" not in rob:
            raise ValueError("improved.nominal: needs robot.preset (nominal = the preset with these overrides)")
        from mobman import robots

        ctrl_model = Model(robots.get(rob["preset"], **dict(imp["nominal"])), velocities=plant.velocities)
        kin = TaskPriorityKinematic(ctrl_model, reference, ee_rows=rows, **kin_kw)
    torque = imp.get("torque", "adaptive")
    if torque == "known":
        from mobman.control import KnownParameterController

        controller = KnownParameterController(ctrl_model, kin, K1=imp.get("K1", 80.0))
    elif torque == "adaptive":
        ad_keys = ("K1", "Gamma", "parameter_set", "sigma", "e_modification", "dead_zone", "bounds")
        ad_kw = {k: imp[k] for k in ad_keys if k in imp}
        p0 = imp.get("p_hat0", "zero")
        if isinstance(p0, str) and p0 == "nominal":
            p0 = ctrl_model.parameter_vector(ad_kw.get("parameter_set", "minimal"))
        else:
            p0 = _p_hat0(p0)
        controller = AdaptiveController(ctrl_model, kin, p_hat0=p0, **ad_kw)
    else:
        raise ValueError(f"improved.torque: expected 'adaptive' or 'known', got {torque!r}")
    init = self.data["initial"]
    sim = {**dict(self.data.get("sim", {})), **dict(imp.get("sim", {}))}
    effects = Effects.from_dict(self.data, plant.n_eta)
    kwargs = dict(q0=np.asarray(init["q"], float), eta0=np.asarray(init.get("eta", np.zeros(plant.n_eta)), float),
                  effects=effects if effects.active else None, **sim)
    return plant, controller, reference, kwargs


Scenario._build_improved = _build_improved  # type: ignore[attr-defined]


def _validated(data: dict, source: str) -> Scenario:
    errors = []
    unknown = sorted(set(data) - _SECTIONS)
    errors += [f"{k}: unknown key (allowed: {', '.join(sorted(_SECTIONS))})" for k in unknown]
    for req in ("name", "robot", "reference", "initial", "controller"):
        if req not in data:
            errors.append(f"{req}: missing")
    ctrl = data.get("controller", {})
    kind = ctrl.get("kind")
    if kind not in CONTROLLER_KINDS:
        errors.append(f"controller.kind: expected one of {', '.join(CONTROLLER_KINDS)}, got {kind!r}")
    else:
        errors += [f"controller.{k}: unknown key for {kind} (allowed: {', '.join(sorted(_CTRL_KEYS[kind]))})"
                   for k in sorted(set(ctrl) - _CTRL_KEYS[kind])]
    errors += [f"sim.{k}: unknown key (allowed: {', '.join(sorted(_SIM_KEYS))})"
               for k in sorted(set(data.get("sim", {})) - _SIM_KEYS)]
    errors += [f"improved.{k}: unknown key (allowed: {', '.join(sorted(_IMPROVED_KEYS))})"
               for k in sorted(set(data.get("improved") or {}) - _IMPROVED_KEYS)]
    rob = data.get("robot", {})
    if isinstance(rob, dict) and not ({"preset", "file", "spec"} & set(rob)):
        errors.append("robot: expected one of preset, file or spec")
    if errors:
        raise ValueError(f"scenario {source}: " + "; ".join(errors))
    return Scenario(data=data, source=source)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a built-in scenario by name, or a scenario TOML file by path.

    Raises
    ------
    ValueError
        Unknown name, unreadable file, or invalid content (every problem named).
    """
    text = None
    source = str(name_or_path)
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise ValueError(f"scenario: file not found: {path}")
        text = path.read_text()
    else:
        entry = _builtin_dir() / f"{name_or_path}.toml"
        if not entry.is_file():
            raise ValueError(f"scenario: unknown name {str(name_or_path)!r} "
                             f"(available: {', '.join(list_scenarios())}; or give a .toml path)")
        text = entry.read_text()
        source = f"<builtin {name_or_path}>"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"scenario {source}: invalid TOML: {exc}") from None
    return _validated(data, source if text is None or path.exists() else source)
