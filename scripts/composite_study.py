"""Composite adaptation against the plain law (thesis Eq. 3.34) on the same exciting trajectory (issue 14).

Usage: python scripts/composite_study.py OUT_DIR [T_FINAL]
  designs the exciting trajectory of ``mobman excite thesis_5dof`` (default options), runs the
  adaptive law on it from p_hat = 0 with composite and with gradient (plain) adaptation on a
  thesis_5dof whose inertial values the controller model does not have, and writes
  OUT_DIR/composite-convergence.png and OUT_DIR/composite-convergence.json
  (||p_hat - p|| / ||p|| at 5, 10, 20, 30, 60 s and the tracking errors).
The design takes about 40 s; the two runs a few seconds each on the compiled path.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from mobman import robots
from mobman.identify.excite import ExciteOptions, excite_scenario, exciting_trajectory
from mobman.model import Model
from mobman.runner import run_scenario
from mobman.scenarios import scenario_from_data

PLANT = {"m_b": 31.7, "m1": 1.8, "m2": 4.1, "I_b": 2.2, "I1": 0.35, "I2": 0.7, "lc2": 0.65}


def main(out: str, t_final: float = 60.0) -> int:
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    model = Model(robots.thesis_5dof())
    traj = exciting_trajectory(model, ExciteOptions())
    p = Model(robots.thesis_5dof(**PLANT)).parameter_vector("minimal")
    curves, summary = {}, {"condition_number": traj.condition_number, "plant": PLANT, "t_final": t_final}
    for law in ("composite", "gradient"):
        cfg = excite_scenario({"preset": "thesis_5dof", "overrides": PLANT}, model, traj, t_final=t_final,
                              adaptation=law)
        data = cfg.to_dict()
        # the controller's model is the nominal robot: estimates start at zero and never see PLANT
        t0 = time.perf_counter()
        res, _ = run_scenario(scenario_from_data(data, "<composite_study>"), None, figures=False)
        assert res.success, res.message
        err = np.linalg.norm(res.p_hat[:, :p.size] - p, axis=1) / np.linalg.norm(p)
        curves[law] = (res.t, err)
        e = np.abs(res.eta - res.eta_c)
        summary[law] = {"wall_s": round(time.perf_counter() - t0, 1),
                        **{f"p_err_at_{s}s": float(np.interp(s, res.t, err)) for s in (5, 10, 20, 30, 60) if s <= t_final},
                        "eta_err_max_after_5s": float(e[res.t > 5].max()), "torque_peak": float(np.abs(res.tau).max())}
        print(law, summary[law], flush=True)
    fig = Figure(figsize=(7, 4), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for law, label in (("gradient", "plain (thesis Eq. 3.34)"), ("composite", "composite (tracking + prediction)")):
        ax.semilogy(curves[law][0], curves[law][1], label=label)
    ax.axhline(0.05, color="0.5", ls=":", label="5 %")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("||p_hat - p|| / ||p||")
    ax.set_title(f"minimal parameters from zero on an exciting trajectory (cond {traj.condition_number:.3g})",
                 fontsize=10)
    ax.legend(fontsize=8)
    fig.savefig(out_dir / "composite-convergence.png", dpi=120)
    (out_dir / "composite-convergence.json").write_text(json.dumps(summary, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], *(float(a) for a in sys.argv[2:3])))
