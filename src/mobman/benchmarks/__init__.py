"""``mobman bench``: the fast path against Pinocchio and against what a user writes without mobman.

All in one run, on one machine, medians over repeats:

(a) one closed-loop right-hand-side call on the fast path for case 1 with the seed
    controller (thesis robot), called from Python (the compiled entry,
    :meth:`mobman.fast.FastLoop.rhs_entry`; ``rhs_dispatcher_us`` through numba's dispatcher)
    and, in a compiled loop, from compiled code (``rhs_us``, ``rhs_compiled_us``; their ratios
    to (b) ``rhs_vs_pinocchio``, ``rhs_compiled_vs_pinocchio``);
(b) Pinocchio's ``crba`` + ``nonLinearEffects`` from Python on the exported URDF of the same
    robot (``pinocchio_crba_nle_us``): the dynamics alone, the floor a Python user gets from
    the best rigid-body library;
(c) the straightforward implementation of case 1 of :mod:`mobman.benchmarks.baseline`
    (sympy-lambdified numpy model, numpy controller, scipy ``solve_ivp`` RK45);
(d) case 1 end to end (10 s, result assembly included) on the fast path
    (``fast_case1_s``) and with (c) (``baseline_case1_s``), at the same tolerances; their
    final states must agree within 1e-6 (``final_state_max_diff``);

and the scaling of the RHS cost and of a case-1-like run over arms of 2, 4 and 6 links.
One-time compilation is excluded from the timings and reported (``compile_s``).
"""

from __future__ import annotations

import json
import math
import os
import platform
import statistics
import sys
import time
import timeit
from typing import Any, Callable, Sequence

import numpy as np

__all__ = ["run_bench", "format_table", "scaling_robot", "scaling_case", "general_robot", "TARGETS"]

TARGETS = {"rhs_vs_pinocchio": 0.45, "rhs_compiled_vs_pinocchio": 0.3, "fast_case1_s": 0.020, "speedup": 100.0, "scaling_exponent": 2.0}


def _median_per_call(fn: Callable[[], Any], number: int, repeats: int) -> float:
    """Median over repeats of the time per call (s) of ``number`` calls."""
    fn()
    times = timeit.repeat(fn, number=number, repeat=repeats)
    return statistics.median(times) / number


def _median_time(fn: Callable[[], Any], repeats: int) -> float:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def scaling_robot(n_links: int):
    """An irregular arm of ``n_links`` links on a differential-drive base (axes z, y, x, z, ...,
    off-axis CoMs, full inertia tensors, rotated joint origins), like the tests' three-link robot."""
    from mobman.robots.spec import DiffDriveBase, Link, RobotSpec

    axes = [(0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0)]
    links = []
    for i in range(n_links):
        a = 0.37 + 0.05 * i
        links.append(Link(name=f"link{i + 1}", mass=4.0, com=(0.4 * a, 0.01 * (i % 3 - 1), 0.02),
                          inertia=((0.5, 0.03, -0.02), (0.03, 0.6, 0.01), (-0.02, 0.01, 0.3)),
                          origin_xyz=(0.0, 0.0, 0.1) if i == 0 else (a, 0.02, -0.01),
                          origin_rpy=(0.03 * i, -0.02 * i, 0.05), axis=axes[i % 3]))
    base = DiffDriveBase(wheel_radius=0.15, half_track=0.25, mass=20.0, yaw_inertia=1.5,
                         com=(-0.1, 0.05, 0.2), wheel_inertia=0.02)
    return RobotSpec(name=f"arm{n_links}", base=base, links=tuple(links), mount_xyz=(0.3, 0.1, 0.4),
                     mount_rpy=(0.0, 0.0, 0.1), ee_xyz=(0.3, 0.0, 0.0), gravity=9.81)


def general_robot(n_links: int, prismatic: tuple[int, ...] = (), seed: int | None = None):
    """An arm of ``n_links`` links with general geometry on a differential-drive base.

    Joint origins with full roll-pitch-yaw and offsets in every direction, a skewed joint
    axis (the second joint's, when there is one), off-axis CoMs, full inertia tensors
    (random principal axes), the base's CoM off the axle, wheel spin inertia; the links
    whose indices are in ``prismatic`` have prismatic joints. Seeded: the same arguments
    give the same robot.

    Parameters
    ----------
    n_links : int
        Number of arm links (1 to :data:`mobman.robots.spec.MAX_LINKS`).
    prismatic : tuple of int
        0-based indices of the prismatic joints.
    seed : int, optional
        Seed of the geometry (default ``n_links``).

    Returns
    -------
    RobotSpec
    """
    from mobman.robots.spec import DiffDriveBase, Link, RobotSpec

    rng = np.random.default_rng(n_links if seed is None else seed)
    links = []
    for i in range(n_links):
        rot, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        d = rng.uniform(0.02, 0.1, 3)
        inertia = rot @ np.diag([d[1] + d[2], d[0] + d[2], d[0] + d[1]]) @ rot.T
        axis = (0.3, -0.5, 0.8) if i == 1 else [(0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0)][i % 3]
        links.append(Link(name=f"link{i + 1}", mass=float(rng.uniform(0.5, 3.0)),
                          com=tuple(float(x) for x in rng.normal(size=3) * 0.1),
                          inertia=tuple(map(tuple, (inertia + inertia.T) / 2)),
                          origin_xyz=tuple(float(x) for x in rng.uniform(-0.15, 0.3, 3)),
                          origin_rpy=tuple(float(x) for x in rng.uniform(-1.0, 1.0, 3)), axis=axis,
                          joint="prismatic" if i in prismatic else "revolute"))
    base = DiffDriveBase(wheel_radius=0.15, half_track=0.25, mass=20.0, yaw_inertia=1.5, com=(-0.1, 0.05, 0.2),
                         wheel_inertia=0.02)
    return RobotSpec(name=f"general{n_links}", base=base, links=tuple(links), mount_xyz=(0.3, 0.1, 0.4),
                     mount_rpy=(0.1, -0.2, 0.3), ee_xyz=(0.1, 0.02, 0.05), gravity=9.81)


def scaling_case(n_links: int):
    """Case 1's task for an arm of ``n_links``: the same base velocity and end-effector motion,
    relative to the initial end-effector position (:func:`robot_case` on
    :func:`scaling_robot`, the base starting at y = 1)."""
    return robot_case(scaling_robot(n_links), y0=1.0)


def robot_case(robot, y0: float = 0.0):
    """The scaling study's case-1-like task for any robot: the base velocity reference of
    case 1, the end effector moving with it from where it starts (arm joints at the middle of
    their ranges, 0.3 where there is none), seed controller (DLS damping 0.1) over the
    minimal parameter set.

    Parameters
    ----------
    robot : RobotSpec
    y0 : float
        The base's initial y.

    Returns
    -------
    plant, controller, reference, kwargs
        As :func:`scaling_case`.
    """
    from mobman.control import AdaptiveController, BacksteppingKinematic
    from mobman.model import Model
    from mobman.reference import Reference

    plant = Model(robot, velocities="wheels")
    q0 = np.zeros(plant.nq)
    q0[1] = y0
    lim = robot.position_limits()
    finite = np.all(np.isfinite(lim), axis=1)
    arm = np.full(plant.nq - 3, 0.3)
    arm[finite] = lim[finite].mean(axis=1)
    q0[3:] = arm
    p0 = plant.ee_position(q0)
    ref = Reference(x_dot="0.1 + 0.05*sin(t)", y_dot="0.1 + 0.05*cos(t)",
                    ee_x=f"0.1*t - 0.05*cos(t) + 0.05 + {float(p0[0])!r}",
                    ee_y=f"0.1*t + 0.05*sin(t) + {float(p0[1])!r}", ee_z=repr(float(p0[2])))
    kin = BacksteppingKinematic(plant, rows=("x_dot", "y_dot", "x", "y", "z"), inverse="dls", damping=0.1, gain=2.6)
    ctrl = AdaptiveController(plant, kin, K1=80.0, Gamma=10.0, parameter_set="minimal")
    kw = dict(q0=q0, eta0=np.zeros(plant.n_eta), t_final=10.0, dt=0.01, method="RK45", rtol=1e-6, atol=1e-9)
    return plant, ctrl, ref, kw


def _pinocchio_us(robot, number: int, repeats: int) -> float | None:
    try:
        import pinocchio as pin
    except ImportError:
        return None
    from mobman.model.urdf import robot_to_urdf

    model = pin.buildModelFromXML(robot_to_urdf(robot))
    model.gravity.linear = np.array([0.0, 0.0, -robot.gravity])
    data = model.createData()
    rng = np.random.default_rng(0)
    q = rng.uniform(-1, 1, model.nq)
    v = rng.uniform(-1, 1, model.nv)
    crba, nle = pin.crba, pin.nonLinearEffects

    def call():
        crba(model, data, q)
        nle(model, data, q, v)

    return _median_per_call(call, number, repeats) * 1e6


def _rhs_timings(loop, x: np.ndarray, t: float, number: int, repeats: int) -> tuple[float, float, float]:
    """(from Python, inside compiled code, from Python through numba's dispatcher) microseconds
    per RHS call; from Python is the compiled entry (:meth:`FastLoop.rhs_entry`), the
    dispatcher's figure is the same call with numba's type resolution on every call."""
    from mobman.fast import kernels

    W = loop.work()
    out = np.empty(loop.nx)
    P = loop.P
    x = np.ascontiguousarray(x, dtype=float)
    t = float(t)
    entry, rhs, buf = loop.rhs_entry(), loop.module.rhs_packed, loop.packed()
    py = _median_per_call(lambda: entry(t, x, buf), number, repeats) * 1e6
    disp = _median_per_call(lambda: rhs(t, x, buf), number, repeats) * 1e6
    n_inner = max(number, 20000)
    kernels.bench_rhs(loop.rhs_c, 10, t, x, P, W, out)
    comp = _median_time(lambda: kernels.bench_rhs(loop.rhs_c, n_inner, t, x, P, W, out), repeats) / n_inner * 1e6
    return py, comp, disp


def _loop_with_compile(plant, ctrl, ref):
    from mobman import fast

    t0 = time.perf_counter()
    loop = fast.get_loop(plant, ctrl, ref)
    wall = time.perf_counter() - t0
    if loop is None:
        raise RuntimeError("fast path unavailable for the benchmark case")
    compiled = getattr(loop.module, "_mobman_compile_s", None)
    return loop, wall, compiled


def _cold_compile_s(n_links: int | None) -> float:
    """Generation + compilation of a loop in a fresh cache folder, in a fresh process."""
    import subprocess
    import tempfile

    code = ("import time, sys; t0 = time.perf_counter(); from mobman import fast; "
            "from mobman.benchmarks import scaling_case; from mobman.scenarios import load_scenario; "
            + ("p, c, r, kw = load_scenario('case1').build()" if n_links is None
               else f"p, c, r, kw = scaling_case({n_links})")
            + "; t1 = time.perf_counter(); fast.get_loop(p, c, r); print(time.perf_counter() - t1)")
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "MOBMAN_CACHE": tmp}
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def run_bench(*, repeats: int = 7, number: int = 20000, baseline_repeats: int = 3, links=(2, 4, 6),
              baseline: bool = True, scaling: bool = True, cold: bool = False,
              log: Callable[[str], None] | None = None, robots: Sequence[tuple[str, Any]] = ()) -> dict:
    """Run the benchmark; returns the JSON-ready results (times in s unless named _us).

    Parameters
    ----------
    repeats : int
        Repeats of each timing (medians are reported).
    number : int
        RHS calls per timing repeat.
    baseline_repeats : int
        Runs of the (slow) baseline.
    links : sequence of int
        Arm sizes of the scaling study (empty or ``scaling=False`` to skip).
    baseline : bool
        Run (c) (takes a few seconds per run).
    cold : bool
        Also measure generation + compilation from an empty cache, in a subprocess.
    robots : sequence of (str, RobotSpec)
        Robots whose closed-loop RHS (:func:`robot_case`) is timed against Pinocchio's crba +
        nonLinearEffects on the same robot (mobman's URDF export), by name.
    """
    from mobman import fast
    from mobman.scenarios import load_scenario

    say = log or (lambda s: None)
    res: dict[str, Any] = {"repeats": repeats, "rhs_calls_per_repeat": number}
    res["machine"] = {"platform": platform.platform(), "python": platform.python_version(),
                      "cpus": os.cpu_count(), "numpy": np.__version__}
    try:
        import numba

        res["machine"]["numba"] = numba.__version__
    except ImportError:  # pragma: no cover
        pass
    try:
        res["machine"]["load_average"] = list(os.getloadavg())
    except OSError:  # pragma: no cover
        pass
    # -------------------------------------------------------------- (a), (d) fast path
    say("case 1 on the fast path ...")
    plant, ctrl, ref, kw = load_scenario("case1").build()
    loop, first_s, compiled = _loop_with_compile(plant, ctrl, ref)
    res["compile_s"] = compiled if compiled is not None else first_s
    res["compile_cached"] = compiled is not None and compiled < 2.0
    sim = lambda: fast.try_simulate(plant, ctrl, ref, **kw)  # noqa: E731
    r0 = sim()
    res["fast_case1_status"] = r0.status
    res["fast_case1_nfev"] = r0.nfev
    res["fast_case1_s"] = _median_time(sim, repeats)
    res["fast_case1_integration_s"] = statistics.median([sim().wall_time for _ in range(repeats)])
    k = r0.t.size // 2
    x_mid = np.concatenate([r0.q[k], r0.eta[k], r0.p_hat[k]])
    res["rhs_us"], res["rhs_compiled_us"], res["rhs_dispatcher_us"] = _rhs_timings(loop, x_mid, float(r0.t[k]),
                                                                                   number, repeats)
    # -------------------------------------------------------------- (b) Pinocchio
    say("Pinocchio crba + nonLinearEffects ...")
    res["pinocchio_crba_nle_us"] = _pinocchio_us(plant.robot, number, repeats)
    if res["pinocchio_crba_nle_us"]:
        res["rhs_vs_pinocchio"] = res["rhs_us"] / res["pinocchio_crba_nle_us"]
        res["rhs_compiled_vs_pinocchio"] = res["rhs_compiled_us"] / res["pinocchio_crba_nle_us"]
    # -------------------------------------------------------------- (c) baseline
    if baseline:
        from mobman.benchmarks.baseline import Baseline

        say("baseline (sympy + numpy + solve_ivp) ...")
        b = Baseline(plant.robot)
        res["baseline_setup_s"] = b.setup_s
        runs = [b.run(t_final=kw["t_final"], dt=kw["dt"], rtol=kw["rtol"], atol=kw["atol"])
                for _ in range(max(1, baseline_repeats))]
        res["baseline_case1_s"] = statistics.median(r[2] for r in runs)
        res["baseline_case1_nfev"] = runs[0][3]
        xb = runs[0][1][-1]
        xf = np.concatenate([r0.q[-1], r0.eta[-1], r0.p_hat[-1]])
        res["final_state_max_diff"] = float(np.max(np.abs(xb - xf))) if xb.shape == xf.shape else None
        res["tolerances"] = {"rtol": kw["rtol"], "atol": kw["atol"]}
        res["speedup"] = res["baseline_case1_s"] / res["fast_case1_s"]
        res["baseline_rhs_us"] = res["baseline_case1_s"] / runs[0][3] * 1e6
    # -------------------------------------------------------------- scaling
    if scaling and links:
        say("scaling over arm sizes ...")
        rows = []
        for n in links:
            say(f"  {n} links (first run generates and compiles, cached afterwards) ...")
            p_, c_, r_, kw_ = scaling_case(n)
            t0 = time.perf_counter()
            lp, wall, comp = _loop_with_compile(p_, c_, r_)
            run = lambda: fast.try_simulate(p_, c_, r_, **kw_)  # noqa: E731
            rr = run()
            kk = rr.t.size // 2
            xm = np.concatenate([rr.q[kk], rr.eta[kk], rr.p_hat[kk]])
            py, cu, _ = _rhs_timings(lp, xm, float(rr.t[kk]), max(2000, number // 4), repeats)
            rows.append({"links": n, "nq": p_.nq, "n_params": c_.n_state, "rhs_us": py, "rhs_compiled_us": cu,
                         "case_s": _median_time(run, max(3, repeats // 2)), "nfev": rr.nfev, "status": rr.status,
                         "compile_s": comp if comp is not None else wall,
                         "setup_s": time.perf_counter() - t0})
        res["scaling"] = rows
        if len(rows) >= 2:
            a, b_ = rows[0], rows[-1]
            ratio = b_["links"] / a["links"]
            res["scaling_exponent_rhs"] = math.log(b_["rhs_compiled_us"] / a["rhs_compiled_us"]) / math.log(ratio)
            res["scaling_exponent_rhs_python"] = math.log(b_["rhs_us"] / a["rhs_us"]) / math.log(ratio)
            per_call = [r["case_s"] / r["nfev"] for r in (a, b_)]
            res["scaling_exponent_case_per_rhs"] = math.log(per_call[1] / per_call[0]) / math.log(ratio)
    if robots:
        rows = []
        for name, spec in robots:
            say(f"robot {name} (its loop is generated and compiled on first use, cached afterwards) ...")
            p_, c_, r_, kw_ = robot_case(spec)
            lp, wall, comp = _loop_with_compile(p_, c_, r_)
            x0 = np.concatenate([kw_["q0"], kw_["eta0"] + 0.1, c_.initial_state() + 0.1])
            py, cu, disp = _rhs_timings(lp, x0, 0.5, max(2000, number // 4), repeats)
            pin_us = _pinocchio_us(spec, max(2000, number // 4), repeats)
            rows.append({"robot": name, "nq": p_.nq, "n_params": c_.n_state, "rhs_us": py, "rhs_compiled_us": cu,
                         "rhs_dispatcher_us": disp, "pinocchio_us": pin_us,
                         "rhs_vs_pinocchio": py / pin_us if pin_us else None,
                         "rhs_compiled_vs_pinocchio": cu / pin_us if pin_us else None,
                         "compile_s": comp if comp is not None else wall})
        res["robots"] = rows
    if cold:
        say("cold generation + compilation (fresh cache, fresh process) ...")
        res["cold_compile_case1_s"] = _cold_compile_s(None)
    res["targets"] = TARGETS
    return res


def format_table(res: dict) -> str:
    """A readable table of a run_bench result, with the ratios against the targets."""
    def f(x, unit="", nd=3):
        if x is None:
            return "n/a"
        return f"{x:.{nd}g}{unit}"

    lines = ["mobman bench (medians of %d repeats; %s, %d CPUs, load %s)" % (
        res["repeats"], res["machine"].get("platform", "?"), res["machine"].get("cpus") or 0,
        ", ".join(f"{v:.1f}" for v in res["machine"].get("load_average", [])) or "?"), ""]
    lines.append(f"{'quantity':44s} {'value':>12s}   target / ratio")
    lines.append("-" * 86)
    pin = res.get("pinocchio_crba_nle_us")
    lines.append(f"{'(a) fast RHS, case 1, from Python':44s} {f(res['rhs_us'], ' us'):>12s}   "
                 + (f"{res['rhs_us'] / pin:.2f} x Pinocchio (target <= {TARGETS['rhs_vs_pinocchio']})" if pin else ""))
    lines.append(f"{'(a) fast RHS, case 1, inside compiled code':44s} {f(res['rhs_compiled_us'], ' us'):>12s}   "
                 + (f"{res['rhs_compiled_us'] / pin:.2f} x Pinocchio (target <= {TARGETS['rhs_compiled_vs_pinocchio']})"
                    if pin else ""))
    if "rhs_dispatcher_us" in res:
        lines.append(f"{'    from Python through numba dispatcher':44s} {f(res['rhs_dispatcher_us'], ' us'):>12s}   "
                     + (f"{res['rhs_dispatcher_us'] / pin:.2f} x Pinocchio (type checks on every call)" if pin else ""))
    lines.append(f"{'(b) Pinocchio crba + nonLinearEffects':44s} {f(pin, ' us'):>12s}")
    lines.append(f"{'(d) case 1 end to end, fast path':44s} {f(res['fast_case1_s'] * 1e3, ' ms'):>12s}   "
                 f"target <= {TARGETS['fast_case1_s'] * 1e3:.0f} ms; {res['fast_case1_nfev']} RHS calls, "
                 f"integration {res['fast_case1_integration_s'] * 1e3:.3g} ms")
    if "baseline_case1_s" in res:
        lines.append(f"{'(c,d) case 1, sympy + numpy + solve_ivp':44s} {f(res['baseline_case1_s'], ' s'):>12s}   "
                     f"{res['speedup']:.0f} x slower than the fast path (target >= {TARGETS['speedup']:.0f}); "
                     f"{f(res['baseline_rhs_us'], ' us')} per RHS")
        lines.append(f"{'    final states, max |fast - baseline|':44s} {f(res['final_state_max_diff'], '', 2):>12s}   "
                     f"target <= 1e-06 (rtol {res['tolerances']['rtol']:g}, atol {res['tolerances']['atol']:g})")
        lines.append(f"{'    baseline set-up (sympy derivation)':44s} {f(res['baseline_setup_s'], ' s'):>12s}")
    lines.append(f"{'fast path compilation (first use)':44s} {f(res['compile_s'], ' s'):>12s}   "
                 + ("cached on disk" if res.get("compile_cached") else "generated and compiled now"))
    if "cold_compile_case1_s" in res:
        lines.append(f"{'fast path generation + compilation, cold':44s} {f(res['cold_compile_case1_s'], ' s'):>12s}")
    if res.get("scaling"):
        lines += ["", "scaling (case-1-like task, minimal parameter set, RK45 10 s):",
                  f"{'links':>5s} {'nq':>3s} {'params':>6s} {'RHS py':>9s} {'RHS comp':>9s} {'run':>9s} "
                  f"{'nfev':>6s} {'compile':>8s}  status"]
        for r in res["scaling"]:
            lines.append(f"{r['links']:5d} {r['nq']:3d} {r['n_params']:6d} {r['rhs_us']:7.2f}us {r['rhs_compiled_us']:7.2f}us "
                         f"{r['case_s'] * 1e3:7.1f}ms {r['nfev']:6d} {r['compile_s']:7.1f}s  {r['status']}")
        if "scaling_exponent_rhs" in res:
            lines.append(f"growth exponent (cost ~ links^k, {res['scaling'][0]['links']} -> {res['scaling'][-1]['links']} links): "
                         f"RHS compiled k = {res['scaling_exponent_rhs']:.2f}, from Python k = "
                         f"{res['scaling_exponent_rhs_python']:.2f}, run time per RHS call k = "
                         f"{res['scaling_exponent_case_per_rhs']:.2f} (target: about <= 2)")
    if res.get("robots"):
        lines += ["", "robots (case-1-like task, minimal parameter set; Pinocchio crba + nonLinearEffects on the same robot):",
                  f"{'robot':16s} {'nq':>3s} {'params':>6s} {'RHS py':>9s} {'RHS comp':>9s} {'Pinocchio':>10s} "
                  f"{'py / Pin':>8s} {'comp/Pin':>8s} {'compile':>8s}"]
        for r in res["robots"]:
            pin_us = r["pinocchio_us"]
            ratio = f"{r['rhs_us'] / pin_us:8.2f}" if pin_us else f"{'n/a':>8s}"
            ratio_c = f"{r['rhs_compiled_us'] / pin_us:8.2f}" if pin_us else f"{'n/a':>8s}"
            lines.append(f"{r['robot'][:16]:16s} {r['nq']:3d} {r['n_params']:6d} {r['rhs_us']:7.2f}us "
                         f"{r['rhs_compiled_us']:7.2f}us {f(pin_us, 'us'):>10s} {ratio} {ratio_c} {r['compile_s']:7.1f}s")
    return "\n".join(lines)


def main_json(res: dict, path: str) -> None:
    """Write ``res`` as JSON (atomically)."""
    from pathlib import Path

    from mobman._io import atomic_write_text

    atomic_write_text(Path(path), json.dumps(res, indent=2, default=float))
