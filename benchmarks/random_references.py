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

``--robot tiago`` (item 6) runs the same study on TIAGo with the references of
:mod:`robot_references` (seed 16), unlimited (1e6) and limited to the URDF's effort limits
(the scenario's own [actuators] table: wheels 6 N m, torso 2000 N, arm 39 to 3 N m), with
the variants ``defaults``, ``defaults-no-antiwindup``, ``rates-10000-20`` (the rule's two rates
that TIAGo needed before Gamma's floor was set in relative parameters: velocity_bandwidth
10,000/s, adaptation_bandwidth 20/s) and ``seed`` (the thesis's law on the five task rows
with the thesis set's gains: DLS k = 1.01, K = 2.6, K1 = 80, Gamma = 10).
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
import robot_references as robot_refgen

from mobman._io import atomic_write_text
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
TIAGO_VARIANTS = {"defaults": ("improved", {}), "defaults-no-antiwindup": ("improved", {"improved.anti_windup": False}),
                  "rates-10000-20": ("improved", {"improved.velocity_bandwidth": 10000.0,
                                               "improved.adaptation_bandwidth": 20.0}),
                  "seed": ("seed", {})}
#: Per robot: the reference generator's seed, the limits of the sweep (None: the scenario's own
#: [actuators] table, the URDF's effort limits) and the variants.
ROBOTS = {"thesis": {"seed": 15, "limits": LIMITS, "variants": VARIANTS},
          "tiago": {"seed": 16, "limits": (1e6, None), "variants": TIAGO_VARIANTS}}


def _limit_label(v) -> str:
    """A limit as the report names it: 'none' (1e6), a number, or 'URDF' (a vector)."""
    if isinstance(v, str):
        v = json.loads(v) if v.startswith("[") else float(v)
    if np.ndim(v):
        return "URDF"
    return "none" if float(v) > 1e5 else f"{float(v):g}"


def write_scenarios(out: Path, n: int, seed: int, robot: str = "thesis") -> list[Path]:
    """The reference set as scenario files (with an [actuators] table) in ``out / "refs"``."""
    (out / "refs").mkdir(parents=True, exist_ok=True)
    listing = out / "refs" / "references.json"
    made = {"robot": robot, "seed": seed, "n": n}
    old = json.loads(listing.read_text()) if listing.is_file() else None
    if isinstance(old, dict) and {k: old.get(k) for k in made} == made:
        refs = old["refs"]                             # generated already (TIAGo's take minutes)
    else:
        refs = refgen.generate(n, seed) if robot == "thesis" else robot_refgen.generate(robot, n, seed)
        atomic_write_text(listing, json.dumps({**made, "refs": refs}, indent=1))
    paths = []
    for ref in refs:
        if robot == "thesis":
            text = refgen.scenario_toml(ref) + "\n[actuators]\nsaturation = 1000000.0\n"
        else:
            text = robot_refgen.scenario_toml(ref, robot)
        p = out / "refs" / f"{ref['name']}.toml"
        atomic_write_text(p, text)          # both parts of a study write them (the same text)
        paths.append(p)
    return paths


def time_at_limit(path: Path, controller: str, overrides: dict, limit) -> tuple[float, float]:
    """(seconds with some |tau_i| at the limit, peak |tau|) of one limited run; ``limit`` None:
    the scenario's own."""
    from mobman.runner import run_scenario

    ov = overrides if limit is None else {**overrides, "actuators.saturation": limit}
    scenario = load_scenario(path, ov)
    result, m = run_scenario(scenario, None, controller=controller, figures=False)
    lim = np.asarray(scenario.config.actuators.saturation if limit is None else limit, float)
    at = np.any(np.abs(result.tau) >= lim * (1 - 1e-9), axis=1)
    dt = np.diff(result.t, append=result.t[-1])
    return float(np.sum(dt[at])), float(m["torque"]["peak"])


def run(out: Path, paths: list[Path], part: tuple[int, int], variants: list[str], robot: str = "thesis") -> None:
    k, mm = part
    table = ROBOTS[robot]
    for name in variants:                                 # variant by variant: the defaults first
        controller, ov = table["variants"][name]
        for i, p in enumerate(paths):
            if i % mm != k:
                continue
            folder = out / "sweeps" / p.stem / name
            if (folder / "saturation.json").is_file():
                continue                                  # done by an earlier call
            t0 = time.perf_counter()
            limits = table["limits"]
            if None in limits:   # the scenario's own limits as the grid's other value
                own = list(load_scenario(p).config.actuators.saturation)
                limits = tuple(own if v is None else v for v in limits)
            spec = SweepSpec(str(p), controller=controller, grid=[Axis("actuators.saturation", limits)],
                             overrides=ov)
            run_sweep(spec, folder, executor="serial", quiet=True, figures=False, table_format="csv")
            sat = {_limit_label(lim): time_at_limit(p, controller, ov, lim) for lim in limits[1:]}
            atomic_write_text(folder / "saturation.json", json.dumps(   # its presence marks the run done
                {lim: {"time_at_limit": v[0], "peak": v[1]} for lim, v in sat.items()}))
            print(f"{p.stem} {name} {time.perf_counter() - t0:.1f} s", flush=True)


def _stat(f, x: np.ndarray) -> float:
    """f(x), NaN for no values (every run of a row failed)."""
    return float(f(x)) if x.size else float("nan")


def report(out: Path, robot: str = "thesis") -> str:
    """The summary tables (markdown) of every finished sweep under ``out``."""
    refs = {r["name"]: r for r in json.loads((out / "refs" / "references.json").read_text())["refs"]}
    rows = []
    for folder in sorted((out / "sweeps").glob("*/*")):
        if not (folder / "table.csv").is_file():
            continue
        tab = load_table(folder)
        sat = json.loads((folder / "saturation.json").read_text()) if (folder / "saturation.json").is_file() else {}
        for _, r in tab.iterrows():
            lim = _limit_label(r["actuators.saturation"])
            rows.append({"ref": folder.parent.name, "variant": folder.name, "limit": lim, "status": r["status"],
                         "ee5": r.get("ee_error.max_after.5", np.nan), "ee2": r.get("ee_error.max_after.2", np.nan),
                         "bv5": r.get("base_velocity_error.max_after.5", np.nan),
                         "peak": r.get("torque.peak", np.nan),
                         "t_sat": sat.get(lim, {}).get("time_at_limit", np.nan) if lim != "none" else 0.0})
    unit = "" if robot == "thesis" else " (URDF: the effort limits of each joint)"
    lines = [(f"| variant | limit [N m]{unit} | runs | failed | EE err max after 5 s: median | worst | worst ref | "
             "<= 2e-3 m | torque peak median / max [N m] | time at limit median / max [s] |"),
             "|---|---|---|---|---|---|---|---|---|---|"]
    labels = [_limit_label(v if v is not None else [0.0]) for v in ROBOTS[robot]["limits"]]
    for variant in ROBOTS[robot]["variants"]:
        for lim in labels:
            sel = [r for r in rows if r["variant"] == variant and r["limit"] == lim]
            if not sel:
                continue
            ok = [r for r in sel if r["status"] == "success"]
            ee = np.array([r["ee5"] if r["status"] == "success" else np.inf for r in sel], float)
            ee = np.where(np.isnan(ee), np.inf, ee)
            w = sel[int(np.argmax(ee))]
            pk = np.array([r["peak"] for r in ok], float)
            ts = np.array([r["t_sat"] for r in ok], float)
            limited = lim != "none"
            lines.append(f"| {variant} | {lim} | {len(sel)} | {len(sel) - len(ok)} | "
                         f"{np.median(ee):.2e} | {ee.max():.2e} | {w['ref']} ({refs[w['ref']]['kind']}, "
                         f"{refs[w['ref']]['arm']}) | {int(np.sum(ee <= 2e-3))}/{len(sel)} | "
                         f"{_stat(np.median, pk):.0f} / {_stat(np.max, pk):.0f} | "
                         f"{(_stat(np.median, ts) if limited else 0):.2f} / {(_stat(np.max, ts) if limited else 0):.2f} |")
    for lim in labels[1:]:
        worst = {}
        for r in rows:
            if r["variant"] == "defaults" and r["limit"] == lim:
                v = r["ee5"] if r["status"] == "success" else np.inf
                if not worst or v > worst["ee5"]:
                    worst = {**r, "ee5": v}
        if not worst:
            continue
        ref = refs[worst["ref"]]
        shape = (f"theta_1 of the exact solution in [{ref['theta1_range'][0]:.2f}, {ref['theta1_range'][1]:.2f}]"
                 if "theta1_range" in ref else f"joint margin {ref['joint_margin']:.3f} of a range")
        lines += ["", (f"Worst reference with the defaults at limit {lim}: {worst['ref']} ({ref['kind']}, arm fixed in the "
                  f"{ref['arm']} frame, speeds base/EE {ref['max_speed'][0]:.3f}/{ref['max_speed'][1]:.3f} m/s, "
                  f"{shape}): "
                  f"EE error max after 2 s {worst['ee2']:.2e} m, after 5 s {worst['ee5']:.2e} m, base velocity "
                  f"error max after 5 s {worst['bv5']:.2e} m/s, torque peak {worst['peak']:.0f} N m, "
                  f"{worst['t_sat']:.2f} s at the limit; status {worst['status']}.")]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="thesis", choices=sorted(ROBOTS))
    ap.add_argument("--out", default=None, help="default /tmp/issue15 (thesis), /tmp/issue15_ROBOT otherwise")
    ap.add_argument("--n", type=int, default=30)
    ap.add_argument("--seed", type=int, default=None, help="default 15 (thesis), 16 (tiago)")
    ap.add_argument("--part", default="0/1")
    ap.add_argument("--variants", default=None, help="comma-separated names of the robot's variants (default all)")
    ap.add_argument("--report", action="store_true")
    a = ap.parse_args(argv)
    table = ROBOTS[a.robot]
    out = Path(a.out or ("/tmp/issue15" if a.robot == "thesis" else f"/tmp/issue15_{a.robot}"))
    seed = table["seed"] if a.seed is None else a.seed
    logging.disable(logging.WARNING)
    if not a.report:
        paths = write_scenarios(out, a.n, seed, a.robot)
        k, mm = (int(v) for v in a.part.split("/"))
        names = [v for v in (a.variants or ",".join(table["variants"])).split(",") if v]
        unknown = [v for v in names if v not in table["variants"]]
        if unknown:
            ap.error(f"--variants: expected names of {', '.join(table['variants'])}, got {unknown[0]!r}")
        run(out, paths, (k, mm), names, a.robot)
    print(report(out, a.robot))


if __name__ == "__main__":
    main()
