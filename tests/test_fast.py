"""The compiled fast path (mobman.fast) against the reference path (mobman.sim.simulate).

Per right-hand-side call (<= 1e-12 relative), whole runs (RK45 within a few rtol, RK4 to
round-off, same statuses, messages, nfev and metadata), divergence handling, errors, the
cases the fast path declines, and the cache across processes; the improved controller
(task-priority kinematic level, robust adaptation) and the plant effects (disturbance,
sensor noise, saturation) likewise.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("numba")

from mobman import fast  # noqa: E402
from mobman.control import AdaptiveController, BacksteppingKinematic, ComputedTorqueController  # noqa: E402
from mobman.control import KnownParameterController  # noqa: E402
from mobman.model import Model  # noqa: E402
from mobman.reference import Reference  # noqa: E402
from mobman.scenarios import load_scenario  # noqa: E402
from mobman.sim.simulate import Diverged, closed_loop_rhs, simulate  # noqa: E402

ARRAYS = ("t", "q", "eta", "eta_c", "eta_c_dot", "tau", "tau_bar", "p_hat", "ee", "ee_d", "base_vel",
          "base_vel_d", "zeta", "zeta_d")


def _case(name, **over):
    plant, ctrl, ref, kw = load_scenario(name).build()
    kw.update(over)
    return plant, ctrl, ref, kw


def _x0(plant, ctrl, kw):
    return np.concatenate([kw["q0"], kw.get("eta0", np.zeros(plant.n_eta)), ctrl.initial_state()])


def _rel(a, b) -> float:
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def _states(plant, ctrl, ref, kw, n=40, seed=0):
    """States along a short fast-path run and random perturbations of them."""
    res = fast.try_simulate(plant, ctrl, ref, **{**kw, "t_final": 2.0})
    rng = np.random.default_rng(seed)
    out = []
    for k in np.linspace(0, res.t.size - 1, n // 2).astype(int):
        x = np.concatenate([res.q[k], res.eta[k], res.p_hat[k]])
        out.append((float(res.t[k]), x))
        out.append((float(rng.uniform(0, 10)), x + 0.2 * rng.normal(size=x.size)))
    return out


def _assert_same_run(a, b, tol_rel: float, nfev_tol: float = 0.02):
    assert a is not None
    assert a.status == b.status and a.message == b.message
    assert abs(a.nfev - b.nfev) <= nfev_tol * b.nfev
    strip = lambda m: {k: v for k, v in m.items() if k != "backend"}  # noqa: E731
    assert strip(a.metadata) == strip(b.metadata)      # the same run, only the path differs
    assert b.metadata.get("backend") == "reference"
    for f in ARRAYS:
        A, B = getattr(a, f), getattr(b, f)
        assert A.shape == B.shape, f
        assert np.array_equal(np.isnan(A), np.isnan(B)), f
        if A.size and not np.all(np.isnan(B)):
            scale = max(1.0, float(np.nanmax(np.abs(B))))
            err = float(np.nanmax(np.abs(A - B)))
            assert err <= tol_rel * scale, f"{f}: {err:.3e} > {tol_rel:.1e} * {scale:.3g}"


# ------------------------------------------------------------------ per call
@pytest.mark.parametrize("name", ["case1", "mbc"])
def test_rhs_matches_reference_per_call(name):
    plant, ctrl, ref, kw = _case(name)
    loop = fast.get_loop(plant, ctrl, ref)
    assert loop is not None
    rhs = closed_loop_rhs(plant, ctrl, ref)
    worst = max(_rel(loop.rhs(t, x), rhs(t, x)) for t, x in _states(plant, ctrl, ref, kw))
    assert worst <= 1e-12


@pytest.mark.slow
@pytest.mark.parametrize("variant", ["case3", "known-pinv", "adaptive-standard", "ct-wheels-Ki", "exact-1link"])
def test_rhs_variants_per_call(variant):
    if variant == "case3":
        plant, ctrl, ref, kw = _case("case3")
    elif variant == "known-pinv":
        plant, _, ref, kw = _case("case1")
        kin = BacksteppingKinematic(plant, rows=("x_dot", "y_dot", "x", "y", "z"), inverse="pinv", gain=[1.0, 2.0, 3.0])
        ctrl = KnownParameterController(plant.with_parameters(plant.parameter_vector() * 1.1), kin, K1=30.0)
    elif variant == "adaptive-standard":
        plant, _, ref, kw = _case("case1")
        kin = BacksteppingKinematic(plant, rows=("x", "y", "z"), inverse="dls", damping=0.3, gain=2.0)
        ctrl = AdaptiveController(plant, kin, parameter_set="standard", Gamma=5.0,
                                  p_hat0=np.linspace(0.0, 1.0, plant.n_p))
    elif variant == "ct-wheels-Ki":
        base, _, ref, kw = _case("mbc")
        plant = Model(base.robot, velocities="wheels")
        ctrl = ComputedTorqueController(plant.with_parameters(plant.parameter_vector() * 0.9), Kp=2.0, Kzeta=1.5,
                                        Ki=0.3)
    else:
        from mobman.robots.spec import DiffDriveBase, Link, RobotSpec

        robot = RobotSpec(name="one", base=DiffDriveBase(wheel_radius=0.2, half_track=0.3, mass=10.0, yaw_inertia=1.0,
                                                         com=(0.1, 0.0, 0.1)),
                          links=(Link(name="l1", mass=2.0, com=(0.2, 0.0, 0.0), inertia=((0.1, 0, 0), (0, 0.1, 0), (0, 0, 0.1)),
                                      origin_xyz=(0.1, 0.0, 0.3), axis=(0.0, 1.0, 0.0)),),
                          mount_xyz=(0.2, 0.0, 0.1), ee_xyz=(0.5, 0.0, 0.0))
        plant = Model(robot, velocities="vw")
        kin = BacksteppingKinematic(plant, rows=("x", "y", "z"), inverse="exact")
        ctrl = AdaptiveController(plant, kin, parameter_set="minimal")
        ref = Reference(ee_x="0.7 + 0.1*t", ee_y="0.05*sin(t)", ee_z="0.4 + 0.05*cos(t)")
        kw = dict(q0=np.array([0.0, 0.0, 0.1, 0.3]), t_final=2.0)
    loop = fast.get_loop(plant, ctrl, ref)
    assert loop is not None
    rhs = closed_loop_rhs(plant, ctrl, ref)
    worst = max(_rel(loop.rhs(t, x), rhs(t, x)) for t, x in _states(plant, ctrl, ref, kw))
    assert worst <= 1e-12


def test_rhs_raises_as_reference():
    plant, ctrl, ref, kw = _case("mbc")
    loop = fast.get_loop(plant, ctrl, ref)
    x = _x0(plant, ctrl, kw)
    x[2] = 0.0                         # sin(theta_b) = 0: the zeta map is singular
    rhs = closed_loop_rhs(plant, ctrl, ref)
    with pytest.raises(ValueError) as e_ref:
        rhs(0.0, x)
    with pytest.raises(ValueError) as e_fast:
        loop.rhs(0.0, x)
    assert str(e_fast.value) == str(e_ref.value)
    x = _x0(plant, ctrl, kw)
    x[6] = np.nan
    with pytest.raises(Diverged, match=r"eta\[1\] = nan"):
        loop.rhs(0.5, x)
    with pytest.raises(Diverged, match=r"diverged at t = 0.5 s: eta\[1\] = nan"):
        rhs(0.5, x)


# ------------------------------------------------------------------ whole runs
def test_case1_rk45_matches_reference():
    plant, ctrl, ref, kw = _case("case1", t_final=1.5)
    a = fast.try_simulate(plant, ctrl, ref, **kw)
    b = simulate(plant, ctrl, ref, backend="reference", **kw)
    _assert_same_run(a, b, 10 * kw["rtol"])


def test_mbc_rk45_and_rk4_match_reference():
    plant, ctrl, ref, kw = _case("mbc")
    _assert_same_run(fast.try_simulate(plant, ctrl, ref, **kw), simulate(plant, ctrl, ref, backend="reference", **kw), 10 * kw["rtol"])
    kw.update(method="RK4", t_final=4.0, dt=0.02, substeps=2)
    a, b = fast.try_simulate(plant, ctrl, ref, **kw), simulate(plant, ctrl, ref, backend="reference", **kw)
    _assert_same_run(a, b, 1e-10, nfev_tol=0.0)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["case1", "case3"])
def test_scenarios_10s_match_reference(name):
    plant, ctrl, ref, kw = _case(name)
    _assert_same_run(fast.try_simulate(plant, ctrl, ref, **kw), simulate(plant, ctrl, ref, backend="reference", **kw), 10 * kw["rtol"])


def test_rk4_divergence_matches_reference():
    # case 1 with a fixed step of 10 ms is unstable (K1 = 80): both stop at the same sample
    plant, ctrl, ref, kw = _case("case1", method="RK4", t_final=0.5)
    a, b = fast.try_simulate(plant, ctrl, ref, **kw), simulate(plant, ctrl, ref, backend="reference", **kw)
    assert b.status == "diverged"
    _assert_same_run(a, b, 1e-6, nfev_tol=0.0)      # round-off grows with the blow-up


def test_rk45_divergence_with_restarts_matches_reference():
    # a bound the run exceeds: the reference retries with shorter steps until the
    # divergence is located within one output interval, keeping every sample before it
    plant, ctrl, ref, kw = _case("mbc", bound=4.05)
    a, b = fast.try_simulate(plant, ctrl, ref, **kw), simulate(plant, ctrl, ref, backend="reference", **kw)
    assert b.status == "diverged" and b.t.size > 10
    _assert_same_run(a, b, 10 * kw["rtol"])


def test_initial_divergence_is_a_result_like_reference():
    # an initial state beyond the bound: status "diverged" at t = 0 (Diverged never escapes)
    plant, ctrl, ref, kw = _case("mbc")
    kw["q0"] = np.array(kw["q0"]) * 1e7
    b = simulate(plant, ctrl, ref, backend="reference", **kw)
    a = fast.try_simulate(plant, ctrl, ref, **kw)
    assert b.status == "diverged" and b.message.startswith("diverged at t = 0 s: q[")
    assert b.t.size == 1 and np.array_equal(b.q[0], kw["q0"]) and np.array_equal(a.q, b.q)
    _assert_same_run(a, b, 1e-6, nfev_tol=0.0)     # the outputs at q ~ 4e7: trig of huge angles


def test_progress_calls_match_reference():
    plant, ctrl, ref, kw = _case("mbc", t_final=3.0)
    seen_a, seen_b = [], []
    fast.try_simulate(plant, ctrl, ref, progress=seen_a.append, **kw)
    simulate(plant, ctrl, ref, backend="reference", progress=seen_b.append, **kw)
    assert np.allclose(seen_a, seen_b, rtol=0, atol=1e-9) and len(seen_a) == len(seen_b)
    seen_a, seen_b = [], []
    kw.update(method="RK4", dt=0.02)
    fast.try_simulate(plant, ctrl, ref, progress=seen_a.append, **kw)
    simulate(plant, ctrl, ref, backend="reference", progress=seen_b.append, **kw)
    assert seen_a == seen_b


# ------------------------------------------------------------------ declines
def test_declines_what_it_does_not_cover():
    plant, ctrl, ref, kw = _case("mbc", t_final=0.1)
    for method in ("LSODA", "DOP853"):
        assert fast.try_simulate(plant, ctrl, ref, **{**kw, "method": method}) is None
    with pytest.raises(ValueError, match="fast path"):
        fast.try_simulate(plant, ctrl, ref, require=True, **{**kw, "method": "LSODA"})

    class Custom(ComputedTorqueController):
        pass

    custom = Custom(ctrl.model, Kp=1.0)
    assert fast.try_simulate(plant, custom, ref, **kw) is None
    # arguments simulate() rejects are left to simulate()
    assert fast.try_simulate(plant, ctrl, ref, **{**kw, "dt": -1.0}) is None


def test_plan_depends_on_structure_not_gains():
    from mobman.fast.loopgen import make_plan

    plant, ctrl, ref, _ = _case("case1")
    p = plant.parameter_vector()
    key = make_plan(plant, ctrl, ref, p).key
    kin = ctrl.kinematic
    k2 = BacksteppingKinematic(kin.model, rows=kin.rows, inverse="dls", damping=0.5, gain=1.0)
    other_gains = AdaptiveController(ctrl.model, k2, K1=10.0, Gamma=3.0, parameter_set="thesis6")
    assert make_plan(plant, other_gains, ref, p * 1.3).key == key
    k3 = BacksteppingKinematic(kin.model, rows=("x_dot", "y_dot", "x", "y"), inverse="dls", damping=0.5)
    assert make_plan(plant, AdaptiveController(ctrl.model, k3, parameter_set="thesis6"), ref, p).key != key
    assert make_plan(plant, ctrl, Reference(**{**ref.to_dict(), "ee_z": "1.5"}), p).key != key
    p0 = p.copy()
    p0[5] = 0.0                                  # a zero pattern change changes the code
    assert make_plan(plant, ctrl, ref, p0).key != key


def test_compiled_code_is_reused_across_processes(tmp_path):
    plant, ctrl, ref, _ = _case("case1")
    loop = fast.get_loop(plant, ctrl, ref)
    assert loop is not None
    code = ("import time; from mobman.scenarios import load_scenario; from mobman import fast; "
            "p, c, r, kw = load_scenario('case1').build(); t0 = time.perf_counter(); "
            "loop = fast.get_loop(p, c, r); print(time.perf_counter() - t0, loop.module.__file__)")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    secs, path = out.stdout.split()
    assert path == loop.module.__file__
    assert float(secs) < 5.0, out.stdout          # loaded from numba's cache, not compiled
    assert any(f.endswith(".nbi") for f in os.listdir(os.path.join(os.path.dirname(path), "__pycache__")))


# ------------------------------------------------------------------ benchmark
@pytest.mark.slow
def test_bench_smoke(tmp_path):
    from mobman.cli import main

    out = tmp_path / "bench.json"
    assert main(["bench", "--repeats", "1", "--number", "200", "--baseline-repeats", "1", "--links", "2",
                 "--json", str(out), "--quiet"]) == 0
    import json

    res = json.loads(out.read_text())
    for key in ("rhs_us", "pinocchio_crba_nle_us", "fast_case1_s", "baseline_case1_s", "compile_s", "scaling"):
        assert key in res
    assert res["final_state_max_diff"] <= 1e-6
    assert res["scaling"][0]["links"] == 2 and res["scaling"][0]["status"] == "success"


@pytest.mark.slow   # a loop of its own (the robot's case), about 12 s cold
def test_bench_robot_times_the_rhs_against_pinocchio_on_that_robot(tmp_path, capsys):
    from mobman.cli import main

    out = tmp_path / "bench.json"
    assert main(["bench", "--repeats", "1", "--number", "200", "--no-baseline", "--no-scaling",
                 "--robot", "thesis_5dof", "--json", str(out)]) == 0
    import json

    row = json.loads(out.read_text())["robots"][0]
    assert row["robot"] == "thesis_5dof" and row["nq"] == 5 and row["n_params"] == 14
    assert 0 < row["rhs_compiled_us"] and 0 < row["pinocchio_us"]
    assert "thesis_5dof" in capsys.readouterr().out


def test_bench_robot_refuses_an_unknown_robot_in_one_line(capsys):
    from mobman.cli import main

    assert main(["bench", "--no-baseline", "--no-scaling", "--robot", "nosuch"]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "robot: expected a preset" in err[0] and "'nosuch'" in err[0]


# ------------------------------------------------------------------ improved controller, effects
def _improved(name, kin=None, ctrl=None, ref=None, **over):
    """The scenario's improved controller with kinematic / adaptive options (and the
    reference, a dict of Reference fields) replaced."""
    from mobman.control.priority import TaskPriorityKinematic

    plant, c, ref0, kw = load_scenario(name).build("improved")
    k = c.kinematic
    ref = ref0 if ref is None else Reference(**ref)
    if kin or ref is not ref0:
        opts = dict(ee_rows=k.rows, K=k.K, K_theta=k.K_theta, w_speed=k.w[0], w_heading=k.w[1], w_yaw=k.w[2],
                    epsilon=k.epsilon, lambda_max=k.lambda_max, objective=k.objective, k_objective=k.k_objective,
                    joint_limits=k.joint_limits, fd_step=k.fd_step, fd_order=k.fd_order, ramp=k.ramp)
        opts.update(kin)
        if opts.get("fd_order") != k.fd_order and "fd_step" not in kin:
            opts["fd_step"] = None
        k = TaskPriorityKinematic(k.model, ref, **opts)
    if isinstance(c, AdaptiveController):
        opts = dict(K1=c.K1, Gamma=c.Gamma, parameter_set=c.parameter_set, p_hat0=c._p0, sigma=c.sigma,
                    e_modification=c.e_modification, dead_zone=c.dead_zone, bounds=c.bounds)
        opts.update(ctrl or {})
        c = AdaptiveController(c.model, k, **opts)
    else:
        c = KnownParameterController(c.model, k, **{"K1": c.K1, **(ctrl or {})})
    kw.update(over)
    return plant, c, ref, kw


JL = [[-1.5707963267948966, 1.5707963267948966], [-3.141592653589793, 3.141592653589793]]
EE_ONLY = dict(ee_x="0.1*t - 0.05*cos(t) + 1.05", ee_y="0.1*t + 0.05*sin(t) + 1", ee_z="1")
ALL_ROWS = dict(w_speed=1.0, w_heading=1.0, w_yaw=1.0)
# realistic configurations (the scenarios' [improved] tables) and the options beyond them
IMPROVED = {
    "case1-z1": ("case1-z1", dict(w_speed=0.0, w_heading=1.0, w_yaw=1.0), {}),   # heading and yaw rows
    "case1-z1-all-rows-ramp-fd4": ("case1-z1", dict(ALL_ROWS, ramp=0.3, fd_order=4), {}),
    "case2-joint-limits": ("case2", dict(w_speed=0.0, w_heading=0.0, w_yaw=0.0, objective="joint_limits",
                                         k_objective=5.0, joint_limits=JL), {}),  # no secondary row, objective
    "case1-z1-rows-joint-limits": ("case1-z1", dict(ALL_ROWS, objective="joint_limits", k_objective=2.0,
                                                    joint_limits=JL), {}),
    # no base velocity in the reference: v_d is None, the speed row is dropped at run time
    "no-base-velocity": ("case1-z1", dict(ALL_ROWS, ramp=0.2), {}, EE_ONLY),
    "no-base-velocity-speed-row-only": ("case1-z1", dict(w_speed=1.0, w_heading=0.0, w_yaw=0.0,
                                                         objective="joint_limits", k_objective=2.0,
                                                         joint_limits=JL), {}, EE_ONLY),
    "case3-2-rows-thesis8": ("case3", dict(ALL_ROWS, ramp=0.5), {}),
    "robust-effects": ("robust", {}, {}),                                      # sigma, dead zone, bounds, effects
    "robust-e-modification": ("robust", {}, dict(e_modification=True)),
    "known-torque": ("case3", {}, "known"),
}


# compiling a structure on a cold cache takes seconds: the default run covers each feature
# once (heading/yaw rows, objective without rows, 2 rows with thesis8, robust options with
# effects), the other structures run with -m slow
# each variant compiles a loop of its own (5-10 s cold): the default run keeps one per kind of
# structure (case1-z1's rows, the joint-limit objective without secondary rows, effects)
_SLOW_VARIANTS = {"case1-z1-all-rows-ramp-fd4", "case1-z1-rows-joint-limits", "no-base-velocity",
                  "no-base-velocity-speed-row-only", "known-torque", "case3-2-rows-thesis8"}


def _variants(names):
    return [pytest.param(v, marks=pytest.mark.slow) if v in _SLOW_VARIANTS else v for v in names]


def _build(variant, **over):
    name, kin, ctrl, *ref = IMPROVED[variant]
    if ref:
        over["ref"] = ref[0]
    if ctrl == "known":
        plant, c, ref, kw = _improved(name, kin, **over)
        c = KnownParameterController(c.model.with_parameters(c.model.parameter_vector() * 1.05), c.kinematic,
                                     K1=100.0)
        return plant, c, ref, kw
    return _improved(name, kin, ctrl, **over)


@pytest.mark.parametrize("variant", _variants(IMPROVED))
def test_improved_rhs_matches_reference_per_call(variant):
    plant, ctrl, ref, kw = _build(variant)
    eff = kw.get("effects")
    loop = fast.get_loop(plant, ctrl, ref, effects=eff)
    assert loop is not None and loop.plan.kin == "priority"
    rhs = closed_loop_rhs(plant, ctrl, ref, effects=eff)
    rng = np.random.default_rng(3)
    x0 = _x0(plant, ctrl, kw)
    worst = 0.0
    for _ in range(12):
        t, x = float(rng.uniform(0, 3)), x0 + 0.2 * rng.normal(size=x0.size)
        worst = max(worst, _rel(loop.rhs(t, x), rhs(t, x)))
    # eta_c_dot is a central difference (h = 1e-5): rounding is amplified about 1e5 times
    assert worst <= 1e-9


def _saturated(plant, kw, limits=(3.0, 3.0, 40.0, 15.0)):
    from mobman.sim.effects import Disturbance, Effects, SensorNoise

    eff = Effects(disturbance=Disturbance(("0.5*sin(3*t)", "-0.5*cos(2*t)", "sin(t + 1)", "2*exp(-t)")),
                  noise=SensorNoise(q_std=1e-3, eta_std=2e-3, bandwidth=5.0, components=8, seed=4),
                  saturation=np.asarray(limits, dtype=float))
    return {**kw, "effects": eff}


@pytest.mark.parametrize("variant", _variants(["case1-z1-all-rows-ramp-fd4", "case2-joint-limits",
                                                "case3-2-rows-thesis8", "robust-effects", "robust-e-modification",
                                                "case1-z1-rows-joint-limits", "no-base-velocity",
                                                "no-base-velocity-speed-row-only", "known-torque"]))
def test_improved_rk4_matches_reference(variant):
    plant, ctrl, ref, kw = _build(variant, t_final=0.5, method="RK4", dt=0.01, substeps=20)
    a, b = fast.try_simulate(plant, ctrl, ref, **kw), simulate(plant, ctrl, ref, backend="reference", **kw)
    assert b.status == "success"
    _assert_same_run(a, b, 1e-8, nfev_tol=0.0)


@pytest.mark.slow
def test_improved_rk45_tight_all_rows_ramp_fd4_matches_reference():
    # at rtol 1e-10 the run takes 64,464 evaluations, more than the default budget for 0.5 s (50,000)
    plant, ctrl, ref, kw = _build("case1-z1-all-rows-ramp-fd4", t_final=0.5, rtol=1e-10, atol=1e-12, max_nfev=200_000)
    a, b = fast.try_simulate(plant, ctrl, ref, **kw), simulate(plant, ctrl, ref, backend="reference", **kw)
    assert b.status == "success"
    _assert_same_run(a, b, 1e-7)


@pytest.mark.slow
def test_improved_rk45_tight_matches_reference():
    # 27,820 evaluations at rtol 1e-10, more than the default budget for 0.2 s (20,000)
    plant, ctrl, ref, kw = _build("case1-z1", t_final=0.2, rtol=1e-10, atol=1e-12, max_nfev=200_000)
    a, b = fast.try_simulate(plant, ctrl, ref, **kw), simulate(plant, ctrl, ref, backend="reference", **kw)
    assert b.status == "success"
    _assert_same_run(a, b, 1e-7)      # the step sequences differ slightly: tolerance-level differences


def _robust_active(**over):
    """robust with every robust option on, an upper bound the first estimate reaches, and
    a disturbance, sensor noise and a saturation that is reached."""
    plant, ctrl, ref, kw = _build("robust-e-modification", t_final=0.5, **over)
    b0 = ctrl.bounds.copy()
    b0[1, 0] = ctrl._p0[0] + 0.02
    ctrl = AdaptiveController(ctrl.model, ctrl.kinematic, K1=ctrl.K1, Gamma=ctrl.Gamma, parameter_set="thesis6",
                              p_hat0=ctrl._p0, sigma=0.5, e_modification=True, dead_zone=0.005, bounds=b0)
    return plant, ctrl, ref, _saturated(plant, kw)


def _check_active(res, ctrl):
    assert res.status == "success" and res.metadata["effects"]["saturation"] == [3.0, 3.0, 40.0, 15.0]
    # the projection acts: the estimate reaches its bound and stays there; a fixed step goes through the
    # bound by at most one step's increment h |p_hat_dot| before the projection holds it (4.3e-4 above 38.02 here)
    assert np.isclose(res.p_hat[:, 0].max(), ctrl.bounds[1, 0], rtol=1e-4, atol=0.0)
    assert np.any(np.isclose(np.abs(res.tau[:, :2]), 3.0, rtol=0, atol=1e-12))   # so does the saturation


def test_robust_options_and_effects_rk4_match_reference():
    """sigma, e-modification, dead zone, active bounds; disturbance, noise and active saturation."""
    plant, ctrl, ref, kw = _robust_active(method="RK4", dt=0.01, substeps=5)
    a, b = fast.try_simulate(plant, ctrl, ref, **kw), simulate(plant, ctrl, ref, backend="reference", **kw)
    _check_active(b, ctrl)
    _assert_same_run(a, b, 1e-8, nfev_tol=0.0)


def test_robust_options_and_effects_rk45_match_reference():
    # the projection and the saturation switch the right-hand side discontinuously: rounding
    # differences (amplified 1e5 times by eta_c_dot's central difference, so ~1e-11 per call;
    # even a fresh compile and numba's cached code differ so) change the step sequences across
    # the switches (nfev within a few %), which bounds the agreement to about 4e-7 of scale,
    # against 1e-9 for the same run without them
    # the projection zeroes p_hat_dot in a jump: at atol 1e-12 a step across the jump must
    # shrink to about 1e-12 s before its error passes, so the default smallest step (1e-12
    # relative) may stop the run where the steps happen to land; 1e-15 lets both paths pass
    plant, ctrl, ref, kw = _robust_active(rtol=1e-10, atol=1e-12)
    kw["min_step"] = 1e-15
    a, b = fast.try_simulate(plant, ctrl, ref, **kw), simulate(plant, ctrl, ref, backend="reference", **kw)
    _check_active(b, ctrl)
    _assert_same_run(a, b, 1e-6, nfev_tol=0.05)


# each compiles a loop of its own (about 8 s cold); the effects are covered in the default run by
# the robust tests above (disturbance, noise, active saturation, every robust option)
@pytest.mark.parametrize("name", [pytest.param("case1", marks=pytest.mark.slow), pytest.param("mbc", marks=pytest.mark.slow)])
def test_effects_rk4_match_reference_for_the_seed_controllers(name):
    plant, ctrl, ref, kw = _case(name, t_final=0.5, method="RK4", dt=0.01, substeps=4)
    kw = _saturated(plant, kw, limits=(20.0, 20.0, 20.0, 20.0))
    a, b = fast.try_simulate(plant, ctrl, ref, **kw), simulate(plant, ctrl, ref, backend="reference", **kw)
    _assert_same_run(a, b, 1e-8, nfev_tol=0.0)


def test_improved_scenarios_run_on_the_fast_path():
    for name in ("robust", "case1-z1", "case3", "case2"):
        plant, ctrl, ref, kw = load_scenario(name).build("improved")
        res = simulate(plant, ctrl, ref, **{**kw, "t_final": 0.2})
        assert res.metadata["backend"] == "fast" and res.status == "success", name


def test_improved_unsupported_options_fall_back():
    plant, ctrl, ref, kw = _improved("case1-z1", dict(objective="manipulability", k_objective=1.0), t_final=0.05)
    assert fast.try_simulate(plant, ctrl, ref, **kw) is None
    with pytest.raises(ValueError, match="fast path: unsupported combination .*TaskPriorityKinematic"):
        fast.try_simulate(plant, ctrl, ref, require=True, **kw)
    res = simulate(plant, ctrl, ref, **{**kw, "t_final": 0.02})
    assert res.metadata["backend"] == "reference"
    # a kinematic level sampling another reference than the run's
    plant, ctrl, ref, kw = _improved("case1-z1", t_final=0.05)
    other = Reference(**{**ref.to_dict(), "ee_z": "1.1"})
    assert fast.try_simulate(plant, ctrl, other, **kw) is None


def test_improved_plan_depends_on_structure_not_gains():
    from mobman.fast.loopgen import make_plan

    plant, ctrl, ref, kw = _improved("robust")
    p, eff = plant.parameter_vector(), kw["effects"]
    key = make_plan(plant, ctrl, ref, p, eff).key
    _, c2, _, _ = _improved("robust", dict(K=1.0, K_theta=0.5, epsilon=0.2, ramp=0.1),
                            dict(sigma=0.1, dead_zone=0.01, Gamma=3.0))
    assert make_plan(plant, c2, ref, p, eff).key == key
    _, c3, _, _ = _improved("robust", dict(w_speed=0.0))
    assert make_plan(plant, c3, ref, p, eff).key != key                       # a secondary row fewer
    # the robust options are run-time inputs of the one adaptation law: the same code serves them all
    _, c4, _, _ = _improved("robust", None, dict(e_modification=True, sigma=0.0, dead_zone=0.0))
    assert make_plan(plant, c4, ref, p, eff).key == key
    assert make_plan(plant, ctrl, ref, p, None).key != key


@pytest.mark.parametrize("parameter_set", ["thesis6", pytest.param("standard", marks=pytest.mark.slow)])
def test_robust_options_with_the_seed_kinematic_level_per_call(parameter_set):
    plant, c, ref, kw = _case("case1")
    n = plant.n_p if parameter_set == "standard" else c.model.parameter_set(parameter_set).size
    bounds = np.array([np.full(n, -0.5), np.full(n, 0.5)])
    ctrl = AdaptiveController(c.model, c.kinematic, K1=c.K1, Gamma=np.diag(np.linspace(1.0, 3.0, n)),
                              parameter_set=parameter_set, sigma=0.3, e_modification=True, dead_zone=0.01,
                              bounds=bounds)
    loop = fast.get_loop(plant, ctrl, ref)
    assert loop is not None and loop.plan.kind == "adaptive"
    rhs = closed_loop_rhs(plant, ctrl, ref)
    rng = np.random.default_rng(7)
    x0 = _x0(plant, ctrl, kw)
    worst = 0.0
    for _ in range(20):
        x = x0 + 0.2 * rng.normal(size=x0.size)
        x[plant.nq + plant.n_eta:] = rng.uniform(-0.7, 0.7, n)       # some estimates beyond the bounds
        t = float(rng.uniform(0, 3))
        worst = max(worst, _rel(loop.rhs(t, x), rhs(t, x)))
    assert worst <= 1e-12


def test_bit_for_bit_whether_compiled_here_or_loaded(tmp_path):
    """A run in the process that first compiled its loop equals, bit for bit, the same run in
    a later process that loads the cached code (numba's freshly compiled and cached machine
    code differ in the last bits, which RK45 turns into another step sequence: 90,398 against
    90,410 evaluations for this run before the loop was compiled in a child process)."""
    import os
    import subprocess
    import sys

    script = tmp_path / "run.py"
    script.write_text(
        "import sys, warnings, numpy as np\n"
        "warnings.simplefilter('ignore')\n"
        "from mobman.scenarios import load_scenario\n"
        "from mobman.runner import run_scenario\n"
        "s = load_scenario('case1-z1').with_overrides({'robot.overrides.m2': 3.3, 'robot.overrides.I2': 1.17})\n"
        "r, _ = run_scenario(s, None, controller='improved')\n"
        "assert r.metadata['backend'] == 'fast', r.metadata['backend']\n"
        "np.savez(sys.argv[1], q=r.q, eta=r.eta, p=r.p_hat, nfev=r.nfev)\n")
    env = {**os.environ, "MOBMAN_CACHE": str(tmp_path / "cache"), "MOBMAN_FAST": "1"}
    for name in ("first", "second"):
        proc = subprocess.run([sys.executable, str(script), str(tmp_path / f"{name}.npz")], env=env,
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr[-2000:]
    a, b = np.load(tmp_path / "first.npz"), np.load(tmp_path / "second.npz")
    assert int(a["nfev"]) == int(b["nfev"])
    for k in ("q", "eta", "p"):
        assert np.array_equal(a[k], b[k]), k


def test_rk45_tableau_is_scipys_bit_for_bit():
    """The kernel's Dormand-Prince coefficients, written out from the papers, are the very
    numbers scipy's RK45 steps with (scipy's private tableau used here as the oracle only)."""
    from scipy.integrate._ivp.rk import RK45

    from mobman.fast import kernels as kn

    for name in "ABCEP":
        ours, theirs = getattr(kn, f"RK_{name}"), np.asarray(getattr(RK45, name), dtype=float)
        assert ours.shape == theirs.shape and np.array_equal(ours, theirs), name
    # the weights of a 5th-order method sum to one, the nodes are the rows' sums
    assert abs(kn.RK_B.sum() - 1) < 1e-15
    np.testing.assert_allclose(kn.RK_A.sum(axis=1), kn.RK_C, atol=1e-15)
