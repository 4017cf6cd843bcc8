"""Issue 15's accuracy study: the improved controller on 30 random feasible references, as sweeps.

For every reference of :mod:`references` (seed 15) a scenario file is written, and for each
controller a sweep (:func:`mobman.sweep.run_sweep`) runs it with the actuators limited to
1e6 N m (never reached: the same compiled loop as the limited runs), to 200 N m (the issue's
target; these references never need it) and to 28 N m (below their unlimited peaks of 25 to
31 N m, above the elbow's holding torque of at most 27 N m on the three references checked:
the runs saturate now and then; at 20 N m, below the holding torque, every run of every
variant spends the whole 30 s at the limit):

- ``defaults``: ``--controller improved`` with no [improved] table (gains from the robot,
  the reference and the limits; :func:`mobman.control.defaults.improved_gains`), knowing the
  limits (anti-windup, the limited soft start);
- ``defaults-no-antiwindup``: the same with ``anti_windup = false`` (the adaptation does not
  know the limits; the unlimited soft start);
- ``defaults-band-0.2``: the update fading out over the last 20 % of a limit instead of 1 %
  (it then slows the adaptation of runs that work near the limit without reaching it);
- ``tuned``: case1-z1's [improved] table (K1 = 500, Gamma = 0.1, ramp 0.5 s, ...), with
  the singularity barrier at its default;
- ``tuned-nobarrier``: the same with ``k_sing = 0``, the improved controller before issue 15;
- ``seed``: the thesis controller of the scenario's [controller] table (case1-z1's gains).

Every run starts on the reference at rest with p_hat(0) = 0. The target is an end-effector
error max after 5 s of at most 2e-3 m on every reference. Time spent at the limit is
measured from the recorded (saturated) torques of each limited run, re-run outside the sweep.

    python benchmarks/random_references.py --out /tmp/issue15 [--n 30] [--part 0/2] [--variants defaults,seed]

``--part K/M`` runs every M-th reference from the K-th (two processes on two cores);
``--report`` only reads the sweeps' tables and prints the summary (markdown).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import references as refgen

from mobman.scenarios import load_scenario
from mobman.sweep import Axis, SweepSpec, load_table, run_sweep

LIMITS = (1e6, 200.0, 28.0)
TUNED = {f"improved.{k}": v for k, v in {
    "K": 2.6, "K_theta": 2.0, "w_speed": 0.0, "w_heading": 1.0, "w_yaw": 1.0, "epsilon": 0.1, "lambda_max": 0.1,
    "ramp": 0.5, "K1": 500.0, "Gamma": 0.1, "parameter_set": "thesis6"}.items()}
VARIANTS = {"defaults": ("improved", {}), "defaults-no-antiwindup": ("improved", {"improved.anti_windup": False}),
            "defaults-band-0.2": ("improved", {"improved.windup_band": 0.2}),
            "tuned": ("improved", TUNED),
            "tuned-nobarrier": ("improved", {**TUNED, "improved.k_sing": 0.0}), "seed": ("seed", {})}


def write_scenarios(out: Path, n: int, seed: int) -> list[Path]:
    """The reference set as scenario files (with an [actuators] table) in ``out / "refs"``."""
    (out / "refs").mkdir(parents=True, exist_ok=True)
    paths = []
    for ref in refgen.generate(n, seed):
        text = refgen.scenario_toml(ref) + "\n[actuators]\nsaturation = 1000000.0\n"
        p = out / "refs" / f"{ref['name']}.toml"
        p.write_text(text)
        paths.append(p)
    (out / "refs" / "references.json").write_text(json.dumps(refgen.generate(n, seed), indent=1))
    return paths


def time_at_limit(path: Path, controller: str, overrides: dict, limit: float) -> tuple[float, float]:
    """(seconds with some |tau_i| at the limit, peak |tau|) of one limited run."""
    from mobman.runner import run_scenario

    result, m = run_scenario(load_scenario(path, {**overrides, "actuators.saturation": limit}), None,
                             controller=controller, figures=False)
    at = np.any(np.abs(result.tau) >= limit * (1 - 1e-9), axis=1)
    dt = np.diff(result.t, append=result.t[-1])
    return float(np.sum(dt[at])), float(m["torque"]["peak"])


def run(out: Path, paths: list[Path], part: tuple[int, int], variants: list[str]) -> None:
    k, mm = part
    for name in variants:                                 # variant by variant: the defaults first
        controller, ov = VARIANTS[name]
        for i, p in enumerate(paths):
            if i % mm != k:
                continue
            folder = out / "sweeps" / p.stem / name
            t0 = time.perf_counter()
            spec = SweepSpec(str(p), controller=controller, grid=[Axis("actuators.saturation", LIMITS)],
                             overrides=ov)
            run_sweep(spec, folder, executor="serial", quiet=True, figures=False, table_format="csv")
            sat = {f"{lim:g}": time_at_limit(p, controller, ov, lim) for lim in LIMITS[1:]}
            (folder / "saturation.json").write_text(json.dumps(
                {lim: {"time_at_limit": v[0], "peak": v[1]} for lim, v in sat.items()}))
            print(f"{p.stem} {name} {time.perf_counter() - t0:.1f} s", flush=True)


def _stat(f, x: np.ndarray) -> float:
    """f(x), NaN for no values (every run of a row failed)."""
    return float(f(x)) if x.size else float("nan")


def report(out: Path) -> str:
    """The summary tables (markdown) of every finished sweep under ``out``."""
    refs = {r["name"]: r for r in json.loads((out / "refs" / "references.json").read_text())}
    rows = []
    for folder in sorted((out / "sweeps").glob("*/*")):
        if not (folder / "table.csv").is_file():
            continue
        tab = load_table(folder)
        sat = json.loads((folder / "saturation.json").read_text()) if (folder / "saturation.json").is_file() else {}
        for _, r in tab.iterrows():
            lim = float(r["actuators.saturation"])
            rows.append({"ref": folder.parent.name, "variant": folder.name, "limit": lim, "status": r["status"],
                         "ee5": r.get("ee_error.max_after.5", np.nan), "ee2": r.get("ee_error.max_after.2", np.nan),
                         "bv5": r.get("base_velocity_error.max_after.5", np.nan),
                         "peak": r.get("torque.peak", np.nan),
                         "t_sat": sat.get(f"{lim:g}", {}).get("time_at_limit", np.nan) if lim < 1e5 else 0.0})
    lines = [("| variant | limit [N m] | runs | failed | EE err max after 5 s: median | worst | worst ref | "
             "<= 2e-3 m | torque peak median / max [N m] | time at limit median / max [s] |"),
             "|---|---|---|---|---|---|---|---|---|---|"]
    for variant in VARIANTS:
        for lim in LIMITS:
            sel = [r for r in rows if r["variant"] == variant and r["limit"] == lim]
            if not sel:
                continue
            ok = [r for r in sel if r["status"] == "success"]
            ee = np.array([r["ee5"] if r["status"] == "success" else np.inf for r in sel], float)
            ee = np.where(np.isnan(ee), np.inf, ee)
            w = sel[int(np.argmax(ee))]
            pk = np.array([r["peak"] for r in ok], float)
            ts = np.array([r["t_sat"] for r in ok], float)
            lines.append(f"| {variant} | {'none' if lim > 1e5 else f'{lim:g}'} | {len(sel)} | {len(sel) - len(ok)} | "
                         f"{np.median(ee):.2e} | {ee.max():.2e} | {w['ref']} ({refs[w['ref']]['kind']}, "
                         f"{refs[w['ref']]['arm']}) | {int(np.sum(ee <= 2e-3))}/{len(sel)} | "
                         f"{_stat(np.median, pk):.0f} / {_stat(np.max, pk):.0f} | "
                         f"{(_stat(np.median, ts) if lim < 1e5 else 0):.2f} / {(_stat(np.max, ts) if lim < 1e5 else 0):.2f} |")
    for lim in LIMITS[1:]:
        worst = {}
        for r in rows:
            if r["variant"] == "defaults" and r["limit"] == lim:
                v = r["ee5"] if r["status"] == "success" else np.inf
                if not worst or v > worst["ee5"]:
                    worst = {**r, "ee5": v}
        if not worst:
            continue
        ref = refs[worst["ref"]]
        lines += ["", (f"Worst reference with the defaults at {lim:g} N m: {worst['ref']} ({ref['kind']}, arm fixed in the "
                  f"{ref['arm']} frame, speeds base/EE {ref['max_speed'][0]:.3f}/{ref['max_speed'][1]:.3f} m/s, "
                  f"theta_1 of the exact solution in [{ref['theta1_range'][0]:.2f}, {ref['theta1_range'][1]:.2f}]): "
                  f"EE error max after 2 s {worst['ee2']:.2e} m, after 5 s {worst['ee5']:.2e} m, base velocity "
                  f"error max after 5 s {worst['bv5']:.2e} m/s, torque peak {worst['peak']:.0f} N m, "
                  f"{worst['t_sat']:.2f} s at the limit; status {worst['status']}.")]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="/tmp/issue15")
    ap.add_argument("--n", type=int, default=30)
    ap.add_argument("--seed", type=int, default=15)
    ap.add_argument("--part", default="0/1")
    ap.add_argument("--variants", default=",".join(VARIANTS),
                    help=f"comma-separated, of {', '.join(VARIANTS)}")
    ap.add_argument("--report", action="store_true")
    a = ap.parse_args(argv)
    out = Path(a.out)
    logging.disable(logging.WARNING)
    if not a.report:
        paths = write_scenarios(out, a.n, a.seed)
        k, mm = (int(v) for v in a.part.split("/"))
        names = [v for v in a.variants.split(",") if v]
        unknown = [v for v in names if v not in VARIANTS]
        if unknown:
            ap.error(f"--variants: expected names of {', '.join(VARIANTS)}, got {unknown[0]!r}")
        run(out, paths, (k, mm), names)
    print(report(out))


if __name__ == "__main__":
    main()
