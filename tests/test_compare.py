"""``mobman compare``: items, overrides, the metrics table, overlays and the ERRATA M4 comparison."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from mobman.cli import main
from mobman.metrics.compare import ItemSpec, m4_items, parse_assignment, parse_item, parse_value, resolve
from mobman.runner import run_scenario
from mobman.scenarios import load_scenario


def one_line_error(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, f"expected one line on stderr, got:\n{err}"
    assert lines[0].startswith("mobman: error:"), lines[0]
    return lines[0]


@pytest.mark.parametrize("text,value", [("250", 250), ("0.3", 0.3), ("[1, 2.5]", [1, 2.5]), ("true", True),
                                        ('"dls"', "dls"), ("dls", "dls"), ("1e-3", 1e-3)])
def test_parse_value(text, value):
    assert parse_value(text) == value


def test_parse_assignment_and_item():
    assert parse_assignment("controller.K1=250") == ("controller.K1", 250)
    assert parse_assignment("sim.method=RK4") == ("sim.method", "RK4")
    for bad in ("K1", "=3", "controller.K1=", "a..b=1", "1a=2"):
        with pytest.raises(ValueError, match="KEY=VALUE"):
            parse_assignment(bad)
    spec = parse_item("case1@controller.K1=250@sim.t_final=0.5")
    assert spec.target == "case1" and spec.overrides == {"controller.K1": 250, "sim.t_final": 0.5}
    assert spec.name() == "case1 [controller.K1=250, sim.t_final=0.5]"
    assert parse_item("case1").overrides == {}
    imp = parse_item("case1@improved@sim.t_final=1")
    assert imp.controller == "improved" and imp.overrides == {"sim.t_final": 1}
    assert imp.name() == "case1 (improved) [sim.t_final=1]"


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cmp_run")
    run_scenario(load_scenario("case1").with_overrides({"sim.t_final": 0.4}), folder, figures=False)
    return folder


def test_cli_compare_scenario_against_its_variant_and_a_saved_run(saved_run, tmp_path, capsys):
    out = tmp_path / "cmp"
    code = main(["compare", "case1", str(saved_run), "--set", "controller.K1=250", "--set-all", "sim.t_final=0.4",
                 "--out", str(out)])
    assert code == 0
    printed = capsys.readouterr().out
    assert "| case1 [controller.K1=250] |" in printed
    rows = list(csv.DictReader((out / "comparison.csv").open()))
    assert [r["run"] for r in rows] == ["case1", "case1 [controller.K1=250]", saved_run.name]
    # the saved run is case1 for 0.4 s: the same as the first item
    assert float(rows[0]["EE err final [m]"]) == pytest.approx(float(rows[2]["EE err final [m]"]), rel=1e-9)
    assert float(rows[0]["torque peak [N m]"]) != pytest.approx(float(rows[1]["torque peak [N m]"]), rel=1e-6)
    md = (out / "comparison.md").read_text()
    assert md.count("\n| ") == 4  # header and three rows
    for name in ("ee_error", "base_velocity_error", "eta_error", "xy_path", "torques"):
        assert (out / f"compare_{name}.png").stat().st_size > 1000, name
    assert (out / "runs" / "case1_controller.K1=250" / "result.npz").is_file()


def test_m4_items_describe_the_comparison():
    specs = m4_items()
    labels = [s.name() for s in specs]
    assert labels == ["adaptive, p_hat(0) = 0", "adaptive, p_hat(0) exact", "adaptive, p_hat(0) +30 %",
                      "model-based (known parameters), exact", "model-based (known parameters), +30 %",
                      "chapter-4 computed torque on mbc-5dof, exact", "chapter-4 computed torque on mbc-5dof, +30 %"]
    known = [s for s in specs if s.scenario is not None]
    assert [s.scenario.data["controller"]["kind"] for s in known] == ["backstepping_known"] * 2
    assert [s.scenario.data["controller"]["mismatch"] for s in known] == [0.0, 0.3]
    seed = load_scenario("case1").data
    for s in known:  # same robot, reference, initial state, kinematic level and K1 as case 1
        for key in ("robot", "reference", "initial", "sim"):
            assert s.scenario.data[key] == seed[key]
        for key in ("rows", "inverse", "damping", "K", "K1"):
            assert s.scenario.data["controller"][key] == seed["controller"][key]
    p0 = np.array(specs[2].overrides["controller.p_hat0"])
    np.testing.assert_allclose(p0, 1.3 * np.array(specs[1].overrides["controller.p_hat0"]))


@pytest.mark.slow   # a loop of its own (about 7 s of compilation on a cold cache)
def test_m4_exact_adaptive_start_equals_the_known_parameter_torque():
    """With p_hat(0) = p, the adaptive torque Y p_hat - K1 e is the known-parameter torque at t = 0."""
    specs = m4_items()
    exact_adaptive, exact_known = specs[1], specs[3]
    a = resolve(exact_adaptive, None, common={"sim.t_final": 0.02, "sim.dt": 0.01})
    k = resolve(exact_known, None, common={"sim.t_final": 0.02, "sim.dt": 0.01})
    np.testing.assert_allclose(a.result.tau[0], k.result.tau[0], rtol=1e-9, atol=1e-9)


@pytest.mark.slow     # 23 s: seven runs of six structures compiled (test_compare's API tests cover the table)
def test_cli_compare_m4_short(tmp_path, capsys):
    out = tmp_path / "m4"
    assert main(["compare", "--m4", "--set-all", "sim.t_final=0.3", "--out", str(out), "--quiet"]) == 0
    assert capsys.readouterr().out == ""
    rows = {r["run"]: r for r in csv.DictReader((out / "comparison.csv").open())}
    assert len(rows) == 7
    md = (out / "comparison.md").read_text()
    assert "ERRATA M4" in md and "KnownParameterController" in md
    # the exact model tracks the commanded velocity far better than estimates starting at zero
    ek = float(rows["model-based (known parameters), exact"]["eta err final"])
    ea = float(rows["adaptive, p_hat(0) = 0"]["eta err final"])
    assert ek < 0.1 * ea
    assert rows["chapter-4 computed torque on mbc-5dof, exact"]["zeta err final"] != ""
    assert (out / "compare_zeta_error.png").is_file()


@pytest.mark.parametrize("argv,needle", [
    (["compare"], "at least one"),
    (["compare", "no_such_case"], "no_such_case"),
    (["compare", "case1@nosuch.K1=3"], "nosuch"),
    (["compare", "case1@controller.K9=3"], "K9"),
    (["compare", "case1", "--set", "controller.K9=3"], "K9"),
    (["compare", "{empty}"], "not a run folder"),
    (["compare", "{run}@controller.K1=3"], "overrides apply to scenarios"),
    (["compare", "{run}", "--set", "controller.K1=3"], "--set"),
    (["compare", "case1", "--m4-base", "mbc", "--m4"], "adaptive"),
    (["compare", "mbc@improved"], "no end-effector reference"),
    (["compare", "{run}@improved"], "overrides apply to scenarios"),
])
def test_cli_compare_bad_arguments_return_2(argv, needle, saved_run, tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    subst = {"empty": str(tmp_path / "empty"), "run": str(saved_run)}
    assert main([a.format(**subst) for a in argv] + ["--out", str(tmp_path / "o")]) == 2
    assert needle in one_line_error(capsys.readouterr().err)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("argv,needle", [
    (["compare", "case1", "--set", "K1"], "KEY=VALUE"),
    (["compare", "case1", "--set-all", "=1"], "KEY=VALUE"),
    (["compare", "case1", "--bogus"], "--bogus"),
])
def test_cli_compare_bad_syntax_exit_2(argv, needle, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert needle in one_line_error(capsys.readouterr().err)


def test_item_spec_label_of_a_toml_path(tmp_path):
    assert ItemSpec(str(tmp_path / "my_case.toml"), {"sim.dt": 0.02}).name() == "my_case [sim.dt=0.02]"
