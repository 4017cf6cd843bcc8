"""The seed's scenarios as TOML data, and the loader that turns a file into a runnable case."""

from __future__ import annotations

import contextlib
import re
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

from mobman._io import parse_toml, read_text_file
from mobman.scenarios.schema import CONTROLLER_KINDS, check_scenario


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
        """A copy with fields replaced, e.g. ``{"controller.K1": 250, "initial.q[2]": 0.3}``.

        Field names and the rules of setting them are :mod:`mobman.scenarios.fields`'s
        (``robot.m2`` is ``robot.overrides.m2`` for a preset robot; a number where the
        scenario has an expression becomes that constant expression); the result is
        validated once.

        Raises
        ------
        ValueError
            ``field 'NAME': ...`` for a path that does not fit the data, or the scenario
            validation's message for a value it rejects.
        """
        from mobman.scenarios.fields import set_fields

        return _validated(set_fields(self.data, overrides), self.source)

    def robot(self):
        """The plant's RobotSpec.

        Raises
        ------
        ValueError
            Naming ``robot.preset``, ``robot.overrides.*``, ``robot.file`` or ``robot.spec``.
        """
        from mobman import robots
        from mobman.robot import RobotSpec

        r = self.data["robot"]
        if "preset" in r:
            return robots.get(r["preset"], **r.get("overrides", {}))
        if "file" in r:
            path = Path(self.source).parent / r["file"] if not str(self.source).startswith("<") else Path(r["file"])
            return RobotSpec.load(path, what="robot.file")
        try:
            return RobotSpec.from_dict(r["spec"])
        except ValueError as exc:
            raise ValueError(f"robot.spec: {exc}") from None

    def build(self, controller: str = "seed"):
        """Plant model, controller, reference and simulate() keyword arguments.

        Parameters
        ----------
        controller : {"seed", "improved"}
            "seed": the [controller] table, as the thesis specifies it; "improved": the
            task-priority kinematic level with the (robust) adaptive torque level of the
            [improved] table.

        Raises
        ------
        ValueError
            For content that does not fit the robot (the length of ``initial.q``, a gain's
            size, a reference that is not finite on the run's span, ...), naming the field;
            raised before anything runs.
        """
        if controller not in ("seed", "improved"):
            raise ValueError(f"controller: expected 'seed' or 'improved', got {controller!r}")
        if controller == "improved":
            return self._build_improved()
        from mobman.control import AdaptiveController, BacksteppingKinematic, ComputedTorqueController
        from mobman.control import KnownParameterController

        plant, reference, kwargs = self._common()
        c = dict(self.data["controller"])
        kind = c.pop("kind")
        ref = self.data["reference"]
        if kind == "computed_torque":
            if "zeta" not in ref:
                raise ValueError("reference.zeta: missing (computed_torque tracks zeta = [y, theta_b, theta_1..])")
        else:
            need = {"x_dot": "x_dot", "y_dot": "y_dot", "x": "ee_x", "y": "ee_y", "z": "ee_z"}
            missing = [need[r] for r in c.get("rows", tuple(need)) if need[r] not in ref]
            if missing:
                raise ValueError(f"reference.{missing[0]}: missing (controller.rows needs "
                                 f"{', '.join('reference.' + m for m in missing)})")
        with _field_errors("controller"):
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
                    ctrl = AdaptiveController(ctrl_model, kin, K1=c.pop("K1", 80.0), Gamma=c.pop("Gamma", 10.0),
                                              parameter_set=c.pop("parameter_set", "minimal"), p_hat0=p0)
                else:
                    ctrl = KnownParameterController(ctrl_model, kin, K1=c.pop("K1", 80.0))
            else:
                ctrl = ComputedTorqueController(ctrl_model, Kp=c.pop("Kp", 1.0), Kzeta=c.pop("Kzeta", 1.0),
                                                Ki=c.pop("Ki", 0.0))
        return plant, ctrl, reference, kwargs

    def _common(self, sim_extra: Mapping[str, Any] | None = None):
        """(plant, reference, simulate() keyword arguments), checked against the robot."""
        from mobman.model import Model
        from mobman.reference import Reference
        from mobman.sim.effects import Effects

        robot = self.robot()
        plant = Model(robot, velocities=self.data.get("model", {}).get("velocities", "wheels"))
        reference = Reference.from_dict(self.data["reference"])
        init = self.data["initial"]
        sim = {**dict(self.data.get("sim", {})), **dict(sim_extra or {})}
        t_final = float(sim.get("t_final", 0.0))
        errors = []
        q0 = np.asarray(init["q"], float)
        if q0.shape != (plant.nq,):
            errors.append(f"initial.q: expected {plant.nq} numbers (x, y, theta_b and {plant.nq - 3} joint "
                          f"coordinates of robot {robot.name!r}), got {q0.size}")
        eta0 = np.asarray(init.get("eta", np.zeros(plant.n_eta)), float)
        if eta0.shape != (plant.n_eta,):
            errors.append(f"initial.eta: expected {plant.n_eta} numbers, got {eta0.size}")
        if reference.zeta is not None and len(reference.zeta) != plant.n_eta:
            errors.append(f"reference.zeta: expected {plant.n_eta} expressions [y, theta_b, theta_1..], "
                          f"got {len(reference.zeta)}")
        try:
            reference.check_span(t_final)
        except ValueError as exc:
            errors.append(str(exc))
        effects = Effects()
        try:
            effects = Effects.from_dict(self.data, plant.n_eta)
            if effects.disturbance is not None:
                effects.disturbance.check_span(t_final)
        except ValueError as exc:
            errors.append(str(exc))
        if errors:
            raise ValueError("; ".join(errors))
        kwargs = dict(q0=q0, eta0=eta0, effects=effects if effects.active else None, **sim)
        return plant, reference, kwargs

    def _build_improved(self):
        from mobman.control import AdaptiveController, KnownParameterController
        from mobman.control.priority import TaskPriorityKinematic
        from mobman.model import Model

        imp = dict(self.data.get("improved") or {})
        if not imp:
            raise ValueError(f"scenario {self.name!r}: no [improved] table; --controller improved needs one")
        plant, reference, kwargs = self._common(imp.get("sim"))
        kin_keys = ("K", "K_theta", "w_speed", "w_heading", "w_yaw", "epsilon", "lambda_max", "objective",
                    "k_objective", "joint_limits", "fd_step", "fd_order", "ramp")
        kin_kw = {k: imp[k] for k in kin_keys if k in imp}
        if "fd_order" in kin_kw:
            kin_kw["fd_order"] = int(kin_kw["fd_order"])
        rows = imp.get("ee_rows") or [r for r in ("x", "y", "z") if f"ee_{r}" in self.data["reference"]]
        missing = [f"ee_{r}" for r in rows if f"ee_{r}" not in self.data["reference"]]
        if missing or not rows:
            raise ValueError(f"reference.{missing[0] if missing else 'ee_x'}: missing (the improved controller "
                             "tracks an end-effector reference: improved.ee_rows, or ee_x/ee_y/ee_z)")
        with _field_errors("improved"):
            # the controller's own model: the plant's robot, or a nominal robot (preset overrides)
            ctrl_model = plant
            if imp.get("nominal") is not None:
                rob = self.data["robot"]
                if "preset" not in rob:
                    raise ValueError("improved.nominal: needs robot.preset (nominal = the preset with these "
                                     "overrides)")
                from mobman import robots

                try:
                    nominal = robots.get(rob["preset"], **dict(imp["nominal"]))
                except ValueError as exc:
                    raise ValueError(f"improved.nominal: {exc}") from None
                ctrl_model = Model(nominal, velocities=plant.velocities)
            kin = TaskPriorityKinematic(ctrl_model, reference, ee_rows=rows, **kin_kw)
            torque = imp.get("torque", "adaptive")
            if torque == "known":
                ctrl = KnownParameterController(ctrl_model, kin, K1=imp.get("K1", 80.0))
            else:
                ad_keys = ("K1", "Gamma", "parameter_set", "sigma", "e_modification", "dead_zone", "bounds")
                ad_kw = {k: imp[k] for k in ad_keys if k in imp}
                p0 = imp.get("p_hat0", "zero")
                if isinstance(p0, str) and p0 == "nominal":
                    p0 = ctrl_model.parameter_vector(ad_kw.get("parameter_set", "minimal"))
                else:
                    p0 = _p_hat0(p0)
                ctrl = AdaptiveController(ctrl_model, kin, p_hat0=p0, **ad_kw)
        return plant, ctrl, reference, kwargs


@contextlib.contextmanager
def _field_errors(table: str):
    """Name the scenario table in a controller's ValueError (its constructor names the option only)."""
    try:
        yield
    except np.linalg.LinAlgError as exc:
        raise ValueError(f"{table}: {exc}") from None
    except ValueError as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else "invalid value"
        for pre in ("controller.", "improved."):
            if msg.startswith(pre):
                msg = msg[len(pre):]
                break
        key = msg.split(":", 1)[0]
        if key in _CONSTRUCTOR_NAMES:            # the law's argument name -> the scenario's key
            msg = _CONSTRUCTOR_NAMES[key] + msg[len(key):]
        elif not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.\[\]]*", key):   # a message naming no field (numpy's)
            msg = f"invalid values ({msg})"
        raise ValueError(f"{table}.{msg}" if not msg.startswith("invalid values") else f"{table}: {msg}") from None


_CONSTRUCTOR_NAMES = {"gain": "K"}
"""Constructor arguments whose scenario key differs (BacksteppingKinematic's gain is controller.K)."""


def _p_hat0(value):
    if isinstance(value, str):
        if value != "zero":
            raise ValueError(f"controller.p_hat0: expected 'zero', 'nominal' (improved only) or a list of "
                             f"numbers, got {value!r}")
        return None
    return value


def _validated(data: dict, source: str) -> Scenario:
    from mobman.sim.arguments import MAX_SAMPLES   # the limit simulate() applies

    errors = check_scenario(data, max_samples=MAX_SAMPLES)
    if errors:
        from mobman.robot import join_errors

        raise ValueError(f"scenario {source}: " + join_errors(errors))
    return Scenario(data=data, source=source)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a built-in scenario by name, or a scenario TOML file by path.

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
    data = parse_toml(text, f"scenario {source}")
    return _validated(data, source)
