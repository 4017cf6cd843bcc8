"""Structural properties of the generated model, each checked against an independent computation.

Robots: the thesis robot, the Li-Ge-Ming robot (wheel inertia, mount offset) and an
irregular 3-link robot (mount offset and rotation, off-axis CoMs, non-diagonal inertias,
joint axes z/y/x, joint origin rotations, base CoM offset, wheel inertia), each in both
velocity forms. Derivatives are checked by central finite differences with step 1e-6.
"""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from conftest import three_link_robot
from mobman import Model
from mobman.model.params import random_states
from mobman.robots import li_ge_ming_2007, thesis_5dof

ROBOTS = {"thesis_5dof": thesis_5dof, "li_ge_ming_2007": li_ge_ming_2007, "three_link": three_link_robot}
CASES = [(r, v) for r in ROBOTS for v in ("wheels", "vw")]
IDS = [f"{r}-{v}" for r, v in CASES]
STEP = 1e-6
FD_RTOL = 1e-6
_MODELS: dict = {}


def get_model(robot: str, velocities: str) -> Model:
    key = (robot, velocities)
    if key not in _MODELS:
        _MODELS[key] = Model(ROBOTS[robot](), velocities=velocities)
    return _MODELS[key]


@pytest.fixture(params=CASES, ids=IDS)
def model(request) -> Model:
    return get_model(*request.param)


def _seed(model: Model, salt: int) -> np.random.Generator:
    return np.random.default_rng([zlib.crc32(f"{model.robot.name}/{model.velocities}".encode()), salt])


def _state(model: Model, rng: np.random.Generator):
    q = rng.uniform(-np.pi, np.pi, model.nq)
    q[:2] = rng.uniform(-3, 3, 2)
    return q, rng.normal(size=model.n_eta)


def fd(f, x: np.ndarray, direction: np.ndarray, h: float = STEP) -> np.ndarray:
    """Central difference of f along direction at x."""
    return (np.asarray(f(x + h * direction)) - np.asarray(f(x - h * direction))) / (2 * h)


def assert_rel(got, want, rtol: float, what: str = "", scale: float | None = None) -> None:
    got, want = np.asarray(got, float), np.asarray(want, float)
    assert got.shape == want.shape, f"{what}: shape {got.shape} != {want.shape}"
    s = max(1.0, float(np.linalg.norm(want))) if scale is None else max(scale, 1e-300)
    err = float(np.linalg.norm(got - want))
    assert err <= rtol * s, f"{what}: |got - want| = {err:.3e} > {rtol:.1e} * {s:.3e}\ngot={got}\nwant={want}"


# ------------------------------------------------------------ inertia
def test_mass_matrices_spd(model):
    rng = _seed(model, 1)
    for _ in range(50):
        q, eta = _state(model, rng)
        m = model.mass_matrix(q)
        assert np.max(np.abs(m - m.T)) <= 1e-12 * np.max(np.abs(m))
        assert np.linalg.eigvalsh(m)[0] > 1e-9 * np.linalg.norm(m)
        mbar = model.reduced_dynamics(q, eta)[0]
        assert np.max(np.abs(mbar - mbar.T)) <= 1e-12 * np.max(np.abs(mbar))
        assert np.linalg.eigvalsh(mbar)[0] > 1e-9 * np.linalg.norm(mbar)


def test_mass_matrix_independent_of_velocity_form():
    for robot in ROBOTS:
        mw, mv = get_model(robot, "wheels"), get_model(robot, "vw")
        rng = np.random.default_rng(5)
        for _ in range(5):
            q, _ = _state(mw, rng)
            np.testing.assert_allclose(mw.mass_matrix(q), mv.mass_matrix(q), rtol=1e-13, atol=1e-13)
            np.testing.assert_allclose(mw.gravity(q), mv.gravity(q), rtol=1e-13, atol=1e-13)


def test_wheel_inertia_enters_mbar_exactly(model):
    """Mbar - H^T M H is Iw times the wheels' rate map squared (wheel KE = 1/2 Iw |phi_dot|^2)."""
    rng = _seed(model, 2)
    q, eta = _state(model, rng)
    h = model.constraint_basis(q)
    mbar = model.reduced_dynamics(q, eta)[0]
    iw = model.robot.base.wheel_inertia
    R, D = model.robot.base.wheel_radius, model.robot.base.half_track
    xd, yd, w = h[:3] @ eta
    v = xd * np.cos(q[2]) + yd * np.sin(q[2])                    # forward speed of the axle midpoint
    phi = np.array([(v + D * w) / R, (v - D * w) / R])           # wheel rates from (v, omega)
    assert_rel(0.5 * eta @ (mbar - h.T @ model.mass_matrix(q) @ h) @ eta, 0.5 * iw * phi @ phi, 1e-12,
               "wheel kinetic energy")


# ------------------------------------------------------- skew symmetry
def test_reduced_skew_symmetry(model):
    rng = _seed(model, 3)
    for _ in range(10):
        q, eta = _state(model, rng)
        qd = model.constraint_basis(q) @ eta
        mbar_dot = fd(lambda x: model.reduced_dynamics(x, eta)[0], q, qd)
        cbar = model.reduced_dynamics(q, eta)[1]
        s = mbar_dot - 2 * cbar
        scale = np.linalg.norm(mbar_dot) + 2 * np.linalg.norm(cbar)
        assert scale > 1e-3
        assert_rel(s + s.T, np.zeros_like(s), FD_RTOL, "Mbar_dot - 2 Cbar symmetric part", scale)


def test_q_space_skew_symmetry(model):
    rng = _seed(model, 4)
    for _ in range(10):
        q, _ = _state(model, rng)
        qd = rng.normal(size=model.nq)          # unconstrained: the identity holds for any qd
        m_dot = fd(model.mass_matrix, q, qd)
        c = model.coriolis_matrix(q, qd)
        s = m_dot - 2 * c
        scale = np.linalg.norm(m_dot) + 2 * np.linalg.norm(c)
        assert_rel(s + s.T, np.zeros_like(s), FD_RTOL, "M_dot - 2 C symmetric part", scale)


def test_coriolis_is_lagrangian_term(model):
    """C qd = d/dt(dT/dqd) - dT/dq - M qdd = M_dot qd - 1/2 d/dq (qd^T M qd)."""
    rng = _seed(model, 5)
    for _ in range(10):
        q, _ = _state(model, rng)
        qd = rng.normal(size=model.nq)
        m_dot = fd(model.mass_matrix, q, qd)
        grad = np.array([fd(lambda x: qd @ model.mass_matrix(x) @ qd, q, e) for e in np.eye(model.nq)])
        want = m_dot @ qd - 0.5 * grad
        assert_rel(model.coriolis_matrix(q, qd) @ qd, want, FD_RTOL, "C qd")


def test_coriolis_linear_in_velocity(model):
    rng = _seed(model, 6)
    q, _ = _state(model, rng)
    a, b = rng.normal(size=model.nq), rng.normal(size=model.nq)
    c = model.coriolis_matrix
    assert_rel(c(q, 2.0 * a - 3.0 * b), 2.0 * c(q, a) - 3.0 * c(q, b), 1e-12, "C linear in qd")


def test_gravity_is_potential_gradient(model):
    rng = _seed(model, 7)
    for _ in range(10):
        q, _ = _state(model, rng)
        want = np.array([fd(model.potential_energy, q, e) for e in np.eye(model.nq)])
        g = model.gravity(q)
        assert np.linalg.norm(g) > 1e-3        # the check is not trivially 0 == 0
        assert_rel(g, want, FD_RTOL, "G")
        assert np.max(np.abs(g[:3])) < 1e-12     # the base moves and turns horizontally


# ----------------------------------------------------------- regressor
def _check_regressor(model: Model, parameter_set: str, theta: np.ndarray, p_std: np.ndarray | None,
                     rng: np.random.Generator, n: int = 10) -> None:
    for _ in range(n):
        q, eta = _state(model, rng)
        er, erd = rng.normal(size=model.n_eta), rng.normal(size=model.n_eta)
        assert np.linalg.norm(er - eta) > 1e-3
        mbar, cbar, gbar = model.reduced_dynamics(q, eta, p_std)
        want = mbar @ erd + cbar @ er + gbar
        y = model.regressor(q, eta, er, erd, parameter_set=parameter_set)
        assert y.shape == (model.n_eta, theta.size)
        assert_rel(y @ theta, want, 1e-10, f"Y p ({parameter_set})")


def test_regressor_standard(model):
    rng = _seed(model, 8)
    _check_regressor(model, "standard", model.parameter_vector(), None, rng)
    # Y does not depend on p: the identity holds for any parameter vector
    p = model.parameter_vector() * rng.uniform(0.5, 1.5, model.n_p)
    _check_regressor(model, "standard", p, p, rng, n=3)


def test_regressor_minimal(model):
    rng = _seed(model, 9)
    theta = model.parameter_vector("minimal")
    assert theta.size == model.parameter_set("minimal").size
    _check_regressor(model, "minimal", theta, None, rng)
    # the minimal set describes any standard vector, not just the robot's own
    p = model.parameter_vector() * rng.uniform(0.5, 1.5, model.n_p) + 0.01 * rng.normal(size=model.n_p)
    _check_regressor(model, "minimal", model.parameter_set("minimal").from_standard(p), p, rng, n=3)


@pytest.mark.parametrize("velocities", ["wheels", "vw"])
@pytest.mark.parametrize("name, size", [("thesis6", 6), ("thesis8", 8)])
def test_regressor_thesis_sets(name, size, velocities):
    model = get_model("thesis_5dof", velocities)
    theta = model.parameter_vector(name)
    assert theta.size == size
    _check_regressor(model, name, theta, None, np.random.default_rng(size))


def test_thesis_set_values():
    r = thesis_5dof(m_b=30.0, m1=2.0, m2=4.0, I_b=1.5, I1=0.7, I2=0.3, lc2=0.8)
    model = Model(r)
    np.testing.assert_allclose(model.parameter_vector("thesis8"),
                               [30.0, 2.0, 4.0, 4.0 * 0.8, 4.0 * 0.8 ** 2, 1.5, 0.7, 0.3], rtol=1e-14)
    np.testing.assert_allclose(model.parameter_vector("thesis6"),
                               [36.0, 4.0 * 0.8, 4.0 * 0.8 ** 2, 1.5, 0.7, 0.3], rtol=1e-14)
    _check_regressor(model, "thesis6", model.parameter_vector("thesis6"), None, np.random.default_rng(1), 4)


@pytest.mark.parametrize("velocities", ["wheels", "vw"])
@pytest.mark.parametrize("name", ["thesis6", "thesis8"])
def test_thesis_sets_rejected_for_other_robots(name, velocities):
    m3 = get_model("three_link", velocities)
    with pytest.raises(ValueError, match=name):
        m3.parameter_vector(name)
    q, eta = _state(m3, np.random.default_rng(0))
    with pytest.raises(ValueError, match=name):
        m3.regressor(q, eta, eta, eta, parameter_set=name)
    # Li-Ge-Ming has 2 links, but wheel inertia and a mount offset the thesis sets cannot express
    with pytest.raises(ValueError, match="structure"):
        get_model("li_ge_ming_2007", velocities).parameter_vector(name)


def test_unknown_parameter_set_rejected(model):
    with pytest.raises(ValueError, match="parameter_set"):
        model.parameter_vector("nonsense")


def test_minimal_set_full_rank_and_minimal(model):
    states = list(random_states(model, 40, seed=2024))
    y_min = np.vstack([model.regressor(*s, parameter_set="minimal") for s in states])
    y_std = np.vstack([model.regressor(*s) for s in states])
    size = model.parameter_set("minimal").size
    assert size < model.n_p
    sv = np.linalg.svd(y_min, compute_uv=False)
    assert sv.size == size
    assert sv[-1] / sv[0] > 1e-8, f"minimal regressor rank-deficient: {sv[-1] / sv[0]:.2e}"
    # nothing identifiable was dropped: the standard regressor has exactly that rank
    sv_std = np.linalg.svd(y_std / np.maximum(np.linalg.norm(y_std, axis=0), 1e-300), compute_uv=False)
    assert int(np.sum(sv_std > 1e-8 * sv_std[0])) == size


# ---------------------------------------------------------- constraint
def test_constraint_basis(model):
    rng = _seed(model, 10)
    for _ in range(20):
        q, eta = _state(model, rng)
        h = model.constraint_basis(q)
        a = model.constraint_matrix(q)
        assert h.shape == (model.nq, model.n_eta) and a.shape == (1, model.nq)
        assert np.max(np.abs(a @ h)) < 1e-15
        sv = np.linalg.svd(h, compute_uv=False)
        assert sv[-1] / sv[0] > 1e-8
        assert np.linalg.matrix_rank(np.vstack([a, h.T])) == model.nq   # H spans all of null(A)
        hd = model.constraint_basis_dot(q, eta)
        assert_rel(hd, fd(model.constraint_basis, q, h @ eta), FD_RTOL, "H_dot")


def test_input_matrix(model):
    rng = _seed(model, 11)
    R, D = model.robot.base.wheel_radius, model.robot.base.half_track
    want = np.eye(model.n_eta)
    if model.velocities == "vw":
        want[:2, :2] = [[1 / R, 1 / R], [D / R, -D / R]]
    for _ in range(5):
        q, _ = _state(model, rng)
        htb = model.constraint_basis(q).T @ model.input_matrix(q)
        np.testing.assert_allclose(htb, want, rtol=0, atol=1e-14)
        # virtual power: tau_wheels . phi_dot = tau_bar . eta, with phi_dot = wheel_map eta
        np.testing.assert_allclose(htb[:2, :2], model.wheel_map[:, :2].T, rtol=0, atol=1e-14)
        np.testing.assert_allclose(model.reduced_input_map(q), htb, rtol=0, atol=1e-14)
    # (v, omega) of the base velocities, by hand: the wheels' mean rim speed and its difference / 2D
    vw = np.eye(2) if model.velocities == "vw" else np.array([[R / 2, R / 2], [R / (2 * D), -R / (2 * D)]])
    np.testing.assert_allclose(model.to_vw, vw, rtol=0, atol=1e-15)


# ---------------------------------------------------------- kinematics
def test_ee_jacobians(model):
    rng = _seed(model, 12)
    for _ in range(10):
        q, eta = _state(model, rng)
        j = model.ee_jacobian(q)
        want = np.column_stack([fd(model.ee_position, q, e) for e in np.eye(model.nq)])
        assert_rel(j, want, FD_RTOL, "ee_jacobian")
        qd = rng.normal(size=model.nq)
        assert_rel(model.ee_jacobian_dot(q, qd), fd(model.ee_jacobian, q, qd), FD_RTOL, "ee_jacobian_dot")
        h = model.constraint_basis(q)
        assert_rel(model.task_jacobian(q), j @ h, 1e-14, "task_jacobian")
        assert_rel(model.task_jacobian_dot(q, eta), fd(model.task_jacobian, q, h @ eta), FD_RTOL,
                   "task_jacobian_dot")


def test_joint_points_end_with_ee(model):
    q, _ = _state(model, _seed(model, 13))
    pts = model.joint_points(q)
    assert pts.shape == (model.robot.n_links + 2, 3)
    np.testing.assert_allclose(pts[-1], model.ee_position(q), rtol=0, atol=1e-14)
    np.testing.assert_allclose(pts[0], [q[0], q[1], 0.0], rtol=0, atol=1e-14)


# -------------------------------------------------------- input checks
def test_wrong_length_q_named(model):
    rng = _seed(model, 14)
    q, eta = _state(model, rng)
    short, long_ = q[:-1], np.append(q, 0.0)
    for bad in (short, long_):
        for call in (lambda x: model.mass_matrix(x), lambda x: model.gravity(x),
                     lambda x: model.reduced_dynamics(x, eta), lambda x: model.ee_position(x),
                     lambda x: model.constraint_basis(x), lambda x: model.regressor(x, eta, eta, eta),
                     lambda x: model.potential_energy(x)):
            with pytest.raises(ValueError, match=r"^q: expected shape"):
                call(bad)


def test_nan_eta_named(model):
    rng = _seed(model, 15)
    q, eta = _state(model, rng)
    bad = eta.copy()
    bad[1] = np.nan
    for call in (lambda e: model.reduced_dynamics(q, e), lambda e: model.constraint_basis_dot(q, e),
                 lambda e: model.regressor(q, e, eta, eta), lambda e: model.task_jacobian_dot(q, e),
                 lambda e: model.kinetic_energy(q, e)):
        with pytest.raises(ValueError, match=r"^eta: expected finite"):
            call(bad)
    with pytest.raises(ValueError, match=r"^eta_r: "):
        model.regressor(q, eta, bad, eta)
    with pytest.raises(ValueError, match=r"^p: "):
        model.mass_matrix(q, np.ones(model.n_p - 1))


# ------------------------------------------- the thesis robot vs ERRATA
def _errata_M(q, m_b, m1, m2, I_b, I1, I2, Lc2, sin, cos):
    psi = q[2] + q[3]
    c2, s2 = cos(q[4]), sin(q[4])
    mt = m_b + m1 + m2
    M = [[0] * 5 for _ in range(5)]
    M[0][0] = M[1][1] = mt
    M[0][2] = M[0][3] = -m2 * Lc2 * c2 * sin(psi)
    M[0][4] = -m2 * Lc2 * s2 * cos(psi)
    M[1][2] = M[1][3] = m2 * Lc2 * c2 * cos(psi)
    M[1][4] = -m2 * Lc2 * s2 * sin(psi)
    M[2][2] = I_b + I1 + I2 + m2 * Lc2 ** 2 * c2 ** 2
    M[2][3] = M[3][3] = I1 + I2 + m2 * Lc2 ** 2 * c2 ** 2
    M[4][4] = I2 + m2 * Lc2 ** 2
    for i in range(5):
        for j in range(i):
            M[i][j] = M[j][i]
    return M


def test_thesis_numeric_M_G_match_errata():
    vals = dict(m_b=30.0, m1=2.0, m2=4.0, I_b=1.5, I1=0.7, I2=0.3, Lc2=0.8)
    g = 9.8
    robot = thesis_5dof(m_b=vals["m_b"], m1=vals["m1"], m2=vals["m2"], I_b=vals["I_b"], I1=vals["I1"],
                        I2=vals["I2"], lc2=vals["Lc2"], g=g)
    model = Model(robot)
    rng = np.random.default_rng(21)
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, 5)
        want = np.array(_errata_M(q, **vals, sin=np.sin, cos=np.cos), dtype=float)
        np.testing.assert_allclose(model.mass_matrix(q), want, rtol=0, atol=1e-12)
        np.testing.assert_allclose(model.gravity(q), [0, 0, 0, 0, vals["m2"] * g * vals["Lc2"] * np.cos(q[4])],
                                   rtol=0, atol=1e-12)


def test_thesis_symbolic_M_matches_errata():
    import symengine as se
    import sympy

    sm = get_model("thesis_5dof", "wheels").symbolic
    m_b, m1, m2, I_b, I1, I2, Lc2 = se.symbols("m_b m1 m2 I_b I1 I2 Lc2")
    l1 = 1
    c = [0, 0, se.Rational(l1, 2)]
    link1_jo = [[(I1 + m1 * sum(x * x for x in c)) * int(i == j) - m1 * c[i] * c[j] for j in range(3)]
                for i in range(3)]
    link2_jo = [[(I2 + m2 * Lc2 ** 2 * int(i > 0)) if i == j else 0 for j in range(3)] for i in range(3)]
    values = {"m_b": m_b, "mx_b": 0, "my_b": 0, "Izz_b": I_b, "Iw": 0,
              "m_1": m1, "mx_1": 0, "my_1": 0, "mz_1": m1 * c[2],
              "m_2": m2, "mx_2": m2 * Lc2, "my_2": 0, "mz_2": 0}
    for k, jo in ((1, link1_jo), (2, link2_jo)):
        for name, (i, j) in (("Ixx", (0, 0)), ("Ixy", (0, 1)), ("Ixz", (0, 2)), ("Iyy", (1, 1)),
                             ("Iyz", (1, 2)), ("Izz", (2, 2))):
            values[f"{name}_{k}"] = jo[i][j]
    assert set(values) == set(sm.param_names)
    subs = {sm.p[i]: se.sympify(values[n]) for i, n in enumerate(sm.param_names)}
    # the same parameter values through parameter_values(): the substitution reads the robot right
    num = dict(m_b=32.0, m1=3.0, m2=3.0, I_b=1.0, I1=1.0, I2=1.0, Lc2=1.0)
    pnum = [float(se.sympify(values[n]).subs({se.Symbol(k): v for k, v in num.items()}))
            for n in sm.param_names]
    np.testing.assert_allclose(pnum, get_model("thesis_5dof", "wheels").parameter_vector(), rtol=1e-15)

    qs = [sympy.Symbol(str(s)) for s in sm.q]
    S = {n: sympy.Symbol(n) for n in ("m_b", "m1", "m2", "I_b", "I1", "I2", "Lc2")}
    want = _errata_M(qs, **S, sin=sympy.sin, cos=sympy.cos)
    nonzero = 0
    for i in range(5):
        for j in range(5):
            expr = se.expand(sm.expand(sm.M[i, j]).subs(subs))
            got = sympy.nsimplify(sympy.sympify(str(expr)), rational=True)
            diff = sympy.expand_trig(sympy.expand(got - sympy.sympify(want[i][j])))
            assert sympy.simplify(diff) == 0, f"M[{i},{j}]: model {got} != ERRATA {want[i][j]}"
            nonzero += got != 0
    assert nonzero == 19      # 5 diagonal + 2 * 7 off-diagonal entries, the rest are 0
