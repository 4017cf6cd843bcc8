"""Passive motion: the reduced dynamics conserve energy and respect the rolling constraint.

Mbar(q) eta_dot = -Cbar(q, eta) eta - Gbar(q), q_dot = H(q) eta, integrated with DOP853
(rtol = atol = 1e-12) for 10 s. Without gravity the kinetic energy 1/2 eta^T Mbar eta is
constant; with gravity kinetic plus potential energy is. Both are computed by the model
(``kinetic_energy`` with the wheels' spin inertia, ``potential_energy`` by its own
forward kinematics), so a Coriolis or gravity term inconsistent with M or V shows up
as drift.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from conftest import three_link_robot
from mobman import Model
from mobman.robots import li_ge_ming_2007, thesis_5dof

T_END = 10.0
ENERGY_RTOL = 1e-8


def _robot(name: str, gravity: bool):
    if name == "thesis_5dof":
        return thesis_5dof() if gravity else thesis_5dof(g=0.0)
    robot = {"li_ge_ming_2007": li_ge_ming_2007, "three_link": three_link_robot}[name]()
    return robot if gravity else robot.replace(gravity=0.0)


def _simulate(model: Model, seed: int):
    rng = np.random.default_rng(seed)
    q0 = rng.uniform(-np.pi, np.pi, model.nq)
    q0[:2] = rng.uniform(-2, 2, 2)
    q0[4:] = rng.uniform(-1.0, 1.0, model.nq - 4)      # arm joints beyond the first
    eta0 = rng.normal(size=model.n_eta)
    nq = model.nq

    def rhs(_t, x):
        q, eta = x[:nq], x[nq:]
        mbar, cbar, gbar = model.reduced_dynamics(q, eta)
        return np.concatenate([model.constraint_basis(q) @ eta, np.linalg.solve(mbar, -cbar @ eta - gbar)])

    sol = solve_ivp(rhs, (0.0, T_END), np.concatenate([q0, eta0]), method="DOP853", rtol=1e-12,
                    atol=1e-12, t_eval=np.linspace(0.0, T_END, 201))
    assert sol.success, sol.message
    return sol.y[:nq].T, sol.y[nq:].T


CASES = [(name, gravity, "wheels") for name in ("thesis_5dof", "li_ge_ming_2007", "three_link")
         for gravity in (False, True)] + [("thesis_5dof", False, "vw"), ("thesis_5dof", True, "vw")]
# the 3-link arm under gravity swings fast (light forearm): about 15 s on its own
SLOW = {("three_link", True, "wheels")}


@pytest.mark.parametrize("name, gravity, velocities",
                         [pytest.param(*c, marks=pytest.mark.slow) if c in SLOW else c for c in CASES],
                         ids=[f"{n}-{'g' if g else 'nog'}-{v}" for n, g, v in CASES])
def test_passive_motion_conserves_energy(name, gravity, velocities):
    robot = _robot(name, gravity)
    model = Model(robot, velocities=velocities)
    qs, etas = _simulate(model, seed=len(name) + 10 * gravity)

    kinetic = np.array([model.kinetic_energy(q, e) for q, e in zip(qs, etas)])
    potential = np.array([model.potential_energy(q) for q in qs])
    if not gravity:
        assert np.all(potential == 0.0)
    energy = kinetic + potential
    scale = float(np.max(kinetic))
    assert scale > 1e-2
    drift = float(np.max(np.abs(energy - energy[0])))
    assert drift <= ENERGY_RTOL * scale, f"energy drift {drift:.3e} > {ENERGY_RTOL:.0e} * {scale:.3e}"

    # the run is not trivial: the configuration and the velocities change
    assert np.max(np.abs(qs[:, 3:] - qs[0, 3:])) > 0.1
    assert np.max(np.abs(etas - etas[0])) > 1e-2
    if gravity:
        # energy flows between kinetic and potential: conservation checks G against V
        assert np.ptp(kinetic) > 0.05 * scale

    # rolling without slipping along the whole run
    for q, e in zip(qs, etas):
        qd = model.constraint_basis(q) @ e
        assert abs(qd[0] * np.sin(q[2]) - qd[1] * np.cos(q[2])) < 1e-12
    # the base actually moved (the constraint check is not about a standing robot)
    assert np.linalg.norm(qs[-1, :2] - qs[0, :2]) > 1e-2 or np.ptp(qs[:, 2]) > 1e-2
