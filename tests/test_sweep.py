"""Issue 7: sweeps and Monte Carlo studies; executors give the same table; resume; failed runs kept."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from mobman.cli import main
from mobman.scenarios import load_scenario
from mobman.sweep import (Axis, SweepSpec, apply_inputs, load_table, parse_grid, parse_sample, run_sweep,
                          run_task)

SHORT = {"sim.t_final": 1.0}


def _spec(**kw):
    base = dict(grid=[parse_grid("controller.K=1:3:2")], samples=[parse_sample("robot.m2*=uniform:0.7:1.3")],
                n_samples=3, seed=7, overrides=SHORT)
    base.update(kw)
    return SweepSpec("case1-z1", **base)


# ---------------------------------------------------------------------------- parsing
def test_parse_grid_linspace_and_lists():
    a = parse_grid("controller.K=0.5:5:10")
    assert a.field == "controller.K"
    np.testing.assert_allclose(a.values, np.linspace(0.5, 5, 10))
    assert parse_grid("controller.inverse=dls,pinv").values == ("dls", "pinv")
    assert parse_grid("noise.seed=1,2,3").values == (1, 2, 3)
    assert parse_grid("initial.q[2]=0:1:2").field == "initial.q[2]"


@pytest.mark.parametrize("text, match", [
    ("controller.K", "FIELD=START:STOP:COUNT"),
    ("controller.K=1:2", "START:STOP:COUNT or a comma"),
    ("controller.K=1:x:3", "STOP: expected a number"),
    ("controller.K=1:2:0", "COUNT: expected a whole number >= 1"),
    ("K=1:2:3", "dotted scenario key"),
])
def test_parse_grid_errors_name_the_part(text, match):
    with pytest.raises(ValueError, match=match):
        parse_grid(text)


def test_parse_sample_and_errors():
    d = parse_sample("robot.m2*=uniform:0.7:1.3")
    assert (d.field, d.dist, d.a, d.b, d.relative) == ("robot.m2", "uniform", 0.7, 1.3, True)
    assert parse_sample("controller.K1=normal:80:5").dist == "normal"
    for text, match in [("robot.m2=beta:1:2", "distribution of uniform"), ("robot.m2=uniform:3:2", "LOW <= HIGH"),
                        ("robot.m2=normal:1:-1", "standard deviation"), ("robot.m2=uniform:1", "DIST:A:B"),
                        ("robot.m2=loguniform:0:1", "LOW > 0")]:
        with pytest.raises(ValueError, match=match):
            parse_sample(text)


def test_spec_validation():
    with pytest.raises(ValueError, match="--samples N"):
        SweepSpec("case1-z1", samples=[parse_sample("robot.m2=uniform:2:4")])
    with pytest.raises(ValueError, match="more than once"):
        SweepSpec("case1-z1", grid=[parse_grid("controller.K=1:2:2")],
                  samples=[parse_sample("controller.K=uniform:1:2")], n_samples=2)
    with pytest.raises(ValueError, match="controller"):
        SweepSpec("case1-z1", controller="best")


# ---------------------------------------------------------------------------- inputs
def test_tasks_grid_times_common_draws_and_relative_scaling():
    spec = _spec()
    tasks = spec.tasks()
    assert len(tasks) == spec.n_runs == 6
    assert [t["run"] for t in tasks] == list(range(6))
    m2 = np.array([t["inputs"]["robot.m2"] for t in tasks]).reshape(2, 3)
    np.testing.assert_array_equal(m2[0], m2[1])           # the same draws at every grid point
    rng = np.random.default_rng(7)
    np.testing.assert_allclose(m2[0], 3.0 * rng.uniform(0.7, 1.3, 3))   # thesis m2 = 3 kg scaled
    assert [t["inputs"]["controller.K"] for t in tasks] == [1.0] * 3 + [3.0] * 3
    assert spec.tasks() == tasks                           # deterministic
    assert _spec(seed=8).tasks() != tasks


def test_apply_inputs_paths():
    data = load_scenario("case1-z1").data
    out = apply_inputs(data, {"robot.m2": 2.5, "initial.q[2]": 0.3, "reference.ee_z": 1.2, "sim.t_final": 2.0})
    assert out["robot"]["overrides"] == {"m2": 2.5}
    assert out["initial"]["q"][2] == 0.3
    assert out["reference"]["ee_z"] == "1.2"               # a number where an expression was
    assert "overrides" not in data["robot"]                # the original is untouched
    with pytest.raises(ValueError, match="index 9 out of range"):
        apply_inputs(data, {"initial.q[9]": 1.0})


def test_failed_and_diverged_runs_are_rows_with_their_status(tmp_path):
    spec = SweepSpec("case1-z1", grid=[parse_grid("controller.K1=80,-5")],
                     overrides={"sim.t_final": 1.0, "sim.method": "RK4", "sim.dt": 0.05})
    df = run_sweep(spec, tmp_path, executor="serial", quiet=True, figures=False, table_format="csv")
    assert list(df["status"]) == ["diverged", "error"]
    assert df.loc[0, "message"].startswith("diverged at t =")
    assert "controller.K1" in df.loc[1, "message"]
    assert np.isfinite(df.loc[0, "ee_error.final"]) and np.isnan(df.loc[1, "ee_error.final"])
    back = load_table(tmp_path)
    assert list(back["status"]) == ["diverged", "error"]


def test_run_task_never_raises():
    row = run_task({"run": 0, "grid_index": 0, "sample": -1, "inputs": {"robot.m2": -1.0},
                    "data": load_scenario("case1-z1").data, "source": "x", "controller": "seed"})
    assert row["status"] == "error" and "robot.overrides.m2" in row["message"]


def test_run_task_silences_the_log_for_the_task_only(monkeypatch):
    import logging

    from mobman.sweep import executors

    lg = logging.getLogger("mobman")
    during = []
    monkeypatch.setattr(lg, "level", logging.INFO)
    monkeypatch.setattr(executors, "_run_task", lambda task: during.append(lg.level) or {"status": "success"})
    assert run_task({}) == {"status": "success"}
    assert during == [logging.ERROR] and lg.level == logging.INFO     # the caller's level is back


# ---------------------------------------------------------------------------- executors
@pytest.fixture(scope="module")
def cold_cache(tmp_path_factory):
    """A fresh code cache for this module's sweeps: the hardest case for reproducibility
    (code compiled in one process can differ in the last bits from its cached copy)."""
    import os

    old = os.environ.get("MOBMAN_CACHE")
    os.environ["MOBMAN_CACHE"] = str(tmp_path_factory.mktemp("cache"))
    yield
    if old is None:
        os.environ.pop("MOBMAN_CACHE")
    else:
        os.environ["MOBMAN_CACHE"] = old


def _warm_tasks():
    t = _spec().tasks()[0]
    bad = {"run": 1, "grid_index": 1, "sample": -1, "inputs": {}, "data": {"not": "a scenario"},
           "source": "x", "controller": "seed"}
    return [dict(t, data=_spec().base_scenario().data, source="x", controller="seed"), bad]


@pytest.fixture(scope="module")
def warmed_cache(cold_cache):
    """warm_cache run first into the module's fresh cache (with a bad task among the good
    one): the loop it compiles is the one the sweeps below load, so that it is compiled once
    for the module (a non-serial run_sweep calls warm_cache itself and then finds it cached).
    Returns the loop caches' numba index files before and after."""
    import os
    from pathlib import Path

    from mobman.sweep import warm_cache

    root = Path(os.environ["MOBMAN_CACHE"])
    before = list(root.glob("fast/loop_*/__pycache__/*.nbi"))
    warm_cache(_warm_tasks())
    return before, list(root.glob("fast/loop_*/__pycache__/*.nbi"))


@pytest.fixture(scope="module")
def serial_table(tmp_path_factory, warmed_cache):
    out = tmp_path_factory.mktemp("serial")
    return run_sweep(_spec(), out, executor="serial", quiet=True), out


def test_serial_sweep_writes_table_summary_and_figures(serial_table):
    df, out = serial_table
    assert len(df) == 6 and set(df["status"]) == {"success"}
    for col in ("run", "controller.K", "robot.m2", "status", "message", "ee_error.final", "torque.peak", "nfev"):
        assert col in df.columns
    assert "wall_time" not in df.columns                   # timings stay out of the table
    assert (out / "table.parquet").is_file() and (out / "timings.csv").is_file()
    assert (out / "fig_distributions.png").is_file()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n_runs"] == 6 and summary["status"] == {"success": 6}
    # each row is that run: re-running one task alone gives its metrics
    t = _spec().tasks()[4]
    row = run_task(dict(t, data=_spec().base_scenario().data, source="x", controller="seed"))
    assert row["metrics"]["ee_error.final"] == pytest.approx(df.loc[4, "ee_error.final"], rel=1e-8)
    # a larger gain K tracks better on average (the metric depends on the input)
    g = df.groupby("controller.K")["ee_error.final"].mean()
    assert g[3.0] < g[1.0]


def test_dask_local_cluster_two_workers_gives_exactly_the_serial_table(serial_table, tmp_path):
    pytest.importorskip("distributed")
    df, _ = serial_table
    dk = run_sweep(_spec(), tmp_path, executor="dask", workers=2, quiet=True, figures=False)
    pd.testing.assert_frame_equal(dk, df)
    pids = pd.read_csv(tmp_path / "timings.csv")["pid"]
    assert pids.nunique() >= 1


def test_process_pool_gives_exactly_the_serial_table(serial_table, tmp_path):
    df, _ = serial_table
    pp = run_sweep(_spec(), tmp_path, executor="processes", workers=2, batch=1, quiet=True, figures=False)
    pd.testing.assert_frame_equal(pp, df)


# ---------------------------------------------------------------------------- resume
def test_interrupted_sweep_resumes_without_redoing_finished_runs(serial_table, tmp_path):
    df, _ = serial_table

    def stop_after_two(done, total):
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(_spec(), tmp_path, executor="serial", quiet=True, progress=stop_after_two)
    lines = (tmp_path / "runs.jsonl").read_text().splitlines()
    assert len(lines) == 2
    # a line cut by the interruption is dropped, not trusted
    with open(tmp_path / "runs.jsonl", "a") as fh:
        fh.write('{"run": 5, "status": "succ')
    calls = []
    again = run_sweep(_spec(), tmp_path, executor="serial", quiet=True, figures=False,
                      progress=lambda d, t: calls.append(d))
    assert calls == [3, 4, 5, 6]                           # four runs left, two kept
    pd.testing.assert_frame_equal(again, df)
    # and a finished sweep runs nothing
    calls.clear()
    run_sweep(_spec(), tmp_path, executor="serial", quiet=True, figures=False, progress=lambda d, t: calls.append(d))
    assert calls == []


def test_out_dir_with_another_sweep_is_refused(serial_table):
    _, out = serial_table
    with pytest.raises(ValueError, match="holds a different sweep"):
        run_sweep(_spec(seed=99), out, executor="serial", quiet=True)


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="executor"):
        run_sweep(_spec(), tmp_path, executor="threads")
    with pytest.raises(ValueError, match="scheduler"):
        run_sweep(_spec(), tmp_path, executor="serial", scheduler="tcp://x:1")
    with pytest.raises(ValueError, match="first run does not build"):
        run_sweep(SweepSpec("case1-z1", grid=[Axis("robot.zz", (1.0,))]), tmp_path, executor="serial")


# ---------------------------------------------------------------------------- CLI
def test_cli_sweep_grid_heatmap_csv(tmp_path, capsys):
    out = tmp_path / "sw"
    rc = main(["sweep", "case1-z1", "--grid", "controller.K=1:3:2", "--grid", "controller.K1=40:80:2",
               "--set", "sim.t_final=1", "--executor", "serial", "--format", "csv", "--metric", "ee_error.final",
               "--out", str(out)])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["runs"] == 4 and summary["status"] == {"success": 4}
    assert (out / "table.csv").is_file() and (out / "fig_heatmap_ee_error_final.png").is_file()


@pytest.mark.parametrize("argv, code, match", [
    (["sweep", "case1-z1", "--grid", "controller.K=1:2"], 2, "START:STOP:COUNT"),
    (["sweep", "case1-z1", "--sample", "robot.m2=uniform:2:4"], 2, "--samples N"),
    (["sweep", "case1-z1", "--samples", "0", "--sample", "robot.m2=uniform:2:4"], 2, ">= 1"),
    (["sweep", "case1-z1", "--scheduler", "tcp://h:1"], 2, "--executor dask"),
    (["sweep", "nope"], 2, "unknown name"),
    (["sweep", "case1-z1", "--grid", "robot.zz=1:2:2", "--executor", "serial"], 2, "unknown override"),
])
def test_cli_sweep_errors_are_one_line(argv, code, match, capsys, tmp_path):
    try:
        rc = main(argv + ["--out", str(tmp_path / "o")])
    except SystemExit as exc:   # argparse's own errors
        rc = exc.code
    err = capsys.readouterr().err
    assert rc == code
    assert match in err and len(err.strip().splitlines()) == 1


def test_cli_unexpected_error_is_one_line(monkeypatch, capsys, tmp_path):
    import mobman.sweep as sw

    def boom(*a, **k):
        raise AssertionError("daemonic processes are not allowed to have children")

    monkeypatch.setattr(sw, "run_sweep", boom)
    rc = main(["sweep", "case1-z1", "--executor", "serial", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 1 and len(err.strip().splitlines()) == 1
    assert err.startswith("mobman: error: AssertionError: daemonic")


def test_warm_cache_compiles_into_the_cache_from_a_plain_subprocess(warmed_cache):
    """warm_cache compiles in a child (not a multiprocessing child: Dask workers are daemonic)
    and leaves the compiled loop in the on-disk cache; a bad task does not crash it."""
    before, after = warmed_cache
    assert before == []                    # a fresh cache: what is there, warm_cache put there
    assert after
