"""The expression language of mobman.expr: what it accepts equals sympy's reading of the same
text, what it refuses never runs, and every refusal names the field in one line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import sympy

from mobman import expr
from mobman.reference import Reference
from mobman.sim.effects import Disturbance

VALID = ["0.1 + 0.05*sin(t)", "0.1*t - 0.05*cos(t) + 0.05 + 1", "2", "pi/2 + sin(t)", "pi/4*(1 - cos(t))",
         "2*(pi/10)*cos(pi/10*t)", "1 - cos(pi/10*t)", "5*sin(0.3*t + 1)", "-5*cos(0.4*t)", "sqrt(1 + t**2)",
         "exp(-t)*tan(0.1*t)", "atan2(sin(t), 2 + cos(t))", "log(2 + t) + asin(0.1*sin(t)) + acos(0.2)",
         "sinh(0.1*t) + cosh(0.1*t) - tanh(t) + atan(t)", "1e-3*t**3", "+t - -t", "t/3/2"]


@pytest.mark.parametrize("text", VALID)
def test_valid_expressions_equal_sympys_reading(text):
    t = sympy.Symbol("t", real=True)
    trusted = sympy.sympify(text, locals={"t": t})   # our own test strings: safe to sympify here
    e = expr.parse(text, "reference.ee_x")
    assert e.free_symbols <= {expr.T}
    for tv in (0.0, 0.37, 2.5, 11.0):
        assert float(e.subs(expr.T, tv)) == pytest.approx(float(trusted.subs(t, tv)), rel=1e-14, abs=1e-14)


def test_derivatives_match_finite_differences():
    f = expr.compile_derivatives("0.3*sin(2*t) + exp(-0.5*t)*t**2", "reference.ee_x")
    h = 1e-5
    for tv in (0.2, 1.0, 3.3):
        v, d1, d2 = f(tv)
        assert d1 == pytest.approx((f(tv + h)[0] - f(tv - h)[0]) / (2 * h), rel=1e-8)
        assert d2 == pytest.approx((f(tv + h)[1] - f(tv - h)[1]) / (2 * h), rel=1e-7)


PAYLOADS = [
    "__import__('os').system('touch {canary}')",
    "__import__(\"os\").system(\"touch {canary}\")",
    "exec(\"open('{canary}', 'w')\")",
    "eval(\"open('{canary}', 'w')\")",
    "open('{canary}', 'w')",
    "getattr(__import__('os'), 'system')('touch {canary}')",
    "().__class__.__bases__[0].__subclasses__()",
    "t.__class__",
    "Symbol('t').__class__",
    "sympify(\"__import__('os').system('touch {canary}')\")",
    "Function('system')(t)",
    "lambda: open('{canary}', 'w')",
    "[open('{canary}', 'w') for _ in t]",
    "sin.__globals__",
    "system(t)",
]


@pytest.mark.parametrize("payload", PAYLOADS)
def test_code_never_runs(payload, tmp_path):
    canary = tmp_path / "pwned.txt"
    text = payload.format(canary=canary)
    with pytest.raises(ValueError) as info:
        expr.parse(text, "reference.ee_z")
    msg = str(info.value)
    assert msg.startswith("reference.ee_z: ") and "\n" not in msg
    with pytest.raises(ValueError):
        Reference(ee_z=text)
    with pytest.raises(ValueError):
        Disturbance((text,))
    assert not canary.exists()


@pytest.mark.parametrize("text, needle", [
    ("True", "not allowed"), ("[t, 1]", "'['"), ("t == 1", "'='"), ("foo(t)", "'foo'"),
    ("Integral(t, t)", "'Integral'"), ("Abs(t)", "'Abs'"), ("Max(t, 0.01)", "'Max'"),
    ("DiracDelta(t)", "'DiracDelta'"), ("I", "'I'"), ("sqrt(-1)", "not real"), ("(-1)**0.5", "not real"),
    ("10**10**10", "overflows"), ("9" * 401, "too large"), ("1e400", "too large"), ("t +", "cannot parse"),
    ("", "empty"), ("   ", "empty"), ("x", "'x'"), ("sin", "function"), ("sin(t, t)", "1 argument"),
    ("atan2(t)", "2 arguments"), ("sin(x=t)", "'='"), ("1/0", "division by zero"),
    ("(" * 5000 + "t" + ")" * 5000, "at most 2000"), ("+".join(["sin(t)"] * 20000), "at most 2000"),
    ("+".join(["t"] * 300), "too large"), ("sin(" * 60 + "t" + ")" * 60, "nested"), ("t % 2", "'%'"),
    ("t.real", "attribute"), ("\u00e9t\u00e9", "not allowed"), ("t if t else 1", "not allowed"),
])
def test_refusals_name_field_and_piece(text, needle):
    with pytest.raises(ValueError) as info:
        expr.parse(text, "disturbance.torque[1]")
    msg = str(info.value)
    assert msg.startswith("disturbance.torque[1]: ") and "\n" not in msg, msg
    assert needle in msg, msg


@pytest.mark.parametrize("value", [True, [1, 2], {"a": 1}, b"t", float("nan"), float("inf"), 10**401])
def test_non_expression_values(value):
    with pytest.raises(ValueError, match=r"^reference\.ee_x: "):
        Reference(ee_x=value)


def test_numbers_are_expressions():
    r = Reference(ee_z=2, ee_x=0.5)
    s = r(1.0)
    assert s.ee[2] == 2.0 and s.ee[0] == 0.5 and s.ee_vel[2] == 0.0


@pytest.mark.parametrize("text, t_final, where", [
    ("1/t", 1.0, "t = 0 s"), ("sqrt(-1 - t)", 1.0, "t = 0 s"), ("log(t - 0.5)", 1.0, "t = 0 s"),
    ("exp(100000*t)", 1.0, "overflow"), ("sqrt(2 - t)", 4.0, "t = 2 s"), ("exp(1000)", 1.0, "overflow"),
    ("t**t", 1.0, "t = 0 s"), ("1/(t - 0.5)", 1.0, "t = 0.5 s"),
    ("+".join(["sin(t)"] * 60) + " + 1/(t - 1)", 2.0, "t = 1 s"),
])
def test_span_check_refuses_non_finite(text, t_final, where):
    r = Reference(ee_x=text)           # parses: the problem is on the run's span
    with pytest.raises(ValueError) as info:
        r.check_span(t_final)
    assert str(info.value).startswith("reference.ee_x: ") and where in str(info.value), str(info.value)


def test_span_check_accepts_finite_and_disturbance_checked():
    Reference(ee_x="sqrt(2 - t)").check_span(1.9)
    with pytest.raises(ValueError, match=r"^disturbance\.torque\[0\]: .*t = 0 s"):
        Disturbance(("1/t", "0")).check_span(1.0)


def test_fast_path_source_has_no_user_text(tmp_path):
    """The compiled loop's reference lines are printed from the parsed expression."""
    from mobman.fast.glue import _texpr

    src = _texpr("0.5*sin(2*t) + pi")
    assert "math.sin" in src and "math.pi" in src
    with pytest.raises(ValueError):
        _texpr("__import__('os').system('touch x')")
    assert not Path("x").exists()


def test_constants_fold_in_floating_point_and_stay_bounded():
    e = expr.parse("(9**9)**9", "f")
    assert isinstance(e, sympy.Float) and float(e) == pytest.approx(9.0 ** 81, rel=1e-15)
    with pytest.raises(ValueError, match="too large"):
        expr.parse("((9**9)**9)**3", "f")
    assert float(expr.parse("2**10", "f")) == 1024.0
    assert np.isclose(float(expr.parse("0.05 + 1", "f")), 1.05)


@pytest.mark.parametrize("text, needle", [
    ("__import__(chr(111)+chr(115)).system(chr(108)+chr(115))", "attribute access ('.system')"),
    ("(lambda)(t)", "cannot parse"), ("sin(t)(t)", "calling an expression"),
])
def test_call_refusals_say_what(text, needle):
    with pytest.raises(ValueError) as info:
        expr.parse(text, "reference.ee_z")
    assert needle in str(info.value), str(info.value)
