"""Sweep throughput: the same Monte Carlo sweep on every executor, as ratios to the serial loop.

Usage: python benchmarks/sweep_scaling.py [N_RUNS] [SCENARIO] [OUT_JSON]
       (default: 200 runs of case1-z1 with +-30 % on the six masses and inertias)

Each configuration runs into a fresh folder (nothing resumed); wall time includes starting
the worker processes (and, for Dask, the LocalCluster) and each worker loading the compiled
closed loop from the cache. All tables are checked equal to the serial one. Compare the
ratios within one run; absolute times depend on what else the machine does.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time

PARAMS = ("m_b", "m1", "m2", "I_b", "I1", "I2")


def main(argv: list[str]) -> int:
    import pandas as pd

    from mobman.sweep import SweepSpec, parse_sample, run_sweep

    n = int(argv[0]) if argv else 200
    scenario = argv[1] if len(argv) > 1 else "case1-z1"
    spec = SweepSpec(scenario, samples=[parse_sample(f"robot.{p}*=uniform:0.7:1.3") for p in PARAMS],
                     n_samples=n, seed=1)
    configs = [("serial", 1), ("processes", 1), ("processes", 2), ("dask", 1), ("dask", 2)]
    results = {}
    ref = None
    # warm the on-disk caches (model code, compiled loop) once, outside the timings
    run_sweep(SweepSpec(scenario, samples=spec.samples, n_samples=1, seed=0, overrides={"sim.t_final": 0.5}),
              tempfile.mkdtemp(), executor="serial", quiet=True, figures=False)
    for ex, w in configs:
        out = tempfile.mkdtemp(prefix=f"sweep-{ex}{w}-")
        t0 = time.perf_counter()
        df = run_sweep(spec, out, executor=ex, workers=w, quiet=True, figures=False)
        wall = time.perf_counter() - t0
        if ref is None:
            ref = df
        else:
            pd.testing.assert_frame_equal(df, ref)
        per_run = pd.read_csv(os.path.join(out, "timings.csv"))["task_s"].median()
        results[f"{ex}-{w}"] = {"wall_s": wall, "median_run_s": float(per_run)}
        print(f"{ex:9s} workers {w}: {wall:7.2f} s for {n} runs (median run {per_run * 1e3:.1f} ms)", flush=True)
    base = results["serial-1"]["wall_s"]
    for k, v in results.items():
        v["speedup_vs_serial"] = base / v["wall_s"]
    for ex in ("processes", "dask"):
        results[f"{ex}-2"]["speedup_vs_1_worker"] = results[f"{ex}-1"]["wall_s"] / results[f"{ex}-2"]["wall_s"]
    print(json.dumps({k: {kk: round(vv, 3) for kk, vv in v.items()} for k, v in results.items()}, indent=1))
    if len(argv) > 2:
        with open(argv[2], "w") as fh:
            json.dump({"n_runs": n, "scenario": scenario, "cpu_count": os.cpu_count(),
                       "load_before": os.getloadavg(), "results": results}, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
