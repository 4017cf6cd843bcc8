"""A user's own controller (a numba law, mobman.control.LawController): compiled path against
the Python path for the same law, in one run.

Usage: python benchmarks/user_law.py [REPEATS]

The law is the user guide's joint-space PD with gravity compensation on the thesis robot,
10 s, RK45. The compiled path's first run (generation and compilation, cached on disk) is
reported apart; the figures are medians of REPEATS runs (default 5) and their ratio.
"""

from __future__ import annotations

import statistics
import sys
import time

import numpy as np
from mobman.numerics.jit import jit

import mobman
from mobman.control import LawController
from mobman.reference import Reference
from mobman.sim import simulate


@jit
def pd_gravity(t, q, eta, z, ref, Mbar, bias, gbar, J, J_dot, p_ee, params, tau_bar, z_dot):
    """tau_bar = Gbar - Kd eta - Kp (q_arm - q_arm_d); params = [Kp, Kd], q_arm_d from ref's zeta."""
    kp, kd = params[0], params[1]
    for i in range(eta.shape[0]):
        tau_bar[i] = gbar[i] - kd * eta[i]
    for i in range(2, eta.shape[0]):
        tau_bar[i] -= kp * (q[i + 1] - ref[13 + i])
    return 0


def main(argv: list[str]) -> int:
    repeats = int(argv[0]) if argv else 5
    model = mobman.Model(mobman.robots.thesis_5dof())
    ref = Reference(zeta=("0", "0", "0.6", "-0.4"))
    ctrl = LawController(model, pd_gravity, [40.0, 15.0], name="PD + gravity")
    kw = dict(q0=np.zeros(5), t_final=10.0)
    t0 = time.perf_counter()
    first = simulate(model, ctrl, ref, **kw)
    first_s = time.perf_counter() - t0
    fast = [simulate(model, ctrl, ref, **kw) for _ in range(repeats)]
    slow = [simulate(model, ctrl, ref, backend="reference", **kw) for _ in range(max(1, repeats // 2))]
    wf = statistics.median(r.wall_time for r in fast)
    ws = statistics.median(r.wall_time for r in slow)
    diff = float(np.abs(fast[0].q - slow[0].q).max())
    print(f"backend of the default run: {first.metadata['backend']} (first run incl. loading/compiling "
          f"{first_s:.2f} s)")
    print(f"compiled path  {wf * 1e3:8.2f} ms   {fast[0].nfev} RHS calls")
    print(f"Python path    {ws * 1e3:8.2f} ms   {slow[0].nfev} RHS calls   ratio {ws / wf:.0f} x")
    print(f"max |q_fast - q_python| = {diff:.1e}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
