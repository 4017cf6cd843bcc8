"""Per-process caches of what does not depend on sampled values (issue 11, item 6).

A sweep builds the same reference, the same model code and the same parameter-set checks
for every run; these are made once per process. The caches must give exactly what a fresh
computation gives, and never serve an entry to an input that differs.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import sympy

from mobman import expr, robots
from mobman.model.feasibility import check_reference
from mobman.model import Model
from mobman.model import model as model_module
from mobman.model import params
from mobman.reference import Reference

TIMES = (0.0, 0.1, 0.37, 1.0, 2.5, 7.3)


# ---------------------------------------------------------------------------- expressions
def _fresh(text: str, order: int = 2):
    """A function made without any cache: parse, differentiate and lambdify anew."""
    e = expr._parse(text.strip(), "x")
    out = [e]
    for _ in range(order):
        out.append(sympy.diff(out[-1], expr.T))
    return sympy.lambdify(expr.T, out, modules="math")


@pytest.mark.parametrize("text", ["0.1*t - 0.05*cos(t) + 1.05", "0.5 + 0.2*sin(pi/5*t)", "exp(-t)*t**2", "2"])
def test_compiled_reference_is_shared_and_bit_identical_to_a_fresh_one(text):
    f1 = expr.compile_derivatives(text, "reference.ee_x")
    f2 = expr.compile_derivatives(f"  {text} ", "reference.ee_y")   # same expression, another field
    assert f1 is f2
    fresh = _fresh(text)
    for t in TIMES:
        assert f1(t) == fresh(t)   # exactly, not approximately
    assert expr.compile_derivatives(text, "x", order=0) is not f1
    assert expr.compile_derivatives(text, "x", order=0)(0.37) == _fresh(text, 0)(0.37)


def test_a_changed_expression_gets_its_own_function():
    a = expr.compile_derivatives("0.5 + 0.2*sin(t)", "reference.ee_x")
    b = expr.compile_derivatives("0.5 + 0.2*sin(2*t)", "reference.ee_x")
    assert a is not b
    assert b(1.0) == _fresh("0.5 + 0.2*sin(2*t)")(1.0) != a(1.0)
    assert b(1.0)[1] == pytest.approx(0.4 * math.cos(2.0), rel=1e-15)


def test_derivatives_are_a_new_list_of_the_same_expressions():
    d1 = expr.derivatives("sin(3*t)", "reference.ee_z")
    d1.append("junk")
    d2 = expr.derivatives("sin(3*t)", "reference.ee_z")
    assert len(d2) == 3 and d2[2] == -9 * sympy.sin(3 * expr.T)


def test_errors_name_the_field_of_every_call():
    for field in ("reference.ee_x", "reference.zeta[1]"):
        with pytest.raises(ValueError, match=rf"^{re_escape(field)}: 'foo' is not allowed"):
            expr.compile_derivatives("foo + t", field)
        with pytest.raises(ValueError, match=rf"^{re_escape(field)}: 'foo' is not allowed"):
            expr.check_expression_span("foo + t", field, 1.0)


def re_escape(s: str) -> str:
    import re

    return re.escape(s)


@pytest.mark.parametrize("text,t_final", [("sqrt(2 - t)", 1.0), ("sqrt(2 - t)", 3.0), ("1/(t - 3)", 2.0),
                                          ("1/(t - 3)", 4.0), ("log(t)", 1.0), ("0.1*t", 5.0)])
def test_span_verdict_equals_the_uncached_check(text, t_final):
    def uncached(field):
        try:
            expr.check_span(_fresh(text), field, t_final)
        except ValueError as exc:
            return str(exc)
        return None

    for field in ("reference.ee_x", "reference.ee_z"):
        for _ in range(2):   # the second call is served from the cache
            try:
                expr.check_expression_span(text, field, t_final)
                got = None
            except ValueError as exc:
                got = str(exc)
            assert got == uncached(field)


def test_span_verdict_depends_on_the_span_and_the_text():
    expr.check_expression_span("sqrt(2 - t)", "reference.ee_x", 1.0)            # fine on [0, 1]
    with pytest.raises(ValueError, match=r"reference.ee_x: .*not be evaluated at t = 2.0\d* s"):
        expr.check_expression_span("sqrt(2 - t)", "reference.ee_x", 3.0)
    expr.check_expression_span("sqrt(4 - t)", "reference.ee_x", 3.0)            # another text: its own check
    with pytest.raises(ValueError, match="reference.ee_y"):
        Reference(ee_y="sqrt(2 - t)").check_span(3.0)
    Reference(ee_y="sqrt(2 - t)").check_span(1.0)


def test_reference_built_twice_evaluates_identically():
    data = {"x_dot": "0.1", "y_dot": "0", "ee_x": "0.1*t + 0.2*cos(t)", "ee_z": "0.5 + 0.1*sin(t)"}
    r1, r2 = Reference.from_dict(data), Reference.from_dict(dict(data, ee_z="0.5 + 0.1*sin(2*t)"))
    r3 = Reference.from_dict(data)
    for t in TIMES:
        a, c = r1(t), r3(t)
        for name in ("base_vel", "base_acc", "ee", "ee_vel", "ee_acc"):
            np.testing.assert_array_equal(getattr(a, name), getattr(c, name))
        assert r2(t).ee[2] == pytest.approx(0.5 + 0.1 * math.sin(2 * t), rel=1e-15)
    assert r2(1.0).ee[2] != r1(1.0).ee[2]


# ---------------------------------------------------------------------------- models
def test_models_of_one_geometry_share_their_generated_module_and_agree_with_a_fresh_import():
    a = Model(robots.get("thesis_5dof"))
    b = Model(robots.get("thesis_5dof", m2=3.3, I2=1.17))
    assert a.key == b.key and a._fn["mass_matrix"] is b._fn["mass_matrix"]
    from mobman.model import codegen

    fresh = codegen.load_module(codegen.module_path(b.key, "dyn"), "mobman_test_fresh_dyn")
    assert fresh.mass_matrix is not b._fn["mass_matrix"]
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(-2, 2, b.nq)
        np.testing.assert_array_equal(b.mass_matrix(q), fresh.mass_matrix(q, b.parameter_vector()))
    assert not np.array_equal(a.mass_matrix(q), b.mass_matrix(q))   # parameters are not shared


def test_another_geometry_gets_its_own_module():
    a = Model(robots.get("thesis_5dof"))
    c = Model(robots.get("thesis_5dof", l1=1.1))
    assert a.key != c.key and a._fn["ee_position"] is not c._fn["ee_position"]
    q = np.array([0.0, 0.0, 0.0, 0.3, 0.4])
    assert not np.array_equal(a.ee_position(q), c.ee_position(q))


def test_a_replaced_module_file_is_imported_again(tmp_path, monkeypatch):
    monkeypatch.setenv("MOBMAN_CACHE", str(tmp_path))
    a = Model(robots.get("thesis_5dof"))
    again = Model(robots.get("thesis_5dof", m1=2.0))
    assert again._fn["ee_position"] is a._fn["ee_position"]
    from mobman._io import atomic_write_text
    from mobman.model import codegen

    path = codegen.module_path(a.key, "kin")
    atomic_write_text(path, path.read_text())   # same text, a new file
    b = Model(robots.get("thesis_5dof"))
    assert b._fn["ee_position"] is not a._fn["ee_position"]
    q = np.array([0.1, -0.2, 0.3, 0.4, 0.5])
    np.testing.assert_array_equal(a.ee_position(q), b.ee_position(q))
    assert str(path) in model_module._MODULES


@pytest.mark.parametrize("name", ["thesis8", "thesis6", "minimal"])
def test_parameter_sets_equal_the_uncached_ones(name, monkeypatch):
    m = Model(robots.get("thesis_5dof", m_b=31.0, I2=0.8))
    cached = m.parameter_set(name)
    monkeypatch.setattr(params, "_REGRESSORS", {})   # nothing cached
    fresh = (params.minimal_set if name == "minimal" else lambda mm: params.named_set(mm, name))(
        m.with_parameters(m.parameter_vector()))
    assert cached.names == fresh.names
    np.testing.assert_array_equal(cached.T, fresh.T)
    np.testing.assert_array_equal(cached.Pi, fresh.Pi)


def test_cached_regressors_are_those_of_the_models_geometry():
    for robot in (robots.get("thesis_5dof"), robots.get("thesis_5dof", l2=0.7), robots.get("thesis_5dof", m2=9.0)):
        m = Model(robot)
        ys = params._regressors(m, 8, 7)
        direct = [m.regressor(*s) for s in params.random_states(m, 8, 7)]
        for y, d in zip(ys, direct):
            np.testing.assert_array_equal(y, d)
            assert not y.flags.writeable
    assert params._regressors(Model(robots.get("thesis_5dof", l2=0.7)), 8, 7) is not \
        params._regressors(Model(robots.get("thesis_5dof")), 8, 7)


def test_named_set_still_refuses_a_robot_without_the_structure(three_link_robot):
    with pytest.raises(ValueError, match="thesis8"):
        Model(three_link_robot).parameter_set("thesis8")


# ---------------------------------------------------------------------------- feasibility
def _case(name: str):
    from mobman.scenarios import load_scenario

    plant, _, ref, kw = load_scenario(name).build("seed")
    return plant, ref, kw["q0"], kw["t_final"]


def test_reference_check_is_served_only_for_the_same_inputs(monkeypatch):
    plant, ref, q0, tf = _case("case2")
    first = check_reference(plant, ref, q0, tf)
    assert first["status"] == "infeasible"
    first["warnings"].append("mutated by the caller")
    again = check_reference(plant.with_parameters(plant.parameter_vector() * 1.3), ref, q0, tf)
    monkeypatch.setattr("mobman.model.feasibility._CHECKS", {})
    fresh = check_reference(plant, ref, q0, tf)
    assert again == fresh and "mutated by the caller" not in again["warnings"]
    # a changed reference, start or span is checked anew
    near = Reference.from_dict(dict(ref.to_dict(), ee_x="2.0*cos(0.1*t)", ee_y="2.0*sin(0.1*t)"))
    assert check_reference(plant, near, q0, tf)["max_distance"] != fresh["max_distance"]
    q1 = np.array(q0, float)
    q1[0] += 0.5
    assert check_reference(plant, ref, q1, tf)["max_distance"] != fresh["max_distance"]
    assert check_reference(plant, ref, q0, tf / 2)["time_of_max_distance"] <= tf / 2
    longer = Model(robots.get("thesis_5dof", l2=1.5))   # another geometry: another reach
    assert check_reference(longer, ref, q0, tf)["reach"] != fresh["reach"]


def test_reference_check_logs_its_warnings_on_every_call(caplog):
    plant, ref, q0, tf = _case("case1")
    for _ in range(2):
        caplog.clear()
        with caplog.at_level("WARNING", logger="mobman.model.feasibility"):
            res = check_reference(plant, ref, q0, tf)
        assert res["warnings"] and [r.getMessage() for r in caplog.records] == \
            [f"reference: {w}" for w in res["warnings"]]


# ---------------------------------------------------------------------------- a sweep's run
@pytest.mark.slow   # compiles its loop into a cache of its own (about 12 s cold); the per-cache tests above run by default
def test_a_run_gives_the_same_row_with_cold_and_warm_caches(monkeypatch):
    from mobman.sweep import SweepSpec, parse_sample, run_task

    spec = SweepSpec("case1-z1", controller="improved", samples=[parse_sample("robot.m2*=uniform:0.7:1.3")],
                     n_samples=1, seed=4, overrides={"improved.sim.t_final": 0.3})
    scn = spec.base_scenario()
    task = dict(spec.tasks()[0], data=scn.data, source=scn.source, controller=spec.controller)
    warm = run_task(task)
    for mod, name in ((model_module, "_MODULES"), (params, "_REGRESSORS")):
        monkeypatch.setattr(mod, name, {})
    monkeypatch.setattr("mobman.model.feasibility._CHECKS", {})
    for f in (expr._parse_cached, expr._derivatives_cached, expr._compiled, expr._span_problem):
        f.cache_clear()
    cold = run_task(copy.deepcopy(task))
    assert warm["status"] == cold["status"] == "success"
    assert warm["metrics"] == cold["metrics"]
