"""Speed of the MuJoCo plant (issue 13 item 8), measured in one run on this machine.

A 10 s case1-z1 run with the improved controller on MuJoCo, control at 1 kHz (MuJoCo's
1 ms step, one control period per step), against two baselines in the same process:

- MuJoCo alone: the same MJCF stepped 10,000 times with constant torques (no controller);
- a Python law every step: the same loop with the Python controller object
  (``backend="reference"``, the law in Python), which is what a user without mobman's
  compiled path would write.

Run: ``python benchmarks/mujoco_plant.py`` (prints a markdown table; ``--json`` for JSON).
The first run compiles the loop (cached afterwards); the figures are the best of 3 runs.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np


def _best(f, n: int = 3) -> float:
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        f()
        out.append(time.perf_counter() - t0)
    return min(out)


def main() -> dict:
    import mujoco

    from mobman.plants.mujoco import MujocoPlant
    from mobman.scenarios import load_scenario
    from mobman.sim import simulate

    plant, ctrl, ref, kw = load_scenario("case1-z1").build("improved")
    mj = MujocoPlant(plant)
    run = dict(q0=kw["q0"], eta0=kw["eta0"], t_final=10.0, dt=0.01, control_rate=1000)
    steps = int(round(10.0 / mj.timestep))
    r = simulate(mj, ctrl, ref, **run)          # compiles (or loads) the loop
    assert r.success and r.metadata["backend"] == "fast", r.message
    ee5 = float(np.linalg.norm(r.ee_error[r.t >= 5], axis=1).max())

    compiled = _best(lambda: simulate(mj, ctrl, ref, **run))

    m, d = mj.m, mj.d

    def alone():
        mujoco.mj_resetData(m, d)
        d.ctrl[:] = 0.1
        mujoco.mj_step(m, d, steps)
    bare = _best(alone)

    short = dict(run, t_final=1.0)
    python = _best(lambda: simulate(mj, ctrl, ref, backend="reference", **short), n=1) * 10.0
    rows = {"mujoco_alone_s": bare, "mobman_compiled_s": compiled, "python_law_s": python,
            "steps": steps, "ee_error_max_after_5s": ee5}
    return rows


if __name__ == "__main__":
    res = main()
    if "--json" in sys.argv:
        print(json.dumps(res, indent=2))
    else:
        n = res["steps"]
        print("| 10 s of case1-z1, improved controller, MuJoCo, control at 1 kHz | wall [s] | steps/s | "
              "ratio to MuJoCo alone |")
        print("|---|---:|---:|---:|")
        for name, key in (("MuJoCo alone (constant torques)", "mujoco_alone_s"),
                          ("mobman, compiled controller every step", "mobman_compiled_s"),
                          ("the Python controller every step (1 s run x 10)", "python_law_s")):
            w = res[key]
            print(f"| {name} | {w:.3f} | {n / w:,.0f} | {w / res['mujoco_alone_s']:.1f} |")
        print(f"\nEE error max after 5 s of the compiled run: {res['ee_error_max_after_5s']:.3g} m")
