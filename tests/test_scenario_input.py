"""Scenario files as hostile input: every problem named with its field path, before anything
runs; unknown keys, booleans, numeric strings, sizes and files refused; the CLI's exit codes."""

from __future__ import annotations

import os
import sys
from importlib import resources
from pathlib import Path

import pytest
import tomli_w

from mobman.cli import main
from mobman.scenarios import load_scenario

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def case(name: str = "case1") -> dict:
    return tomllib.loads((resources.files("mobman.scenarios") / f"{name}.toml").read_text())


def write(tmp_path: Path, data: dict, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(tomli_w.dumps(data))
    return p


def refused(tmp_path: Path, data: dict, *needles: str, build: str | None = None) -> str:
    path = write(tmp_path, data)
    with pytest.raises(ValueError) as info:
        scn = load_scenario(path)
        if build is not None:
            scn.build(build)
    msg = str(info.value)
    assert "\n" not in msg, msg
    for n in needles:
        assert n in msg, f"{n!r} not in {msg!r}"
    return msg


def test_every_problem_at_once_with_paths(tmp_path):
    d = case()
    d["sim"]["t_final"] = "10"
    d["sim"]["rtol"] = True
    d["controller"]["K1"] = {"a": 1}
    d["controller"]["bogus"] = 1
    d["initial"]["extra"] = 1
    d["model"]["what"] = 1
    d["robot"]["colour"] = "red"
    d["reference"]["ee_z"] = "foo(t)"
    msg = refused(tmp_path, d, "sim.t_final: expected a number > 0, got a string '10'",
                  "sim.rtol: expected a number > 0 <= 1, got a boolean (true)", "controller.K1:",
                  "controller.bogus: unknown key for backstepping_adaptive", "initial.extra: unknown key",
                  "model.what: unknown key", "robot.colour: unknown key", "reference.ee_z: function 'foo'")
    assert msg.count(";") >= 7


@pytest.mark.parametrize("table", ["controller", "sim", "robot", "reference", "initial", "noise", "actuators",
                                   "improved", "model", "disturbance"])
@pytest.mark.parametrize("value", [5, "text", [1, 2]])
def test_table_given_as_scalar(tmp_path, table, value):
    d = case("robust")
    d[table] = value
    refused(tmp_path, d, f"{table}: expected")


@pytest.mark.parametrize("path, value, needle", [
    ("sim.method", ["RK45"], "sim.method: expected one of"),
    ("sim.max_step", "abc", "sim.max_step: expected"),
    ("sim.substeps", 2.5, "sim.substeps: expected an integer"),
    ("noise.seed", [1], "noise.seed: expected an integer"),
    ("noise.components", 0, "noise.components: expected an integer >= 1"),
    ("robot.preset", ["thesis_5dof"], "robot.preset: expected a string"),
    ("improved.ee_rows", 5, "improved.ee_rows: expected an array"),
    ("improved.nominal", 5, "improved.nominal: expected a table"),
    ("improved.e_modification", 1, "improved.e_modification: expected true or false"),
    ("improved.sim", {"bogus": 1}, "improved.sim.bogus: unknown key"),
    ("controller.Gamma", True, "controller.Gamma: expected"),
    ("controller.K1", "1.0", "controller.K1: expected"),
    ("controller.p_hat0", "nominal", "controller.p_hat0"),
    ("initial.q", [0.0, 1.0, "x", 0.0, 0.0], "initial.q[2]: expected a number"),
    ("sim.t_final", 10**401, "sim.t_final: expected a number > 0, got an integer of 402 digits"),
    ("sim.t_final", float("inf"), "sim.t_final: expected a finite"),
    ("sim.dt", float("nan"), "sim.dt: expected a finite"),
    ("name", "../../etc", "name: expected letters"),
    ("name", 'x"""\nimport os', "name: expected letters"),
])
def test_value_types(tmp_path, path, value, needle):
    d = case("robust")
    node = d
    parts = path.split(".")
    for p in parts[:-1]:
        node = node[p]
    node[parts[-1]] = value
    refused(tmp_path, d, needle)


def test_sizes_checked_before_anything_runs(tmp_path):
    d = case()
    d["sim"]["t_final"] = 1e6
    refused(tmp_path, d, "sim.t_final, sim.dt: 1e+08 output samples, at most 2,000,000")
    d["sim"]["t_final"] = 1e308
    refused(tmp_path, d, "output samples")


def test_missing_tables_and_keys(tmp_path):
    d = case()
    del d["sim"]
    del d["initial"]["q"]
    del d["controller"]["kind"]
    refused(tmp_path, d, "sim: missing", "initial.q: missing", "controller.kind: missing")


def test_robot_overrides(tmp_path):
    d = case()
    d["robot"] = {"preset": "li_ge_ming_2007", "overrides": {"m1": 2.0}}
    refused(tmp_path, d, "robot.overrides.m1: unknown override for li_ge_ming_2007", build="seed")
    d["robot"] = {"preset": "thesis_5dof", "overrides": {"m9": 2.0}}
    refused(tmp_path, d, "robot.overrides.m9: unknown override", build="seed")
    d["robot"] = {"preset": "thesis_5dof", "overrides": {"I_b": 1e300}}
    refused(tmp_path, d, "robot.overrides.I_b: expected a positive number of magnitude at most 1e+09", build="seed")


def test_shapes_that_need_the_robot(tmp_path):
    d = case()
    d["initial"]["q"] = [0.0, 1.0, 0.0, 0.0]
    refused(tmp_path, d, "initial.q: expected 5 numbers", build="seed")
    d = case()
    d["controller"]["K1"] = [[1.0, 0.0], [0.0, 1.0]]
    refused(tmp_path, d, "controller.K1: expected a scalar, (4,) or (4, 4)", build="seed")
    d = case()
    d["reference"]["ee_x"] = "1/t"
    refused(tmp_path, d, "reference.ee_x: cannot be evaluated at t = 0 s", build="seed")
    d = case("case1")
    d["improved"]["fd_order"] = 3
    refused(tmp_path, d, "improved.fd_order: expected 2 or 4", build="improved")


def test_files(tmp_path):
    d = case()
    d["robot"] = {"file": "missing.toml"}
    refused(tmp_path, d, "robot.file: file not found", build="seed")
    (tmp_path / "adir").mkdir()
    d["robot"] = {"file": "adir"}
    refused(tmp_path, d, "robot.file: expected a file, got a directory", build="seed")
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe\x00\x01" * 10)
    d["robot"] = {"file": "bin.toml"}
    refused(tmp_path, d, "is not UTF-8", build="seed")
    if hasattr(os, "mkfifo"):
        os.mkfifo(tmp_path / "fifo.toml")
        d["robot"] = {"file": "fifo.toml"}
        refused(tmp_path, d, "special file", build="seed")        # would block forever if read
    d["robot"] = {"file": "/dev/zero"}
    refused(tmp_path, d, "special file", build="seed")
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * (2 << 20))
    with pytest.raises(ValueError, match="at most 1,048,576"):
        load_scenario(big)
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 2000 + "]" * 2000)
    with pytest.raises(ValueError, match="invalid TOML"):
        load_scenario(deep)
    with pytest.raises(ValueError, match="expected a file, got a directory"):
        load_scenario(tmp_path / "adir")


def test_robot_names_never_reach_generated_code(tmp_path, monkeypatch):
    """A robot name or link name with quotes is data: the generated module holds none of it."""
    import mobman
    from mobman.robots.spec import RobotSpec

    monkeypatch.chdir(tmp_path)
    canary = tmp_path / "pwned.txt"
    evil = 'x""" + __import__("os").system("touch pwned.txt") + """'
    spec = mobman.robots.thesis_5dof(l1=1.2345)
    d = spec.to_dict()
    d["name"] = evil
    d["links"][0]["name"] = evil[:90]
    monkeypatch.setenv("MOBMAN_CACHE", str(tmp_path / "cache"))
    model = mobman.Model(RobotSpec.from_dict(d))
    model.mass_matrix([0.0, 0.0, 0.0, 0.1, 0.2])
    for f in (tmp_path / "cache").rglob("*.py"):
        assert "__import__" not in f.read_text()
    assert not canary.exists()
    with pytest.raises(ValueError, match="printable"):
        RobotSpec.from_dict({**d, "name": "a\nb"})


def _run_cli(args, capsys):
    code = main(args)
    out, err = capsys.readouterr()
    lines = [ln for ln in err.splitlines() if ln.strip()]
    return code, lines


def test_cli_code_execution_payload(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    d = case()
    d["reference"]["ee_z"] = "__import__('os').system('touch pwned.txt')"
    p = write(tmp_path, d)
    code, lines = _run_cli(["run", str(p), "--out", str(tmp_path / "o"), "--quiet"], capsys)
    assert code == 2 and len(lines) == 1 and lines[0].startswith("mobman: error: ")
    assert "reference.ee_z" in lines[0]
    assert not (tmp_path / "pwned.txt").exists() and not (tmp_path / "o").exists()


@pytest.mark.parametrize("edit, needle", [
    (lambda d: d["controller"].__setitem__("K1", [[1.0]]), "controller.K1"),          # after loading
    (lambda d: d["initial"].__setitem__("q", [0.0, 1.0]), "initial.q"),
    (lambda d: d["controller"].__setitem__("inverse", "lu"), "controller.inverse"),
    (lambda d: d["robot"].__setitem__("overrides", {"m1": -1.0}), "robot.overrides.m1"),
    (lambda d: d["sim"].__setitem__("dt", 20.0), "sim.dt"),
])
def test_cli_input_errors_exit_2(tmp_path, capsys, edit, needle):
    d = case()
    edit(d)
    p = write(tmp_path, d)
    code, lines = _run_cli(["run", str(p), "--out", str(tmp_path / "o"), "--quiet"], capsys)
    assert code == 2, lines
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in lines[0]
