"""The improved controller's sampled-data defaults on arms it was never tuned on (issue 23).

Two arms of example-robot-data on a differential-drive base (tests/test_urdf_import.py's
``ARM_BASE``: R = 0.12 m, D = 0.3 m, 25 kg, yaw inertia 1.2 kg m^2, CoM (-0.05, 0.01, 0.2),
Iw = 0.015 kg m^2), imported with :func:`mobman.robots.urdf_import.import_urdf`:

- ``ur5``: ``ur_description/urdf/ur5_robot.urdf``, end effector ``ee_link``, mounted at
  (0.12, 0, 0.35) with yaw 0.3 rad (the import test's mount);
- ``panda``: ``panda_description/urdf/panda.urdf``, end effector ``panda_hand`` (the fingers
  locked at 0 and merged into link 7), mounted at (0.15, 0, 0.38).

The wheels get TIAGo's wheel motor limits, read from example-robot-data's
``tiago_no_hand.urdf`` (effort 6 N m, velocity 10.15 rad/s): the one differential drive of
that package, taken as it is, not chosen for these arms.

Steps, one command:

1. Each robot as a robot TOML (:meth:`mobman.RobotSpec.save`) in ``OUT/robots/``.
2. ``--n`` feasible random references per robot over a 20 s span, from
   :func:`robot_references.generate_for_spec` (the TIAGo generator with a box per robot,
   :data:`BOXES`), as scenarios in ``OUT/scenarios/`` with ``[robot] file = ...``,
   ``[actuators] saturation`` = the URDF's effort limits and no ``[improved]`` table.
3. Each scenario with ``controller="improved"`` in each configuration of :data:`CONFIGS`
   (torque interface at 1 kHz and 200 Hz on the ideal plant, velocity interface at 100 Hz on
   the ideal plant and on MuJoCo), arrays saved in ``OUT/runs/NAME/``.
4. From the saved arrays only (``result.npz``): the end effector recomputed with Pinocchio
   from the ORIGINAL URDF (``pin.buildModelFromUrdf``), placed on the base pose (x, y, theta
   of q, the mount transform), against the reference expressions of the scenario file
   evaluated here with sympy; max ||ee - ee_d|| for t >= 5 s; the largest |tau| / effort
   limit, joint rate / URDF velocity limit (arm joints and wheels), joint range violations;
   with metrics.json's verdict and control step mean wall time.
5. A markdown table printed and written atomically with the numbers to ``OUT/results.md`` and
   ``OUT/results.json``.

A run's target: EE max after 5 s <= 2e-3 m, every ratio <= 1 and no range violation.
Runs already in ``OUT/runs/NAME/`` for the same scenario text are not run again (``--rerun``
forces).

    python benchmarks/arms_on_base.py --out /tmp/arms_on_base --n 1
    python benchmarks/arms_on_base.py --out /tmp/arms_on_base --n 3 --configs torque1000 torque200 velocity100
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import robot_references as rr

from mobman._io import atomic_write_text

if TYPE_CHECKING:
    from mobman.robots.urdf_import import UrdfImport

__all__ = ["ARMS", "ARM_BASE", "BOXES", "CONFIGS", "TARGET", "T_FINAL", "PinocchioEE", "build_robot", "evaluate",
           "main"]

T_FINAL = 20.0
"""Each reference's span, s."""
AFTER = 5.0
"""The EE error is judged for t >= AFTER, s."""
TARGET = 2e-3
"""Largest EE error after AFTER, m."""
ARM_BASE = {"wheel_radius": 0.12, "half_track": 0.3, "mass": 25.0, "yaw_inertia": 1.2, "com": (-0.05, 0.01, 0.2),
            "wheel_inertia": 0.015}
"""tests/test_urdf_import.py's ARM_BASE (the wheel limits are added from TIAGo's URDF)."""
ARMS: dict[str, dict[str, Any]] = {
    "ur5": {"urdf": ("ur_description", "urdf", "ur5_robot.urdf"), "ee_link": "ee_link",
            "mount_xyz": (0.12, 0.0, 0.35), "mount_rpy": (0.0, 0.0, 0.3)},
    "panda": {"urdf": ("panda_description", "urdf", "panda.urdf"), "ee_link": "panda_hand",
              "mount_xyz": (0.15, 0.0, 0.38), "mount_rpy": (0.0, 0.0, 0.0)},
}
BOXES = {
    # c0 (base frame, m): in front of the base and above the mount, inside both arms' reach
    "ur5": ((0.45, 0.7), (-0.2, 0.2), (0.45, 0.85)),
    "panda": ((0.45, 0.65), (-0.2, 0.2), (0.5, 0.9)),
}
CONFIGS: dict[str, dict[str, Any]] = {
    "torque1000": {"sim.control_rate": 1000.0},
    "torque200": {"sim.control_rate": 200.0},
    "velocity100": {"sim.control_rate": 100.0, "interface.command": "velocity"},
    "mujoco-velocity100": {"sim.control_rate": 100.0, "interface.command": "velocity", "plant.engine": "mujoco"},
}
LIMIT_TOL = 1e-9
"""Relative slack before a limit counts as exceeded (float round-off at saturation)."""


# ------------------------------------------------------------------------------ robots
def urdf_path(robot: str) -> Path:
    """The example-robot-data URDF of ``robot`` (a key of :data:`ARMS`)."""
    from mobman.robots import example_robot_data_file

    return example_robot_data_file(*ARMS[robot]["urdf"])


def wheel_limits() -> tuple[float, float]:
    """TIAGo's wheel motor limits (effort N m, velocity rad/s) from example-robot-data's URDF."""
    from mobman.robots import tiago

    b = tiago().base
    return float(b.wheel_effort_limit), float(b.wheel_velocity_limit)


def build_robot(robot: str) -> UrdfImport:
    """Import ``robot``'s arm URDF on the base.

    Parameters
    ----------
    robot : str
        A key of :data:`ARMS`.

    Returns
    -------
    mobman.robots.urdf_import.UrdfImport
    """
    from mobman.robots.spec import DiffDriveBase
    from mobman.robots.urdf_import import import_urdf

    effort, rate = wheel_limits()
    base = DiffDriveBase(**ARM_BASE, wheel_effort_limit=effort, wheel_velocity_limit=rate)
    a = ARMS[robot]
    return import_urdf(urdf_path(robot), ee_link=a["ee_link"], base=base, mount_xyz=a["mount_xyz"],
                       mount_rpy=a["mount_rpy"], name=robot)


# ---------------------------------------------------------------- independent end effector
class PinocchioEE:
    """The end effector from the original URDF with Pinocchio, on mobman's base pose.

    Parameters
    ----------
    robot : str
        A key of :data:`ARMS`.
    chain : sequence of str
        The URDF joints of q[3:], in order (the import's ``chain``).
    """

    def __init__(self, robot: str, chain: Sequence[str]) -> None:
        import pinocchio as pin

        self._pin = pin
        self.model = pin.buildModelFromUrdf(str(urdf_path(robot)))
        self.data = self.model.createData()
        self.idx = []
        for jn in chain:
            jid = self.model.getJointId(jn)
            if jid >= self.model.njoints or self.model.joints[jid].nq != 1:
                raise ValueError(f"joint {jn!r}: not a one-coordinate joint of the Pinocchio model")
            self.idx.append(self.model.joints[jid].idx_q)
        a = ARMS[robot]
        self.f_ee = self.model.getFrameId(a["ee_link"])
        if self.f_ee >= self.model.nframes:
            raise ValueError(f"ee_link: no frame {a['ee_link']!r} in the Pinocchio model")
        r, p, y = a["mount_rpy"]
        self.mount = pin.SE3(pin.rpy.rpyToMatrix(r, p, y), np.asarray(a["mount_xyz"], float))
        self.root_link = self._root_link()

    def _root_link(self) -> int:
        """The URDF's root link frame (the arm's mount frame: mobman's default base_link)."""
        pin = self._pin
        for i, f in enumerate(self.model.frames):
            if f.type == pin.FrameType.BODY and f.parentJoint == 0 and f.name != "universe":
                return i
        raise ValueError("no root link frame in the Pinocchio model")

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """World end-effector positions for rows of q = [x, y, theta, chain joints]."""
        pin = self._pin
        q = np.atleast_2d(q)
        out = np.empty((q.shape[0], 3))
        qp = pin.neutral(self.model)
        for k, row in enumerate(q):
            for i, v in zip(self.idx, row[3:]):
                qp[i] = v
            pin.framesForwardKinematics(self.model, self.data, qp)
            ee_in_mount = self.data.oMf[self.root_link].actInv(self.data.oMf[self.f_ee])
            c, s = math.cos(row[2]), math.sin(row[2])
            base = pin.SE3(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.array([row[0], row[1], 0.0]))
            out[k] = (base * self.mount * ee_in_mount).translation
        return out


def reference_ee(scenario_file: Path, t: np.ndarray) -> np.ndarray:
    """ee_d(t) from the scenario file's expressions, evaluated here with sympy."""
    import sympy as sp
    import tomllib

    ref = tomllib.loads(scenario_file.read_text())["reference"]
    ts = sp.Symbol("t")
    cols = []
    for k in ("ee_x", "ee_y", "ee_z"):
        f = sp.lambdify(ts, sp.sympify(ref[k], locals={"t": ts}), "numpy")
        cols.append(np.broadcast_to(np.asarray(f(t), float), t.shape))
    return np.stack(cols, axis=1)


def evaluate(robot: str, imp: UrdfImport, scenario_file: Path, run_dir: Path, ee_fn: PinocchioEE) -> dict:
    """The numbers of one run from its saved arrays and metrics.json.

    Parameters
    ----------
    robot : str
    imp : mobman.robots.urdf_import.UrdfImport
        The robot's import (limits, chain).
    scenario_file : Path
    run_dir : Path
        Holds result.npz and metrics.json.
    ee_fn : PinocchioEE

    Returns
    -------
    dict
    """
    z = np.load(run_dir / "result.npz", allow_pickle=False)
    metrics = json.loads((run_dir / "metrics.json").read_text())
    meta = json.loads((run_dir / "metadata.json").read_text())
    t, q, eta, tau = z["t"], z["q"], z["eta"], z["tau"]
    spec = imp.spec
    names = ["wheel_right", "wheel_left", *imp.chain]
    ee = ee_fn(q)
    ee_d = reference_ee(scenario_file, t)
    err = np.linalg.norm(ee - ee_d, axis=1)
    late = t >= AFTER - 1e-12
    i_err = int(np.flatnonzero(late)[np.argmax(err[late])]) if late.any() else 0
    # cross-checks: Pinocchio against mobman's own saved ee, our ee_d against the saved ee_d
    ee_vs_mobman = float(np.nanmax(np.linalg.norm(ee - z["ee"], axis=1)))
    # the plant's own end effector (MuJoCo's site, with the base's rocking) against the same ee_d
    saved_err = np.linalg.norm(z["ee"] - ee_d, axis=1)
    eed_vs_mobman = float(np.nanmax(np.linalg.norm(ee_d - z["ee_d"], axis=1)))

    def worst(ratio: np.ndarray) -> dict:
        i, j = np.unravel_index(int(np.nanargmax(ratio)), ratio.shape)
        return {"ratio": float(ratio[i, j]), "actuator": names[j], "t": float(t[i])}

    eff = spec.effort_limits()
    tau_ratio = np.abs(tau) / eff
    # wheel rates: eta's first two with wheel velocities, else from (v, omega)
    if meta.get("velocities", "wheels") == "vw":
        v, w = eta[:, 0], eta[:, 1]
        R, D = spec.base.wheel_radius, spec.base.half_track
        rates = np.column_stack([(v + D * w) / R, (v - D * w) / R, eta[:, 2:]])
    else:
        rates = eta
    rate_ratio = np.abs(rates) / spec.velocity_limits()
    L = spec.position_limits()
    lo_x, hi_x = L[:, 0] - q[:, 3:], q[:, 3:] - L[:, 1]
    excess = np.maximum(lo_x, hi_x)
    viol = excess > LIMIT_TOL * np.maximum(1.0, np.abs(L).max(axis=1))
    range_info = {"samples": int(viol.any(axis=1).sum())}
    if viol.any():
        i, j = np.unravel_index(int(np.argmax(excess)), excess.shape)
        range_info.update(joint=imp.chain[j], excess=float(excess[i, j]), t=float(t[i]),
                          first_t=float(t[np.flatnonzero(viol.any(axis=1))[0]]))
    margin = np.minimum(q[:, 3:] - L[:, 0], L[:, 1] - q[:, 3:]) / (L[:, 1] - L[:, 0])
    jm = int(np.argmin(margin.min(axis=0)))
    ee_max = float(err[late].max()) if late.any() else math.nan
    tr, rt = worst(tau_ratio), worst(rate_ratio)
    verdict = metrics.get("verdict", {})
    ok = (meta["status"] == "success" and ee_max <= TARGET and tr["ratio"] <= 1 + LIMIT_TOL and rt["ratio"] <= 1 + LIMIT_TOL
          and range_info["samples"] == 0)
    return {"ee_max_after": ee_max, "ee_max_t": float(t[i_err]),
            "ee_plant_max_after": float(saved_err[late].max()) if late.any() else math.nan,
            "ee_rms_after": float(np.sqrt(np.mean(err[late] ** 2))) if late.any() else math.nan,
            "ee_pin_vs_mobman": ee_vs_mobman, "ee_d_vs_mobman": eed_vs_mobman,
            "t_end": float(t[-1]), "tau": tr, "rate": rt, "range": range_info,
            "min_range_margin": {"share": float(margin[:, jm].min()), "joint": imp.chain[jm],
                                 "t": float(t[int(np.argmin(margin[:, jm]))])},
            "verdict": verdict.get("result"), "verdict_reasons": verdict.get("reasons"),
            "status": meta["status"], "message": meta["message"], "step_mean_s": (metrics.get("control") or {}).get("step_mean_s"),
            "target_met": bool(ok)}


# ---------------------------------------------------------------------------------- runs
def run_one(scenario_file: Path, overrides: dict, run_dir: Path) -> float:
    """Run ``scenario_file`` with the improved controller and save its arrays; wall time, s."""
    from mobman.runner import run_scenario
    from mobman.scenarios import load_scenario

    t0 = time.perf_counter()
    run_scenario(load_scenario(scenario_file, overrides), run_dir, controller="improved",
                                   figures=False)
    return time.perf_counter() - t0


def _fmt(x: float | None, f: str = ".2e") -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, f)


def table(rows: list[dict]) -> str:
    """The results as a markdown table."""
    head = ("| run | config | status | verdict | EE max t>=5 s (m) | at t (s) | plant's EE max (m) | "
            "max abs(tau)/limit | max rate/limit | range violations | min range margin | step mean (ms) | target |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        e = r.get("eval")
        if e is None:
            lines.append(f"| {r['scenario']} | {r['config']} | error | - | - | - | - | - | - | - | - | - | "
                         f"{r.get('error', '')[:80]} |")
            continue
        rng, mg = e["range"], e["min_range_margin"]
        rv = "0" if rng["samples"] == 0 else f"{rng['samples']} samples, {rng['joint']} +{rng['excess']:.2e} at {rng['t']:.2f} s"
        step = e["step_mean_s"]
        lines.append(
            f"| {r['scenario']} | {r['config']} | {e['status']} | {e['verdict']} | {_fmt(e['ee_max_after'])} | "
            f"{e['ee_max_t']:.2f} | {_fmt(e['ee_plant_max_after'])} | {e['tau']['ratio']:.3f} ({e['tau']['actuator']}, {e['tau']['t']:.2f} s) | "
            f"{e['rate']['ratio']:.3f} ({e['rate']['actuator']}, {e['rate']['t']:.2f} s) | {rv} | "
            f"{mg['share']:.3f} ({mg['joint']}, {mg['t']:.2f} s) | "
            f"{_fmt(None if step is None else 1e3 * step, '.3f')} | {'yes' if e['target_met'] else 'NO'} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="/tmp/arms_on_base")
    ap.add_argument("--robots", nargs="+", default=list(ARMS), choices=list(ARMS))
    ap.add_argument("--n", type=int, default=3, help="references per robot")
    ap.add_argument("--seed", type=int, default=23)
    ap.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=list(CONFIGS))
    ap.add_argument("--rerun", action="store_true", help="run again even where metrics.json exists")
    a = ap.parse_args(argv)
    import mobman

    out = Path(a.out)
    (out / "robots").mkdir(parents=True, exist_ok=True)
    (out / "scenarios").mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    wheels = wheel_limits()
    refs_info: dict[str, list] = {}
    for robot in a.robots:
        imp = build_robot(robot)
        spec = imp.spec
        robot_file = out / "robots" / f"{robot}.toml"
        spec.save(robot_file)
        spec = mobman.RobotSpec.load(robot_file)          # what the scenarios read
        print(f"# {robot}: {spec.n_links} joints {', '.join(imp.chain)}; effort {spec.effort_limits().tolist()}",
              flush=True)
        listing = out / "scenarios" / f"{robot}-refs.json"
        known = json.loads(listing.read_text()) if listing.exists() else {}
        if known.get("seed") == a.seed and known.get("n", 0) >= a.n:
            refs = known["refs"][:a.n]
        else:
            t0 = time.perf_counter()
            model = mobman.Model(spec)
            print(f"  model built in {time.perf_counter() - t0:.0f} s", flush=True)
            refs = rr.generate_for_spec(spec, BOXES[robot], a.n, a.seed, t_final=T_FINAL, model=model)
            atomic_write_text(listing, json.dumps({"robot": robot, "seed": a.seed, "n": a.n, "box": BOXES[robot],
                                                   "refs": refs}, indent=2))
        refs_info[robot] = [{k: r[k] for k in ("name", "kind", "max_speed", "joint_margin", "rate_share", "draws")}
                            for r in refs]
        ee_fn = PinocchioEE(robot, imp.chain)
        for ref in refs:
            name = f"{robot}-{ref['name']}"
            sc = out / "scenarios" / f"{name}.toml"
            atomic_write_text(sc, rr.scenario_toml_for_file(ref, f"../robots/{robot}.toml", spec, name=name,
                                                            t_final=T_FINAL))
            print(f"  {name}: {ref['kind']}, speeds {ref['max_speed'][0]:.3f} {ref['max_speed'][1]:.3f} m/s, "
                  f"margin {ref['joint_margin']:.3f}, rate share {ref['rate_share']:.2f}", flush=True)
            for cfg in a.configs:
                run_dir = out / "runs" / f"{name}-{cfg}"
                row: dict[str, Any] = {"robot": robot, "scenario": name, "config": cfg, "overrides": CONFIGS[cfg]}
                try:
                    ran = run_dir / "scenario.toml"     # the scenario the saved run is of
                    if (a.rerun or not (run_dir / "metrics.json").exists() or not ran.exists()
                            or ran.read_text() != sc.read_text()):
                        row["wall_s"] = run_one(sc, CONFIGS[cfg], run_dir)
                        atomic_write_text(ran, sc.read_text())
                    row["eval"] = evaluate(robot, imp, sc, run_dir, ee_fn)
                except Exception as exc:  # noqa: BLE001 -- a failed run is a row of the table, not the end of the study
                    row["error"] = f"{type(exc).__name__}: {exc}"
                rows.append(row)
                print("   " + table([row]).splitlines()[-1], flush=True)
                md = table(rows)
                atomic_write_text(out / "results.md", md)
                atomic_write_text(out / "results.json", json.dumps(
                    {"target_m": TARGET, "after_s": AFTER, "t_final_s": T_FINAL, "seed": a.seed,
                     "wheel_limits": wheels, "base": ARM_BASE, "arms": ARMS, "boxes": BOXES,
                     "references": refs_info, "runs": rows}, indent=2, default=str))
    print()
    print(table(rows))


if __name__ == "__main__":
    main()
