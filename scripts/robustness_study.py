"""Robustness study of issue 5: the `robust` scenario (plant +-30 % off nominal, 5 N m
disturbances, sensor noise, 600 s) with three torque levels on the improved kinematic level.

Usage: python scripts/robustness_study.py VARIANT [T_FINAL] [OUT_DIR]
  VARIANT: robust (sigma-modification, dead zone, projection), plain (Eq. 3.34 as is),
           ct (model-based torque with the nominal parameters)
       python scripts/robustness_study.py figure PLAIN_DIR ROBUST_DIR OUT.png
  draws the estimates of the two adaptive runs against time.

A 600 s run takes about a minute on the compiled fast path.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from mobman.runner import run_scenario
from mobman.scenarios import load_scenario

VARIANTS = {
    "robust": {},
    "plain": {"improved.sigma": 0.0, "improved.dead_zone": 0.0, "improved.bounds": None},
    "ct": {"improved.torque": "known"},
}


def figure(plain_dir: str, robust_dir: str, out: str) -> int:
    """p_hat(t) of the plain and the robust law, one panel per estimated parameter."""
    import json
    from pathlib import Path

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from mobman.sim import SimResult

    runs = {"plain (Eq. 3.34)": SimResult.load(plain_dir), "robust": SimResult.load(robust_dir)}
    names = json.loads((Path(plain_dir) / "metadata.json").read_text())["parameter_names"]
    fig = Figure(figsize=(10, 5.2), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 3, sharex=True).ravel()
    for k, ax in enumerate(axes[:len(names)]):
        for (label, r), color in zip(runs.items(), ("C3", "C0")):
            ax.plot(r.t, r.p_hat[:, k], color=color, lw=1.0, label=label)
        ax.set_title(f"estimate of {names[k]}", fontsize=10)
        ax.grid(alpha=0.3)
    for ax in axes[3:]:
        ax.set_xlabel("t [s]")
    axes[0].legend(fontsize=8)
    fig.suptitle("robust scenario: +-30 % plant, 5 N m disturbances, sensor noise")
    fig.savefig(out, dpi=80)
    return 0


def main(argv: list[str]) -> int:
    if argv and argv[0] == "figure" and len(argv) == 4:
        return figure(*argv[1:])
    if not argv or argv[0] not in VARIANTS:
        print(__doc__)
        return 2
    overrides = dict(VARIANTS[argv[0]])
    overrides["sim.t_final"] = float(argv[1]) if len(argv) > 1 else 600.0
    out = argv[2] if len(argv) > 2 else None
    scenario = load_scenario("robust").with_overrides(overrides)
    t0 = time.time()
    result, metrics = run_scenario(scenario, out, controller="improved")
    print(argv[0], result.status, result.message, f"wall {time.time() - t0:.0f} s", "nfev", result.nfev)
    for key in ("ee_error", "base_velocity_error", "eta_error"):
        m = metrics[key]
        print(f"  {key}: final {m['final']:.3g}, rms {m['rms']:.3g}, max_after",
              {k: float(f"{v:.3g}") for k, v in m["max_after"].items()})
    print(f"  torque peak {metrics['torque']['peak']:.4g}, total variation {metrics['torque']['total_variation']:.4g}")
    if result.p_hat.shape[1]:
        print("  p_hat at the end", np.round(result.p_hat[-1], 3), "max |p_hat|",
              np.round(np.abs(result.p_hat).max(axis=0), 3))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
