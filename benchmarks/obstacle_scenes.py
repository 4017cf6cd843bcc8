"""NEO-style reach scenes and their success benchmark (issue 24): seeded random targets and obstacles.

For each scene (the built-in scenarios ``tiago-shelf`` and ``panda-shelf``: a table between the
robot and a shelf, the gripper's goal a fixed point inside the shelf) ``--n`` seeded variations
are run with ``whole_body_qp`` on each ``--plants`` plant, and judged from the saved arrays only.

The variations (uniform, per run; feasible by construction)
----------------------------------------------------------
Offsets from the scene's file, m:

- ``shelf_dx`` in [-0.2, 0.2], ``shelf_dy`` in [-0.3, 0.3], ``shelf_dz`` in [-0.1, 0.1]: the
  shelf (its two boards and its back wall) moves as one;
- the goal: between the boards' mid-plane +-0.03 (z), ``goal_dy`` in [-0.15, 0.15] from the
  shelf's middle (the boards are 0.8 m wide), ``goal_depth`` in [0.1, 0.18] m behind the shelf's
  front edge (the file's: 0.15 m): always inside the shelf, at least 0.105 m from either board's
  face and 0.2 m from its sides;
- the table: ``table_gap`` in [0, 0.05] (the gap between the table's far edge and the shelf's
  front), ``table_dy`` in [-0.1, 0.1], ``table_dz`` in [-0.05, 0] (its height; it stays below the
  lower board). The table spans 1.2 m across, so the base always has to stop at its edge and reach
  over it: the goal stays within 0.23 m of the file's distance from the table edge, inside the
  arm's reach (TIAGo: 0.88 m ahead of the base centre at z = 0.8 m; the Panda: 0.95 m).

Judged from ``result.npz`` (t, q, base_vel) and ``metrics.json`` only
-------------------------------------------------------------------
- the EE recomputed with Pinocchio from the original URDF on the saved base pose (TIAGo: a
  planar root joint, frame ``arm_tool_link``; the Panda: ``arms_on_base.PinocchioEE``, the arm on
  its (0.15, 0, 0.38) mount); success: final ||p - p_d|| <= 1 cm (within the 20 s run);
- the distance to each obstacle recomputed independently: coal on the shapes of
  ``pin.buildGeomFromUrdf(..., pin.GeometryType.COLLISION)`` placed by Pinocchio (meshes as their
  convex hulls, as tests/test_collision.py does), at every saved sample (pairs whose bounding
  spheres cannot beat the running minimum are skipped: the minimum is exact);
- the joint ranges (the URDF's), the joint rates (finite differences of the saved q against the
  URDF's velocity limits) and the base's speed and turning rate (``base_vel`` along the heading
  and the finite differences of theta, against the
  scenario's [interface] limits), with a relative slack of 1e-6 (rates) and 1e-9 (ranges);
- a failure's reason: ``collision`` (a recomputed distance < 0), ``limit`` (a range or rate
  exceeded), ``failed`` (the run stopped: its message), else ``local minimum`` (the EE error at
  the end, and where the base stopped).

Run::

    python benchmarks/obstacle_scenes.py --out /tmp/obstacle_scenes                  # 50 per scene, kinematic
    python benchmarks/obstacle_scenes.py --out /tmp/os-ode --n 10 --plants ode mujoco

Written atomically into OUT: ``runs/<scene>/<plant>/<k>/`` (each run's result.npz, metrics.json,
variation.json), ``results.json`` (every run's row and the summaries) and ``results.md``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from importlib import resources
from pathlib import Path
from typing import Any, Callable

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["SCENES", "EE_TOL", "PinocchioRobot", "vary", "judge", "run_scene", "summarize", "table_markdown",
           "main"]

SCENES = ("tiago-shelf", "panda-shelf")
"""The built-in scenarios benchmarked."""
EE_TOL = 0.01
"""Success: the final EE error at most this, m."""
RANGE_TOL = 1e-9
RATE_TOL = 1e-6
JITTER: dict[str, tuple[float, float]] = {
    "shelf_dx": (-0.2, 0.2), "shelf_dy": (-0.3, 0.3), "shelf_dz": (-0.1, 0.1),
    "goal_dy": (-0.15, 0.15), "goal_dz": (-0.03, 0.03), "goal_depth": (0.1, 0.18),
    "table_gap": (0.0, 0.05), "table_dy": (-0.1, 0.1), "table_dz": (-0.05, 0.0),
}
"""The variations' boxes (the module docstring)."""
SHELF = ("shelf_lower", "shelf_upper", "shelf_back")


# ------------------------------------------------------------------------------ the variations
def scene_data(scene: str) -> dict[str, Any]:
    """The built-in scenario ``scene`` as plain TOML data.

    Parameters
    ----------
    scene : str
        A name of :data:`SCENES`.

    Returns
    -------
    dict
    """
    return tomllib.loads((resources.files("mobman.scenarios") / f"{scene}.toml").read_text())


def vary(data: dict[str, Any], rng: np.random.Generator) -> tuple[dict[str, Any], dict[str, float]]:
    """One seeded variation of a shelf scene (the module docstring's boxes).

    Parameters
    ----------
    data : dict
        The scene's data (:func:`scene_data`): obstacles named ``table``, ``shelf_lower``,
        ``shelf_upper``, ``shelf_back``; the goal a constant ``ee_x``, ``ee_y``, ``ee_z``.
    rng : numpy.random.Generator

    Returns
    -------
    data : dict
        A new scenario dict.
    draw : dict of str to float
        The offsets drawn (:data:`JITTER`'s keys).
    """
    draw = {k: float(rng.uniform(*b)) for k, b in JITTER.items()}
    out = json.loads(json.dumps(data))
    obs = {o["name"]: o for o in out["scene"]["obstacles"]}
    for name in SHELF:
        p = obs[name]["position"]
        obs[name]["position"] = [p[0] + draw["shelf_dx"], p[1] + draw["shelf_dy"], p[2] + draw["shelf_dz"]]
    lower, upper = obs["shelf_lower"], obs["shelf_upper"]
    front = lower["position"][0] - 0.5 * lower["size"][0]
    mid_z = 0.5 * (lower["position"][2] + upper["position"][2])
    goal = [front + draw["goal_depth"], lower["position"][1] + draw["goal_dy"], mid_z + draw["goal_dz"]]
    out["reference"] = {"ee_x": repr(goal[0]), "ee_y": repr(goal[1]), "ee_z": repr(goal[2])}
    tab = obs["table"]
    lx, ly, lz = tab["size"]
    lz = lz + draw["table_dz"]
    tab["size"] = [lx, ly, lz]
    tab["position"] = [front - draw["table_gap"] - 0.5 * lx, tab["position"][1] + draw["table_dy"], 0.5 * lz]
    draw["goal"] = goal
    return out, draw


# ------------------------------------------------------------------------------ independent truth
class PinocchioRobot:
    """The robot of a scene from its original URDF with Pinocchio: the EE and the obstacle distances.

    Parameters
    ----------
    preset : {"tiago", "panda_base"}
        The scene's robot preset.
    """

    def __init__(self, preset: str) -> None:
        import coal
        import pinocchio as pin

        from mobman.robots import example_robot_data_file

        self._pin, self._coal = pin, coal
        self.preset = preset
        if preset == "tiago":
            path = example_robot_data_file("tiago_description", "robots", "tiago_no_hand.urdf")
            self.model = pin.buildModelFromUrdf(str(path), pin.JointModelPlanar())
            chain = ["torso_lift_joint"] + [f"arm_{i}_joint" for i in range(1, 8)]
            ee_link = "arm_tool_link"
            self.mount = None
        elif preset == "panda_base":
            sys.path.insert(0, str(Path(__file__).resolve().parent))
            from arms_on_base import PinocchioEE

            path = example_robot_data_file("panda_description", "urdf", "panda.urdf")
            chain = [f"panda_joint{i}" for i in range(1, 8)]
            self._arm = PinocchioEE("panda", chain)
            self.model = self._arm.model
            ee_link = "panda_hand"
            # world <- base <- mount <- the URDF's root link
            self.mount = self._arm.mount
        else:
            raise ValueError(f"preset: expected 'tiago' or 'panda_base', got {preset!r}")
        self.data = self.model.createData()
        self.idx = [self.model.joints[self.model.getJointId(j)].idx_q for j in chain]
        self.vidx = [self.model.joints[self.model.getJointId(j)].idx_v for j in chain]
        self.lower = np.array([self.model.lowerPositionLimit[i] for i in self.idx])
        self.upper = np.array([self.model.upperPositionLimit[i] for i in self.idx])
        self.rate = np.array([self.model.velocityLimit[i] for i in self.vidx])
        self.f_ee = self.model.getFrameId(ee_link)
        pkg = [str(p) for p in path.parents[:5]]
        self.geom = pin.buildGeomFromUrdf(self.model, str(path), pin.GeometryType.COLLISION, package_dirs=pkg)
        self.gdata = pin.GeometryData(self.geom)
        self.shapes, self.radius = [], []
        for o in self.geom.geometryObjects:
            g = o.geometry
            if isinstance(g, coal.BVHModelBase):          # a mesh: its convex hull
                pts = coal.StdVec_Vec3s()
                pts.extend([np.array(v) for v in g.vertices()])
                g = coal.Convex.convexHull(pts, False, None)
                r = float(np.max(np.linalg.norm(np.array([np.array(v) for v in o.geometry.vertices()]), axis=1)))
            else:
                g.computeLocalAABB()
                r = float(np.linalg.norm(np.maximum(np.abs(g.aabb_local.min_), np.abs(g.aabb_local.max_))))
            self.shapes.append(g)
            self.radius.append(r)
        self.radius = np.array(self.radius)
        self.req = coal.DistanceRequest()
        self.req.gjk_tolerance = 1e-9

    def _pin_q(self, row: np.ndarray) -> np.ndarray:
        pin = self._pin
        qp = pin.neutral(self.model)
        if self.mount is None:
            qp[:4] = [row[0], row[1], math.cos(row[2]), math.sin(row[2])]
        for i, v in zip(self.idx, row[3:]):
            qp[i] = v
        return qp

    def _world(self, row: np.ndarray) -> Any:
        """The SE3 from Pinocchio's world to mobman's world at q (identity for a planar root)."""
        pin = self._pin
        if self.mount is None:
            return None
        c, s = math.cos(row[2]), math.sin(row[2])
        base = pin.SE3(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.array([row[0], row[1], 0.0]))
        root = self.data.oMf[self._arm.root_link]
        return base * self.mount * root.inverse()

    def ee(self, q: np.ndarray) -> np.ndarray:
        """World EE positions for rows of q = [x, y, theta, the chain's joints].

        Parameters
        ----------
        q : (N, nq) ndarray

        Returns
        -------
        (N, 3) ndarray
        """
        pin = self._pin
        q = np.atleast_2d(q)
        out = np.empty((q.shape[0], 3))
        for k, row in enumerate(q):
            pin.framesForwardKinematics(self.model, self.data, self._pin_q(row))
            w = self._world(row)
            m = self.data.oMf[self.f_ee]
            out[k] = (m if w is None else w * m).translation
        return out

    def min_distances(self, q: np.ndarray, obstacles: list[dict[str, Any]]) -> list[float]:
        """The robot's smallest distance to each obstacle over the rows of q (coal, exact minimum).

        Parameters
        ----------
        q : (N, nq) ndarray
        obstacles : list of dict
            ``[[scene.obstacles]]`` entries (shape, position, size, optional rpy).

        Returns
        -------
        list of float
            m, one per obstacle (negative: penetration).
        """
        pin, coal = self._pin, self._coal
        obs = []
        for o in obstacles:
            s = o["size"]
            if o["shape"] == "sphere":
                g, r = coal.Sphere(float(s)), float(s)
            elif o["shape"] == "box":
                g, r = coal.Box(*map(float, s)), 0.5 * float(np.linalg.norm(s))
            else:
                g, r = coal.Cylinder(float(s[0]), float(s[1])), float(math.hypot(s[0], 0.5 * s[1]))
            R = pin.rpy.rpyToMatrix(*map(float, o.get("rpy", (0.0, 0.0, 0.0))))
            obs.append((g, coal.Transform3s(R, np.array(o["position"], float)), np.array(o["position"], float), r))
        best = np.full(len(obs), np.inf)
        for row in np.atleast_2d(q):
            qp = self._pin_q(row)
            pin.framesForwardKinematics(self.model, self.data, qp)
            pin.updateGeometryPlacements(self.model, self.data, self.geom, self.gdata, qp)
            w = self._world(row)
            for i, shape in enumerate(self.shapes):
                m = self.gdata.oMg[i]
                if w is not None:
                    m = w * m
                c = m.translation
                ta = None
                for k, (g, tb, centre, r) in enumerate(obs):
                    if np.linalg.norm(c - centre) - self.radius[i] - r >= best[k]:
                        continue                      # cannot beat the running minimum
                    if ta is None:
                        ta = coal.Transform3s(m.rotation, m.translation)
                    d = coal.distance(shape, ta, g, tb, self.req, coal.DistanceResult())
                    best[k] = min(best[k], d)
        return best.tolist()


# ------------------------------------------------------------------------------ judging
def judge(run_dir: Path, data: dict[str, Any], truth: PinocchioRobot) -> dict[str, Any]:
    """One run's row, from its saved arrays only (the module docstring's rules).

    Parameters
    ----------
    run_dir : Path
        Holds result.npz and metrics.json.
    data : dict
        The scenario as run (the obstacles, the goal, the base limits).
    truth : PinocchioRobot

    Returns
    -------
    dict
        ``success``, ``reason``, ``ee_final``, ``min_distance`` (per obstacle), ``violations``,
        ``t_end``, ``base_final``, ``step_mean_s``, ...
    """
    metrics = json.loads((run_dir / "metrics.json").read_text())
    row: dict[str, Any] = {"run_dir": str(run_dir), "step_mean_s": (metrics.get("control") or {}).get("step_mean_s")}
    npz = run_dir / "result.npz"
    failed = [r for r in (metrics.get("verdict") or {}).get("reasons", []) if r.get("kind") == "failed"]
    if not npz.is_file():
        row.update(success=False, reason="failed: no result.npz", min_distance=None)
        return row
    with np.load(npz) as a:
        t, q, base_vel = np.asarray(a["t"], float), np.asarray(a["q"], float), np.asarray(a["base_vel"], float)
        v_fwd = base_vel[:, 0] * np.cos(q[:, 2]) + base_vel[:, 1] * np.sin(q[:, 2])
        omega = np.abs(np.diff(q[:, 2])) / np.diff(t)
    goal = np.array([float(data["reference"][k]) for k in ("ee_x", "ee_y", "ee_z")])
    p = truth.ee(q[-1:])[0]
    e_final = float(np.linalg.norm(p - goal))
    dmin = truth.min_distances(q, data["scene"]["obstacles"])
    arm = q[:, 3:]
    rates = np.abs(np.diff(arm, axis=0)) / np.diff(t)[:, None]
    iface = data.get("interface", {})
    viol = {"joint_range": int(np.sum((arm < truth.lower - RANGE_TOL) | (arm > truth.upper + RANGE_TOL))),
            "joint_rate": int(np.sum(rates > truth.rate * (1 + RATE_TOL))),
            # base_vel is the axle midpoint's (x_dot, y_dot): v along the heading, omega from theta
            "base_v": int(np.sum((v_fwd > iface.get("speed", np.inf) * (1 + RATE_TOL))
                                 | (v_fwd < -iface.get("reverse", np.inf) * (1 + RATE_TOL)))),
            "base_omega": int(np.sum(omega > iface.get("turn", np.inf) * (1 + RATE_TOL)))}
    row.update(ee_final=e_final, ee_final_at=p.tolist(), goal=goal.tolist(), t_end=float(t[-1]),
               base_final=q[-1, :3].tolist(), min_distance=dmin,
               min_distance_metrics=[o.get("min_distance") for o in metrics.get("obstacles", [])],
               max_rate_ratio=float((rates / truth.rate).max()), violations=viol)
    reasons = []
    if failed:
        reasons.append("failed: " + failed[0].get("message", "")[:120])
    if min(dmin) < 0:
        reasons.append(f"collision ({min(dmin) * 1e3:.1f} mm)")
    if any(viol.values()):
        reasons.append("limit (" + ", ".join(f"{k} {v}" for k, v in viol.items() if v) + ")")
    if e_final > EE_TOL and not failed:
        reasons.append(f"local minimum (EE {e_final * 100:.1f} cm off at the end, base at "
                       f"({q[-1, 0]:.2f}, {q[-1, 1]:.2f}) m)")
    ok = e_final <= EE_TOL and t[-1] >= float(data["sim"]["t_final"]) - 1e-9 and not reasons
    row.update(success=bool(ok), reason="; ".join(reasons))
    return row


def run_scene(scene: str, plant: str, n: int, seed: int, out: Path,
              log: Callable[[str], None] = print) -> list[dict[str, Any]]:
    """Run and judge ``n`` variations of ``scene`` on ``plant``.

    Parameters
    ----------
    scene : str
        A name of :data:`SCENES`.
    plant : {"kinematic", "ode", "mujoco"}
    n : int
        Variations (seeds seed, seed + 1, ...).
    seed : int
    out : Path
        Runs in ``out/runs/<scene>/<plant>/<k>``.
    log : callable
        Progress lines.

    Returns
    -------
    list of dict
        One row per run (:func:`judge`, with ``seed`` and ``draw``).
    """
    from mobman._io import atomic_write_text
    from mobman.runner import run_scenario
    from mobman.scenarios import scenario_from_data

    base = scene_data(scene)
    truth = PinocchioRobot(base["robot"]["preset"])
    rows = []
    for k in range(n):
        rng = np.random.default_rng([seed, k])
        data, draw = vary(base, rng)
        data["plant"] = {**data.get("plant", {}), "engine": plant}
        run_dir = out / "runs" / scene / plant / f"{k:03d}"
        run_dir.mkdir(parents=True, exist_ok=True)
        atomic_write_text(run_dir / "variation.json", json.dumps({"seed": [seed, k], "draw": draw}, indent=1))
        t0 = time.perf_counter()
        try:
            run_scenario(scenario_from_data(data, f"<{scene} {k}>"), run_dir, figures=False)
            err = None
        except Exception as exc:                     # a build or run error: the row says so
            err = f"{type(exc).__name__}: {exc}"
        wall = time.perf_counter() - t0
        if (run_dir / "metrics.json").is_file():
            row = judge(run_dir, data, truth)
        else:
            row = {"success": False, "reason": f"failed: {err}", "min_distance": None, "step_mean_s": None}
        row.update(seed=[seed, k], draw=draw, wall_s=wall, plant=plant, scene=scene)
        rows.append(row)
        dm = row.get("min_distance")
        log(f"{scene} {plant} {k:3d}: {'ok  ' if row['success'] else 'FAIL'} EE {row.get('ee_final', float('nan')):.2e} m, "
            f"min d {min(dm) if dm else float('nan'):.4f} m, {wall:.1f} s {row['reason']}")
    return rows


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """One scene and plant's summary: success share, failures by reason, min distance, step time.

    Parameters
    ----------
    rows : list of dict
        :func:`run_scene`'s rows.

    Returns
    -------
    dict
    """
    n = len(rows)
    ok = sum(r["success"] for r in rows)
    kinds: dict[str, int] = {}
    for r in rows:
        for part in filter(None, r["reason"].split("; ")):
            key = part.split(" (")[0].split(":")[0]
            kinds[key] = kinds.get(key, 0) + 1
    dm = [min(r["min_distance"]) for r in rows if r.get("min_distance")]
    steps = [r["step_mean_s"] for r in rows if r.get("step_mean_s")]
    ee = [r["ee_final"] for r in rows if "ee_final" in r]
    return {"n": n, "success": ok, "success_pct": 100.0 * ok / n if n else None, "failures": kinds,
            "min_distance": min(dm) if dm else None, "runs_below_zero": sum(d < 0 for d in dm),
            "ee_final_max": max(ee) if ee else None, "ee_final_median": float(np.median(ee)) if ee else None,
            "step_mean_s": float(np.mean(steps)) if steps else None,
            "failed_runs": [{"k": r["seed"][1], "reason": r["reason"], "ee_final": r.get("ee_final"),
                             "draw": {k: v for k, v in r["draw"].items() if k != "goal"}}
                            for r in rows if not r["success"]]}


def table_markdown(summaries: dict[str, dict[str, Any]]) -> str:
    """The results table (one row per scene and plant) and the failures, in markdown.

    Parameters
    ----------
    summaries : dict
        ``"<scene> <plant>"`` -> :func:`summarize`'s dict.

    Returns
    -------
    str
    """
    lines = ["| scene | plant | runs | success | failures | min distance (recomputed) | final EE error "
             "(median / max) | step mean |", "|---|---|---|---|---|---|---|---|"]
    for key, s in summaries.items():
        scene, plant = key.split(" ")
        fails = ", ".join(f"{k} {v}" for k, v in s["failures"].items()) or "none"
        md = "n/a" if s["min_distance"] is None else f"{s['min_distance'] * 1e3:.1f} mm"
        ee = "n/a" if s["ee_final_max"] is None else f"{s['ee_final_median'] * 1e3:.3g} / {s['ee_final_max'] * 1e3:.3g} mm"
        st = "n/a" if s["step_mean_s"] is None else f"{s['step_mean_s'] * 1e3:.2f} ms"
        lines.append(f"| {scene} | {plant} | {s['n']} | {s['success_pct']:.0f} % | {fails} | {md} | {ee} | {st} |")
    lines.append("")
    for key, s in summaries.items():
        if s["failed_runs"]:
            lines.append(f"Failures, {key}:")
            for f in s["failed_runs"]:
                lines.append(f"- run {f['k']}: {f['reason']}")
            lines.append("")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Command line: ``--out DIR [--n 50] [--seed 0] [--plants kinematic ...] [--scenes ...]``.

    Parameters
    ----------
    argv : list of str, optional

    Returns
    -------
    int
        0 (the tables are printed and written), 2 for bad input or a missing example-robot-data.
    """
    from mobman._io import atomic_write_text

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--plants", nargs="+", default=["kinematic"], choices=("kinematic", "ode", "mujoco"))
    ap.add_argument("--scenes", nargs="+", default=list(SCENES), choices=SCENES)
    args = ap.parse_args(argv)
    if args.n < 1:
        print("obstacle_scenes: error: --n: expected a positive number", file=sys.stderr)
        return 2
    try:
        from mobman.robots import example_robot_data_file

        example_robot_data_file("tiago_description", "robots", "tiago_no_hand.urdf")
    except (ModuleNotFoundError, FileNotFoundError) as exc:
        print(f"obstacle_scenes: error: {exc}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    all_rows, summaries = [], {}
    for scene in args.scenes:
        for plant in args.plants:
            rows = run_scene(scene, plant, args.n, args.seed, args.out, log=lambda s: print(s, flush=True))
            all_rows += rows
            summaries[f"{scene} {plant}"] = summarize(rows)
    md = table_markdown(summaries)
    head = (f"# Obstacle scenes (issue 24)\n\n`python benchmarks/obstacle_scenes.py --out {args.out} --n {args.n} "
            f"--seed {args.seed} --plants {' '.join(args.plants)} --scenes {' '.join(args.scenes)}`\n\n"
            "Success: final EE error <= 1 cm (Pinocchio on the URDF), every recomputed distance >= 0 "
            "(coal on Pinocchio's collision shapes), no joint range, joint rate or base limit exceeded.\n\n")
    atomic_write_text(args.out / "results.md", head + md)
    atomic_write_text(args.out / "results.json", json.dumps({"summaries": summaries, "runs": all_rows,
                                                             "jitter": JITTER}, indent=1, default=float))
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
