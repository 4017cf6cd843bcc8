"""Verdicts: each reason from synthetic runs with known arrays, the thresholds at their
boundaries, the [verdict] table, and --strict through the CLI."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from conftest import three_link_robot
from mobman.cli import main
from mobman.metrics import compute_metrics
from mobman.scenarios import load_scenario
from mobman.scenarios.config import ScenarioConfig, VerdictConfig
from mobman.sim.result import SimResult
from mobman.metrics.verdict import (AFTER, CHATTER_RATE, EE_TOL, RANGE_TOL, describe_reason, verdict_of,
                            verdict_settings)

DT = 0.01


def robot_dict(*, ranges=None, velocity=None, effort=None, wheel_velocity=None) -> dict:
    """The three-link test robot with optional joint ranges and limits (per arm joint)."""
    spec = three_link_robot()
    links = []
    for i, link in enumerate(spec.links):
        links.append(dataclasses.replace(
            link, position_limits=None if ranges is None else ranges[i],
            velocity_limit=None if velocity is None else velocity[i],
            effort_limit=None if effort is None else effort[i]))
    base = dataclasses.replace(spec.base, wheel_velocity_limit=wheel_velocity)
    return dataclasses.replace(spec, base=base, links=tuple(links)).to_dict()


def run(err=lambda t: 0.02 * np.exp(-t), *, t_final: float = 10.0, status: str = "success", message: str = "",
        tau=None, q=None, eta=None, robot: dict | None = None, saturation=None, velocities: str = "wheels",
        verdict: dict | None = None, ee_ref: bool = True, zeta_err=None) -> SimResult:
    """A run of the three-link robot (nq 6, 5 actuators) with |ee - ee_d| = err(t)."""
    t = np.round(np.arange(int(round(t_final / DT)) + 1) * DT, 12)
    N, ne = t.size, 5
    ee_d = np.column_stack([0.1 * t, np.ones(N), np.full(N, 0.8)])
    ee = ee_d + np.asarray(err(t), dtype=float)[:, None] * np.array([0.6, 0.8, 0.0])
    if not ee_ref:
        ee_d[:] = np.nan
    zeta = np.zeros((N, 0)) if zeta_err is None else np.column_stack([np.sin(t), zeta_err(t)])
    zeta_d = np.zeros((N, 0)) if zeta_err is None else np.column_stack([np.sin(t), np.zeros(N)])
    meta = {"robot": robot if robot is not None else robot_dict(), "velocities": velocities, "t_final": t_final,
            "effects": {} if saturation is None else {"saturation": saturation}}
    if verdict is not None:
        meta["scenario_data"] = {"verdict": verdict}
    zeros = np.zeros((N, ne))
    return SimResult(t=t, q=np.zeros((N, 6)) if q is None else q, eta=zeros.copy() if eta is None else eta,
                     eta_c=zeros.copy(), eta_c_dot=zeros.copy(), tau=zeros.copy() if tau is None else tau,
                     tau_bar=zeros.copy(), p_hat=np.zeros((N, 0)), ee=ee, ee_d=ee_d, base_vel=np.zeros((N, 2)),
                     base_vel_d=np.full((N, 2), np.nan), zeta=zeta, zeta_d=zeta_d, status=status,
                     message=message or f"reached t = {t_final:g} s", metadata=meta)


def kinds(v) -> list[str]:
    return [r["kind"] for r in v.reasons]


# ------------------------------------------------------------------------ tracking and lost
def test_tracking_run():
    v = verdict_of(run())
    assert v.result == "tracking" and v.tracking and v.reasons == ()
    assert (v.ee_tol, v.after) == (EE_TOL, AFTER)
    assert v.summary() == "tracking"


def test_lost_run_names_the_error_and_the_tolerance():
    v = verdict_of(run(lambda t: 0.5 + 0.0 * t))
    assert v.result == "lost"
    (r,) = v.reasons
    assert r["kind"] == "lost" and r["max_after"] == pytest.approx(0.5) and r["tol"] == EE_TOL
    assert r["after"] == AFTER
    assert "0.5 m > 0.01 m after 5 s" in describe_reason(r)


@pytest.mark.parametrize("tol", [EE_TOL, 0.002])
def test_ee_tolerance_boundary(tol):
    kw = {} if tol == EE_TOL else {"ee_tol": tol}
    assert verdict_of(run(lambda t: np.full(t.size, tol * (1 - 1e-9))), **kw).result == "tracking"  # just within
    assert verdict_of(run(lambda t: np.full(t.size, tol * (1 + 1e-6))), **kw).result == "lost"  # just outside
    # the window starts at `after`: a large error before it does not count, one at it does
    assert verdict_of(run(lambda t: np.where(t < AFTER - DT / 2, 1.0, 0.0)), **kw).result == "tracking"
    assert verdict_of(run(lambda t: np.where(t < AFTER + DT / 2, 1.0, 0.0)), **kw).result == "lost"


def test_nan_error_in_the_window_is_lost():
    v = verdict_of(run(lambda t: np.where(t > 8, np.nan, 0.0)))
    assert v.result == "lost" and v.reasons[0]["max_after"] is None


def test_zeta_run_is_judged_on_zeta():
    v = verdict_of(run(ee_ref=False, zeta_err=lambda t: 0.005 + 0 * t))
    assert v.result == "tracking"
    v = verdict_of(run(ee_ref=False, zeta_err=lambda t: 0.5 + 0 * t))
    assert v.result == "lost" and v.reasons[0]["error"] == "zeta"
    assert verdict_of(run(ee_ref=False, zeta_err=lambda t: 0.5 + 0 * t), zeta_tol=0.6).result == "tracking"


def test_no_reference_is_inconclusive():
    v = verdict_of(run(ee_ref=False))
    assert v.result == "inconclusive" and kinds(v) == ["no_reference"]


# ------------------------------------------------------------------------ stopped runs
def test_diverged_run():
    v = verdict_of(run(t_final=3.0, status="diverged", message="diverged at t = 3 s: |q| > 1e6"))
    assert v.result == "diverged"
    assert v.reasons[0] == {"kind": "diverged", "t": 3.0, "message": "diverged at t = 3 s: |q| > 1e6"}


def test_failed_run():
    r = run(status="failed", message="max_nfev = 100 right-hand-side evaluations reached at t = 7 s",
            err=lambda t: 0.5 + 0 * t)
    v = verdict_of(r)
    assert v.result == "failed" and kinds(v) == ["failed", "lost"]   # every reason, the stop first


# ------------------------------------------------------------------------ short runs and `after`
def test_default_after_is_half_a_short_span():
    v = verdict_of(run(t_final=4.0))
    assert v.after == 2.0 and v.result == "tracking"
    v = verdict_of(run(lambda t: np.where(t < 2.0 - DT / 2, 1.0, 0.0), t_final=4.0))
    assert v.result == "tracking"
    assert verdict_of(run(lambda t: np.where(t < 2.0 + DT / 2, 1.0, 0.0), t_final=4.0)).result == "lost"
    assert verdict_of(run(t_final=30.0)).after == AFTER


def test_run_shorter_than_after_is_inconclusive():
    v = verdict_of(run(t_final=4.0), after=5.0)
    assert v.result == "inconclusive"
    assert v.reasons == ({"kind": "short", "t_final": 4.0, "after": 5.0},)
    assert verdict_of(run(t_final=5.0), after=5.0).result == "tracking"    # the window is the last sample


# ------------------------------------------------------------------------ the robot's limits
def ranged_robot(**kw) -> dict:
    return robot_dict(ranges=[(-1.0, 1.0), (-0.5, 2.0), (-3.0, 3.0)], **kw)


def test_joint_range_left():
    r = run(robot=ranged_robot())
    q = r.q.copy()
    q[:, 4] = np.where(r.t >= 3.0, 2.05, 1.0)             # joint 2 above its upper limit 2.0 from t = 3
    v = verdict_of(dataclasses.replace(r, q=q))
    assert v.result == "limits" and v.checked["joint_range"]
    (rec,) = v.reasons
    assert rec["kind"] == "joint_range" and rec["joint"] == 2 and rec["name"] == "upper_arm"
    assert rec["by"] == pytest.approx(0.05) and rec["t_first"] == pytest.approx(3.0)
    assert (rec["lower"], rec["upper"]) == (-0.5, 2.0)


def test_joint_range_tolerance_boundary():
    r = run(robot=ranged_robot())
    for by, expected in ((0.9 * RANGE_TOL, "tracking"), (1.1 * RANGE_TOL, "limits")):
        q = r.q.copy()
        q[:, 3] = -1.0 - by                                # joint 1 below its lower limit
        assert verdict_of(dataclasses.replace(r, q=q)).result == expected
    assert verdict_of(dataclasses.replace(r, q=q), range_tol=0.01).result == "tracking"


def test_no_ranges_no_range_check():
    r = run()
    q = r.q.copy()
    q[:, 3] = 100.0
    v = verdict_of(dataclasses.replace(r, q=q))
    assert v.result == "tracking" and not v.checked["joint_range"]


def test_lost_comes_before_limits():
    r = run(lambda t: 0.5 + 0 * t, robot=ranged_robot())
    q = r.q.copy()
    q[:, 3] = 1.5
    v = verdict_of(dataclasses.replace(r, q=q))
    assert v.result == "lost" and kinds(v) == ["lost", "joint_range"]


def test_velocity_limit():
    robot = robot_dict(velocity=[1.0, 1.0, 1.0])
    r = run(robot=robot)
    for rate, expected in ((1.019, "tracking"), (1.021, "limits")):
        eta = r.eta.copy()
        eta[:, 3] = np.where(r.t > 6.0, -rate, 0.0)        # actuator 3 = the second arm joint
        v = verdict_of(dataclasses.replace(r, eta=eta))
        assert v.result == expected
    (rec,) = v.reasons
    assert rec["kind"] == "velocity" and rec["actuator"] == 3 and rec["name"] == "upper_arm"
    assert rec["max"] == pytest.approx(1.021) and rec["t_first"] == pytest.approx(6.01)


def test_wheel_rate_limit_from_v_omega():
    spec = three_link_robot()
    R, D = spec.base.wheel_radius, spec.base.half_track
    r = run(robot=robot_dict(wheel_velocity=10.0), velocities="vw")
    eta = r.eta.copy()
    eta[:, 1] = 12.0 * R / D          # omega alone: wheel rates +-12 rad/s
    v = verdict_of(dataclasses.replace(r, eta=eta))
    assert v.result == "limits"
    assert [(x["name"], round(x["max"], 9)) for x in v.reasons] == [("right wheel", 12.0), ("left wheel", 12.0)]
    eta[:, 0] = 9.0 * R               # v alone, 9 rad/s per wheel: within
    eta[:, 1] = 0.0
    assert verdict_of(dataclasses.replace(r, eta=eta)).result == "tracking"
    # the same eta read as wheel rates exceeds nothing either: the conversion is what matters
    eta[:, 1] = 12.0 * R / D
    assert verdict_of(dataclasses.replace(r, eta=eta, metadata={**r.metadata, "velocities": "wheels"})).result \
        == "tracking"


def test_effort_limit_without_saturation():
    r = run(robot=robot_dict(effort=[5.0, 5.0, 5.0]))
    tau = r.tau.copy()
    tau[:, 4] = 5.5
    v = verdict_of(dataclasses.replace(r, tau=tau))
    assert v.result == "limits" and kinds(v) == ["effort"] and v.reasons[0]["name"] == "forearm"


# ------------------------------------------------------------------------ chattering
def switching_torque(t: np.ndarray, switch_times, limit: float = 10.0) -> np.ndarray:
    """+limit, changing sign at each of switch_times."""
    sign = np.ones(t.size)
    for s in switch_times:
        sign = np.where(t >= s - 1e-9, -sign, sign)
    return limit * sign


def with_torque(col: np.ndarray, j: int = 0, saturation=10.0, **kw) -> SimResult:
    r = run(saturation=saturation, **kw)
    tau = r.tau.copy()
    tau[:, j] = col
    return dataclasses.replace(r, tau=tau)


def test_chattering_bang_bang():
    t = run().t
    col = np.where((t >= 6) & (t < 7), 10.0 * (-1.0) ** np.arange(t.size), 3.0)
    v = verdict_of(with_torque(col, j=2))
    assert v.result == "limits" and v.checked["chattering"]
    (rec,) = v.reasons
    assert rec["kind"] == "chattering" and rec["actuator"] == 2 and rec["name"] == "shoulder"
    assert rec["limit"] == 10.0 and rec["switches_per_window"] == 99 and rec["t_first"] == pytest.approx(6.01)
    assert rec["share_at_limit"] == pytest.approx(100 / t.size)


def test_chattering_count_boundary():
    t = run().t
    n = int(CHATTER_RATE)
    fast = [2.0 + 0.2 * i for i in range(n)]                   # n switches within 0.8 s
    assert verdict_of(with_torque(switching_torque(t, fast))).result == "limits"
    assert verdict_of(with_torque(switching_torque(t, fast[:-1]))).result == "tracking"  # n - 1
    spread = [2.0 + 0.3 * i for i in range(n)]                 # n switches over 1.2 s: n - 1 per second
    assert verdict_of(with_torque(switching_torque(t, spread))).result == "tracking"
    assert verdict_of(with_torque(switching_torque(t, spread)), chatter_rate=CHATTER_RATE - 1).result == "limits"


def test_saturation_band():
    t = run().t
    fast = [2.0 + 0.1 * i for i in range(10)]
    assert verdict_of(with_torque(switching_torque(t, fast, limit=9.95))).result == "limits"    # within 1 %
    assert verdict_of(with_torque(switching_torque(t, fast, limit=9.8))).result == "tracking"   # 2 % below
    assert verdict_of(with_torque(switching_torque(t, fast, limit=9.8)), saturation_band=0.05).result == "limits"


def test_held_at_the_limit_is_not_chattering():
    t = run().t
    v = verdict_of(with_torque(np.full(t.size, 10.0), saturation=[10.0, 1, 1, 1, 1]))
    assert v.result == "tracking"


def test_chattering_at_the_effort_limit_without_saturation():
    t = run().t
    r = with_torque(switching_torque(t, [2.0 + 0.1 * i for i in range(10)], limit=5.0), j=3, saturation=None,
                    robot=robot_dict(effort=[5.0, 5.0, 5.0]))
    v = verdict_of(r)
    assert v.result == "limits" and kinds(v) == ["chattering"]


def test_chattering_at_the_controllers_own_command_limit():
    """The improved controller's traction limit on the wheels (metadata controller.command_limits)
    is a limit the torques can chatter at, though no actuator saturates there."""
    t = run().t
    r = with_torque(switching_torque(t, [2.0 + 0.1 * i for i in range(10)], limit=4.0), j=0, saturation=None)
    assert verdict_of(r).result == "tracking"                  # no known limit at 4 N m
    md = {**r.metadata, "controller": {**r.metadata.get("controller", {}),
                                       "command_limits": [4.0, 4.0, None, None, None]}}
    v = verdict_of(dataclasses.replace(r, metadata=md))
    assert v.result == "limits" and kinds(v) == ["chattering"] and v.reasons[0]["limit"] == 4.0
    assert v.checked["chattering"]


# ------------------------------------------------------------------------ settings
def test_settings_from_the_scenario_and_arguments():
    r = run(lambda t: 0.005 + 0 * t, verdict={"ee_tol": 0.002, "after": 1.0})
    v = verdict_of(r)
    assert (v.result, v.ee_tol, v.after) == ("lost", 0.002, 1.0)
    assert verdict_of(r, ee_tol=0.01).result == "tracking"      # an argument wins over the table
    assert verdict_settings(r)["chatter_rate"] == CHATTER_RATE


@pytest.mark.parametrize("kw, needle", [({"ee_tol": -1.0}, "verdict.ee_tol: expected a finite number > 0"),
                                        ({"after": math.nan}, "verdict.after"),
                                        ({"ee_tol": "1"}, "verdict.ee_tol: expected a number, got str"),
                                        ({"saturation_band": 0.9}, "verdict.saturation_band"),
                                        ({"nope": 1.0}, "verdict.nope: unknown setting")])
def test_bad_settings(kw, needle):
    with pytest.raises(ValueError, match=needle.replace(".", r"\.")):
        verdict_settings(run(), **kw)


def test_verdict_recomputed_from_a_saved_run(tmp_path):
    r = run(lambda t: 0.5 + 0 * t, robot=ranged_robot(), verdict={"ee_tol": 0.002})
    r.save(tmp_path)
    metrics = compute_metrics(r)
    assert metrics["verdict"] == verdict_of(SimResult.load(tmp_path)).to_dict()
    assert metrics["verdict"]["result"] == "lost"
    json.dumps(metrics, allow_nan=False)


# ------------------------------------------------------------------------ the [verdict] table
def test_verdict_table_round_trip_and_override():
    base = load_scenario("case1")
    assert base.config.verdict is None
    scn = base.with_overrides({"verdict.ee_tol": 0.002, "verdict.after": 3})
    assert scn.config.verdict == VerdictConfig(ee_tol=0.002, after=3.0)
    assert ScenarioConfig.from_toml(scn.config.to_toml()) == scn.config
    assert scn.data["verdict"]["chatter_rate"] == CHATTER_RATE


def test_verdict_table_reports_every_problem():
    with pytest.raises(ValueError) as exc:
        load_scenario("case1").with_overrides({"verdict.ee_tol": -1, "verdict.after": math.nan,
                                               "verdict.range_tol": "x", "verdict.bogus": 1})
    msg = str(exc.value)
    assert "\n" not in msg
    for needle in ("verdict.ee_tol: expected a number > 0, got -1", "verdict.after: expected a finite number",
                   "verdict.range_tol: expected a number >= 0, got a string", "verdict.bogus: unknown key"):
        assert needle in msg


# ------------------------------------------------------------------------ the CLI
SHORT = ["--set", "sim.t_final=0.5"]


def test_run_summary_names_the_verdict(capsys, tmp_path):
    assert main(["run", "case1", *SHORT, "--out", str(tmp_path / "a")]) == 0   # lost, but not --strict
    summary = json.loads(capsys.readouterr().out)
    assert summary["status"] == "success" and summary["verdict"] == "lost"
    assert summary["reasons"] and "after 0.25 s" in summary["reasons"][0]
    metrics = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert metrics["verdict"]["result"] == "lost" and metrics["verdict"]["after"] == 0.25


def test_strict_exit_codes(capsys, tmp_path):
    assert main(["run", "case1", *SHORT, "--strict", "--quiet", "--out", str(tmp_path / "a")]) == 3
    # the same run with a tolerance it meets (its error stays below 2 m) tracks: exit 0
    assert main(["run", "case1", *SHORT, "--set", "verdict.ee_tol=2", "--strict", "--out",
                 str(tmp_path / "b")]) == 0
    assert json.loads(capsys.readouterr().out)["verdict"] == "tracking"
    # a span shorter than an explicit `after` is inconclusive, not tracking
    assert main(["run", "case1", *SHORT, "--set", "verdict.ee_tol=2", "--set", "verdict.after=1", "--strict",
                 "--quiet", "--out", str(tmp_path / "c")]) == 3


@pytest.mark.parametrize("setting, needle", [("verdict.ee_tol=-0.1", "verdict.ee_tol: expected a number > 0"),
                                             ("verdict.after=nan", "verdict.after: expected a finite number"),
                                             ("verdict.ee_tol='a'", "verdict.ee_tol: expected a number"),
                                             ("verdict.tol=1", "verdict.tol: unknown key")])
def test_bad_verdict_setting_exit_2(capsys, tmp_path, setting, needle):
    assert main(["run", "case1", "--set", setting, "--strict", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and needle in err


# ------------------------------------------------------------------------ where it is shown
def test_compare_table_and_report_show_the_verdict(tmp_path):
    from mobman.metrics.compare import Item, metrics_rows, rows_to_csv
    from mobman.viz.report import _metrics_section

    good, bad = run(), run(lambda t: 0.5 + 0 * t, saturation=10.0)
    items = [Item(name, r, compute_metrics(r), "synthetic") for name, r in (("good", good), ("bad", bad))]
    header, rows = metrics_rows(items)
    col = header.index("verdict")
    assert [row[col] for row in rows] == ["tracking", "lost"]
    assert rows[1][header.index("verdict reasons")] == "lost"
    assert "verdict" in rows_to_csv(header, rows).splitlines()[0]
    html = _metrics_section(items[1].metrics)
    assert "Verdict: <b>lost</b>" in html and "0.5 m &gt; 0.01 m after 5 s" in html


def test_sweep_table_verdict_column():
    import pandas as pd

    from mobman.sweep.table import VERDICT_COLUMN, verdict_counts

    df = pd.DataFrame({"status": ["success", "success", "error"], VERDICT_COLUMN: ["tracking", "lost", None]})
    assert verdict_counts(df) == {"tracking": 1, "lost": 1, "none": 1}


def test_run_without_samples_failed():
    r = run(status="failed", message="singular matrix at t = 0 s")
    empty = dataclasses.replace(r, **{k: getattr(r, k)[:0] for k in ("t", "q", "eta", "tau", "ee", "ee_d")})
    v = verdict_of(empty)
    assert v.result == "failed" and kinds(v) == ["failed"]
