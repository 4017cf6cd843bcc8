"""The EE error of the improved controller against its control rate (issue 23): the thesis robot
(case1-z1) and TIAGo (tiago-reach), the ideal plant and MuJoCo, the torque and the velocity
interface, each with the defaults the controller derives from the robot and the period.

For each run: the EE error max after 5 s recomputed from the saved arrays (the plant's
end-effector positions against the reference's), the run's verdict, its largest torque and the
controller's wall time per step. Rates above 1 kHz on MuJoCo use a timestep of 1 / rate; the
velocity interface's servo runs at max(1 kHz, rate).

    python benchmarks/rate_sweep.py --out /tmp/rate_sweep          # the whole grid (about 20 min)
    python benchmarks/rate_sweep.py --rates 100,1000 --cases tiago-reach --plants ode

It writes ``rate_sweep.json`` and ``rate_sweep.png`` (EE error against rate, log-log; a run
that is not "tracking" is drawn hollow, a diverged one at the top edge).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from mobman._io import atomic_write_text

__all__ = ["RATES", "CASES", "run_one", "sweep", "figure"]

RATES = (50.0, 100.0, 200.0, 500.0, 1000.0, 2000.0, 5000.0)
CASES = {"case1-z1": ("torque",), "tiago-reach": ("torque", "velocity")}
AFTER = 5.0


def run_one(case: str, rate: float, plant: str, interface: str) -> dict:
    """One run of ``case`` with the improved controller at ``rate`` Hz.

    Parameters
    ----------
    case : str
        A built-in scenario.
    rate : float
        Control rate, Hz.
    plant : {"ode", "mujoco"}
    interface : {"torque", "velocity"}

    Returns
    -------
    dict
        case, rate, plant, interface, ee_max_after (m, NaN without samples after 5 s), t_end,
        status, verdict, reasons (their kinds), tau_max, step_mean_s, wall_s.
    """
    from mobman.runner import run_scenario
    from mobman.scenarios import load_scenario

    ov: dict = {"sim.control_rate": float(rate)}
    if plant == "mujoco":
        ov["plant.engine"] = "mujoco"
        if rate > 1000.0:
            ov["plant.timestep"] = 1.0 / rate
    if interface == "velocity":
        ov["interface.command"] = "velocity"
        ov["interface.servo_rate"] = max(1000.0, float(rate))
    t0 = time.perf_counter()
    res, m = run_scenario(load_scenario(case, ov), controller="improved", figures=False)
    e = np.linalg.norm(np.asarray(res.ee) - np.asarray(res.ee_d), axis=1)
    sel = np.asarray(res.t) >= AFTER
    v = m.get("verdict", {})
    return {"case": case, "rate": float(rate), "plant": plant, "interface": interface,
            "ee_max_after": float(e[sel].max()) if sel.any() and np.all(np.isfinite(e[sel])) else math.nan,
            "t_end": float(res.t[-1]) if len(res.t) else 0.0, "status": res.status,
            "verdict": v.get("result"), "reasons": sorted({r.get("kind") for r in v.get("reasons", [])}),
            "tau_max": float(np.abs(res.tau).max()) if np.size(res.tau) and np.all(np.isfinite(res.tau)) else math.nan,
            "step_mean_s": (m.get("control") or {}).get("step_mean_s"), "wall_s": time.perf_counter() - t0}


def sweep(cases: list[str], rates: list[float], plants: list[str], interfaces: list[str] | None = None,
          log=print) -> list[dict]:
    """:func:`run_one` over the grid; a run that raises is recorded with its error."""
    rows = []
    for case in cases:
        for iface in CASES.get(case, ("torque",)):
            if interfaces and iface not in interfaces:
                continue
            for plant in plants:
                for rate in rates:
                    try:
                        row = run_one(case, rate, plant, iface)
                    except Exception as exc:   # a bad grid point is a row, not the end of the sweep
                        row = {"case": case, "rate": rate, "plant": plant, "interface": iface,
                               "ee_max_after": math.nan, "status": "error", "verdict": "error",
                               "reasons": [f"{type(exc).__name__}: {str(exc)[:200]}"]}
                    rows.append(row)
                    log(f"{case:12s} {iface:8s} {plant:6s} {rate:7.0f} Hz  {row.get('verdict')!s:12s} "
                        f"EE {row['ee_max_after']:.3e} m  {row.get('reasons')}  "
                        f"step {row.get('step_mean_s') or float('nan'):.2e} s")
    return rows


def figure(rows: list[dict], path: Path) -> None:
    """EE error max after 5 s against control rate, one line per (case, interface, plant)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    keys = sorted({(r["case"], r["interface"], r["plant"]) for r in rows})
    top = 1.0
    for key in keys:
        rs = sorted((r for r in rows if (r["case"], r["interface"], r["plant"]) == key), key=lambda r: r["rate"])
        x = np.array([r["rate"] for r in rs])
        y = np.array([r["ee_max_after"] if np.isfinite(r["ee_max_after"]) else top for r in rs])
        y = np.minimum(y, top)
        line, = ax.plot(x, y, "-", lw=1.2, label=f"{key[0]} {key[1]} ({key[2]})")
        ok = np.array([r.get("verdict") == "tracking" for r in rs])
        ax.plot(x[ok], y[ok], "o", color=line.get_color(), ms=5)
        ax.plot(x[~ok], y[~ok], "o", mfc="none", color=line.get_color(), ms=7)
    ax.axhline(2e-3, color="0.4", ls="--", lw=0.8)
    ax.text(55, 2.3e-3, "2 mm target", fontsize=8, color="0.3")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("control rate [Hz]")
    ax.set_ylabel("EE error, max after 5 s [m]")
    ax.set_title("Improved controller, sampled: filled = tracking, hollow = not (top edge: diverged)", fontsize=9)
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    tmp.replace(path)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--rates", default=",".join(f"{r:g}" for r in RATES))
    ap.add_argument("--plants", default="ode,mujoco")
    ap.add_argument("--interfaces", default="")
    ap.add_argument("--out", default="/tmp/rate_sweep")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = sweep(a.cases.split(","), [float(r) for r in a.rates.split(",")], a.plants.split(","),
                 [s for s in a.interfaces.split(",") if s])
    atomic_write_text(out / "rate_sweep.json", json.dumps(rows, indent=1, default=str))
    figure(rows, out / "rate_sweep.png")
    print(f"wrote {out / 'rate_sweep.json'} and {out / 'rate_sweep.png'}")


if __name__ == "__main__":
    main()
