"""Derivation / code-generation time (cold and cached) and per-call cost of the numeric model.

Usage: python benchmarks/model_build.py [N_LINKS ...]   (default: thesis_5dof and a 6-link arm)

Cold builds use a fresh cache folder; times are wall-clock on this machine, so compare them
within one run.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
import timeit

import numpy as np


def arm(n: int):
    """An n-link arm on the base with general geometry (axes z, y, x in turn, offsets, rpy)."""
    from mobman.robot import DiffDriveBase, Link, RobotSpec

    rng = np.random.default_rng(0)
    links = []
    for i in range(n):
        Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        d = rng.uniform(0.05, 0.1, 3)
        inertia = Q @ np.diag([d[1] + d[2], d[0] + d[2], d[0] + d[1]]) @ Q.T
        links.append(Link(name=f"l{i + 1}", mass=1 + 0.1 * i, com=tuple(rng.normal(size=3) * 0.1),
                          inertia=tuple(map(tuple, (inertia + inertia.T) / 2)),
                          origin_xyz=(0.1, 0.05, 0.3) if i else (0.0, 0.0, 0.2), origin_rpy=(0.1 * i, 0.0, 0.2),
                          axis=[(0, 0, 1), (0, 1, 0), (1, 0, 0)][i % 3]))
    return RobotSpec(name=f"arm{n}", base=DiffDriveBase(wheel_radius=0.2, half_track=0.3, mass=20, yaw_inertia=2,
                                                        com=(0.1, 0.02, 0.1), wheel_inertia=0.05),
                     links=tuple(links), mount_xyz=(0.3, 0.1, 0.4), ee_xyz=(0.1, 0.0, 0.05))


def measure(robot) -> None:
    import mobman

    with tempfile.TemporaryDirectory() as cache:
        os.environ["MOBMAN_CACHE"] = cache
        rng = np.random.default_rng(1)
        t0 = time.perf_counter()
        model = mobman.Model(robot)
        q = rng.normal(size=model.nq)
        e = rng.normal(size=model.n_eta)
        model.regressor(q, e, e, e)
        cold = time.perf_counter() - t0
        parts = {k: round(v, 3) for k, v in model.timings.items()}
        t0 = time.perf_counter()
        model = mobman.Model(robot)
        model.regressor(q, e, e, e)
        cached = time.perf_counter() - t0
        n = 200
        per = {name: min(timeit.repeat(f, number=n, repeat=3)) / n * 1e6 for name, f in (
            ("mass_matrix", lambda: model.mass_matrix(q)),
            ("reduced_dynamics", lambda: model.reduced_dynamics(q, e)),
            ("regressor", lambda: model.regressor(q, e, e, e)))}
    print(f"{robot.name}: n = {robot.n_links}, cold {cold:.2f} s {parts}, cached {cached:.3f} s, "
          + ", ".join(f"{k} {v:.1f} us" for k, v in per.items()))


if __name__ == "__main__":
    import mobman

    sizes = [int(a) for a in sys.argv[1:]] or [6]
    measure(mobman.robots.thesis_5dof())
    for n in sizes:
        measure(arm(n))
