"""MuJoCo against the ideal plant under one torque history (issue 13 item 4).

The thesis controller's case1-z1 run on the ideal plant (the MJCF's own mobman robot, control
at 1 kHz) records its torques; they are replayed open loop (TorquePlayback, zero-order hold)
on MuJoCo with grip (friction 2, 10 no-slip iterations, the plant's defaults otherwise) and,
to show which effect the residual comes from, with one setting changed at a time. Writes
docs/img/mujoco_agreement.png (the difference over time) and prints a markdown table.

Run: ``python benchmarks/mujoco_agreement.py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
GRIP = {"friction": (2.0, 0.0, 0.0), "noslip_iterations": 10}
VARIANTS = [
    ("grip (the test's plant)", {}),
    ("no no-slip iterations", {"noslip_iterations": 0}),
    ("friction 1.0", {"friction": (1.0, 0.0, 0.0)}),
    ("softer contacts (solref 0.02 s)", {"solref": (0.02, 1.0)}),
    ("half the time step (0.5 ms)", {"timestep": 0.0005}),
    ("cylinder wheels", {"wheel_shape": "cylinder"}),
    ("casters R/50 clear", {"caster_clearance": 0.01}),
]


def main() -> list[dict]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mobman.control.playback import TorquePlayback
    from mobman.plants.mujoco import MujocoPlant
    from mobman.scenarios import load_scenario
    from mobman.sim import simulate

    plant, ctrl, ref, kw = load_scenario("case1-z1").build()
    ideal = MujocoPlant(plant, options=GRIP).model
    run = dict(q0=kw["q0"], eta0=kw["eta0"], t_final=5.0, dt=0.001)
    rec = simulate(ideal, ctrl, ref, control_rate=1000, **run)
    pb = TorquePlayback(ideal, rec.t, rec.tau)
    rows, curves = [], {}
    for name, change in VARIANTS:
        mj = MujocoPlant(plant, options={**GRIP, **change})
        r = simulate(mj, pb, ref, control_rate=1000, **run)
        d = np.abs(r.q - rec.q[:r.t.size])
        pos = np.linalg.norm(r.q[:, :2] - rec.q[:r.t.size, :2], axis=1)
        rows.append({"plant": name, "base_mm": 1e3 * pos.max(), "heading_mrad": 1e3 * d[:, 2].max(),
                     "arm_mrad": 1e3 * d[:, 3:].max(), "slip_after_0.05s": float(np.abs(
                         r.extras["slip"][r.t >= 0.05]).max()), "tilt_mrad": 1e3 * float(np.abs(
                             r.extras["roll_pitch"]).max())})
        curves[name] = (r.t, pos, d[:, 2], d[:, 3:].max(axis=1))
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), layout="constrained")
    for name, (t, pos, th, arm) in curves.items():
        for ax, y in zip(axes, (pos, th, arm)):
            ax.semilogy(t, np.maximum(y, 1e-9), lw=1, label=name)
    for ax, lab in zip(axes, ("|base (x, y) difference| [m]", "|heading difference| [rad]",
                              "max |arm joint difference| [rad]")):
        ax.set_xlabel("t [s]")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize="x-small")
    fig.suptitle("MuJoCo minus the ideal plant, one torque history (case1-z1, thesis controller, 1 kHz)")
    out = ROOT / "docs" / "img" / "mujoco_agreement.png"
    fig.savefig(out, dpi=110)
    return rows


if __name__ == "__main__":
    rows = main()
    print("| MuJoCo plant | base max [mm] | heading max [mrad] | arm max [mrad] | slip after 0.05 s [m/s] | "
          "tilt max [mrad] |")
    print("|---|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['plant']} | {r['base_mm']:.3f} | {r['heading_mrad']:.2f} | {r['arm_mrad']:.2f} | "
              f"{r['slip_after_0.05s']:.2e} | {r['tilt_mrad']:.2f} |")
