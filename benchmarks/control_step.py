"""The controller's wall time per control step (metrics.json's ``control``), for each command
interface and execution path, in one run, as ratios against the compiled torque interface.

    python benchmarks/control_step.py                      # tiago-reach and case1-z1, 2 s at 100 Hz
    python benchmarks/control_step.py --cases tiago-reach --rate 200 --t-final 4

Each row: the mean and 95th percentile of the controller's wall time per step (the sampler's
call: the kinematic level, and in the torque interface the torque level and its update), the
steps, and the mean over the baseline's. The servo of the velocity interface is the plant's,
not the controller's, and is not in these times.
"""

from __future__ import annotations

import argparse

__all__ = ["VARIANTS", "measure"]

VARIANTS = (("torque", "fast"), ("torque", "reference"), ("velocity", "fast"), ("velocity", "reference"))
"""(interface, execution path) pairs; the first is the baseline."""


def measure(case: str, rate: float, t_final: float, interface: str, backend: str) -> dict:
    """One run's control step times.

    Parameters
    ----------
    case : str
    rate : float
        Hz.
    t_final : float
        s.
    interface : {"torque", "velocity"}
    backend : {"fast", "reference"}
        Compiled or Python controller.

    Returns
    -------
    dict
        step_mean_s, step_p95_s, steps, backend (the one that ran).
    """
    from mobman.scenarios import load_scenario
    from mobman.sim import simulate

    from rate_sweep import OVERRIDES   # case1-z1: the rule's gains (its table's are unstable sampled)

    ov = {"sim.control_rate": float(rate), "sim.t_final": float(t_final), "interface.command": interface,
          **OVERRIDES.get(case, {})}
    plant, ctrl, ref, kw = load_scenario(case, ov).build("improved")
    r = simulate(plant, ctrl, ref, backend=backend, **kw)
    return {**r.metadata["control"], "backend": r.metadata["backend"], "status": r.status}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="tiago-reach,case1-z1")
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--t-final", type=float, default=2.0)
    a = ap.parse_args(argv)
    print(f"{'case':12s} {'interface':9s} {'path':9s} {'mean [us]':>10s} {'p95 [us]':>10s} {'steps':>6s} {'x baseline':>10s}")
    for case in a.cases.split(","):
        base = None
        for iface, backend in VARIANTS:
            measure(case, a.rate, min(a.t_final, 0.1), iface, backend)     # warm: compile and caches
            m = measure(case, a.rate, a.t_final, iface, backend)
            base = base if base is not None else m["step_mean_s"]
            print(f"{case:12s} {iface:9s} {m['backend']:9s} {1e6 * m['step_mean_s']:10.1f} "
                  f"{1e6 * m['step_p95_s']:10.1f} {m['steps']:6d} {m['step_mean_s'] / base:10.2f}")


if __name__ == "__main__":
    main()
