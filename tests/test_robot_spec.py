"""RobotSpec: validation with named fields, exact TOML round trip, presets, DH import."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from conftest import three_link_robot
from mobman import Model
from mobman.robots.spec import DiffDriveBase, Link, RobotSpec, links_from_dh
from mobman.robots import li_ge_ming_2007, thesis_5dof

EYE = ((0.1, 0.0, 0.0), (0.0, 0.1, 0.0), (0.0, 0.0, 0.1))


def _base(**kw) -> DiffDriveBase:
    args = dict(wheel_radius=0.2, half_track=0.3, mass=10.0, yaw_inertia=0.5)
    args.update(kw)
    return DiffDriveBase(**args)


def _link(**kw) -> Link:
    args = dict(name="link1", mass=1.0, com=(0.0, 0.0, 0.1), inertia=EYE)
    args.update(kw)
    return Link(**args)


def odd_float_robot() -> RobotSpec:
    """A 3-link robot whose floats have no short decimal form (0.1 + 0.2, 1/3, pi/7...)."""
    x = 0.1 + 0.2                       # 0.30000000000000004
    third = 1.0 / 3.0
    base = DiffDriveBase(wheel_radius=x, half_track=third, mass=12.0 + x, yaw_inertia=math.pi / 7,
                         com=(x, -third, 1e-17), wheel_inertia=math.e / 100)
    inertia = ((0.05 + x / 10, 0.001 * third, -0.002), (0.001 * third, 0.06, 0.003 * x),
               (-0.002, 0.003 * x, 0.04 + 1e-13))
    links = (
        Link(name="a", mass=1.0 + x, com=(x, third, -x), inertia=inertia,
             origin_xyz=(0.0, x, 0.1), origin_rpy=(third, -x, math.pi / 9), axis=(0.0, 0.0, 1.0)),
        Link(name="b", mass=math.sqrt(2), com=(0.2, 0.0, 1 / 7), inertia=EYE,
             origin_xyz=(x, 0.0, third), origin_rpy=(0.0, 0.0, 0.0), axis=(1.0, 2.0, 3.0)),
        Link(name="c", mass=third, com=(0.1, 0.1, 0.1), inertia=inertia,
             origin_xyz=(0.3, 0.0, 0.0), axis=(0.0, -1.0, 0.0)),
    )
    return RobotSpec(name="odd floats", base=base, links=links, mount_xyz=(x, 0.0, third),
                     mount_rpy=(0.0, x, -third), ee_xyz=(x, x, x), gravity=9.81 + x)


# ------------------------------------------------------------- validation
@pytest.mark.parametrize(
    "kwargs, field, phrase",
    [
        (dict(mass=-1.0), "link 'link1'.mass", "positive"),
        (dict(mass=0.0), "link 'link1'.mass", "positive"),
        (dict(inertia=((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, -0.5))),
         "link 'link1'.inertia", "positive semi-definite"),
        (dict(inertia=((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 3.0))),
         "link 'link1'.inertia", "triangle inequality"),
        (dict(inertia=((1.0, 0.1, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))),
         "link 'link1'.inertia", "symmetric"),
        (dict(com=(0.0, float("nan"), 0.0)), "link 'link1'.com", "finite"),
        (dict(axis=(0.0, 0.0, 0.0)), "link 'link1'.axis", "non-zero"),
        (dict(inertia=((1.0, 0.0), (0.0, 1.0))), "link 'link1'.inertia", "3x3"),
    ],
)
def test_link_validation_names_field(kwargs, field, phrase):
    with pytest.raises(ValueError) as exc:
        _link(**kwargs)
    msg = str(exc.value)
    assert field in msg, msg
    assert phrase in msg, msg


def test_rotated_inertia_satisfying_triangle_is_accepted():
    # a valid principal inertia rotated into a non-diagonal tensor must not be rejected
    rng = np.random.default_rng(3)
    qmat, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    inertia = qmat @ np.diag([0.2, 0.3, 0.45]) @ qmat.T
    inertia = 0.5 * (inertia + inertia.T)
    link = _link(inertia=tuple(map(tuple, inertia)))
    assert np.allclose(link.inertia, inertia, rtol=0, atol=1e-15)


def test_axis_is_normalized():
    link = _link(axis=(0.0, 3.0, 4.0))
    assert link.axis == pytest.approx((0.0, 0.6, 0.8), abs=1e-15)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(mass=-2.0), "base.mass"),
        (dict(wheel_radius=0.0), "base.wheel_radius"),
        (dict(half_track=-0.1), "base.half_track"),
        (dict(yaw_inertia=-0.1), "base.yaw_inertia"),
        (dict(wheel_inertia=-1e-3), "base.wheel_inertia"),
        (dict(com=(0.0, float("inf"), 0.0)), "base.com"),
    ],
)
def test_base_validation_names_field(kwargs, field):
    with pytest.raises(ValueError, match=re.escape(field)):
        _base(**kwargs)


def test_zero_links_rejected():
    with pytest.raises(ValueError, match=r"links: expected at least 1 link"):
        RobotSpec(name="r", base=_base(), links=())


def test_robot_level_fields_named():
    with pytest.raises(ValueError) as exc:
        RobotSpec(name="r", base=_base(), links=(_link(), _link()), gravity=-9.81,
                  ee_xyz=(0.0, float("nan"), 0.0))
    msg = str(exc.value)
    assert "links[1].name" in msg and "duplicate" in msg, msg
    assert "gravity" in msg, msg
    assert "ee_xyz" in msg, msg


def _good_dict() -> dict:
    return odd_float_robot().to_dict()


def test_from_dict_reports_all_problems_at_once():
    d = _good_dict()
    d["links"][0]["mass"] = -1.0
    d["links"][2]["inertia"] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 5.0]]
    with pytest.raises(ValueError) as exc:
        RobotSpec.from_dict(d)
    msg = str(exc.value)
    assert "links[0].mass" in msg, msg
    assert "links[2].inertia" in msg and "triangle" in msg, msg
    assert "links[1]" not in msg, msg       # the good link is not blamed


def test_from_dict_reports_link_and_top_level_errors_together():
    d = _good_dict()
    d["links"][0]["mass"] = -1.0
    d["gravity"] = -9.81
    with pytest.raises(ValueError) as exc:
        RobotSpec.from_dict(d)
    msg = str(exc.value)
    assert "links[0].mass" in msg, msg
    assert "gravity" in msg, msg


def test_from_dict_reports_unknown_key_and_base_error_together():
    d = _good_dict()
    d["colour"] = "red"
    d["base"]["mass"] = -1.0
    with pytest.raises(ValueError) as exc:
        RobotSpec.from_dict(d)
    msg = str(exc.value)
    assert "colour: unknown key" in msg, msg
    assert "base.mass" in msg, msg


def test_from_dict_reports_base_and_link_errors_together():
    d = _good_dict()
    d["base"]["wheel_radius"] = 0.0
    d["links"][1]["com"] = [0.0, float("nan"), 0.0]
    with pytest.raises(ValueError) as exc:
        RobotSpec.from_dict(d)
    msg = str(exc.value)
    assert "base.wheel_radius" in msg and "links[1].com" in msg, msg


def test_from_dict_missing_key_named():
    d = _good_dict()
    del d["links"][1]["mass"]
    with pytest.raises(ValueError, match=re.escape("links[1].mass: missing required key")):
        RobotSpec.from_dict(d)


# ------------------------------------------------------------------ TOML
ROUND_TRIP = {"thesis_5dof": thesis_5dof, "li_ge_ming_2007": li_ge_ming_2007,
              "odd_floats": odd_float_robot, "three_link": three_link_robot}


@pytest.mark.parametrize("name", sorted(ROUND_TRIP))
def test_toml_round_trip_exact(name):
    robot = ROUND_TRIP[name]()
    text = robot.to_toml()
    back = RobotSpec.from_toml(text)
    assert back == robot
    assert back.digest() == robot.digest()
    assert back.to_toml() == text
    # the float that has no short decimal form survived bit for bit
    if name == "odd_floats":
        assert back.base.wheel_radius == 0.1 + 0.2
        assert back.links[1].axis == robot.links[1].axis


def test_toml_round_trip_preserves_defaults_and_types():
    robot = thesis_5dof()
    back = RobotSpec.from_toml(robot.to_toml())
    assert isinstance(back.links, tuple) and all(isinstance(l, Link) for l in back.links)
    assert isinstance(back.base, DiffDriveBase)
    assert isinstance(back.links[0].inertia, tuple) and isinstance(back.links[0].inertia[0], tuple)


def test_unknown_toml_key_top_level():
    text = thesis_5dof().to_toml()
    text = 'colour = "red"\n' + text
    with pytest.raises(ValueError, match=r"colour: unknown key"):
        RobotSpec.from_toml(text)


def test_unknown_toml_key_in_link_and_base():
    d = thesis_5dof().to_dict()
    d["links"][1]["friction"] = 0.3
    d["base"]["colour"] = "red"
    import tomli_w

    with pytest.raises(ValueError) as exc:
        RobotSpec.from_toml(tomli_w.dumps(d))
    msg = str(exc.value)
    assert "links[1].friction: unknown key" in msg, msg
    assert "base.colour: unknown key" in msg, msg


def test_invalid_toml_syntax_is_value_error():
    with pytest.raises(ValueError, match="invalid TOML"):
        RobotSpec.from_toml("name = [unclosed")


def test_save_load(tmp_path):
    robot = odd_float_robot()
    path = tmp_path / "sub" / "robot.toml"
    path.parent.mkdir()
    robot.save(path)
    assert path.read_text() == robot.to_toml()
    assert RobotSpec.load(path) == robot
    robot2 = thesis_5dof(m2=4.5)
    robot2.save(str(path))        # overwrite, str path
    assert RobotSpec.load(str(path)) == robot2


# --------------------------------------------------------------- presets
def test_thesis_overrides_applied():
    r = thesis_5dof(m_b=40.0, m2=5.0, lc2=0.7, l1=1.5, l2=1.2, I2=0.3, R=0.25, D=0.6, g=0.0)
    assert r.base.mass == 40.0
    assert r.base.wheel_radius == 0.25 and r.base.half_track == 0.6
    assert r.links[1].mass == 5.0
    assert r.links[1].com == (0.7, 0.0, 0.0)
    assert r.links[1].inertia == ((0.3, 0.0, 0.0), (0.0, 0.3, 0.0), (0.0, 0.0, 0.3))
    assert r.links[1].origin_xyz == (0.0, 0.0, 1.5)
    assert r.links[0].com == (0.0, 0.0, 0.75)
    assert r.ee_xyz == (1.2, 0.0, 0.0)
    assert r.gravity == 0.0
    # untouched defaults
    d = thesis_5dof()
    assert r.links[0].mass == d.links[0].mass == 3.0
    assert r.base.yaw_inertia == d.base.yaw_inertia == 1.0


def test_thesis_unknown_override_rejected():
    with pytest.raises(ValueError, match=r"unknown override.*\bmass\b"):
        thesis_5dof(mass=3.0)


def test_thesis_invalid_override_value_rejected():
    with pytest.raises(ValueError, match=re.escape("link 'link2'.mass")):
        thesis_5dof(m2=-1.0)


# -------------------------------------------------------------------- DH
def _rz(t):
    c, s = math.cos(t), math.sin(t)
    m = np.eye(4)
    m[:2, :2] = [[c, -s], [s, c]]
    return m


def _rx(t):
    c, s = math.cos(t), math.sin(t)
    m = np.eye(4)
    m[1:3, 1:3] = [[c, -s], [s, c]]
    return m


def _tr(x, y, z):
    m = np.eye(4)
    m[:3, 3] = [x, y, z]
    return m


DH_ROWS = [
    dict(a=0.0, alpha=0.0, d=0.4, offset=0.3),
    dict(a=0.15, alpha=-math.pi / 2, d=0.05, offset=-0.4),
    dict(a=0.5, alpha=0.7, d=-0.1, offset=1.1),
]


def _dh_rows():
    rows = []
    for i, r in enumerate(DH_ROWS):
        rows.append(dict(r, name=f"l{i + 1}", mass=1.0 + i, com=(0.1, -0.02 * i, 0.03),
                         inertia=((0.02, 0.001, 0.0), (0.001, 0.03, 0.0), (0.0, 0.0, 0.025))))
    return rows


def _dh_fk(angles, convention, tool):
    t = np.eye(4)
    for r, th in zip(DH_ROWS, angles):
        th = th + r["offset"]
        if convention == "modified":
            t = t @ _rx(r["alpha"]) @ _tr(r["a"], 0, 0) @ _rz(th) @ _tr(0, 0, r["d"])
        else:
            t = t @ _rz(th) @ _tr(0, 0, r["d"]) @ _tr(r["a"], 0, 0) @ _rx(r["alpha"])
    return (t @ np.append(tool, 1.0))[:3]


@pytest.mark.parametrize("convention", ["modified", "standard"])
def test_links_from_dh_matches_direct_product(convention):
    from mobman.model.derive import rpy_matrix

    rng = np.random.default_rng(11 if convention == "modified" else 12)
    tool = np.array([0.07, -0.03, 0.11])        # a point in the last DH frame
    links, ee_xyz, ee_rpy = links_from_dh(_dh_rows(), convention=convention)
    if convention == "modified":
        assert ee_xyz == (0.0, 0.0, 0.0) and ee_rpy == (0.0, 0.0, 0.0)
    ee = np.asarray(ee_xyz) + rpy_matrix(*ee_rpy) @ tool      # the tool point in the last link frame
    robot = RobotSpec(name=f"dh_{convention}", base=_base(), links=links, ee_xyz=tuple(ee))
    model = Model(robot)
    for _ in range(10):
        angles = rng.uniform(-np.pi, np.pi, 3)
        got = model.ee_position(np.concatenate([[0.0, 0.0, 0.0], angles]))
        np.testing.assert_allclose(got, _dh_fk(angles, convention, tool), rtol=0, atol=1e-12)
    # with the base moved and turned the arm moves rigidly with it
    x, y, th = 0.7, -1.3, 0.9
    angles = rng.uniform(-np.pi, np.pi, 3)
    world = _tr(x, y, 0) @ _rz(th) @ np.append(_dh_fk(angles, convention, tool), 1.0)
    np.testing.assert_allclose(model.ee_position(np.concatenate([[x, y, th], angles])), world[:3],
                               rtol=0, atol=1e-12)


def test_links_from_dh_rejects_unknown_convention():
    with pytest.raises(ValueError, match="convention"):
        links_from_dh(_dh_rows(), convention="craig")


# ---------------------------------------------------------------- joint and actuator limits
def test_limits_are_checked_every_problem_at_once_with_its_field():
    with pytest.raises(ValueError) as exc:
        RobotSpec.from_dict({
            "name": "r", "base": {"wheel_radius": 0.2, "half_track": 0.3, "mass": 10.0, "yaw_inertia": 0.5,
                                  "wheel_effort_limit": 0.0},
            "links": [{"name": "a", "mass": 1.0, "com": [0, 0, 0], "inertia": [list(r) for r in EYE],
                       "position_limits": [1.0, -1.0], "effort_limit": -5.0},
                      {"name": "b", "mass": 1.0, "com": [0, 0, 0], "inertia": [list(r) for r in EYE],
                       "position_limits": [0.0], "velocity_limit": float("inf")}]})
    msg = str(exc.value)
    for part in ("base.wheel_effort_limit: expected a positive number, got 0.0",
                 "links[0].position_limits: expected lower < upper, got [1.0, -1.0]",
                 "links[0].effort_limit: expected a positive number, got -5.0",
                 "links[1].position_limits: expected [lower, upper], got [0.0]",
                 "links[1].velocity_limit: expected a finite number, got inf"):
        assert part in msg, (part, msg)


def test_limits_round_trip_and_come_out_in_actuator_order():
    base = _base(wheel_effort_limit=6.0, wheel_velocity_limit=10.0)
    links = (_link(name="a", position_limits=(-1.5, 2.0), effort_limit=40.0),
             _link(name="b", joint="prismatic", position_limits=(0.0, 0.35), velocity_limit=0.07),
             _link(name="c"))
    spec = RobotSpec(name="lim", base=base, links=links)
    assert RobotSpec.from_toml(spec.to_toml()) == spec
    np.testing.assert_array_equal(spec.effort_limits(), [6.0, 6.0, 40.0, np.inf, np.inf])
    np.testing.assert_array_equal(spec.velocity_limits(), [10.0, 10.0, np.inf, 0.07, np.inf])
    np.testing.assert_array_equal(spec.position_limits(), [[-1.5, 2.0], [0.0, 0.35], [-np.inf, np.inf]])
    # a robot without limits writes none (its digest, and TOML files written before, unchanged)
    plain = thesis_5dof()
    assert "limit" not in plain.to_toml()
    assert np.all(np.isinf(plain.effort_limits())) and np.all(np.isinf(plain.position_limits()))
