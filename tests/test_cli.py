"""The ``mobman`` command line, called in-process through :func:`mobman.cli.main`.

Errors must be one line on stderr with a non-zero exit (2 for bad arguments), never a
traceback; ``run`` writes result, metadata, metrics and figures into its folder.
"""

from __future__ import annotations

import dataclasses
import json
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from mobman.cli import main
from mobman.metrics import error_norm
from mobman.runner import run_scenario
from mobman.scenarios import load_scenario
from mobman.sim import SimResult

SCENARIOS = ("case1", "case1-z1", "case2", "case3", "mbc")
CASE_FIGURES = ("ee_x", "ee_y", "ee_z", "ee_error", "xy_path", "path_3d", "base_velocity", "eta",
                "eta_error", "p_hat", "torques")


def case1_text() -> str:
    return (resources.files("mobman.scenarios") / "case1.toml").read_text()


def short_case1(path: Path, t_final: float = 0.5, *, extra: dict[str, str] | None = None) -> Path:
    """case1.toml with t_final edited (and optional lines appended after a section header)."""
    text = case1_text()
    assert "t_final = 10.0" in text
    text = text.replace("t_final = 10.0", f"t_final = {t_final}")
    for header, line in (extra or {}).items():
        if header:
            assert header in text
            text = text.replace(header, f"{header}\n{line}", 1)
        else:
            text = f"{line}\n{text}"
    path.write_text(text)
    return path


def assert_one_line_error(err: str, *needles: str) -> None:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, f"expected one line on stderr, got:\n{err}"
    assert lines[0].startswith("mobman: error:"), lines[0]
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], f"{n!r} not in {lines[0]!r}"


# -------------------------------------------------------------------- list
def test_list_prints_all_scenarios(capsys):
    assert main(["list"]) == 0
    out, err = capsys.readouterr()
    names = [ln.split()[0] for ln in out.splitlines() if ln.strip()]
    assert set(SCENARIOS) <= set(names)
    # exactly the built-in TOML files, each once
    builtin = sorted(e.name[:-5] for e in resources.files("mobman.scenarios").iterdir() if e.name.endswith(".toml"))
    assert sorted(names) == builtin
    assert err == ""
    # each with its summary
    for ln in out.splitlines():
        assert len(ln.split(maxsplit=1)) == 2, ln


# -------------------------------------------------------------------- errors
def test_run_improved_without_improved_table(capsys, tmp_path, monkeypatch):
    """--controller improved runs on a scenario without an [improved] table (the defaults'
    gains, derived from the robot; issue 15) and records them in the run's metadata."""
    text = case1_text()
    if "[improved]" in text:
        text = text[:text.index("[improved]")]
    (tmp_path / "plain.toml").write_text(text)
    out_dir = tmp_path / "out"
    monkeypatch.setenv("MOBMAN_FAST", "0")       # the Python path: no loop to compile for 0.05 s
    assert main(["run", str(tmp_path / "plain.toml"), "--out", str(out_dir), "--controller", "improved",
                 "--set", "sim.t_final=0.05", "--quiet"]) == 0
    meta = json.loads((out_dir / "metadata.json").read_text())
    assert "task_priority" in json.dumps(meta)


def test_run_unknown_scenario(capsys, tmp_path):
    code = main(["run", "nosuch", "--out", str(tmp_path / "o")])
    assert code != 0
    _, err = capsys.readouterr()
    assert_one_line_error(err, "nosuch", "case1")   # names the bad one and the choices


def test_run_missing_file(capsys, tmp_path):
    code = main(["run", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o")])
    assert code != 0
    _, err = capsys.readouterr()
    assert_one_line_error(err, "missing.toml")


@pytest.mark.parametrize("argv,needle", [
    (["run", "case1", "--controller", "bogus"], "bogus"),
    (["run"], "scenario"),
    (["bogus-command"], "bogus-command"),
    ([], "command"),
    (["export", "urdf", "thesis_5dof"], "-o"),
    (["model", "show", "thesis_5dof", "--velocities", "xy"], "xy"),
])
def test_bad_arguments_exit_2(capsys, argv, needle):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    _, err = capsys.readouterr()
    assert_one_line_error(err, needle)


def test_unknown_robot_is_a_clean_error(capsys):
    assert main(["model", "show", "no_such_robot"]) == 2
    _, err = capsys.readouterr()
    assert_one_line_error(err, "no_such_robot")


@pytest.mark.parametrize("header,line,needle", [
    ("[controller]", "K2 = 3.0", "controller.K2"),
    ("[sim]", "tfinal = 1.0", "sim.tfinal"),
    ("", "bogus_section = 1", "bogus_section"),
    ("[reference]", 'ee_w = "1"', "reference.ee_w"),
])
def test_unknown_key_in_scenario_file(capsys, tmp_path, header, line, needle):
    path = short_case1(tmp_path / "bad.toml", extra={header: line})
    out_dir = tmp_path / "out"
    code = main(["run", str(path), "--out", str(out_dir)])
    assert code != 0
    _, err = capsys.readouterr()
    assert_one_line_error(err, needle)
    assert not out_dir.exists()


def test_invalid_toml_is_a_clean_error(capsys, tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text(case1_text().replace("[sim]", "[sim"))
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) != 0
    _, err = capsys.readouterr()
    assert_one_line_error(err, "TOML")


# ---------------------------------------------------------------- model, export
def test_model_show_thesis(capsys):
    assert main(["model", "show", "thesis_5dof"]) == 0
    out, _ = capsys.readouterr()
    lines = [ln.strip() for ln in out.splitlines()]
    # total mass on the diagonal; gravity only on theta_2: g m2 lc2 cos(theta_2), g = 9.8 = 49/5
    assert "M[1,1] = m_1 + m_2 + m_b" in lines
    assert "G[5] = 49*mx_2*cos(theta_2)/5" in lines
    assert not any(ln.startswith(("G[1]", "G[2]", "G[3]", "G[4]")) for ln in lines)


def test_export_urdf_parses_with_pinocchio(capsys, tmp_path):
    pin = pytest.importorskip("pinocchio")
    path = tmp_path / "robot.urdf"
    assert main(["export", "urdf", "thesis_5dof", "-o", str(path)]) == 0
    out, _ = capsys.readouterr()
    assert str(path) in out
    model = pin.buildModelFromUrdf(str(path))
    for name in ("base_x", "base_y", "base_yaw", "joint1", "joint2"):
        assert model.existJointName(name), name
    assert model.nq == model.nv == 5
    assert pin.computeTotalMass(model) == pytest.approx(32.0 + 3.0 + 3.0, rel=1e-12)


def test_export_urdf_to_stdout(capsys):
    assert main(["export", "urdf", "li_ge_ming_2007", "-o", "-"]) == 0
    out, _ = capsys.readouterr()
    assert out.lstrip().startswith("<?xml") and "</robot>" in out


# ---------------------------------------------------------------- run a file
@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    """`mobman run short.toml --out DIR` on case1 cut to 0.5 s."""
    root = tmp_path_factory.mktemp("short")
    path = short_case1(root / "short.toml")
    out_dir = root / "out"
    capture = pytest.MonkeyPatch()
    import io
    import sys
    buf_out, buf_err = io.StringIO(), io.StringIO()
    capture.setattr(sys, "stdout", buf_out)
    capture.setattr(sys, "stderr", buf_err)
    try:
        code = main(["run", str(path), "--out", str(out_dir)])
    finally:
        capture.undo()
    return path, out_dir, code, buf_out.getvalue(), buf_err.getvalue()


def test_run_file_writes_outputs(short_run):
    path, out_dir, code, out, err = short_run
    assert code == 0, err
    summary = json.loads(out)
    assert summary["status"] == "success"
    assert summary["out"] == str(out_dir)
    for name in ("result.npz", "metadata.json", "metrics.json"):
        assert (out_dir / name).is_file(), name
    for fig in CASE_FIGURES:
        png = out_dir / f"{fig}.png"
        assert png.is_file(), fig
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", fig
    assert not list(out_dir.glob("*.pdf"))     # no --pdf
    assert not list(out_dir.glob("*.tmp*"))    # atomic writes leave no temporaries


def test_run_file_metrics(short_run):
    path, out_dir, code, out, _ = short_run
    metrics = json.loads((out_dir / "metrics.json").read_text())
    ee = metrics["ee_error"]
    assert set(ee) >= {"final", "rms", "max_after"}
    assert isinstance(ee["final"], float) and isinstance(ee["rms"], float)
    assert isinstance(ee["max_after"], dict)
    assert ee["max_after"] == {}           # every T of max_after is beyond 0.5 s
    assert metrics["status"] == "success"
    assert metrics["t_final"] == pytest.approx(0.5)
    # consistent with the stored arrays
    res = SimResult.load(out_dir)
    err = error_norm(res.ee, res.ee_d)
    assert ee["final"] == pytest.approx(err[-1], rel=1e-12)
    assert 0 < ee["rms"] <= err.max()
    assert json.loads(out)["ee_error_final"] == pytest.approx(ee["final"], rel=1e-12)


def test_run_file_metadata(short_run):
    path, out_dir, *_ = short_run
    meta = json.loads((out_dir / "metadata.json").read_text())
    assert meta["status"] == "success"
    assert meta["scenario"] == "case1"
    assert meta["t_final"] == 0.5
    assert meta["scenario_data"]["sim"]["t_final"] == 0.5
    assert meta["integrator"]["method"] == "RK45"
    assert meta["controller"]["kind"] == "backstepping_adaptive"
    assert meta["controller_choice"] == "seed"
    assert {"mobman", "numpy", "scipy"} <= set(meta["versions"])


def test_load_equals_in_memory(short_run, tmp_path):
    path, cli_out, *_ = short_run
    result, metrics = run_scenario(load_scenario(path), tmp_path / "again", figures=False)
    assert not list((tmp_path / "again").glob("*.png"))
    for folder in (tmp_path / "again", cli_out):
        loaded = SimResult.load(folder)
        arrays = [f.name for f in dataclasses.fields(result) if isinstance(getattr(result, f.name), np.ndarray)]
        assert {"t", "q", "eta", "eta_c", "tau", "p_hat", "ee", "ee_d"} <= set(arrays)
        for name in arrays:
            a, b = getattr(loaded, name), getattr(result, name)
            assert a.shape == b.shape, name
            np.testing.assert_array_equal(a, b, err_msg=name)
        assert loaded.status == result.status
        assert loaded.message == result.message
        assert loaded.metadata["scenario"] == result.metadata["scenario"]
        assert loaded.metadata["parameter_names"] == result.metadata["parameter_names"]
    same = SimResult.load(tmp_path / "again")
    assert same.nfev == result.nfev
    assert same.wall_time == pytest.approx(result.wall_time)


def test_run_quiet_prints_nothing(capsys, tmp_path):
    path = short_case1(tmp_path / "tiny.toml", t_final=0.05)
    assert main(["run", str(path), "--out", str(tmp_path / "o"), "--quiet"]) == 0
    out, _ = capsys.readouterr()
    assert out == ""
    assert (tmp_path / "o" / "metrics.json").is_file()


def test_run_diverged_exit_code_and_outputs(capsys, tmp_path):
    """case1's K1 = 80 is too stiff for RK4 at dt = 0.01: the run diverges early, exits 3
    and still writes what it computed."""
    text = short_case1(tmp_path / "rk4.toml").read_text().replace('method = "RK45"', 'method = "RK4"')
    (tmp_path / "rk4.toml").write_text(text)
    out_dir = tmp_path / "o"
    assert main(["run", str(tmp_path / "rk4.toml"), "--out", str(out_dir)]) == 3
    out, _ = capsys.readouterr()
    summary = json.loads(out)
    assert summary["status"] == "diverged" and summary["message"].startswith("diverged at t = ")
    metrics = json.loads((out_dir / "metrics.json").read_text())
    assert metrics["status"] == "diverged"
    res = SimResult.load(out_dir)
    assert res.status == "diverged" and 1 < res.t.size and res.t[-1] < 0.5
    assert metrics["n_samples"] == res.t.size
    assert (out_dir / "ee_error.png").is_file()


@pytest.mark.slow
def test_run_case1_full(capsys, tmp_path):
    out_dir = tmp_path / "case1"
    assert main(["run", "case1", "--out", str(out_dir)]) == 0
    out, _ = capsys.readouterr()
    assert json.loads(out)["status"] == "success"
    metrics = json.loads((out_dir / "metrics.json").read_text())
    assert metrics["t_final"] == pytest.approx(10.0)
    ee = metrics["ee_error"]
    assert ee["final"] is not None and ee["rms"] is not None
    assert set(ee["max_after"]) == {"1", "2", "5", "10"}
