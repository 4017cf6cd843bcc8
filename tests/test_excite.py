"""Exciting trajectories (mobman.identify.excite, `mobman excite`): conditioning, limits, consistency.

The optimiser runs with a small budget here (3 harmonics, 40 samples); the properties hold
for any budget: the condition number falls, every limit holds on a grid 10x finer than the
design's, the series starts at rest, and (q, eta, eta_dot) of the design are the motion of
the zeta series (checked by finite differences of zeta and of eta through H).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mobman import robots
from mobman.cli import main
from mobman.identify.excite import ExciteOptions, excite_scenario, exciting_trajectory
from mobman.model import Model
from mobman.scenarios import load_scenario
from mobman.scenarios.config import ScenarioConfig

OPTIONS = ExciteOptions(harmonics=3, samples=30, max_iter=15, joint_limits=((-1.2, 1.2), (-0.5, 1.4)))


@pytest.fixture(scope="module")
def model() -> Model:
    return Model(robots.thesis_5dof())


@pytest.fixture(scope="module")
def traj(model):
    return exciting_trajectory(model, OPTIONS)


def test_condition_number_falls_and_is_that_of_the_stacked_regressor(model, traj):
    assert traj.condition_number < 0.1 * traj.info["initial_condition_number"]
    t = np.linspace(0, traj.period, 301)[:-1]
    q, eta, etad = traj.states(model, t)
    y = np.vstack([model.regressor(q[k], eta[k], eta[k], etad[k], "minimal") for k in range(t.size)])
    assert np.linalg.matrix_rank(y) == model.parameter_set("minimal").size
    assert np.linalg.cond(y) == pytest.approx(traj.condition_number, rel=0.3)


def test_limits_hold_on_a_fine_grid_and_it_starts_at_rest(model, traj):
    t = np.linspace(0, 3 * traj.period, 4801)
    q, eta, _ = traj.states(model, t)
    lims = np.array(OPTIONS.joint_limits)
    tol = 1e-3   # the limits are sampled at 1000 points per period
    assert np.all(q[:, 3:] >= lims[:, 0] - tol) and np.all(q[:, 3:] <= lims[:, 1] + tol)
    assert np.all(q[:, 2] >= OPTIONS.heading[0] - tol) and np.all(q[:, 2] <= OPTIONS.heading[1] + tol)
    assert np.abs(eta[:, 2:]).max() <= OPTIONS.joint_rate + tol
    vw = eta[:, :2] @ model.to_vw.T
    assert np.abs(vw[:, 0]).max() <= OPTIONS.speed + tol and np.abs(vw[:, 1]).max() <= OPTIONS.yaw_rate + tol
    assert np.abs(eta @ model.wheel_map.T).max() <= OPTIONS.wheel_rate + tol
    np.testing.assert_allclose(eta[0], 0.0, atol=1e-12)
    # periodic: the same state one period later
    q1, eta1, _ = traj.states(model, [traj.period])
    np.testing.assert_allclose(q1[0][1:], q[0][1:], atol=1e-9)
    np.testing.assert_allclose(eta1[0], eta[0], atol=1e-9)


def test_states_are_the_motion_of_the_series(model, traj):
    """H(q) eta = d/dt q for y, theta_b, the joints, and eta_dot = d/dt eta (central differences)."""
    h = 1e-5
    for t in (0.7, 3.1, 8.9):
        q, eta, etad = traj.states(model, [t - h, t, t + h])
        qdot = model.constraint_basis(q[1]) @ eta[1]
        np.testing.assert_allclose(qdot[1:], (q[2, 1:] - q[0, 1:]) / (2 * h), rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(etad[1], (eta[2] - eta[0]) / (2 * h), rtol=1e-6, atol=1e-7)


def test_expressions_are_the_series(traj):
    from mobman import expr

    t = np.array([0.0, 1.3, 7.7])
    for j, text in enumerate(traj.expressions()):
        f = expr.parse(text, "reference.zeta")
        vals = np.array([float(f.subs(expr.T, tt)) for tt in t])
        np.testing.assert_allclose(vals, traj.zeta(t)[:, j], rtol=1e-9, atol=1e-9)


def test_scenario_loads_through_the_typed_config_and_builds(model, traj, tmp_path):
    cfg = excite_scenario({"preset": "thesis_5dof"}, model, traj, t_final=30.0)
    assert ScenarioConfig.from_toml(cfg.to_toml()) == cfg
    path = tmp_path / "excite.toml"
    cfg.save(path)
    _plant, ctrl, ref, kwargs = load_scenario(str(path)).build()
    assert ctrl.adaptation == "composite" and ctrl.parameter_set == "minimal"
    np.testing.assert_allclose(ref(0.0).zeta, np.r_[kwargs["q0"][1], kwargs["q0"][2:]], atol=1e-9)


def test_bad_options():
    with pytest.raises(ValueError, match="harmonics: expected an integer"):
        ExciteOptions(harmonics=0)
    with pytest.raises(ValueError, match="heading: expected"):
        ExciteOptions(heading=(0.0, math.pi))


@pytest.mark.slow   # the optimiser and a run through the CLI (about 10 s)
def test_cli_writes_a_scenario_that_runs(tmp_path, capsys):
    out = tmp_path / "excite.toml"
    assert main(["excite", "thesis_5dof", "--t-final", "30", "-o", str(out), "--harmonics", "2", "--samples", "30",
                 "--iterations", "10", "--quiet"]) == 0
    cfg = ScenarioConfig.load(out)
    assert cfg.controller.kind == "zeta_adaptive" and cfg.sim.t_final == 30.0
    run = tmp_path / "run"
    assert main(["run", str(out), "--set", "sim.t_final=0.3", "--out", str(run), "--quiet"]) == 0
    assert (run / "result.npz").is_file()
    capsys.readouterr()
    assert main(["excite", "thesis_5dof", "-o", str(out), "--joint-limits", "1:2:3"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mobman: error: --joint-limits"), err
