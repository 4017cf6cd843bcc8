"""Model build time (cold and cached) and per-call cost of the model, against Pinocchio.

Usage::

    python benchmarks/model_build.py [--links 2 4 6 7] [--no-tiago] [--no-rhs] [--markdown]

For each robot (general geometry of n links, :func:`mobman.benchmarks.general_robot`: a skewed
joint axis, full roll-pitch-yaw origins, off-axis CoMs, full inertia tensors; and TIAGo with its
prismatic torso and 7 arm joints when example-robot-data is installed):

- **cold**: a fresh process and an empty cache folder: ``Model(robot)`` (kinematics and
  dynamics), the regressor, the reduced dynamics and the momentum regressor (every generated part);
- **cached**: a fresh process on that cache folder, the same calls;
- **per call** (microseconds, the fastest of repeated timings: the machine is shared) from Python: ``mass_matrix``,
  ``reduced_dynamics``, ``regressor``; the compiled closed loop's right-hand side
  (``rhs_packed``, adaptive controller in the minimal parameter set over a DLS kinematic
  level) and the compile time of that loop from a cold cache; Pinocchio's ``crba`` +
  ``nonLinearEffects`` on the same robot (loading mobman's URDF export) from Python, timed
  in alternation with the RHS.

Times are wall clock on this machine: compare them within one run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import timeit


def _robot(name: str):
    from mobman.benchmarks import general_robot
    from mobman.robots import tiago

    if name == "tiago":
        return tiago()
    return general_robot(int(name.removeprefix("general")))


def _build(robot) -> tuple[object, float]:
    import numpy as np

    import mobman

    t0 = time.perf_counter()
    model = mobman.Model(robot)
    q = np.linspace(-0.2, 0.3, model.nq)
    e = np.linspace(0.1, -0.4, model.n_eta)
    model.regressor(q, e, e, e)
    model.reduced_dynamics(q, e)
    model.momentum_regressor(q, e)
    return model, time.perf_counter() - t0


def _per_call(fn, number: int = 200, repeat: int = 15) -> float:
    """Microseconds per call: the fastest of ``repeat`` timings (the machine is shared)."""
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def _pinocchio_call(robot):
    """crba + nonLinearEffects of Pinocchio on ``robot`` (mobman's URDF export), from Python."""
    import numpy as np
    import pinocchio as pin

    from mobman.model.urdf import robot_to_urdf

    model = pin.buildModelFromXML(robot_to_urdf(robot))
    model.gravity.linear = np.array([0.0, 0.0, -robot.gravity])
    data = model.createData()
    rng = np.random.default_rng(0)
    q, v = rng.uniform(-1, 1, model.nq), rng.uniform(-1, 1, model.nv)
    crba, nle = pin.crba, pin.nonLinearEffects

    def call():
        crba(model, data, q)
        nle(model, data, q, v)

    return call


def _paired(f, g, rounds: int = 60, number: int = 2000) -> tuple[float, float]:
    """Microseconds per call of f and of g, timed in alternation; the fastest round of each."""
    best_f = best_g = float("inf")
    for _ in range(rounds):
        best_f = min(best_f, timeit.timeit(f, number=number) / number * 1e6)
        best_g = min(best_g, timeit.timeit(g, number=number) / number * 1e6)
    return best_f, best_g


def _loop_case(model):
    import numpy as np

    from mobman.control import AdaptiveController, BacksteppingKinematic
    from mobman.reference import Reference

    q0 = np.zeros(model.nq)
    p0 = model.ee_position(q0)
    ref = Reference(x_dot="0.1", y_dot="0.05*sin(t)", ee_x=f"{float(p0[0])!r} + 0.1*t",
                    ee_y=f"{float(p0[1])!r} + 0.05*sin(t)", ee_z=f"{float(p0[2])!r} + 0.02*sin(t)")
    kin = BacksteppingKinematic(model, rows=("x_dot", "y_dot", "x", "y", "z"), inverse="dls", damping=0.1, gain=2.0)
    ctrl = AdaptiveController(model, kin, K1=50.0, Gamma=5.0, parameter_set="minimal")
    return ctrl, ref


def measure_one(name: str, rhs: bool) -> dict:
    """Build (cold or cached: whatever the cache folder holds) and per-call costs of one robot."""
    import numpy as np

    robot = _robot(name)
    model, build = _build(robot)
    out = {"robot": name, "links": robot.n_links, "build_s": build, "timings": model.timings}
    if not rhs:
        return out
    rng = np.random.default_rng(1)
    q, e = rng.uniform(-1, 1, model.nq), rng.uniform(-1, 1, model.n_eta)
    out["mass_matrix_us"] = _per_call(lambda: model.mass_matrix(q))
    out["reduced_dynamics_us"] = _per_call(lambda: model.reduced_dynamics(q, e))
    out["regressor_us"] = _per_call(lambda: model.regressor(q, e, e, e))
    from mobman import fast

    ctrl, ref = _loop_case(model)
    t0 = time.perf_counter()
    loop = fast.get_loop(model, ctrl, ref)
    out["loop_s"] = time.perf_counter() - t0
    x = np.concatenate([q, e, ctrl.initial_state()])
    f, buf = loop.module.rhs_packed, loop.packed()
    f(0.1, x, buf)
    out["rhs_us"], out["pinocchio_us"] = _paired(lambda: f(0.1, x, buf), _pinocchio_call(robot))
    return out


def _run(name: str, cache: str, rhs: bool) -> dict:
    env = {**os.environ, "MOBMAN_CACHE": cache}
    code = f"import json, sys; sys.path.insert(0, {os.path.dirname(__file__)!r}); import model_build as mb; " \
           f"print(json.dumps(mb.measure_one({name!r}, {rhs!r})))"
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--links", type=int, nargs="*", default=[2, 4, 6, 7])
    ap.add_argument("--no-tiago", action="store_true")
    ap.add_argument("--no-rhs", action="store_true", help="build times only (no compiled loop)")
    ap.add_argument("--json", help="also write the rows to this file")
    args = ap.parse_args(argv)
    names = [f"general{n}" for n in args.links] + ([] if args.no_tiago else ["tiago"])
    rows = []
    for name in names:
        with tempfile.TemporaryDirectory() as cache:
            cold = _run(name, cache, False)
            warm = _run(name, cache, not args.no_rhs)     # cached build; the loop compiles cold here
        row = {**warm, "cold_s": cold["build_s"], "cached_s": warm["build_s"], "cold_timings": cold["timings"]}
        rows.append(row)
        print(json.dumps(row), file=sys.stderr, flush=True)
    head = "| robot | links | build cold | build cached |"
    if not args.no_rhs:
        head += " M | reduced dynamics | regressor | RHS (compiled, from Python) | Pinocchio crba + nle | RHS / Pinocchio | loop compile |"
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for r in rows:
        line = f"| {r['robot']} | {r['links']} | {r['cold_s']:.2f} s | {r['cached_s']:.3f} s |"
        if not args.no_rhs:
            line += (f" {r['mass_matrix_us']:.0f} us | {r['reduced_dynamics_us']:.0f} us | {r['regressor_us']:.0f} us |"
                     f" {r['rhs_us']:.1f} us | {r['pinocchio_us']:.1f} us | {r['rhs_us'] / r['pinocchio_us']:.2f} |"
                     f" {r['loop_s']:.1f} s |")
        print(line)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
