"""One field-path module (mobman.scenarios.fields) serves with_overrides, run/compare/sweep --set,
compare's case@KEY=VALUE items and sweep's grids: paths, get/set, the value parser, mobman run --set."""

from __future__ import annotations

import json

import pytest

from mobman.cli import build_parser, main
from mobman.metrics.compare import parse_item
from mobman.scenarios import load_scenario
from mobman.scenarios.fields import (get_field, parse_assignment, parse_path, parse_value, path_text, resolve,
                                     set_fields)
from mobman.sweep import SweepSpec, apply_inputs, parse_grid


# ---------------------------------------------------------------------------- paths
@pytest.mark.parametrize("text, path", [
    ("controller.K1", ("controller", "K1")),
    ("initial.q[2]", ("initial", "q", 2)),
    ("disturbance.torque[0]", ("disturbance", "torque", 0)),
    ("improved.sim.t_final", ("improved", "sim", "t_final")),
    ("name", ("name",)),
])
def test_parse_path_and_back(text, path):
    assert parse_path(text) == path
    assert path_text(path) == text


@pytest.mark.parametrize("text", ["a..b", "1a.b", "initial.q[x]", "initial.q[-1]", "a.b.", "", "a b"])
def test_parse_path_refuses_bad_syntax_in_one_line(text):
    with pytest.raises(ValueError, match=r"^field .*: expected a dotted scenario key") as exc:
        parse_path(text)
    assert "\n" not in str(exc.value)


def test_robot_shortcut_for_a_preset_only():
    data = load_scenario("case1-z1").data
    assert resolve(data, "robot.m2") == ("robot", "overrides", "m2")
    assert resolve(data, "robot.preset") == ("robot", "preset")
    spec_robot = {"robot": {"spec": {}}}
    with pytest.raises(ValueError, match="field 'robot.m2': robot.NAME is short for robot.overrides.NAME"):
        resolve(spec_robot, "robot.m2")


# ---------------------------------------------------------------------------- get and set
def test_get_field_values_and_preset_defaults():
    data = load_scenario("case1-z1").data
    assert get_field(data, "controller.K1") == data["controller"]["K1"]
    assert get_field(data, "initial.q[2]") == data["initial"]["q"][2]
    assert get_field(data, "robot.m2") == 3.0                      # the preset's default (thesis m2 = 3 kg)
    with pytest.raises(ValueError, match=r"^field 'noise.seed': the scenario has no noise$"):
        get_field(data, "noise.seed")
    with pytest.raises(ValueError, match="the scenario has no initial.q\\[9\\]"):
        get_field(data, "initial.q[9]")


def test_set_fields_copies_creates_tables_and_names_the_field():
    data = load_scenario("case1-z1").data
    out = set_fields(data, {"robot.m2": 2.5, "initial.q[2]": 0.3, "noise.seed": 4, "sim.t_final": 2.0})
    assert out["robot"]["overrides"] == {"m2": 2.5}
    assert out["initial"]["q"][2] == 0.3 and out["noise"] == {"seed": 4} and out["sim"]["t_final"] == 2.0
    assert "overrides" not in data["robot"] and "noise" not in data    # the original is untouched
    for values, match in [({"initial.q[9]": 1.0}, r"^field 'initial.q\[9\]': index 9 out of range$"),
                          ({"sim.t_final.x": 1}, r"^field 'sim.t_final.x': sim.t_final is not a table$"),
                          ({"initial.qq[0]": 1}, r"^field 'initial.qq\[0\]': the scenario has no initial.qq$"),
                          ({"controller.K1[0]": 1}, r"^field 'controller.K1\[0\]': controller.K1 is not an array$")]:
        with pytest.raises(ValueError, match=match):
            set_fields(data, values)


def test_unknown_table_is_the_validation_s_one_line_error():
    with pytest.raises(ValueError, match=r"foo: unknown key \(allowed: actuators, ") as exc:
        load_scenario("case1").with_overrides({"foo.bar": 1})
    assert "\n" not in str(exc.value)
    with pytest.raises(ValueError, match="controller.K1: expected a number"):
        load_scenario("case1").with_overrides({"controller.K1": "fast"})


def test_a_number_where_an_expression_is_becomes_that_constant_expression():
    data = load_scenario("case1-z1").data
    assert isinstance(data["reference"]["ee_z"], str)
    out = set_fields(data, {"reference.ee_z": 1.2, "controller.K1": 250})
    assert out["reference"]["ee_z"] == "1.2" and out["controller"]["K1"] == 250
    assert set_fields(data, {"reference.ee_z": 2})["reference"]["ee_z"] == "2.0"
    scn = load_scenario("case1-z1").with_overrides({"reference.ee_z": 1.2})
    assert scn.data["reference"]["ee_z"] == "1.2"


# ---------------------------------------------------------------------------- values
@pytest.mark.parametrize("text, value", [
    ("250", 250), ("-3", -3), ("2.5", 2.5), ("1e-3", 1e-3), ("1_000", 1000), ("true", True), ("false", False),
    ('"text"', "text"), ("'dls'", "dls"), ("dls", "dls"), ("RK4", "RK4"), ("True", "True"),
    ("[1, 2]", [1, 2]), ("[[1, 0], [0, 1]]", [[1, 0], [0, 1]]), ("{a = 1}", {"a": 1}), (" 7 ", 7),
])
def test_parse_value_reads_toml_and_bare_text(text, value):
    got = parse_value(text)
    assert got == value and type(got) is type(value)


@pytest.mark.parametrize("text", [".5", "1.", "05"])
def test_parse_value_refuses_numbers_toml_does_not_spell(text):
    with pytest.raises(ValueError, match="expected a TOML number such as 0.5"):
        parse_value(text)


@pytest.mark.parametrize("text, got", [("K1", "no '='"), ("=3", "no key"), ("controller.K1=", "no value"),
                                       ("a..b=1", "the key 'a..b'"), ("controller.K=.5", "'.5'")])
def test_parse_assignment_errors_are_one_line(text, got):
    with pytest.raises(ValueError, match=f"^override '{text}': expected .*got {got}$".replace("[", r"\[")):
        parse_assignment(text)


def test_parse_assignment_takes_indices():
    assert parse_assignment("initial.q[2]=0.3") == ("initial.q[2]", 0.3)
    assert parse_assignment("controller.inverse = pinv") == ("controller.inverse", "pinv")


# ---------------------------------------------------------------------------- one syntax everywhere
SETS = ["controller.K1=250", "initial.q[2]=0.3", "reference.ee_z=1.2", "robot.m2=2.5", "controller.inverse=pinv"]


def test_run_compare_sweep_and_with_overrides_agree():
    parser = build_parser()
    flags = [a for s in SETS for a in ("--set", s)]
    run = dict(parser.parse_args(["run", "case1-z1", *flags]).set)
    cmp_ = dict(parser.parse_args(["compare", "case1-z1", *flags]).set)
    sweep = dict(parser.parse_args(["sweep", "case1-z1", *flags]).set)
    item = parse_item("case1-z1@" + "@".join(SETS)).overrides
    assert run == cmp_ == sweep == item == {"controller.K1": 250, "initial.q[2]": 0.3, "reference.ee_z": 1.2,
                                            "robot.m2": 2.5, "controller.inverse": "pinv"}
    base = load_scenario("case1-z1")
    expected = base.with_overrides(run).data
    assert expected["robot"]["overrides"] == {"m2": 2.5} and expected["reference"]["ee_z"] == "1.2"
    assert SweepSpec("case1-z1", overrides=run).base_scenario().data == expected       # sweep --set
    assert apply_inputs(base.data, run) == expected                                    # a sweep run's inputs
    grid = {s.partition("=")[0]: parse_grid(s).values[0] for s in SETS}                # sweep --grid F=V
    assert base.with_overrides(grid).data == expected


def test_a_sweep_spec_loads_and_validates_its_scenario_once(monkeypatch):
    import mobman.scenarios as scenarios

    calls = []
    real = scenarios._validated
    monkeypatch.setattr(scenarios, "_validated", lambda *a, **k: calls.append(1) or real(*a, **k))
    spec = SweepSpec("case1-z1", grid=[parse_grid("controller.K=1,2")], overrides={"sim.t_final": 0.5})
    spec.base_scenario()
    spec.tasks()
    spec.base_scenario()
    assert len(calls) == 1                                  # the file with its overrides, once


# ---------------------------------------------------------------------------- mobman run --set
def test_cli_run_set_applies_before_the_run(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["run", "case1", "--set", "sim.t_final=0.2", "--set", "controller.K1=90", "--out", str(out),
               "--quiet"])
    assert rc == 0
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["scenario_data"]["sim"]["t_final"] == 0.2
    assert meta["scenario_data"]["controller"]["K1"] == 90
    assert json.loads((out / "metrics.json").read_text())


@pytest.mark.parametrize("argv, match", [
    (["--set", "sim.nope=1"], "sim.nope: unknown key"),
    (["--set", "foo.bar=1"], "foo: unknown key"),
    (["--set", "initial.q[9]=1"], "field 'initial.q[9]': index 9 out of range"),
    (["--set", "sim.t_final"], "expected KEY=VALUE"),
    (["--set", "sim.t_final=.5"], "expected a TOML number"),
])
def test_cli_run_bad_set_is_one_line_exit_2(argv, match, capsys, tmp_path):
    try:
        rc = main(["run", "case1", *argv, "--out", str(tmp_path / "o"), "--quiet"])
    except SystemExit as exc:   # argparse's own errors
        rc = exc.code
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert rc == 2
    assert len(err) == 1 and err[0].startswith("mobman: error:") and match in err[0], err
    assert not (tmp_path / "o").exists()


def test_none_removes_a_key():
    from mobman.scenarios import load_scenario

    scn = load_scenario("robust").with_overrides({"improved.bounds": None, "improved.sigma": 0.0})
    assert "bounds" not in scn.data["improved"] and scn.data["improved"]["sigma"] == 0.0
    scn.build("improved")
