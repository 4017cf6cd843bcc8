"""The peer, side by side (issue 24 item 3): RTB's holistic mobile-manipulator QP controller.

Haviland and Corke's holistic controller (the Robotics Toolbox for Python, RTB,
``examples/holistic_mm_non_holonomic.py``) run offline and headless on one fixed work, and
mobman's ``whole_body_qp`` controller on the same work, in one markdown table.

The work (fixed)
----------------
- Robot: RTB's Panda (``rtb.models.Panda()``, its bundled ``qut_frankie_description`` model,
  offline) on a differential-drive base of two virtual joints, a rotation ``Rz(q0)`` then a
  forward translation ``tx(q1)``, the arm mounted at (0.15, 0, 0.38) m in the base frame.
  ``rtb.models.Frankie()`` of RTB 1.5.0 cannot be used: it loads the ``panda`` model of
  ``robot_descriptions``, which clones a git repository on first use (no network here), and that
  model has no base at all. The robot is therefore built here from the Panda's own links, with
  the link order of RTB's Frankie (base0, base1, base_arm, link0, link1, ...), and checked at
  start-up against RTB's bundled Frankie xacro
  (``qut_frankie_description/robots/frankie_arm_hand.urdf.xacro``, whose ``base_arm_joint`` is
  the same (0.15, 0, 0.38) mount): the two agree to 1e-12 m.
- End effector: the ``panda_hand`` frame (the flange, 0.107 m past link 7, turned -pi/4), the
  point mobman tracks and recomputes with Pinocchio on example-robot-data's panda.urdf
  (``--ee tcp`` uses RTB's gripper tool point instead, 0.1034 m further along z).
- Start: the Panda's ready pose ``qr`` = (0, -0.3, 0, -2.2, 0, 2.0, pi/4) (RTB's
  ``Panda().qr``), the base at the origin, heading 0.
- Reference: p_d(t) = (0.6 + sin(pi t / 10), 1.0 - cos(pi t / 10), 0.8) m, a horizontal
  circle of radius 1 m about (0.6, 1.0, 0.8), period 20 s; t_final = 20 s.
- Command: the EE linear velocity v = p_dot_d + Kp (p_d - p), position only; the orientation
  is left free (no angular rows in the task).
- Rates 100 Hz and 1 kHz; Kp in (1.5, 5, 10) (1.5 is the gain of RTB's ``p_servo`` call in the
  example).
- Limits: the arm's joint rates within RTB's ``Panda().qdlim`` (2.175 rad/s for joints 1-4,
  2.61 rad/s for 5-7), base |v| <= 1 m/s and |omega| <= 2 rad/s (the bounds of the two
  virtual joints).
- Plant: the peer's own, as in the example: q += qd dt, then the base pose is taken as the
  pose of the ``base_arm`` link (rotate by omega dt, then move v dt along the new heading: a
  unicycle) and the two virtual joints are reset to 0.

The controller (the example's QP, with two departures)
------------------------------------------------------
Variables x = (omega, v, qd_1..qd_7, delta_1..delta_3) (delta: the task slack).

- min 1/2 x^T Q x + c^T x with Q = diag(Y, ..., Y, 1/et I_3), Y = 0.01, the base block times
  1/et, et = sum |p_d - p| (floored at 1e-9 m, a guard the example does not need because it
  stops at et < 0.02); c = -(manipulability Jacobian of the arm, ``jacobm(start=link1)``) and
  c_0 = -0.5 atan2(y_e, x_e) (turn the base to face the end effector, EE in the base frame).
- s.t. J_e[:3] qd + delta = R_e^T v (the task, in the EE frame like the example's
  ``jacobe``), the joint velocity damper (``joint_velocity_damper(0.1, 0.9, n)``), and the
  bounds above (slack within +-10).
- Solved with qpsolvers' ``solve_qp(..., solver="quadprog")``.

Departures from the example, both forced by the work: the task is position-only (the
example's p_servo serves position and orientation, for a point-to-point reach), and the
example's post-scaling of the solution (qd *= 0.7 / et far away, qd *= 1.4 near, until
et < 0.02) is dropped: it is a reach heuristic, and applied to a tracking command with its
velocity fed forward it would break the feed-forward and the rate limits.

Measured
--------
From the peer's own arrays (the EE by RTB's fkine) and again with Pinocchio from
example-robot-data's panda.urdf on the saved base pose (``arms_on_base.PinocchioEE``; the
two agree to about 1e-15 m):
EE max ||p - p_d|| for t >= 5 s, EE RMS for t >= 5 s, the controller's wall time per step
(fkine, Jacobians, damper, QP build and solve; mean and p95; the plant update is not
counted), the QP solve alone, and limit violations (commands over the joint-rate or base
limits, arm joint positions outside ``qlim``; relative slack 1e-9).

Run (the main venv runs this; the peer runs in the RTB venv's python, ``--peer-python``,
default ``$MOBMAN_PEER_PYTHON`` or /work/venv-rtb/bin/python)::

    python3 -m venv /work/venv-rtb
    /work/venv-rtb/bin/pip install roboticstoolbox-python==1.5.0 qpsolvers quadprog
    python benchmarks/peer_holistic.py --out /tmp/peer_holistic
    python benchmarks/peer_holistic.py --out /tmp/peer_holistic --rates 100 --kp 1.5

Written atomically into OUT: ``peer/R<rate>_kp<Kp>.npz`` (t, q = [x, y, theta, q_arm],
base = [x, y, theta], qd = the commands [omega, v, qd_arm], ee, ee_d), ``peer.json`` (the
peer's rows and versions), ``results.json`` and ``results.md`` (the table, with mobman's rows
when ``mobman.control.wholebody`` exists: :func:`mobman_rows`). A missing peer python: one
line, exit 2.

Peer table measured (RTB 1.5.0, qpsolvers 4.13.0, quadprog 0.1.14, numpy 2.4.6, EE
``panda_hand``; this machine, 2 shared cores, so the wall times are indicative):

| tool | plant | rate | Kp | EE max after 5 s | RMS | step mean | p95 | QP mean | violations |
|---|---|---|---|---|---|---|---|---|---|
| RTB holistic | peer (q += qd dt) | 100 Hz | 1.5 | 6.537 mm | 4.581 mm | 0.910 ms | 1.367 ms | 0.049 ms | none |
| RTB holistic | peer (q += qd dt) | 100 Hz | 5 | 4.551 mm | 2.616 mm | 0.892 ms | 1.099 ms | 0.047 ms | none |
| RTB holistic | peer (q += qd dt) | 100 Hz | 10 | 3.305 mm | 1.716 mm | 0.917 ms | 1.220 ms | 0.049 ms | none |
| RTB holistic | peer (q += qd dt) | 1000 Hz | 1.5 | 6.934 mm | 4.757 mm | 1.013 ms | 1.463 ms | 0.057 ms | none |
| RTB holistic | peer (q += qd dt) | 1000 Hz | 5 | 4.786 mm | 2.719 mm | 0.906 ms | 1.355 ms | 0.049 ms | none |
| RTB holistic | peer (q += qd dt) | 1000 Hz | 10 | 3.494 mm | 1.788 mm | 1.031 ms | 1.509 ms | 0.058 ms | none |

The EE figures are Pinocchio's (RTB's fkine agrees to 2e-14 m). With ``--ee tcp`` at 100 Hz:
6.23 / 4.34 / 3.16 mm; with ``--orientation tilt``: 6.27 / 4.58 / 3.37 mm. No joint rate
exceeds qdlim (the largest ratio is 1.0, at the bound, in the start's transient), no joint
leaves its range, the base stays under 0.84 m/s and 0.81 rad/s (Kp 10's start), and quadprog
never failed.

Against the figures measured before (RTB 1.5.0, quadprog, 100 Hz: 3.6 / 1.06 / 0.53 mm for
Kp 1.5 / 5 / 10, 0.64-0.81 ms a step, QP 0.03-0.04 ms) these differ: the error here is larger
and does not fall as 1/Kp (theirs does, about 5.4 mm/s / Kp). The residual here looks set
by the QP's trade-off rather than by the gain: the base's weight Y/et and the slack's 1/et
both grow as et shrinks, which leaves a slack of the order of Y times the base's speed
(0.01 x 0.4 m/s, 4 mm/s) whatever Kp (a reading of the optimality conditions, not measured:
the slack is not saved). The earlier script is not at hand, so which of its choices
differed (the weights, the task's rows, the EE point) cannot be said; the two departures
above are stated, and ``--ee`` and ``--orientation`` do not close the gap. The step times
agree: the table's 0.9-1.0 ms (QP 0.05 ms) were taken while other work shared the 2 cores; a
rerun of 100 Hz, Kp 1.5 on a quieter machine gave 0.749 ms a step (p95 0.854 ms) and 0.038 ms
for the QP, the same EE figures.
"""

from __future__ import annotations

import argparse
import importlib.util
import io
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["AFTER", "ARM_QR", "BASE_LIMITS", "KPS", "MOUNT", "RATES", "T_FINAL", "main", "mobman_rows",
           "peer_rows", "reference", "run_peer", "table_markdown"]

T_FINAL = 20.0
"""Length of each run, s."""
AFTER = 5.0
"""The EE error is judged for t >= AFTER, s."""
RATES = (100.0, 1000.0)
"""Control rates, Hz."""
KPS = (1.5, 5.0, 10.0)
"""Position gains, 1/s (1.5: RTB's default)."""
MOUNT = (0.15, 0.0, 0.38)
"""The arm's mount in the base frame, m."""
ARM_QR = (0.0, -0.3, 0.0, -2.2, 0.0, 2.0, math.pi / 4)
"""The Panda's ready pose (RTB's ``Panda().qr``), rad."""
BASE_LIMITS = (1.0, 2.0)
"""Base |v| (m/s) and |omega| (rad/s) bounds."""
LIMIT_TOL = 1e-9
"""Relative slack before a limit counts as exceeded."""
CENTER = (0.6, 1.0, 0.8)
RADIUS = 1.0
PERIOD = 20.0
DEFAULT_PEER_PYTHON = "/work/venv-rtb/bin/python"
PANDA_CHAIN = tuple(f"panda_joint{i}" for i in range(1, 8))


def reference(t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """The circle p_d(t) and its velocity.

    Parameters
    ----------
    t : float or ndarray
        Time(s), s.

    Returns
    -------
    p_d, p_dot_d : ndarray
        Shape (..., 3), m and m/s.
    """
    t = np.asarray(t, dtype=float)
    w = 2.0 * math.pi / PERIOD
    p = np.stack([CENTER[0] + RADIUS * np.sin(w * t), CENTER[1] - RADIUS * np.cos(w * t),
                  np.full_like(t, CENTER[2])], axis=-1)
    v = np.stack([RADIUS * w * np.cos(w * t), RADIUS * w * np.sin(w * t), np.zeros_like(t)], axis=-1)
    return p, v


def ee_errors(t: np.ndarray, ee: np.ndarray, ee_d: np.ndarray) -> tuple[float, float]:
    """Max and RMS of ||ee - ee_d|| for t >= :data:`AFTER`.

    Parameters
    ----------
    t : ndarray, shape (N,)
    ee, ee_d : ndarray, shape (N, 3)

    Returns
    -------
    max, rms : float
        m.
    """
    e = np.linalg.norm(np.asarray(ee) - np.asarray(ee_d), axis=1)[np.asarray(t) >= AFTER - 1e-12]
    return float(e.max()), float(np.sqrt(np.mean(e ** 2)))


# ================================================================== the peer (RTB venv only)
def _build_frankie(rtb: Any, ee: str) -> tuple[Any, Any, Any]:
    """RTB's Panda on two virtual base joints with the mount; and the EE link and tool."""
    import spatialmath as sm
    from roboticstoolbox.ets.ET import ET
    from roboticstoolbox.ets.ETS import ETS
    from roboticstoolbox.robot.Link import Link
    from roboticstoolbox.robot.Robot import Robot

    panda = rtb.models.Panda()
    b0 = Link(ETS(), name="base0", parent=None)
    b1 = Link(ETS(ET.Rz()), name="base1", parent=b0, qlim=[-1e6, 1e6], jindex=0)
    b2 = Link(ETS(ET.tx()), name="base_arm", parent=b1, qlim=[-1e6, 1e6], jindex=1)
    links = [b0, b1, b2]
    new: dict[str, Any] = {}
    for link in panda.links:
        ets = link.ets
        if link.parent is None:       # panda_link0: the fixed mount
            ets = ETS(ET.SE3(sm.SE3(*MOUNT).A)) * ets if len(ets) else ETS(ET.SE3(sm.SE3(*MOUNT).A))
            parent = b2
        else:
            parent = new[link.parent.name]
        jindex = None if link.jindex is None else link.jindex + 2
        nl = Link(ets, name=link.name, parent=parent, qlim=link.qlim, jindex=jindex)
        new[link.name] = nl
        links.append(nl)
    hand = panda.grippers[0].links[0]              # panda_hand: link8 turned -pi/4
    nh = Link(hand.ets, name="panda_hand", parent=new[hand.parent.name])
    new["panda_hand"] = nh
    links.append(nh)
    robot = Robot(links, name="FrankieBuilt", manufacturer="Franka Emika, Omron (built here)")
    robot.qdlim = np.r_[BASE_LIMITS[1], BASE_LIMITS[0], np.asarray(panda.qdlim[:7], float)]
    robot.qr = np.r_[0.0, 0.0, np.asarray(panda.qr, float)]
    if not np.allclose(robot.qr[2:], ARM_QR, atol=0, rtol=0):
        raise RuntimeError(f"RTB's Panda().qr is {panda.qr}, not {ARM_QR}")
    tool = sm.SE3(panda.grippers[0].tool).A if ee == "tcp" else np.eye(4)
    return robot, nh, tool


def _check_against_bundled_frankie(robot: Any, hand: Any) -> float | None:
    """Largest EE distance between the built robot and RTB's bundled Frankie xacro (or None)."""
    try:
        from roboticstoolbox.models.URDF.URDFRobot import URDFRobot

        ref = URDFRobot("qut_frankie_description/robots/frankie_arm_hand.urdf.xacro", gripper_link_index=12)
    except Exception:               # noqa: BLE001 - the check is optional
        return None
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(20):
        q = np.r_[rng.uniform(-1, 1, 2), rng.uniform(robot.qlim[0, 2:], robot.qlim[1, 2:])]
        a = robot.fkine(q, end=hand).A[:3, 3]
        b = ref.fkine(q, end="panda_link8").A[:3, 3]
        worst = max(worst, float(np.linalg.norm(a - b)))
    return worst


def run_peer(rate: float, kp: float, ee: str = "hand", orientation: str = "free") -> dict[str, Any]:
    """One run of RTB's holistic controller (in the RTB venv).

    Parameters
    ----------
    rate : float
        Control rate, Hz.
    kp : float
        Position gain, 1/s.
    ee : {"hand", "tcp"}
        The tracked point: ``panda_hand`` or RTB's gripper tool point.
    orientation : {"free", "tilt"}
        ``"free"``: no angular rows. ``"tilt"``: the EE's z axis held on its start direction
        (two angular rows, EE x and y, with their own slack of the same weight; the yaw about
        it free), commanded 1.3 Kp (z x z_0) as the example's ``v[3:] *= 1.3``.

    Returns
    -------
    dict
        ``"metrics"`` (JSON numbers) and ``"arrays"`` (lists: t, q, base, qd, ee, ee_d).
    """
    import qpsolvers as qp
    import roboticstoolbox as rtb

    r, hand, tool = _build_frankie(rtb, ee)
    n = r.n                                            # 9: omega, v, 7 arm joints
    dt = 1.0 / rate
    steps = round(T_FINAL * rate)
    q = r.qr.copy()
    r._T = np.eye(4)
    arm_start = r.links[4]                             # panda_link1, as the example's links[4]
    base_link = r.links[2]
    Y, ps, pi_, k_eps = 0.01, 0.1, 0.9, 0.5
    m = 3 if orientation == "free" else 5              # task rows: position (+ two tilt rows)
    lb = -np.r_[r.qdlim, 10.0 * np.ones(m)]
    ub = np.r_[r.qdlim, 10.0 * np.ones(m)]
    Aeq = np.zeros((m, n + m))
    Aeq[:, n:] = np.eye(m)
    Ain = np.zeros((n + m, n + m))
    bin_ = np.zeros(n + m)
    z0 = r.fkine(q, end=hand, tool=tool).A[:3, 2].copy()
    t_arr = np.arange(steps + 1) * dt
    pd_all, vd_all = reference(t_arr)
    Q_log = np.empty((steps + 1, 3 + 7))
    base_log = np.empty((steps + 1, 3))
    qd_log = np.zeros((steps + 1, n))
    ee_log = np.empty((steps + 1, 3))
    step_s = np.empty(steps + 1)
    qp_s = np.empty(steps + 1)
    fails = 0
    for k in range(steps + 1):
        T = r._T
        theta = math.atan2(T[1, 0], T[0, 0])
        base_log[k] = (T[0, 3], T[1, 3], theta)
        # ---- the controller step (timed)
        t0 = time.perf_counter()
        wTe = r.fkine(q, end=hand, tool=tool).A
        p = wTe[:3, 3]
        err = pd_all[k] - p
        v_w = vd_all[k] + kp * err
        et = max(float(np.sum(np.abs(err))), 1e-9)
        Q = np.eye(n + m)
        Q[:n, :n] *= Y
        Q[:2, :2] *= 1.0 / et
        Q[n:, n:] = (1.0 / et) * np.eye(m)
        Je = r.jacobe(q, end=hand, tool=tool)
        Re = wTe[:3, :3]
        if m == 3:
            Aeq[:, :n] = Je[:3]
            beq = Re.T @ v_w
        else:
            Aeq[:, :n] = Je[:5]
            w_e = Re.T @ (1.3 * kp * np.cross(Re[:, 2], z0))
            beq = np.r_[Re.T @ v_w, w_e[:2]]
        Ain[:n, :n], bin_[:n] = r.joint_velocity_damper(q=q, ps=ps, pi=pi_, n=n)
        c = np.zeros(n + m)
        c[2:n] = -r.jacobm(q, end=hand, start=arm_start).reshape(n - 2)
        bTe = r.fkine(q, end=hand, tool=tool, include_base=False).A
        c[0] = -k_eps * math.atan2(bTe[1, 3], bTe[0, 3])
        t1 = time.perf_counter()
        x = qp.solve_qp(Q, c, Ain, bin_, Aeq, beq, lb=lb, ub=ub, solver="quadprog")
        t2 = time.perf_counter()
        if x is None:
            fails += 1
            qd = np.zeros(n)
        else:
            qd = x[:n]
        step_s[k] = t2 - t0
        qp_s[k] = t2 - t1
        # ---- log, then the plant (not timed)
        Q_log[k] = (*base_log[k], *q[2:])
        ee_log[k] = p
        qd_log[k] = qd
        if k == steps:
            break
        q = q + qd * dt
        r._T = r.fkine(q, end=base_link).A          # the base: rotate, then roll forward
        q[:2] = 0.0
    base_log[:, 2] = np.unwrap(base_log[:, 2])
    Q_log[:, 2] = base_log[:, 2]
    emax, erms = ee_errors(t_arr, ee_log, pd_all)
    arm_qd = np.abs(qd_log[:, 2:]) / r.qdlim[2:]
    qlim = r.qlim[:, 2:]
    range_over = np.maximum(qlim[0] - Q_log[:, 3:], Q_log[:, 3:] - qlim[1])
    viol = {"joint_rate": int(np.sum(arm_qd > 1 + LIMIT_TOL)),
            "base_v": int(np.sum(np.abs(qd_log[:, 1]) > BASE_LIMITS[0] * (1 + LIMIT_TOL))),
            "base_omega": int(np.sum(np.abs(qd_log[:, 0]) > BASE_LIMITS[1] * (1 + LIMIT_TOL))),
            "joint_range": int(np.sum(range_over > LIMIT_TOL)), "qp_failed": fails}
    metrics = {"tool": "RTB holistic", "plant": "peer (q += qd dt)", "rate": rate, "kp": kp, "ee": ee,
               "orientation": orientation,
               "ee_max_after_5": emax, "ee_rms_after_5": erms,
               "step_mean_s": float(step_s.mean()), "step_p95_s": float(np.percentile(step_s, 95)),
               "qp_mean_s": float(qp_s.mean()), "qp_p95_s": float(np.percentile(qp_s, 95)),
               "violations": viol, "n_violations": int(sum(viol.values())),
               "max_rate_ratio": float(arm_qd.max()), "max_base_v": float(np.abs(qd_log[:, 1]).max()),
               "max_base_omega": float(np.abs(qd_log[:, 0]).max()), "steps": steps + 1}
    return {"metrics": metrics, "arrays": {"t": t_arr.tolist(), "q": Q_log.tolist(), "base": base_log.tolist(),
                                           "qd": qd_log.tolist(), "ee": ee_log.tolist(),
                                           "ee_d": pd_all.tolist()}}


def _worker(spec: str) -> int:
    """The peer's entry point (``--worker JSON``): JSON on stdout; exit 2 without RTB."""
    cfg = json.loads(spec)
    try:
        import qpsolvers
        import quadprog  # noqa: F401
        import roboticstoolbox as rtb
    except ImportError as exc:
        print(f"peer_holistic: the peer python {sys.executable} lacks {exc.name} "
              f"(pip install roboticstoolbox-python==1.5.0 qpsolvers quadprog)", file=sys.stderr)
        return 2
    from importlib.metadata import version

    robot, hand, _ = _build_frankie(rtb, cfg["ee"])
    check = _check_against_bundled_frankie(robot, hand)
    runs = []
    for rate in cfg["rates"]:
        for kp in cfg["kps"]:
            runs.append(run_peer(float(rate), float(kp), cfg["ee"], cfg.get("orientation", "free")))
            m = runs[-1]["metrics"]
            print(f"peer {rate:g} Hz Kp {kp:g}: EE max {m['ee_max_after_5'] * 1e3:.3f} mm, "
                  f"step {m['step_mean_s'] * 1e3:.3f} ms", file=sys.stderr, flush=True)
    versions = {p: version(p) for p in ("roboticstoolbox-python", "qpsolvers", "quadprog", "numpy",
                                         "spatialmath-python", "rtb-data")}
    out = {"versions": versions, "python": sys.version.split()[0], "qp_solver": "quadprog",
           "qpsolvers_solvers": list(qpsolvers.available_solvers),
           "mount": list(MOUNT), "vs_bundled_frankie_max_m": check, "runs": runs}
    sys.stdout.write(json.dumps(out))
    return 0


# ============================================================ the driver (mobman's main venv)
def _missing_peer(python: str) -> bool:
    """True if ``python`` is not an executable file."""
    return not (os.path.isfile(python) and os.access(python, os.X_OK))


def _recompute_pinocchio(rows: list[dict[str, Any]], arrays: dict[str, dict[str, np.ndarray]]) -> None:
    """EE error of the peer's runs again, with Pinocchio on example-robot-data's panda.urdf."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from arms_on_base import PinocchioEE

    ee = PinocchioEE("panda", PANDA_CHAIN)
    for row in rows:
        a = arrays[row["key"]]
        p = ee(a["q"])
        row["ee_max_after_5_pinocchio"], row["ee_rms_after_5_pinocchio"] = ee_errors(a["t"], p, a["ee_d"])
        row["fkine_vs_pinocchio_max_m"] = float(np.max(np.linalg.norm(p - a["ee"], axis=1)))


def peer_rows(rates: list[float], kps: list[float], out: Path, python: str, ee: str = "hand",
              orientation: str = "free") -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Run the peer in ``python`` and save its arrays and rows into ``out``.

    Parameters
    ----------
    rates : list of float
        Control rates, Hz.
    kps : list of float
        Position gains, 1/s.
    out : Path
        Output folder (``peer/*.npz`` and ``peer.json`` are written atomically).
    python : str
        The RTB venv's python.
    ee : {"hand", "tcp"}
        The tracked point.
    orientation : {"free", "tilt"}
        The orientation task (:func:`run_peer`).

    Returns
    -------
    rows : list of dict
        One per run (the table's fields).
    info : dict
        Versions and the check against RTB's bundled Frankie.

    Raises
    ------
    SystemExit
        Code 2 if the peer python lacks RTB (its one line passed on).
    RuntimeError
        If the peer failed otherwise.
    """
    from mobman._io import atomic_write_bytes, atomic_write_text

    spec = json.dumps({"rates": rates, "kps": kps, "ee": ee, "orientation": orientation})
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env.setdefault("OMP_NUM_THREADS", "1")
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    proc = subprocess.run([python, str(Path(__file__).resolve()), "--worker", spec], stdout=subprocess.PIPE,
                          stderr=None if os.environ.get("PEER_VERBOSE") else subprocess.PIPE, text=True, env=env,
                          check=False)
    if proc.returncode == 2:
        line = (proc.stderr or "").strip().splitlines()
        print(line[-1] if line else f"peer_holistic: the peer python {python} failed (exit 2)", file=sys.stderr)
        raise SystemExit(2)
    if proc.returncode != 0:
        raise RuntimeError(f"the peer failed (exit {proc.returncode}): {(proc.stderr or '')[-2000:]}")
    res = json.loads(proc.stdout)
    rows, arrays = [], {}
    for run in res.pop("runs"):
        m = dict(run["metrics"])
        m["key"] = f"R{m['rate']:g}_kp{m['kp']:g}"
        a = {k: np.asarray(v, dtype=float) for k, v in run["arrays"].items()}
        arrays[m["key"]] = a
        buf = io.BytesIO()
        np.savez_compressed(buf, **a)
        atomic_write_bytes(out / "peer" / f"{m['key']}.npz", buf.getvalue())
        rows.append(m)
    if ee == "hand":
        _recompute_pinocchio(rows, arrays)
    atomic_write_text(out / "peer.json", json.dumps({**res, "rows": rows}, indent=2))
    return rows, res


# ------------------------------------------------------------------------------------------
# MOBMAN HALF (issue 24 items 1 and 4, being written elsewhere): mobman's whole_body_qp on the
# built-in scenario panda-base-circle. Runs only if mobman.control.wholebody is importable.
# ------------------------------------------------------------------------------------------
MOBMAN_PLANTS = ("kinematic", "ode", "mujoco")
"""mobman's plants in the table: the kinematic plant (the peer's own), the ideal plant, MuJoCo."""


def _mobman_row(run_dir: Path, rate: float, plant: str, ee: Any) -> dict[str, Any]:
    """One mobman run's row, from its saved arrays (EE recomputed with Pinocchio)."""
    with np.load(run_dir / "result.npz") as data:
        t, q = np.asarray(data["t"], float), np.asarray(data["q"], float)
        base_vel = np.asarray(data["base_vel"], float)
    metrics = json.loads((run_dir / "metrics.json").read_text())
    p = ee(q)
    emax, erms = ee_errors(t, p, reference(t)[0])
    ctrl = metrics.get("control") or {}
    model = ee.model
    lo = np.array([model.lowerPositionLimit[i] for i in ee.idx])
    hi = np.array([model.upperPositionLimit[i] for i in ee.idx])
    vmax = np.array([model.velocityLimit[model.joints[model.getJointId(j)].idx_v] for j in PANDA_CHAIN])
    arm = q[:, 3:10]
    rates = np.abs(np.diff(arm, axis=0)) / np.diff(t)[:, None]     # finite differences of the saved q
    viol = {"joint_range": int(np.sum((arm < lo - LIMIT_TOL) | (arm > hi + LIMIT_TOL))),
            "joint_rate": int(np.sum(rates > vmax * (1 + 1e-6)))}
    meta = run_dir / "metadata.json"                # the task gain K the run's controller used
    kp = json.loads(meta.read_text()).get("controller", {}).get("K") if meta.is_file() else None
    if base_vel.ndim == 2 and base_vel.shape[1] >= 2:       # (x_dot, y_dot) of the axle midpoint; omega from theta
        viol["base_v"] = int(np.sum(np.hypot(base_vel[:, 0], base_vel[:, 1]) > BASE_LIMITS[0] * (1 + 1e-6)))
        omega = np.abs(np.diff(q[:, 2])) / np.diff(t)
        viol["base_omega"] = int(np.sum(omega > BASE_LIMITS[1] * (1 + 1e-6)))
    own = ((metrics.get("ee_error") or {}).get("max_after") or {}).get("5")
    return {"tool": "mobman whole_body_qp", "plant": plant, "rate": rate, "kp": kp,
            "ee_max_after_5": emax, "ee_rms_after_5": erms, "ee_max_after_5_pinocchio": emax,
            "ee_max_after_5_metrics_json": own, "max_rate_ratio": float((rates / vmax).max()),
            "step_mean_s": ctrl.get("step_mean_s"), "step_p95_s": ctrl.get("step_p95_s"),
            "qp_mean_s": ctrl.get("qp_mean_s"), "violations": viol, "n_violations": int(sum(viol.values())),
            "verdict": (metrics.get("verdict") or {}).get("result"), "run_dir": str(run_dir)}


def mobman_rows(rates: list[float], out: Path) -> list[dict[str, Any]]:
    """mobman's ``whole_body_qp`` on ``panda-base-circle``, one row per rate and plant.

    Runs ``mobman run panda-base-circle --set sim.control_rate=R --plant P --out DIR`` for P in
    :data:`MOBMAN_PLANTS` and recomputes the EE from ``result.npz`` (q) with Pinocchio from
    example-robot-data's panda.urdf placed on the base pose (``arms_on_base.PinocchioEE``).
    The joint rates are judged from finite differences of the saved q, the base speeds from
    ``base_vel``.

    Parameters
    ----------
    rates : list of float
        Control rates, Hz.
    out : Path
        Output folder (runs in ``out/mobman/<plant>_R<rate>``).

    Returns
    -------
    list of dict
        The rows; [] (with a printed note) if ``mobman.control.wholebody`` is not importable.
    """
    try:
        found = importlib.util.find_spec("mobman.control.wholebody") is not None
    except ModuleNotFoundError:
        found = False
    if not found:
        print("note: mobman.control.wholebody is not importable yet: mobman's rows are left out", file=sys.stderr)
        return []
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from arms_on_base import PinocchioEE

    ee = PinocchioEE("panda", PANDA_CHAIN)
    rows = []
    for rate in rates:
        for plant in MOBMAN_PLANTS:
            run_dir = out / "mobman" / f"{plant}_R{rate:g}"
            cmd = [sys.executable, "-m", "mobman", "run", "panda-base-circle", "--set", f"sim.control_rate={rate:g}",
                   "--plant", plant, "--out", str(run_dir), "--quiet"]
            proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
            if proc.returncode not in (0, 3) or not (run_dir / "result.npz").is_file():
                msg = (proc.stderr.strip().splitlines() or ["no output"])[-1]
                print(f"note: mobman on {plant} at {rate:g} Hz failed: {msg}", file=sys.stderr)
                rows.append({"tool": "mobman whole_body_qp", "plant": plant, "rate": rate, "error": msg})
                continue
            rows.append(_mobman_row(run_dir, rate, plant, ee))
    return rows


# ------------------------------------------------------------------------------------ table
def _mm(x: float | None) -> str:
    return "n/a" if x is None else f"{x * 1e3:.4g} mm"


def _ms(x: float | None) -> str:
    return "n/a" if x is None else f"{x * 1e3:.3f} ms"


def table_markdown(rows: list[dict[str, Any]]) -> str:
    """The side-by-side markdown table.

    Parameters
    ----------
    rows : list of dict
        Peer and mobman rows (:func:`peer_rows`, :func:`mobman_rows`).

    Returns
    -------
    str
        The table (the EE figures are Pinocchio's recomputation where there is one).
    """
    lines = ["| tool | plant | rate | Kp | EE max after 5 s | RMS | step mean | p95 | QP mean | violations |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['tool']} | {r['plant']} | {r['rate']:g} Hz | | failed: {r['error']} | | | | | |")
            continue
        kp = "scenario" if r.get("kp") is None else f"{r['kp']:g}"
        if r["tool"].startswith("mobman") and r.get("kp") is not None:
            kp = f"K = {r['kp']:g}"
        emax = r.get("ee_max_after_5_pinocchio", r["ee_max_after_5"])
        erms = r.get("ee_rms_after_5_pinocchio", r["ee_rms_after_5"])
        v = r["violations"]
        vtxt = "none" if not r["n_violations"] else ", ".join(f"{k} {n}" for k, n in v.items() if n)
        if v.get("joint_rate") and r.get("max_rate_ratio") is not None:
            vtxt += f" (up to {r['max_rate_ratio']:.4f} x qdlim)"
        lines.append(f"| {r['tool']} | {r['plant']} | {r['rate']:g} Hz | {kp} | {_mm(emax)} | {_mm(erms)} | "
                     f"{_ms(r.get('step_mean_s'))} | {_ms(r.get('step_p95_s'))} | {_ms(r.get('qp_mean_s'))} | "
                     f"{vtxt} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line: run the peer (and mobman's rows) and print the table.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0, or 2 if the peer python is missing or lacks RTB.
    """
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--worker"]:
        return _worker(argv[1])
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True, type=Path, help="output folder")
    ap.add_argument("--rates", nargs="+", type=float, default=list(RATES), help="control rates, Hz")
    ap.add_argument("--kp", nargs="+", type=float, default=list(KPS), help="position gains, 1/s")
    ap.add_argument("--peer-python", default=os.environ.get("MOBMAN_PEER_PYTHON") or DEFAULT_PEER_PYTHON,
                    help="the python of the venv with roboticstoolbox-python (default $MOBMAN_PEER_PYTHON or "
                         f"{DEFAULT_PEER_PYTHON})")
    ap.add_argument("--ee", choices=("hand", "tcp"), default="hand",
                    help="the tracked point: panda_hand (mobman's, default) or RTB's gripper tool point")
    ap.add_argument("--orientation", choices=("free", "tilt"), default="free",
                    help="the peer's orientation task: free (default) or the tool axis held on its start direction")
    ap.add_argument("--no-mobman", action="store_true", help="the peer only")
    args = ap.parse_args(argv)
    if any(not (r > 0 and math.isfinite(r)) for r in args.rates) or any(not math.isfinite(k) or k < 0
                                                                         for k in args.kp):
        print("peer_holistic: --rates must be positive and --kp non-negative, finite", file=sys.stderr)
        return 2
    if _missing_peer(args.peer_python):
        print(f"peer_holistic: no peer python at {args.peer_python} (make it: python3 -m venv /work/venv-rtb && "
              "/work/venv-rtb/bin/pip install roboticstoolbox-python==1.5.0 qpsolvers quadprog)", file=sys.stderr)
        return 2
    from mobman._io import atomic_write_text

    out: Path = args.out
    try:
        rows, info = peer_rows(args.rates, args.kp, out, args.peer_python, args.ee, args.orientation)
    except SystemExit as exc:
        return int(exc.code or 2)
    mrows = [] if args.no_mobman else mobman_rows(args.rates, out)
    table = table_markdown(rows + mrows)
    print(table)
    for r in mrows:
        own, mine = r.get("ee_max_after_5_metrics_json"), r.get("ee_max_after_5_pinocchio")
        if own is not None and mine is not None and abs(own - mine) > 0.1 * max(own, mine) + 1e-9:
            print(f"note: mobman on {r['plant']} at {r['rate']:g} Hz: EE max after 5 s {mine * 1e3:.4f} mm "
                  f"recomputed from q, {own * 1e3:.4f} mm in its metrics.json (its own EE)")
    v = info["versions"]
    head = (f"RTB {v['roboticstoolbox-python']}, qpsolvers {v['qpsolvers']}, quadprog {v['quadprog']}, "
            f"numpy {v['numpy']}; EE {args.ee}, orientation {args.orientation}; built robot vs RTB's bundled Frankie xacro: "
            f"{info['vs_bundled_frankie_max_m']} m")
    print(head)
    atomic_write_text(out / "results.md", head + "\n\n" + table + "\n")
    atomic_write_text(out / "results.json", json.dumps({"info": info, "rows": rows + mrows}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
