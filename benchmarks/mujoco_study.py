"""The controllers on MuJoCo (issue 13 items 5, 6, 7): tables and figures, one command.

    python benchmarks/mujoco_study.py [--out out/mujoco_study] [--workers 1] [--docs]

- Item 5: the seed and the improved controllers on case1-z1 and case3, the ideal plant against
  MuJoCo at friction 1.0 and 0.3, control at 1 kHz; then, one run per effect, what each effect
  costs (slip, rocking, contact compliance, sampling, the wheel inertia floor), each switched
  on or off alone from the MuJoCo plant's defaults.
- Item 6: the gains K1 of both controllers at control rates of 100 Hz, 250 Hz and 1 kHz on the
  ideal plant and on MuJoCo (friction 1.0): stable or diverged, EE error after 5 s.
- Item 7: ``mobman sweep case1-z1 --controller improved --plant mujoco --grid
  plant.friction=0.1:1.0:10`` (and the seed, for comparison): EE error and slip against friction.

Writes OUT/tables.md (every table as markdown), OUT/results.json (every run's numbers), the
CLI sweeps' folders OUT/friction-{improved,seed}/ and the figures docs/img/mujoco_*.png. With
``--docs`` the tables also replace the text between the markers
``<!-- mujoco_study:NAME -->`` and ``<!-- /mujoco_study:NAME -->`` in docs/reproduction.md.

The ideal plant of every comparison is the MuJoCo plant's equivalent model
(``MujocoPlant(...).model``: the thesis robot with the wheel spin inertia raised to the
plant's floor, 0.4 kg m^2 by default), except where a row says "thesis robot (Iw = 0)".
Everything is deterministic (no random draws; MuJoCo and the compiled loops are
deterministic); runs use mobman's public API, item 7 the CLI.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
IMG = ROOT / "docs" / "img"
DOC = ROOT / "docs" / "reproduction.md"

CASES = ("case1-z1", "case3")
CONTROLLERS = ("seed", "improved")
RATE = 1000.0
SUBSTEPS = 4           # RK4 steps of the ideal plant per control period
RATES = (100.0, 250.0, 1000.0)
K1S = (20.0, 80.0, 200.0, 500.0)
TARGET = 2e-3          # issue 13: improved, MuJoCo, friction 1.0, 1 kHz, EE error max after 5 s
R = 0.5                # the thesis robot's wheel radius (checked against the robot in run())


# ------------------------------------------------------------------------------------ one run
def run(job: dict) -> dict:
    """One closed-loop run; the numbers the tables need (and the time series if asked)."""
    from mobman.metrics import compute_metrics
    from mobman.plants.mujoco import MujocoPlant
    from mobman.scenarios import load_scenario
    from mobman.sim import simulate

    sc = load_scenario(job["case"], overrides=job.get("overrides") or None)
    model, ctrl, ref, kw = sc.build(job["controller"])
    assert abs(model.robot.base.wheel_radius - R) < 1e-12
    mj = MujocoPlant(model, options=dict(job.get("options") or {}))
    kind = job["plant"]
    plant = {"mujoco": mj, "ideal": mj.model, "thesis": model}[kind]
    kw = dict(kw)
    rate = job.get("rate")
    if rate is not None:      # sampled: the integrator settings of the scenario are not used
        for k in ("method", "rtol", "atol", "max_step"):
            kw.pop(k, None)
        kw.update(control_rate=rate)
        if kind != "mujoco":
            kw.update(substeps=SUBSTEPS)
    t0 = time.perf_counter()
    res = simulate(plant, ctrl, ref, max_wall_time=300.0, **kw)
    wall = time.perf_counter() - t0
    m = compute_metrics(res)

    def get(*path):
        v = m
        for p in path:
            if not isinstance(v, dict) or v.get(p) is None:
                return None
            v = v[p]
        return v

    out = {**{k: v for k, v in job.items() if k != "series"}, "status": res.status, "message": res.message,
           "t_end": float(res.t[-1]) if len(res.t) else 0.0, "wall_time": wall,
           "wheel_inertia": float(mj.model.robot.base.wheel_inertia if kind != "thesis" else
                                  model.robot.base.wheel_inertia),
           "ee_2": get("ee_error", "max_after", "2"), "ee_5": get("ee_error", "max_after", "5"),
           "ee_10": get("ee_error", "final"), "bv_5": get("base_velocity_error", "max_after", "5"),
           "torque_peak": get("torque", "peak")}
    for k in ("longitudinal_max", "lateral_max", "longitudinal_rms_after_1s", "lateral_rms_after_1s",
              "roll_pitch_max_after_1s", "contact_loss_time"):
        out[k] = get("slip", k)
    # the arm's elevation theta_2 (pi/2: straight up, 0: horizontal, the x-y reach's singularity), lowest
    # value before the run ended (0.1 s before a divergence)
    t = np.asarray(res.t)
    keep = t <= (t[-1] if res.status == "success" else t[-1] - 0.1) if t.size else t.astype(bool)
    if keep.any() and res.q.shape[1] > 4:
        k = int(np.argmin(res.q[keep, 4]))
        out["q2_min"], out["q2_min_t"] = float(res.q[keep, 4][k]), float(t[keep][k])
    else:
        out["q2_min"] = out["q2_min_t"] = None
    if res.status != "success":   # the metrics of a cut run are not the run's: keep the reason
        for k in ("ee_2", "ee_5", "ee_10", "bv_5"):
            out[k] = None
    if job.get("series"):
        err = np.linalg.norm(np.nan_to_num(res.ee - res.ee_d), axis=1)
        s = {"t": res.t.tolist(), "ee_error": err.tolist()}
        if "slip" in res.extras:
            sl = np.asarray(res.extras["slip"])
            s["slip_long"] = np.abs(sl[:, [0, 2]]).max(axis=1).tolist()
            s["slip_lat"] = np.abs(sl[:, [1, 3]]).max(axis=1).tolist()
            s["pitch"] = np.abs(np.asarray(res.extras["roll_pitch"])[:, 1]).tolist()
        out["series"] = s
    return out


def run_all(jobs: list[dict], workers: int) -> list[dict]:
    if workers <= 1:
        return [run(j) for j in jobs]
    with ProcessPoolExecutor(workers) as ex:
        return list(ex.map(run, jobs))


# ------------------------------------------------------------------------------------ the jobs
F1, F03 = {"friction": (1.0, 0.0, 0.0)}, {"friction": (0.3, 0.0, 0.0)}
STIFF = {"timestep": 0.0005, "solref": (0.001, 1.0)}
NOSLIP = {"noslip_iterations": 10}
HIGH_F = {"friction": (10.0, 0.0, 0.0)}

#: Item 5's plants: (label, plant, rate, options).
PLANTS = [
    ("ideal, thesis robot (Iw = 0), continuous", "thesis", None, F1),
    ("ideal, 1 kHz", "ideal", RATE, F1),
    ("MuJoCo, friction 1.0, 1 kHz", "mujoco", RATE, F1),
    ("MuJoCo, friction 0.3, 1 kHz", "mujoco", RATE, F03),
]

#: Item 5's effects: (label, plant, rate, options), each from the MuJoCo plant's defaults at friction 1.0.
EFFECTS = [
    ("MuJoCo, plant defaults (friction 1.0, 1 kHz)", "mujoco", RATE, F1),
    ("slip off: noslip_iterations = 10", "mujoco", RATE, {**F1, **NOSLIP}),
    ("slip off: friction 10", "mujoco", RATE, HIGH_F),
    ("rocking on: caster_clearance R/50 (default R/5000)", "mujoco", RATE, {**F1, "caster_clearance": R / 50}),
    ("rocking off: caster_clearance 0 (casters touch)", "mujoco", RATE, {**F1, "caster_clearance": 0.0}),
    ("softer contact: solref 0.02 (default 0.002)", "mujoco", RATE, {**F1, "solref": (0.02, 1.0)}),
    ("stiffer contact: timestep 0.5 ms, solref 0.001", "mujoco", RATE, {**F1, **STIFF}),
    ("all contact effects off: noslip 10, friction 10, timestep 0.5 ms, solref 0.001", "mujoco", RATE,
     {**HIGH_F, **NOSLIP, **STIFF}),
    ("MuJoCo at 2 kHz (timestep 0.5 ms, solref 0.001)", "mujoco", 2 * RATE, {**F1, **STIFF}),
    ("MuJoCo, wheel inertia floor 0.05 kg m^2", "mujoco", RATE, {**F1, "min_wheel_inertia": 0.05}),
    ("MuJoCo, wheel inertia floor 0.8 kg m^2", "mujoco", RATE, {**F1, "min_wheel_inertia": 0.8}),
    ("no contact at all: the ideal plant, 1 kHz", "ideal", RATE, F1),
    ("ideal plant, 2 kHz", "ideal", 2 * RATE, F1),
    ("no sampling: the ideal plant, continuous", "ideal", None, F1),
    ("ideal plant, wheel inertia floor 0.05, 1 kHz", "ideal", RATE, {**F1, "min_wheel_inertia": 0.05}),
    ("no wheel inertia floor: thesis robot (Iw = 0), continuous", "thesis", None, F1),
    ("thesis robot (Iw = 0), 1 kHz", "thesis", RATE, F1),
]


#: Item 5's controllers per case: (label, controller, scenario overrides).
VARIANTS = {
    "case1-z1": [("seed", "seed", {}), ("improved", "improved", {})],
    "case3": [("seed", "seed", {}), ("improved", "improved", {}),
              ("improved, K1 = 500", "improved", {"improved.K1": 500.0})],
}


def item5_jobs() -> list[dict]:
    jobs = []
    for case in CASES:
        for name, c, ov in VARIANTS[case]:
            main = case == "case1-z1" and name == "improved"
            for label, kind, rate, opts in PLANTS:
                jobs.append({"item": "5", "case": case, "controller": c, "variant": name, "label": label,
                             "plant": kind, "rate": rate, "options": opts, "overrides": ov, "series": main})
            for label, kind, rate, opts in EFFECTS:
                jobs.append({"item": "5e", "case": case, "controller": c, "variant": name, "label": label,
                             "plant": kind, "rate": rate, "options": opts, "overrides": ov,
                             "series": main and opts.get("caster_clearance") == R / 50})
    return jobs


#: Item 6's plants: the thesis robot (Iw = 0) and the floored robot as ideal plants, and MuJoCo.
PLANTS6 = (("thesis", "ideal, Iw = 0"), ("ideal", "ideal, Iw floor"), ("mujoco", "MuJoCo"))


def item6_jobs() -> list[dict]:
    jobs = []
    for case in CASES:
        for c in CONTROLLERS:
            field = "controller.K1" if c == "seed" else "improved.K1"
            for k1 in K1S:
                for kind, _ in PLANTS6:
                    for rate in RATES:
                        jobs.append({"item": "6", "case": case, "controller": c, "K1": k1, "plant": kind,
                                     "rate": rate, "options": F1, "overrides": {field: k1}})
    # what diverges: the improved controller of case1-z1 with the known-parameter torque level (no
    # adaptation) on the floored ideal plant
    for k1 in K1S:
        for rate in RATES:
            jobs.append({"item": "6k", "case": "case1-z1", "controller": "improved", "K1": k1, "plant": "ideal",
                         "rate": rate, "options": F1, "overrides": {"improved.K1": k1, "improved.torque": "known"}})
    return jobs


def scenario_k1(case: str, controller: str) -> float:
    from mobman.scenarios import load_scenario

    d = load_scenario(case).data
    return float((d["controller"] if controller == "seed" else d["improved"])["K1"])


# ------------------------------------------------------------------------------------ item 7: the CLI
def friction_sweep(out: Path, controller: str, workers: int) -> list[dict]:
    folder = out / f"friction-{controller}"
    cmd = [sys.executable, "-m", "mobman", "sweep", "case1-z1", "--controller", controller, "--plant", "mujoco",
           "--grid", "plant.friction=0.1:1.0:10", "--set", "sim.control_rate=1000", "--format", "csv",
           "--workers", str(workers), "--out", str(folder), "--quiet"]
    subprocess.run(cmd, check=False)
    import csv

    with open(folder / "table.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    num = lambda v: float(v) if v not in ("", None) else None
    keep = {"plant.friction": "friction", "ee_error.max_after.2": "ee_2", "ee_error.max_after.5": "ee_5",
            "base_velocity_error.max_after.5": "bv_5", "slip.longitudinal_max": "longitudinal_max",
            "slip.lateral_max": "lateral_max", "slip.longitudinal_rms_after_1s": "longitudinal_rms_after_1s",
            "slip.lateral_rms_after_1s": "lateral_rms_after_1s", "slip.longitudinal_max_after_1s":
            "longitudinal_max_after_1s", "torque.peak": "torque_peak"}
    res = []
    for r in sorted(rows, key=lambda r: float(r["plant.friction"])):
        res.append({"controller": controller, "status": r["status"], "message": r["message"],
                    **{v: num(r.get(k)) for k, v in keep.items()}})
    return res, " ".join(cmd[2:]).replace(str(folder), f"OUT/friction-{controller}")


# ------------------------------------------------------------------------------------ tables
def fmt(x, digits=2) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    if x == 0:
        return "0"
    if 1e-2 <= abs(x) < 1e3:
        return f"{x:.{digits + 1}g}"
    return f"{x:.{digits - 1}e}".replace("e-0", "e-").replace("e+0", "e")


def status_cell(r: dict) -> str:
    if r["status"] == "success":
        return "ok"
    return f"{r['status']} at {r['t_end']:.2f} s"


def table5(rows: list[dict]) -> str:
    head = ("| case | controller | plant | status | EE error max after 2 s [m] | after 5 s [m] | base velocity "
            "error max after 5 s [m/s] | slip max long / lat [m/s] | slip rms after 1 s long / lat [m/s] | "
            "wheel off the ground [s] | torque peak [N m] |\n|---|---|---|---|---|---|---|---|---|---|---|\n")
    body = ""
    for r in rows:
        slip = ("-" if r["longitudinal_max"] is None else
                f"{fmt(r['longitudinal_max'])} / {fmt(r['lateral_max'])}")
        slip1 = ("-" if r["longitudinal_rms_after_1s"] is None else
                 f"{fmt(r['longitudinal_rms_after_1s'])} / {fmt(r['lateral_rms_after_1s'])}")
        body += (f"| {r['case']} | {r['variant']} | {r['label']} | {status_cell(r)} | {fmt(r['ee_2'])} | "
                 f"{fmt(r['ee_5'])} | {fmt(r['bv_5'])} | {slip} | {slip1} | {fmt(r['contact_loss_time'])} | "
                 f"{fmt(r['torque_peak'])} |\n")
    return head + body


def table_effects(rows: list[dict]) -> str:
    head = ("| case, controller | run | Iw [kg m^2] | status | EE error max after 2 s [m] | after 5 s [m] | "
            "base velocity error max after 5 s [m/s] | slip max long [m/s] | slip rms after 1 s long / lat [m/s] | "
            "wheel off the ground [s] | pitch max after 1 s [rad] | torque peak [N m] |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|\n")
    body = ""
    for r in rows:
        slip1 = ("-" if r["longitudinal_rms_after_1s"] is None else
                 f"{fmt(r['longitudinal_rms_after_1s'])} / {fmt(r['lateral_rms_after_1s'])}")
        body += (f"| {r['case']}, {r['variant']} | {r['label']} | {fmt(r['wheel_inertia'])} | {status_cell(r)} | "
                 f"{fmt(r['ee_2'])} | {fmt(r['ee_5'])} | {fmt(r['bv_5'])} | {fmt(r['longitudinal_max'])} | {slip1} | "
                 f"{fmt(r['contact_loss_time'])} | {fmt(r['roll_pitch_max_after_1s'])} | {fmt(r['torque_peak'])} |\n")
    return head + body


#: The columns of the cost table: (heading, label of the EFFECTS row).
COST_COLUMNS = [
    ("MuJoCo defaults", "MuJoCo, plant defaults"),
    ("noslip 10", "slip off: noslip"),
    ("friction 10", "slip off: friction 10"),
    ("casters R/50", "rocking on"),
    ("casters touch", "rocking off"),
    ("solref 0.02", "softer contact"),
    ("0.5 ms, solref 0.001", "stiffer contact"),
    ("all contact off", "all contact effects off"),
    ("MuJoCo 2 kHz", "MuJoCo at 2 kHz"),
    ("ideal 1 kHz", "no contact at all"),
    ("ideal 2 kHz", "ideal plant, 2 kHz"),
    ("ideal continuous", "no sampling"),
    ("Iw = 0 continuous", "no wheel inertia floor"),
    ("Iw = 0, 1 kHz", "thesis robot (Iw = 0), 1 kHz"),
]


def table_cost(rows: list[dict]) -> str:
    """EE error max after 5 s of each effect's run, one row per case and controller."""
    head = ("| case, controller | " + " | ".join(h for h, _ in COST_COLUMNS) + " |\n|---|"
            + "---|" * len(COST_COLUMNS) + "\n")
    body = ""
    for case in CASES:
        for name, _, _ in VARIANTS[case]:
            cells = []
            for _, lab in COST_COLUMNS:
                r = next(x for x in rows if x["case"] == case and x["variant"] == name and x["label"].startswith(lab))
                cells.append(fmt(r["ee_5"]) if r["status"] == "success" else f"**div {r['t_end']:.2f} s**")
            body += f"| {case}, {name} | " + " | ".join(cells) + " |\n"
    return head + body


def table_arm(rows: list[dict]) -> str:
    """case3, improved: how close the arm comes to horizontal (the x-y task's singularity)."""
    head = ("| controller | run | Iw [kg m^2] | status | lowest theta_2 [rad] (at t [s]) |\n"
            "|---|---|---|---|---|\n")
    body = ""
    for r in rows:
        if r["case"] != "case3" or r["controller"] != "improved":
            continue
        if r["item"] != "5e" or not r["label"].startswith(("MuJoCo, plant defaults", "MuJoCo, wheel inertia",
                                                             "no contact", "no sampling", "ideal plant, wheel",
                                                             "no wheel inertia", "thesis robot")):
            continue
        q2 = "-" if r["q2_min"] is None else f"{r['q2_min']:.3f} ({r['q2_min_t']:.2f})"
        body += f"| {r['variant']} | {r['label']} | {fmt(r['wheel_inertia'])} | {status_cell(r)} | {q2} |\n"
    return head + body


def _cell6(r: dict) -> str:
    if r["status"] == "success":
        return fmt(r["ee_5"])
    return f"**{'div' if r['status'] == 'diverged' else 'fail'} {r['t_end']:.2f} s**"


def table6(rows: list[dict], own: dict) -> str:
    cols = [(kind, rate) for kind, _ in PLANTS6 for rate in RATES]
    names = dict(PLANTS6)
    head = ("| case | controller | K1 | " + " | ".join(f"{names[k]}, {int(r)} Hz" for k, r in cols)
            + " |\n|---|---|---|" + "---|" * len(cols) + "\n")
    body = ""
    for case in CASES:
        for c in CONTROLLERS:
            for k1 in K1S:
                cells = []
                for kind, rate in cols:
                    r = next(x for x in rows if x["item"] == "6" and x["case"] == case and x["controller"] == c
                             and x["K1"] == k1 and x["plant"] == kind and x["rate"] == rate)
                    cells.append(_cell6(r))
                mark = " (scenario)" if own[(case, c)] == k1 else ""
                body += f"| {case} | {c} | {k1:g}{mark} | " + " | ".join(cells) + " |\n"
    return head + body


def table6k(rows: list[dict], own: dict) -> str:
    """The improved controller of case1-z1, adaptive and known-parameter torque, on the floored ideal plant."""
    head = ("| torque level | K1 | " + " | ".join(f"{int(r)} Hz" for r in RATES) + " |\n|---|---|"
            + "---|" * len(RATES) + "\n")
    body = ""
    for item, name in (("6", "adaptive (Eq. 3.34, Gamma = 0.1)"), ("6k", "known parameters (Eq. 3.31)")):
        for k1 in K1S:
            cells = []
            for rate in RATES:
                r = next(x for x in rows if x["item"] == item and x["case"] == "case1-z1"
                         and x["controller"] == "improved" and x["K1"] == k1 and x["plant"] == "ideal"
                         and x["rate"] == rate)
                cells.append(_cell6(r))
            body += f"| {name} | {k1:g} | " + " | ".join(cells) + " |\n"
    return head + body


def inertia_rows() -> list[dict]:
    """Smallest eigenvalue of Mbar(q0) per case and wheel inertia, and the largest K1 a zero-order-held
    velocity loop on it tolerates at each rate (K1 T < 2 lambda_min)."""
    from mobman.plants.mujoco import MujocoPlant
    from mobman.scenarios import load_scenario

    out = []
    for case in CASES:
        model, _, _, kw = load_scenario(case).build("seed")
        for iw in (0.0, 0.05, 0.4):
            m = model if iw == 0 else MujocoPlant(model, options={**F1, "min_wheel_inertia": iw}).model
            mbar = m.reduced_dynamics(np.asarray(kw["q0"]), np.zeros(m.n_eta))[0]
            lam = float(np.linalg.eigvalsh(0.5 * (mbar + mbar.T)).min())
            out.append({"case": case, "velocities": m.velocities, "Iw": float(m.robot.base.wheel_inertia),
                        "lambda_min": lam, "K1_max": {str(int(r)): 2 * lam * r for r in RATES}})
    return out


def table_inertia(rows: list[dict]) -> str:
    head = ("| case (velocities) | Iw [kg m^2] | smallest eigenvalue of Mbar(q0) | " +
            " | ".join(f"K1 < 2 lambda_min / T at {int(r)} Hz" for r in RATES) + " |\n|---|---|---|"
            + "---|" * len(RATES) + "\n")
    body = ""
    for r in rows:
        body += (f"| {r['case']} ({r['velocities']}) | {fmt(r['Iw'])} | {fmt(r['lambda_min'])} | "
                 + " | ".join(fmt(r["K1_max"][str(int(x))]) for x in RATES) + " |\n")
    return head + body


def table7(rows: list[dict]) -> str:
    head = ("| controller | friction | status | EE error max after 2 s [m] | after 5 s [m] | slip max long / lat "
            "[m/s] | slip max after 1 s long [m/s] | slip rms after 1 s long / lat [m/s] | torque peak [N m] |\n"
            "|---|---|---|---|---|---|---|---|---|\n")
    body = ""
    for r in rows:
        body += (f"| {r['controller']} | {r['friction']:.1f} | {r['status']} | {fmt(r['ee_2'])} | {fmt(r['ee_5'])} | "
                 f"{fmt(r['longitudinal_max'])} / {fmt(r['lateral_max'])} | {fmt(r['longitudinal_max_after_1s'])} | "
                 f"{fmt(r['longitudinal_rms_after_1s'])} / {fmt(r['lateral_rms_after_1s'])} | "
                 f"{fmt(r['torque_peak'])} |\n")
    return head + body


# ------------------------------------------------------------------------------------ figures
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, name: str) -> Path:
    IMG.mkdir(parents=True, exist_ok=True)
    path = IMG / name
    fig.savefig(path, dpi=110, metadata={"Software": None})
    _plt().close(fig)
    return path


def figure5(rows: list[dict]) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8))
    for i, r in enumerate(rows):
        s = r.get("series")
        if not s:
            continue
        t = np.asarray(s["t"])
        col = f"C{i}"
        ax[0].semilogy(t, np.maximum(s["ee_error"], 1e-7), color=col, label=r["label"])
        if "slip_long" in s:
            ax[1].semilogy(t, np.maximum(s["slip_long"], 1e-7), color=col, label=r["label"])
            ax[2].semilogy(t, np.maximum(s["pitch"], 1e-7), color=col, label=r["label"])
    ax[0].axhline(TARGET, color="k", ls=":", lw=1, label="target after 5 s")
    ax[0].set(title="improved, case1-z1: EE error", xlabel="t [s]", ylabel="m")
    ax[1].set(title="longitudinal slip (larger wheel)", xlabel="t [s]", ylabel="m/s")
    ax[2].set(title="|pitch| of the base", xlabel="t [s]", ylabel="rad")
    ax[0].legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, "mujoco_item5.png")


def figure6(rows: list[dict], own: dict) -> Path:
    """A map per case and controller: K1 (rows) by plant and control rate (columns), coloured by the EE
    error max after 5 s, diverged runs black with the time they diverged."""
    plt = _plt()
    from matplotlib.colors import LogNorm

    fig, axes = plt.subplots(2, 2, figsize=(14, 7.5), constrained_layout=True)
    cols = [(kind, rate) for kind, _ in PLANTS6 for rate in RATES]
    norm = LogNorm(1e-4, 1.0)
    cmap = plt.get_cmap("viridis").copy()
    cmap.set_bad("black")
    for i, case in enumerate(CASES):
        for j, c in enumerate(CONTROLLERS):
            ax = axes[i, j]
            grid = np.full((len(K1S), len(cols)), np.nan)
            for a_, k1 in enumerate(K1S):
                for b_, (kind, rate) in enumerate(cols):
                    r = next(x for x in rows if x["item"] == "6" and x["case"] == case and x["controller"] == c
                             and x["K1"] == k1 and x["plant"] == kind and x["rate"] == rate)
                    ok = r["status"] == "success" and r["ee_5"] is not None
                    if ok:
                        grid[a_, b_] = max(r["ee_5"], 1e-4)
                    txt = fmt(r["ee_5"]) if ok else f"div\n{r['t_end']:.2f} s"
                    ax.text(b_, a_, txt, ha="center", va="center", fontsize=7,
                            color="white" if not ok or grid[a_, b_] < 3e-2 else "black")
            im = ax.imshow(np.ma.masked_invalid(grid), cmap=cmap, norm=norm, aspect="auto")
            ax.set_xticks(range(len(cols)), [f"{int(r)} Hz" for _, r in cols], fontsize=7)
            for g, (_, name) in enumerate(PLANTS6):
                ax.text(3 * g + 1, -0.62, name, ha="center", va="bottom", fontsize=8)
            ax.set_yticks(range(len(K1S)), [f"K1 = {k:g}" + (" *" if own[(case, c)] == k else "") for k in K1S],
                          fontsize=8)
            for x in (2.5, 5.5):
                ax.axvline(x, color="white", lw=2)
            ax.set_title(f"{case}, {c} (* the scenario's gain)", fontsize=10, pad=26)
    fig.colorbar(im, ax=axes, label="EE error max after 5 s [m] (black: diverged)", shrink=0.8)
    return _save(fig, "mujoco_stability.png")


def figure7(rows: list[dict]) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for c, col in (("improved", "tab:red"), ("seed", "tab:blue")):
        sel = [r for r in rows if r["controller"] == c and r["status"] == "success"]
        f = [r["friction"] for r in sel]
        ax[0].semilogy(f, [r["ee_2"] for r in sel], "o--", color=col, label=f"{c}: max after 2 s")
        ax[0].semilogy(f, [r["ee_5"] for r in sel], "o-", color=col, label=f"{c}: max after 5 s")
        ax[1].semilogy(f, [r["longitudinal_max"] for r in sel], "o-", color=col, label=f"{c}: longitudinal max")
        ax[1].semilogy(f, [r["longitudinal_rms_after_1s"] for r in sel], "s--", color=col,
                       label=f"{c}: longitudinal rms after 1 s")
        ax[1].semilogy(f, [r["lateral_rms_after_1s"] for r in sel], "^:", color=col,
                       label=f"{c}: lateral rms after 1 s")
    ax[0].axhline(TARGET, color="k", ls=":", lw=1, label="target (improved, after 5 s)")
    ax[0].set(title="case1-z1 on MuJoCo, 1 kHz: EE error", xlabel="friction coefficient", ylabel="m")
    ax[1].set(title="wheel slip at the contact point", xlabel="friction coefficient", ylabel="m/s")
    ax[0].legend(fontsize=7, loc="center right")
    ax[1].legend(fontsize=7, loc="center right", bbox_to_anchor=(1.0, 0.62))
    fig.tight_layout()
    return _save(fig, "mujoco_friction.png")


# ------------------------------------------------------------------------------------ docs
def update_docs(tables: dict[str, str]) -> None:
    text = DOC.read_text()
    for name, body in tables.items():
        pat = re.compile(rf"(<!-- mujoco_study:{name} -->\n).*?(<!-- /mujoco_study:{name} -->)", re.DOTALL)
        if not pat.search(text):
            print(f"docs: no markers for {name}; skipped", file=sys.stderr)
            continue
        text = pat.sub(lambda m, body=body: m.group(1) + body + m.group(2), text)
    DOC.write_text(text)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "out" / "mujoco_study"))
    ap.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    ap.add_argument("--docs", action="store_true", help="write the tables into docs/reproduction.md")
    ap.add_argument("--items", default="5,6,7", help="which items (default 5,6,7)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    items = set(args.items.split(","))
    t0 = time.perf_counter()
    results = json.loads((out / "results.json").read_text()) if (out / "results.json").exists() else {}
    tables: dict[str, str] = {}
    if "5" in items:
        rows = run_all(item5_jobs(), args.workers)
        results["item5"] = rows
    if "6" in items:
        results["item6"] = run_all(item6_jobs(), args.workers)
    if "7" in items:
        rows7, cmds = [], []
        for c in ("improved", "seed"):
            r, cmd = friction_sweep(out, c, args.workers)
            rows7 += r
            cmds.append(cmd)
        results["item7"], results["item7_commands"] = rows7, cmds
    import mobman

    results["mobman"] = {"version": getattr(mobman, "__version__", "?"), "path": str(Path(mobman.__file__).parent)}
    try:
        import mujoco

        results["mujoco"] = mujoco.__version__
    except ImportError:
        pass
    if "item5" in results:
        rows = results["item5"]
        tables["item5"] = table5([r for r in rows if r["item"] == "5"])
        tables["item5_cost"] = table_cost([r for r in rows if r["item"] == "5e"])
        tables["item5_effects"] = table_effects([r for r in rows if r["item"] == "5e"])
        tables["item5_arm"] = table_arm(rows)
        figure5([r for r in rows if r.get("series") and r["case"] == "case1-z1" and r["variant"] == "improved"
                 and (r["item"] == "5" or r["label"].startswith("rocking on"))])
    if "item6" in results:
        own = {(case, c): scenario_k1(case, c) for case in CASES for c in CONTROLLERS}
        results["inertia"] = inertia_rows()
        tables["item6_inertia"] = table_inertia(results["inertia"])
        tables["item6"] = table6(results["item6"], own)
        tables["item6_known"] = table6k(results["item6"], own)
        figure6(results["item6"], own)
    if "item7" in results:
        tables["item7"] = table7(results["item7"])
        figure7(results["item7"])
    series_free = {k: ([{kk: vv for kk, vv in r.items() if kk != "series"} for r in v] if isinstance(v, list)
                       and v and isinstance(v[0], dict) else v) for k, v in results.items()}
    (out / "results.json").write_text(json.dumps(results, indent=1, default=float) + "\n")
    (out / "results_summary.json").write_text(json.dumps(series_free, indent=1, default=float) + "\n")
    md = "".join(f"## {k}\n\n{v}\n" for k, v in tables.items())
    (out / "tables.md").write_text(md)
    print(md)
    if args.docs:
        update_docs(tables)
    print(f"mujoco_study: {time.perf_counter() - t0:.0f} s; tables in {out / 'tables.md'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
