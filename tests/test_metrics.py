"""Metrics of synthetic results against exact values; figure sets; SimResult round trip."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mobman.metrics import compute_metrics, error_norm, settling_time, write_metrics
from mobman.sim.result import SimResult
from mobman.viz import plots
from mobman.viz.plots import plot_case, plot_mbc, plot_result

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
CASE_FIGURES = ("ee_x", "ee_y", "ee_z", "ee_error", "xy_path", "path_3d", "base_velocity", "eta",
                "eta_error", "p_hat", "torques")
MBC_FIGURES = ("joint_positions", "tracking_error", "torques", "joint_velocities")


def _grid(t_final: float, dt: float) -> np.ndarray:
    n = int(round(t_final / dt))
    return np.arange(n + 1) * dt  # exact multiples of dt, contains t = 1, 2, 5, ... for dt = 1/2^k


def case_result(t_final: float = 12.0, dt: float = 1.0 / 256, *, n_links: int = 3, n_p: int = 4,
                z_ref: bool = False) -> SimResult:
    """A task-space run with ||ee - ee_d|| = exp(-t), base velocity error 0.1, sine torques."""
    t = _grid(t_final, dt)
    N, ne = t.size, n_links + 2
    ee_d = np.column_stack([np.cos(0.3 * t), np.sin(0.3 * t), np.full(N, 0.8)])
    direction = np.array([0.6, 0.8, 0.0])  # unit vector in the xy plane
    ee = ee_d + np.exp(-t)[:, None] * direction
    if not z_ref:
        ee_d[:, 2] = np.nan
        ee[:, 2] = 0.8 + 0.05 * np.sin(t)  # any z: without a reference it must not count
    base_vel_d = np.column_stack([-0.3 * np.sin(0.3 * t), 0.3 * np.cos(0.3 * t)])
    base_vel = base_vel_d + 0.1 * np.array([1.0, 0.0])
    q = np.column_stack([np.cos(0.3 * t) - 0.5, np.sin(0.3 * t), 0.3 * t + math.pi / 2]
                        + [0.2 * np.sin(0.5 * t + j) for j in range(n_links)])
    eta_c = np.column_stack([np.full(N, 1.0 + 0.1 * j) for j in range(ne)])
    eta = eta_c + 0.2 * np.exp(-2.0 * t)[:, None] * np.eye(ne)[0]
    tau = np.column_stack([(j + 1) * np.sin(2 * math.pi * t) for j in range(ne)])
    p_hat = np.column_stack([1.0 + 0.1 * j - 0.05 * j * np.exp(-t) for j in range(n_p)] or [np.zeros((N, 0))])
    return SimResult(t=t, q=q, eta=eta, eta_c=eta_c, eta_c_dot=np.zeros((N, ne)), tau=tau,
                     tau_bar=tau.copy(), p_hat=p_hat, ee=ee, ee_d=ee_d, base_vel=base_vel,
                     base_vel_d=base_vel_d, zeta=np.zeros((N, 0)), zeta_d=np.zeros((N, 0)),
                     status="success", message="reached t_final", nfev=1234, wall_time=1.5,
                     metadata={"scenario": "case_test", "parameter_names": ["m_b", "Izz_b", "m1", "mx1"][:n_p]})


def mbc_result(t_final: float = 6.0, dt: float = 1.0 / 128, n_links: int = 3) -> SimResult:
    """A model-based run: no ee / base reference, joint-space tracking with error exp(-t)."""
    t = _grid(t_final, dt)
    N, ne, k = t.size, n_links + 2, n_links + 2
    zeta_d = np.column_stack([0.5 * np.sin(0.5 * t + j) for j in range(k)])
    zeta = zeta_d.copy()
    zeta[:, 1] += np.exp(-t)
    nan2, nan3 = np.full((N, 2), np.nan), np.full((N, 3), np.nan)
    ee = np.column_stack([np.cos(t), np.sin(t), np.full(N, 0.7)])
    q = np.column_stack([0.1 * t, zeta[:, 0], zeta[:, 1:]])
    eta = np.column_stack([np.cos(t + j) for j in range(ne)])
    tau = np.column_stack([np.sin(t + j) for j in range(ne)])
    return SimResult(t=t, q=q, eta=eta, eta_c=np.zeros((N, ne)), eta_c_dot=np.zeros((N, ne)), tau=tau,
                     tau_bar=tau.copy(), p_hat=np.zeros((N, 0)), ee=ee, ee_d=nan3,
                     base_vel=np.column_stack([0.1 * np.ones(N), np.gradient(zeta[:, 0], t)]),
                     base_vel_d=nan2, zeta=zeta, zeta_d=zeta_d, metadata={"controller": "mbc"})


# ---------------------------------------------------------------------------------- metrics

def test_ee_error_exact_values():
    r = case_result()
    m = compute_metrics(r)
    ee = m["ee_error"]
    assert ee["final"] == pytest.approx(math.exp(-12.0), rel=1e-12, abs=1e-15)
    assert set(ee["max_after"]) == {"1", "2", "5", "10"}  # 20 and 40 are beyond t_final = 12
    for T in (1, 2, 5, 10):
        assert abs(ee["max_after"][str(T)] - math.exp(-T)) < 1e-12
    # rms^2 = 1/T int_0^T exp(-2t) dt = (1 - exp(-2T)) / (2T)
    exact = math.sqrt((1.0 - math.exp(-24.0)) / 24.0)
    assert ee["rms"] == pytest.approx(exact, rel=1e-4)


def test_nan_reference_components_are_ignored():
    r = case_result(z_ref=False)
    err = error_norm(r.ee, r.ee_d)
    np.testing.assert_allclose(err, np.exp(-r.t), rtol=1e-12, atol=1e-15)
    # an entirely missing reference gives null
    r.ee_d[:] = np.nan
    m = compute_metrics(r)
    assert m["ee_error"] is None
    assert error_norm(r.ee, r.ee_d) is None


def test_nan_rows_are_skipped():
    r = case_result(t_final=4.0)
    r.ee_d[r.t > 3.0, :] = np.nan  # reference ends at t = 3
    m = compute_metrics(r)["ee_error"]
    assert m["final"] == pytest.approx(math.exp(-3.0), rel=1e-12)
    assert m["max_after"]["2"] == pytest.approx(math.exp(-2.0), rel=1e-12)
    assert m["rms"] == pytest.approx(math.sqrt((1 - math.exp(-6.0)) / 6.0), rel=1e-4)


def test_base_velocity_and_eta_errors():
    r = case_result()
    m = compute_metrics(r)
    bv = m["base_velocity_error"]
    assert bv["final"] == pytest.approx(0.1, abs=1e-13)
    assert bv["rms"] == pytest.approx(0.1, abs=1e-13)
    assert all(v == pytest.approx(0.1, abs=1e-13) for v in bv["max_after"].values())
    eta = m["eta_error"]
    assert eta["max_after"]["1"] == pytest.approx(0.2 * math.exp(-2.0), rel=1e-12)
    assert eta["rms"] == pytest.approx(math.sqrt(0.04 * (1 - math.exp(-48.0)) / 48.0), rel=1e-4)
    assert m["zeta_error"] is None


def test_torque_metrics_of_a_sine():
    # tau_j = (j+1) sin(2 pi t) on [0, 12]: |d tau_j| integrates to 4 (j+1) per period
    r = case_result()
    tq = compute_metrics(r)["torque"]
    ne = r.tau.shape[1]
    assert tq["peak_per_actuator"] == pytest.approx([j + 1.0 for j in range(ne)], rel=1e-12)
    assert tq["peak"] == pytest.approx(float(ne), rel=1e-12)
    exact_tv = 12 * 4 * sum(j + 1 for j in range(ne))
    assert tq["total_variation"] == pytest.approx(exact_tv, rel=1e-9)  # the grid hits every extremum
    assert tq["total_variation"] == pytest.approx(float(np.abs(np.diff(r.tau, axis=0)).sum()), rel=1e-14)


def test_run_fields_and_json(tmp_path):
    r = case_result()
    m = compute_metrics(r)
    assert m["wall_time"] == 1.5 and m["nfev"] == 1234
    assert m["status"] == "success" and m["message"] == "reached t_final"
    assert m["t_final"] == 12.0 and m["n_samples"] == r.t.size
    path = tmp_path / "sub" / "metrics.json"
    written = write_metrics(r, path)
    assert json.loads(path.read_text()) == json.loads(json.dumps(written))
    assert json.loads(path.read_text())["ee_error"]["max_after"]["2"] == pytest.approx(math.exp(-2.0), rel=1e-12)
    assert not list(path.parent.glob(".*tmp"))


def test_model_based_metrics():
    r = mbc_result()
    m = compute_metrics(r)
    assert m["ee_error"] is None and m["base_velocity_error"] is None and m["eta_error"] is None
    z = m["zeta_error"]
    assert set(z["max_after"]) == {"1", "2", "5"}
    assert z["max_after"]["5"] == pytest.approx(math.exp(-5.0), rel=1e-12)
    assert z["rms"] == pytest.approx(math.sqrt((1 - math.exp(-12.0)) / 12.0), rel=1e-4)
    json.dumps(m, allow_nan=False)


def test_short_diverged_run():
    r = case_result(t_final=1.5)
    r.status, r.message = "diverged", "t = 1.5: |eta| > 1e6"
    m = compute_metrics(r)
    assert set(m["ee_error"]["max_after"]) == {"1"}
    assert m["status"] == "diverged" and m["t_final"] == 1.5


# ---------------------------------------------------------------------------- settling time

def test_settling_time():
    t = _grid(10.0, 1.0 / 64)
    err = np.exp(-t)
    assert settling_time(t, err, math.exp(-3.0) * (1 + 1e-9)) == 3.0
    assert settling_time(t, err, math.exp(-3.0) * (1 - 1e-9)) == 3.0 + 1.0 / 64  # strict <
    assert settling_time(t, err, 2.0) == 0.0
    assert settling_time(t, err, 1e-9) is None
    bump = err.copy()
    bump[t == 6.0] = 1.0  # a late excursion resets the settling time
    assert settling_time(t, bump, 0.01) == pytest.approx(6.0 + 1.0 / 64)
    bump[-1] = np.nan
    assert settling_time(t, bump, 0.01) is None
    assert settling_time(np.array([]), np.array([]), 1.0) is None


# -------------------------------------------------------------------------------- plotting

def _check_pngs(paths, out, names, prefix=""):
    assert sorted(p.name for p in paths if p.suffix == ".png") == sorted(f"{prefix}{n}.png" for n in names)
    for n in names:
        f = out / f"{prefix}{n}.png"
        assert f.is_file(), f
        data = f.read_bytes()
        assert data[:8] == PNG_MAGIC, f
        assert len(data) > 5_000, (f, len(data))


def test_plot_case_writes_all_figures(tmp_path):
    r = case_result(t_final=6.0, dt=1.0 / 32)
    paths = plot_case(r, tmp_path, prefix="c3_")
    _check_pngs(paths, tmp_path, CASE_FIGURES, prefix="c3_")
    assert len(paths) == len(CASE_FIGURES)
    assert not list(tmp_path.glob(".*"))  # no temporary files left


def test_plot_case_numbers_long_parameter_names_and_keeps_its_layout(tmp_path):
    """A minimal set's names are combinations (TIAGo's: up to 80 characters, 50 of them): the
    legend then says p1 .. p50, and matplotlib keeps its layout (no 'axes sizes collapsed'
    warning, which 50 long names gave)."""
    import warnings

    r = case_result(t_final=3.0, dt=1.0 / 32, n_p=50)
    r.metadata["parameter_names"] = [f"m_b - 24.4589437063*Izz_b + 0.1225467*m_{j} + 3.0329090*mx_{j}"
                                     for j in range(50)]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        paths = plot_case(r, tmp_path)
    assert not [w for w in caught if "collapsed" in str(w.message)]
    _check_pngs(paths, tmp_path, CASE_FIGURES)
    legend = plots._fig_p_hat(r).axes[0].get_legend()
    assert [t.get_text() for t in legend.get_texts()] == [f"p{j + 1}" for j in range(50)]
    # short names are kept
    r8 = case_result(t_final=3.0, dt=1.0 / 32, n_p=8)
    r8.metadata["parameter_names"] = [f"m_{j}" for j in range(8)]
    short = plots._fig_p_hat(r8).axes[0].get_legend()
    assert [t.get_text() for t in short.get_texts()] == [f"m_{j}" for j in range(8)]


def test_plot_case_without_adaptation_or_references(tmp_path):
    r = case_result(t_final=3.0, dt=1.0 / 32, n_p=0)
    r.base_vel_d[:] = np.nan
    paths = plot_result(r, tmp_path)
    _check_pngs(paths, tmp_path, CASE_FIGURES)


def test_plot_mbc_writes_all_figures(tmp_path):
    r = mbc_result()
    paths = plot_mbc(r, tmp_path, formats=("png", "pdf"))
    _check_pngs(paths, tmp_path, MBC_FIGURES)
    pdfs = [p for p in paths if p.suffix == ".pdf"]
    assert sorted(p.stem for p in pdfs) == sorted(MBC_FIGURES)
    assert all(p.read_bytes()[:5] == b"%PDF-" and p.stat().st_size > 5_000 for p in pdfs)
    assert not list(tmp_path.glob(".*"))


def test_plot_result_dispatch(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(plots, "plot_mbc", lambda r, out, **kw: calls.append(("mbc", kw)) or [])
    monkeypatch.setattr(plots, "plot_case", lambda r, out, **kw: calls.append(("case", kw)) or [])
    plots.plot_result(mbc_result(t_final=1.0), tmp_path, ("png", "pdf"))
    plots.plot_result(case_result(t_final=1.0), tmp_path)
    r = case_result(t_final=1.0)
    r.zeta, r.zeta_d = r.q[:, 1:].copy(), r.q[:, 1:].copy()  # zeta present but eta_c nonzero
    plots.plot_result(r, tmp_path)
    assert [c[0] for c in calls] == ["mbc", "case", "case"]
    assert calls[0][1]["formats"] == ("png", "pdf")


def test_plot_rejects_unknown_format(tmp_path):
    with pytest.raises(ValueError, match="formats"):
        plot_case(case_result(t_final=1.0, dt=0.125), tmp_path, formats=("bmp",))


# ------------------------------------------------------------------------- save/load round trip

@pytest.mark.parametrize("make", [case_result, mbc_result])
def test_simresult_save_load_round_trip(tmp_path, make):
    r = make()
    r.metadata = {**r.metadata, "gains": {"Kp": [1.0, 2.0], "lambda": 0.5}, "integrator": "LSODA",
                  "tolerances": {"rtol": 1e-8, "atol": 1e-10}}
    r.save(tmp_path / "run")
    back = SimResult.load(tmp_path / "run")
    for name in ("t", "q", "eta", "eta_c", "eta_c_dot", "tau", "tau_bar", "p_hat", "ee", "ee_d",
                 "base_vel", "base_vel_d", "zeta", "zeta_d"):
        a, b = getattr(r, name), getattr(back, name)
        assert a.shape == b.shape, name
        np.testing.assert_array_equal(a, b, err_msg=name)  # NaN == NaN here
    assert back.metadata == r.metadata
    assert (back.status, back.message, back.nfev, back.wall_time) == (r.status, r.message, r.nfev, r.wall_time)
    assert compute_metrics(back) == compute_metrics(r)
