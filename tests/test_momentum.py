"""Model.momentum_regressor: tau_bar = d/dt (Y_m p) + Y_r p, against the reduced dynamics.

Y_m p = Mbar eta is checked against the Slotine-Li regressor (another generated function),
Y_r p = Gbar - Cbar^T eta against Cbar from the Christoffel symbols (momentum_full uses
1/2 d/dq (qd^T M qd) instead), and the identity as a whole by a central difference in time
along the dynamics, for parameter vectors that are not the robot's.
"""

from __future__ import annotations

import numpy as np
import pytest

from mobman import robots
from mobman.model import Model
from mobman.model.params import random_states


@pytest.fixture(scope="module", params=["wheels", "vw"])
def model(request) -> Model:
    return Model(robots.thesis_5dof(m2=3.1, lc2=0.7), velocities=request.param)


def test_momentum_is_mbar_eta_and_rest_is_gbar_minus_cbar_t_eta(model):
    rng = np.random.default_rng(7)
    for q, eta, _, _ in random_states(model, 6, seed=11):
        ym, yr = model.momentum_regressor(q, eta)
        zero = np.zeros(model.n_eta)
        np.testing.assert_allclose(ym, model.regressor(q, zero, zero, eta) - model.regressor(q, zero, zero, zero),
                                   atol=1e-12)
        p = model.parameter_vector() * rng.uniform(0.5, 1.5, model.n_p)
        mb, cb, gb = model.reduced_dynamics(q, eta, p)
        scale = 1.0 + np.abs(mb).max() * (1 + np.abs(eta).max() ** 2)
        assert np.abs(ym @ p - mb @ eta).max() <= 1e-12 * scale
        assert np.abs(yr @ p - (gb - cb.T @ eta)).max() <= 1e-12 * scale


def test_time_derivative_of_momentum_closes_the_dynamics(model):
    """d/dt (Y_m p) + Y_r p = tau_bar along eta_dot = Mbar^-1 (tau_bar - Cbar eta - Gbar)."""
    rng = np.random.default_rng(3)
    h = 1e-5
    for q, eta, _, _ in random_states(model, 5, seed=5):
        p = model.parameter_vector() * rng.uniform(0.5, 1.5, model.n_p)
        tau_bar = rng.normal(size=model.n_eta) * 5
        mb, cb, gb = model.reduced_dynamics(q, eta, p)
        eta_dot = np.linalg.solve(mb, tau_bar - cb @ eta - gb)
        q_dot = model.constraint_basis(q) @ eta
        mom = [model.momentum_regressor(q + s * q_dot, eta + s * eta_dot)[0] @ p for s in (-2 * h, -h, h, 2 * h)]
        dm = (8 * (mom[2] - mom[1]) - (mom[3] - mom[0])) / (12 * h)
        rest = model.momentum_regressor(q, eta)[1] @ p
        np.testing.assert_allclose(dm + rest, tau_bar, atol=1e-6 * (1 + np.abs(tau_bar).max()))


def test_parameter_set_columns(model):
    q, eta, _, _ = next(random_states(model, 1, seed=2))
    ps = model.parameter_set("minimal")
    ym, yr = model.momentum_regressor(q, eta)
    ym_s, yr_s = model.momentum_regressor(q, eta, "minimal")
    np.testing.assert_allclose(ym_s, ym @ ps.Pi, atol=1e-13)
    np.testing.assert_allclose(yr_s, yr @ ps.Pi, atol=1e-13)
    p = model.parameter_vector()
    np.testing.assert_allclose(ym_s @ ps.from_standard(p), ym @ p, atol=1e-10)
