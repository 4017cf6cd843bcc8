"""RK45 against ROS34PW2 on the improved controller's case1-z1 (the stiff case of issue 11, item 6).

Usage: python benchmarks/stiff.py [REPEATS] [OUT_JSON]   (default 5 repeats, best wall time kept)

Both runs use the compiled path and the scenario's tolerances (rtol 1e-6, atol 1e-9); the
accuracy is measured twice: by the run's metrics (end-effector error max after 2 s and 5 s,
base-velocity error max after 5 s, as metrics.json has them) and as the largest state error
against an RK45 run at rtol 1e-11, atol 1e-13 (q, eta, p_hat separately). Prints each figure
and the ratio ROS34PW2 / RK45. Compare the ratios within one run; absolute times depend on
what else the machine does.
"""

from __future__ import annotations

import json
import sys

import numpy as np


def _metrics(r) -> dict[str, float]:
    from mobman.metrics import compute_metrics

    m = compute_metrics(r)
    return {"ee_max_after_2": m["ee_error"]["max_after"]["2"], "ee_max_after_5": m["ee_error"]["max_after"]["5"],
            "base_vel_max_after_5": m["base_velocity_error"]["max_after"]["5"]}


def main(argv: list[str]) -> int:
    from mobman.scenarios import load_scenario
    from mobman.sim import simulate

    repeats = int(argv[0]) if argv else 5
    plant, ctrl, ref, kw = load_scenario("case1-z1").build("improved")
    kw = {**kw, "rtol": 1e-6, "atol": 1e-9}
    nq, ne = plant.nq, plant.n_eta
    truth = simulate(plant, ctrl, ref, **{**kw, "method": "RK45", "rtol": 1e-11, "atol": 1e-13, "max_nfev": 10**8},
                     backend="fast")
    x_ref = np.column_stack([truth.q, truth.eta, truth.p_hat])
    rows = {}
    for method in ("RK45", "ROS34PW2"):
        runs = [simulate(plant, ctrl, ref, **{**kw, "method": method}, backend="fast") for _ in range(repeats + 1)]
        r = min(runs[1:], key=lambda r: r.wall_time)           # the first run loads the kernels
        err = np.abs(np.column_stack([r.q, r.eta, r.p_hat]) - x_ref).max(axis=0)
        rows[method] = {"wall_s": r.wall_time, "nfev": r.nfev, **_metrics(r),
                        "err_q": float(err[:nq].max()), "err_eta": float(err[nq:nq + ne].max()),
                        "err_p_hat": float(err[nq + ne:].max()), "status": r.status}
    print(f"improved case1-z1, compiled path, rtol 1e-6, atol 1e-9 (best of {repeats})")
    print(f"{'':22s} {'RK45':>12s} {'ROS34PW2':>12s} {'ratio':>8s}")
    for key in ("wall_s", "nfev", "ee_max_after_2", "ee_max_after_5", "base_vel_max_after_5", "err_q", "err_eta",
                "err_p_hat"):
        a, b = rows["RK45"][key], rows["ROS34PW2"][key]
        print(f"{key:22s} {a:12.4g} {b:12.4g} {b / a:8.3f}")
    if len(argv) > 1:
        with open(argv[1], "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
