"""Identification on data from the MuJoCo plant (issue 14 item 4): what contact and slip do to
the estimates.

``mobman excite thesis_5dof --t-final 30`` designs the exciting trajectory; it is run on the
ideal plant and on MuJoCo (friction 1.0, 0.3, 0.05; casters R/50 clear, where the base
rocks), and ``mobman identify`` fits the minimal parameters to each run, noise-free and with
noise (std 1e-3 on q and eta, 1 % on tau). The truth is the plant's robot (the MJCF's: the
thesis robot with the wheel spin inertia raised to the plant's floor, 0.4 kg m^2).

Run: ``python benchmarks/identify_mujoco.py [--out DIR]`` (about 5 minutes on 2 cores);
prints a markdown table (worst parameter error relative to ||p_true||, condition number,
slip during the run).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

PLANTS = [
    ("ideal plant", []),
    ("MuJoCo, friction 1.0", ["--plant", "mujoco", "--set", "plant.friction=1.0"]),
    ("MuJoCo, friction 0.3", ["--plant", "mujoco", "--set", "plant.friction=0.3"]),
    ("MuJoCo, friction 0.05", ["--plant", "mujoco", "--set", "plant.friction=0.05"]),
    ("MuJoCo, friction 1.0, casters R/50 clear", ["--plant", "mujoco", "--set", "plant.friction=1.0",
                                                   "--set", "plant.caster_clearance=0.01"]),
]
NOISE = "1e-3,1e-3,0.01"


def _mobman(*args: str, ok: tuple[int, ...] = (0,)) -> int:
    rc = subprocess.run([sys.executable, "-m", "mobman", *args, "--quiet"]).returncode
    if rc not in ok:
        raise SystemExit(f"mobman {' '.join(args)}: exit {rc}")
    return rc


def main(out: Path) -> list[dict]:
    out.mkdir(parents=True, exist_ok=True)
    scenario = out / "excite.toml"
    if not scenario.exists():
        _mobman("excite", "thesis_5dof", "--t-final", "30", "-o", str(scenario), "--seed", "0")
    rows = []
    for k, (name, extra) in enumerate(PLANTS):
        run = out / f"run{k}"
        if not (run / "result.npz").exists():
            _mobman("run", str(scenario), "--out", str(run), *extra, ok=(0, 3))   # 3: stopped, data kept
        metrics = json.loads((run / "metrics.json").read_text())
        slip = metrics.get("slip") or {}
        for noisy in (False, True):
            ident = out / f"id{k}{'n' if noisy else ''}"
            if not (ident / "identified.json").exists():
                _mobman("identify", str(run), "--robot", "thesis_5dof", "--out", str(ident),
                        *(["--add-noise", NOISE] if noisy else []))
            d = json.loads((ident / "identified.json").read_text())
            e, t = np.asarray(d["estimate"]), np.asarray(d["true"])
            rows.append({"plant": name, "noise": noisy, "run": metrics["message"], "worst": float(np.abs(e - t).max() / np.linalg.norm(t)),
                         "cond": float(d["condition_number"]),
                         "slip": slip.get("longitudinal_max_after_1s"), "lateral": slip.get("lateral_max_after_1s"),
                         "tilt": slip.get("roll_pitch_max")})
    return rows


if __name__ == "__main__":
    args = sys.argv[1:]
    out = Path(args[args.index("--out") + 1]) if "--out" in args else Path(tempfile.mkdtemp(prefix="idmj-"))
    rows = main(out)
    print(f"(runs in {out})\n")
    print("| plant | run | noise | worst parameter error / norm of p_true | condition number | slip long./lat. max after "
          "1 s [m/s] | tilt max [rad] |")
    print("|---|---|---|---:|---:|---:|---:|")
    for r in rows:
        slip = "-" if r["slip"] is None else f"{r['slip']:.2g} / {r['lateral']:.2g}"
        tilt = "-" if r["tilt"] is None else f"{r['tilt']:.2g}"
        print(f"| {r['plant']} | {r['run']} | {'1e-3, 1 %' if r['noise'] else 'none'} | {r['worst']:.2e} | {r['cond']:.2f} | "
              f"{slip} | {tilt} |")
