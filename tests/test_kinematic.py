"""Kinematic level: generalized inverses with their exact time derivatives, and the
backstepping velocity command eta_c with its derivative eta_c_dot.

Derivatives are checked against central finite differences: of the inverse along the
matrix path J(t) = J0 + t J1, and of eta_c along a trajectory of the robot
(q_dot = H(q) eta with eta held constant, q integrated over +-h by RK4). eta_c depends on
(t, q) only, so this is its total time derivative.
"""

from __future__ import annotations

import numpy as np
import pytest

from mobman import Model
from mobman.control import BacksteppingKinematic
from mobman.control.kinematic import inverse_and_derivative
from mobman.reference import Reference
from mobman.robots import thesis_5dof

H_MAT = 1e-6          # finite-difference step along the matrix path
H_TIME = 1e-4         # finite-difference step in time along a trajectory
FD_RTOL = 1e-6

REFERENCE = dict(x_dot="0.1 + 0.05*sin(t)", y_dot="0.1 + 0.05*cos(2*t)",
                 ee_x="0.1*t - 0.05*cos(t) + 1.05", ee_y="0.1*t + 0.05*sin(t) + 1",
                 ee_z="1.5 + 0.2*sin(3*t)")

_MODELS: dict[str, Model] = {}


def get_model(velocities: str) -> Model:
    if velocities not in _MODELS:
        _MODELS[velocities] = Model(thesis_5dof(), velocities=velocities)
    return _MODELS[velocities]


def assert_rel(got, want, rtol: float, what: str) -> None:
    got, want = np.asarray(got, float), np.asarray(want, float)
    assert got.shape == want.shape, f"{what}: shape {got.shape} != {want.shape}"
    err, scale = float(np.linalg.norm(got - want)), max(1.0, float(np.linalg.norm(want)))
    assert err <= rtol * scale, f"{what}: |got - want| = {err:.3e} > {rtol:.1e} * {scale:.3e}\ngot={got}\nwant={want}"


# --------------------------------------------------------------- inverses
# (method, shape, damping); pinv/exact use full-rank matrices (random Gaussian ones are,
# almost surely); DLS with damping > 0 also for the tall 5x4 case where J J^T is singular.
INVERSE_CASES = [
    ("exact", (4, 4), 0.0),
    ("exact", (5, 5), 0.0),
    ("pinv", (5, 4), 0.0),
    ("pinv", (3, 4), 0.0),
    ("pinv", (4, 4), 0.0),
    ("dls", (5, 4), 0.3),
    ("dls", (3, 4), 1.01),
    ("dls", (3, 4), 0.05),
    ("dls", (4, 4), 0.5),
]


def _matrices(shape, seed):
    rng = np.random.default_rng(seed)
    J0 = rng.normal(size=shape)
    J1 = rng.normal(size=shape)
    # keep J0 well conditioned so that the path stays away from rank drops
    u, s, vt = np.linalg.svd(J0, full_matrices=False)
    J0 = u @ np.diag(np.linspace(1.0, 2.0, s.size)) @ vt
    return J0, J1


@pytest.mark.parametrize("method,shape,damping", INVERSE_CASES,
                         ids=[f"{m}-{s[0]}x{s[1]}-k{d}" for m, s, d in INVERSE_CASES])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_inverse_derivative_matches_finite_difference(method, shape, damping, seed):
    J0, J1 = _matrices(shape, seed)
    inv, inv_dot = inverse_and_derivative(J0, J1, method, damping)
    plus, _ = inverse_and_derivative(J0 + H_MAT * J1, J1, method, damping)
    minus, _ = inverse_and_derivative(J0 - H_MAT * J1, J1, method, damping)
    assert inv.shape == (shape[1], shape[0])
    assert_rel(inv_dot, (plus - minus) / (2 * H_MAT), FD_RTOL, f"{method} derivative")


@pytest.mark.parametrize("method,shape,damping", INVERSE_CASES,
                         ids=[f"{m}-{s[0]}x{s[1]}-k{d}" for m, s, d in INVERSE_CASES])
def test_inverse_values(method, shape, damping):
    """The inverse itself: exact/pinv by their defining identities, DLS by its formula."""
    J, _ = _matrices(shape, 7)
    m, n = shape
    inv, _ = inverse_and_derivative(J, np.zeros_like(J), method, damping)
    if method == "exact":
        assert_rel(inv @ J, np.eye(n), 1e-12, "exact inverse")
    elif method == "pinv":
        # Moore-Penrose conditions
        assert_rel(J @ inv @ J, J, 1e-12, "J P J = J")
        assert_rel(inv @ J @ inv, inv, 1e-12, "P J P = P")
        assert_rel((J @ inv).T, J @ inv, 1e-12, "J P symmetric")
        assert_rel((inv @ J).T, inv @ J, 1e-12, "P J symmetric")
    else:
        # DLS minimizes |J x - b|^2 + k^2 |x|^2: (J^T J + k^2 I) x = J^T b
        b = np.arange(1.0, m + 1.0)
        x = inv @ b
        assert_rel((J.T @ J + damping ** 2 * np.eye(n)) @ x, J.T @ b, 1e-12, "DLS normal equations")


@pytest.mark.parametrize("shape", [(3, 4), (4, 4), (2, 5)])
def test_dls_without_damping_is_pinv_for_full_row_rank(shape):
    J0, J1 = _matrices(shape, 3)
    a, a_dot = inverse_and_derivative(J0, J1, "dls", 0.0)
    p, p_dot = inverse_and_derivative(J0, J1, "pinv")
    assert_rel(a, p, 1e-12, "DLS(0) vs pinv")
    assert_rel(a_dot, p_dot, 1e-10, "DLS(0) derivative vs pinv derivative")


def test_inverse_bad_arguments():
    with pytest.raises(ValueError, match="inverse"):
        inverse_and_derivative(np.ones((3, 4)), np.zeros((3, 4)), "exact")
    with pytest.raises(ValueError, match="inverse"):
        inverse_and_derivative(np.eye(3), np.zeros((3, 3)), "cholesky")


# ------------------------------------------------- backstepping command
def _rk4_q(model: Model, q: np.ndarray, eta: np.ndarray, h: float, steps: int = 4) -> np.ndarray:
    """q after time h (h may be negative) along q_dot = H(q) eta with eta constant."""
    f = lambda x: model.constraint_basis(x) @ eta  # noqa: E731
    dt = h / steps
    x = q.copy()
    for _ in range(steps):
        k1 = f(x)
        k2 = f(x + dt / 2 * k1)
        k3 = f(x + dt / 2 * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


COMMAND_CASES = [
    # (velocities, rows, inverse, damping, gain)
    ("wheels", ("x_dot", "y_dot", "x", "y", "z"), "dls", 1.01, 2.6),
    ("wheels", ("x_dot", "y_dot", "x", "y", "z"), "dls", 0.3, [1.0, 2.0, 3.0]),
    ("vw", ("x_dot", "y_dot", "x", "y"), "dls", 0.05, 1.2),
    # (x_dot, y_dot) = v (cos theta_b, sin theta_b) has rank 1, so these tasks are
    # rank-deficient with constant rank: the pinv derivative still holds
    ("vw", ("x_dot", "y_dot", "x", "y"), "pinv", 0.0, 1.2),
    ("wheels", ("x_dot", "y_dot", "x", "y", "z"), "pinv", 0.0, 2.6),
    ("wheels", ("x", "y", "z"), "pinv", 0.0, 2.0),
    ("vw", ("x", "y", "z"), "pinv", 0.0, [0.5, 1.0, 1.5]),
]


@pytest.mark.parametrize("velocities,rows,inverse,damping,gain", COMMAND_CASES,
                         ids=[f"{c[0]}-{len(c[1])}rows-{c[2]}-k{c[3]}" for c in COMMAND_CASES])
@pytest.mark.parametrize("seed", [0, 1])
def test_command_derivative_along_trajectory(velocities, rows, inverse, damping, gain, seed):
    model = get_model(velocities)
    kin = BacksteppingKinematic(model, rows=rows, inverse=inverse, damping=damping, gain=gain)
    ref = Reference(**REFERENCE)
    rng = np.random.default_rng(seed)
    q = np.array([0.3, -0.2, 0.4, 0.7, 0.5]) + 0.3 * rng.normal(size=5)
    eta = rng.normal(size=model.n_eta)
    t = 0.8 + rng.uniform()
    eta_c, eta_c_dot = kin.command(q, eta, ref(t))
    assert eta_c.shape == eta_c_dot.shape == (model.n_eta,)
    # eta_c does not depend on eta, only on (t, q)
    eta_c_other, _ = kin.command(q, rng.normal(size=model.n_eta), ref(t))
    assert_rel(eta_c_other, eta_c, 1e-14, "eta_c independent of eta")
    h = H_TIME
    plus, _ = kin.command(_rk4_q(model, q, eta, h), eta, ref(t + h))
    minus, _ = kin.command(_rk4_q(model, q, eta, -h), eta, ref(t - h))
    assert_rel(eta_c_dot, (plus - minus) / (2 * h), FD_RTOL, "eta_c_dot")


def test_command_realizes_task_for_full_row_rank_pinv():
    """EE-only task with the pseudo-inverse (3x4, full row rank): Delta eta_c = nu, i.e.
    the commanded EE velocity is p_dot_d + K (p_d - p); eta_c is the minimum-norm one."""
    model = get_model("wheels")
    gain = np.array([0.5, 1.0, 1.5])
    kin = BacksteppingKinematic(model, rows=("x", "y", "z"), inverse="pinv", gain=gain)
    ref = Reference(**REFERENCE)
    q = np.array([0.2, 0.9, 0.3, 0.5, 0.4])
    s = ref(1.3)
    eta_c, _ = kin.command(q, np.zeros(4), s)
    J = model.task_jacobian(q)
    want = s.ee_vel + gain * (s.ee - model.ee_position(q))
    assert_rel(J @ eta_c, want, 1e-12, "EE velocity")
    # minimum norm: orthogonal to the null space of J
    null = np.linalg.svd(J)[2][-1]
    assert abs(null @ eta_c) < 1e-12 * max(1.0, np.linalg.norm(eta_c))


def test_base_rows_command_base_velocity_feedforward():
    """Base rows carry the desired base velocity itself (no position feedback): for a
    reference velocity along the heading and DLS with tiny damping, the commanded base
    velocity is the desired one."""
    model = get_model("vw")
    theta = 0.6
    ref = Reference(x_dot=f"0.3*cos({theta})", y_dot=f"0.3*sin({theta})", ee_x="1", ee_y="1")
    kin = BacksteppingKinematic(model, rows=("x_dot", "y_dot"), inverse="dls", damping=1e-4)
    q = np.array([5.0, -3.0, theta, 0.5, 0.4])
    eta_c, _ = kin.command(q, np.zeros(4), ref(0.0))
    assert_rel(model.base_velocity(q, eta_c), [0.3 * np.cos(theta), 0.3 * np.sin(theta)], 1e-7, "base velocity")


# ------------------------------------------------------------ bad arguments
@pytest.mark.parametrize("kwargs,field", [
    (dict(rows=("x_dot", "y_dot", "w")), "rows"),
    (dict(rows=("x_dot", "x", "y", "z")), "rows"),
    (dict(rows=("y_dot", "x")), "rows"),
    (dict(rows=()), "rows"),
    (dict(rows=("x", "x")), "rows"),
    (dict(damping=-0.1), "damping"),
    (dict(damping=float("nan")), "damping"),
    (dict(gain=[1.0, 2.0]), "gain"),
    (dict(rows=("x_dot", "y_dot", "x", "y"), gain=[1.0, 2.0, 3.0]), "gain"),
    (dict(gain=float("inf")), "gain"),
    (dict(inverse="svd"), "inverse"),
])
def test_bad_arguments_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=rf"^{field}\b"):
        BacksteppingKinematic(get_model("wheels"), **kwargs)


def test_reference_missing_for_a_row():
    kin = BacksteppingKinematic(get_model("wheels"), rows=("x_dot", "y_dot", "x", "y", "z"), damping=1.0)
    ref = Reference(x_dot="0.1", y_dot="0.1", ee_x="1", ee_y="1")   # no ee_z
    with pytest.raises(ValueError, match="reference"):
        kin.command(np.array([0.0, 1.0, 0.0, 0.0, 1.0]), np.zeros(4), ref(0.0))


def test_reference_x_dot_without_y_dot():
    with pytest.raises(ValueError, match="x_dot and y_dot"):
        Reference(x_dot="0.1", ee_x="1")
