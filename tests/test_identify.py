"""Identification of the minimal parameters (mobman.identify, `mobman identify`) against truth.

The data come from an open-loop-independent simulation written here (scipy solve_ivp on
Model.reduced_dynamics of a thesis_5dof with inertial values used nowhere else, driven by a
velocity feedback to a sum of sinusoids), 20 s at 100 Hz; the identification model is the
*default* thesis_5dof, so only its geometry is shared with the truth.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mobman import robots
from mobman.cli import main
from mobman.identify import (
    IdentificationData,
    identify,
    load_data,
    true_minimal,
    validate,
)
from mobman.identify.report import add_noise, write_report
from mobman.model.model import Model

TRUTH = {"m_b": 27.3, "m1": 2.2, "m2": 3.7, "I_b": 1.3, "I1": 0.6, "I2": 0.9, "lc2": 0.8}
FREQ = np.array([[0.31, 0.73, 1.27], [0.41, 0.89, 1.53], [0.37, 0.97, 1.61], [0.29, 0.83, 1.41]])
AMP = np.array([[1.0, 0.6, 0.4], [0.9, 0.7, 0.3], [0.96, 0.6, 0.48], [0.7, 0.5, 0.35]])


def _tau(t: float, q: np.ndarray, eta: np.ndarray, freq: np.ndarray = FREQ) -> np.ndarray:
    eta_d = np.sum(AMP * np.cos(2 * np.pi * freq * t), axis=1)
    tau = 8.0 * (eta_d - eta)
    tau[3] += 60.0 * (0.3 * np.sin(2 * np.pi * 0.23 * t) + 0.2 - q[4]) + 25.0   # keep link 2 near level
    return tau


def _simulate(model: Model, t_final: float = 20.0, fs: float = 100.0, freq: np.ndarray = FREQ):
    nq, ne = model.nq, model.n_eta

    def rhs(t, x):
        q, eta = x[:nq], x[nq:]
        mbar, cbar, gbar = model.reduced_dynamics(q, eta)
        h = model.constraint_basis(q)
        tau_bar = h.T @ model.input_matrix(q) @ _tau(t, q, eta, freq)
        return np.concatenate([h @ eta, np.linalg.solve(mbar, tau_bar - cbar @ eta - gbar)])

    t = np.arange(round(t_final * fs) + 1) / fs
    x0 = np.zeros(nq + ne)
    x0[4] = 0.2
    sol = solve_ivp(rhs, (0.0, t[-1]), x0, t_eval=t, method="DOP853", rtol=1e-8, atol=1e-8)
    assert sol.success
    q, eta = sol.y[:nq].T, sol.y[nq:].T
    tau = np.array([_tau(tt, qq, ee, freq) for tt, qq, ee in zip(t, q, eta)])
    return t, q, eta, tau


@pytest.fixture(scope="module")
def truth_model() -> Model:
    return Model(robots.thesis_5dof(**TRUTH))


@pytest.fixture(scope="module")
def nominal() -> Model:
    return Model(robots.thesis_5dof())


@pytest.fixture(scope="module")
def clean(truth_model):
    return IdentificationData(*_simulate(truth_model))


@pytest.fixture(scope="module")
def noisy(clean):
    rng = np.random.default_rng(20261215)
    tau_std = 0.01 * np.sqrt(np.mean(clean.tau ** 2, axis=0))   # 1 % of each channel's RMS
    return IdentificationData(clean.t, clean.q + 1e-3 * rng.standard_normal(clean.q.shape),
                              clean.eta + 1e-3 * rng.standard_normal(clean.eta.shape),
                              clean.tau + tau_std * rng.standard_normal(clean.tau.shape))


@pytest.fixture(scope="module")
def clean_result(nominal, clean):
    return identify(nominal, clean)


@pytest.fixture(scope="module")
def noisy_result(nominal, noisy):
    return identify(nominal, noisy)


def _table(result, true) -> str:
    rows = [f"{'parameter':28s} {'true':>10s} {'estimate':>12s} {'std err':>9s} {'err/|p|':>9s}"]
    norm = np.linalg.norm(true)
    for n, tv, e, s in zip(result.names, true, result.estimate, result.std_error):
        rows.append(f"{n:28s} {tv:10.5g} {e:12.7g} {s:9.2e} {abs(e - tv) / norm:9.2e}")
    rows.append(f"condition number {result.condition_number:.3f}")
    return "\n".join(rows)


def test_noise_free_equals_truth(clean_result, truth_model):
    true = truth_model.parameter_vector("minimal")
    r = clean_result
    assert r.parameter_set == "minimal" and r.names == truth_model.parameter_set("minimal").names
    print("\nnoise-free\n" + _table(r, true))
    assert np.max(np.abs(r.estimate - true)) <= 1e-6 * np.linalg.norm(true)
    nz = np.abs(true) > 0
    assert np.all(np.abs(r.estimate - true)[nz] <= 1e-6 * np.abs(true[nz]))
    assert 1.0 <= r.condition_number < 20.0
    assert np.all(r.residual_rms <= 1e-6 * r.torque_rms)


def test_noisy_within_standard_errors(noisy_result, truth_model):
    true = truth_model.parameter_vector("minimal")
    r = noisy_result
    print("\nnoise std 1e-3 on q, eta; 1 % on tau\n" + _table(r, true))
    z = np.abs(r.estimate - true) / r.std_error
    assert np.all(r.std_error > 0)
    assert np.sum(z <= 3.0) >= r.estimate.size - 2, z
    assert np.all(z <= 6.0), z
    assert np.max(np.abs(r.estimate - true)) <= 0.02 * np.linalg.norm(true)   # issue 14's target
    assert r.info["rows_used"] > 10 * r.estimate.size


def _consistent(model: Model, pi: np.ndarray) -> None:
    m_b, mx_b, my_b, izz_b, iw = pi[:5]
    assert m_b > 0 and iw >= 0 and izz_b - (mx_b ** 2 + my_b ** 2) / m_b > 0
    for i in range(model.robot.n_links):
        p = pi[5 + 10 * i:15 + 10 * i]
        m, h = p[0], p[1:4]
        jo = np.array([[p[4], p[5], p[6]], [p[5], p[7], p[8]], [p[6], p[8], p[9]]])
        c = h / m
        ic = jo - m * (c @ c * np.eye(3) - np.outer(c, c))
        assert m > 0
        assert np.linalg.eigvalsh(ic).min() > 0, (i, np.linalg.eigvalsh(ic))


@pytest.mark.parametrize("which", ["clean", "noisy"])
def test_standard_estimate_is_consistent_and_maps_back(which, clean_result, noisy_result, nominal):
    r = clean_result if which == "clean" else noisy_result
    pi = r.standard_estimate
    assert pi is not None and pi.shape == (nominal.n_p,) and r.standard_names == tuple(nominal.param_names)
    _consistent(nominal, pi)
    mapped = nominal.parameter_set("minimal").from_standard(pi)
    assert np.all(np.abs(mapped - r.estimate) <= 0.1 * r.std_error + 1e-9 * np.linalg.norm(r.estimate))


def test_ols_and_csv_input(tmp_path, nominal, noisy, noisy_result, clean):
    cols = (["t", "q_x", "q_y", "q_theta_b", "q_theta_1", "q_theta_2"] + [f"eta_{i}" for i in range(1, 5)]
            + [f"tau_{i}" for i in range(1, 5)] + ["extra"])
    block = np.hstack([noisy.t[:, None], noisy.q, noisy.eta, noisy.tau, np.zeros((noisy.t.size, 1))])
    path = tmp_path / "data.csv"
    with open(path, "w") as fh:
        fh.write(",".join(cols) + "\n")
        np.savetxt(fh, block, delimiter=",", fmt="%.17g")
    data = load_data(path)
    np.testing.assert_array_equal(data.q, noisy.q)
    r = identify(nominal, data, method="ols", standard=False)
    assert r.standard_estimate is None
    assert np.max(np.abs(r.estimate - noisy_result.estimate)) <= 0.01 * np.linalg.norm(noisy_result.estimate)
    json.loads(r.to_json())


def test_bad_input(nominal, clean):
    with pytest.raises(ValueError, match="method: expected"):
        identify(nominal, clean, method="magic")
    with pytest.raises(ValueError, match="t: expected uniformly"):
        IdentificationData(np.r_[clean.t[:-1], clean.t[-1] + 0.5], clean.q, clean.eta, clean.tau)
    with pytest.raises(ValueError, match="data: expected"):
        load_data("/nonexistent/folder")


@pytest.mark.slow   # runs case1-z1 first (a loop compile of about 8 s cold); the library tests run by default
def test_cli_on_a_run_folder(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["run", "case1-z1", "--set", "sim.t_final=3", "--out", str(run), "--quiet"]) == 0
    out = tmp_path / "id"
    assert main(["identify", str(run), "--robot", "thesis_5dof", "--out", str(out)]) == 0
    d = json.loads((out / "identified.json").read_text())
    model = Model(robots.thesis_5dof())
    assert d["parameter_set"] == "minimal" and d["names"] == list(model.parameter_set("minimal").names)
    for key in ("estimate", "std_error", "true"):
        assert len(d[key]) == len(d["names"])
    assert len(d["standard_estimate"]) == model.n_p and d["condition_number"] >= 1
    np.testing.assert_allclose(d["true"], model.parameter_vector("minimal"), rtol=1e-12)
    assert true_minimal(model, robots.thesis_5dof()) is not None
    capsys.readouterr()
    assert main(["identify", str(tmp_path / "nothing"), "--robot", "thesis_5dof", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mobman: error: data:"), err
    assert main(["identify", str(run), "--robot", "no_such_robot", "--out", str(out)]) == 2


def test_validation_run_torque_prediction(truth_model, nominal, noisy_result, tmp_path):
    """Another reference (other frequencies): the identified parameters predict its filtered torque."""
    other = IdentificationData(*_simulate(truth_model, t_final=6.0, freq=FREQ * 1.17))
    exact = validate(nominal, other, truth_model.parameter_vector("minimal"))
    assert exact["relative_rms_error"] <= 1e-6          # the filtered equations hold with the truth
    noisy_other = add_noise(other, 1e-3, 1e-3, 0.01, seed=5)
    v = validate(nominal, noisy_other, noisy_result.estimate)
    assert v["relative_rms_error"] <= 0.02                # issue 14's target
    assert v["measured"].shape == v["predicted"].shape == (v["t"].size, nominal.n_eta)
    # a wrong parameter vector predicts worse
    assert validate(nominal, noisy_other, nominal.parameter_vector("minimal"))["relative_rms_error"] > 0.02
    report = write_report(tmp_path, noisy_result, truth_model.parameter_vector("minimal"), v, "other")
    text = report.read_text()
    assert "RMS error" in text and (tmp_path / "validation.png").is_file() and (tmp_path / "estimates.png").is_file()
    with pytest.raises(ValueError, match="estimate: expected 14"):
        validate(nominal, other, np.zeros(3))
