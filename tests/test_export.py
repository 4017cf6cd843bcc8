"""Exports of a SimResult (pandas, CSV, .mat, Parquet) and save/load round trips, array by array."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.io import loadmat

from mobman.cli import main
from mobman.sim.result import column_names, from_pandas, read_csv, read_mat, to_csv, to_mat
from mobman.runner import run_scenario
from mobman.scenarios import load_scenario
from mobman.sim import SimResult
from mobman.sim.result import _ARRAYS


def synthetic(n: int = 7, *, zeta: int = 0, p: int = 3, seed: int = 0) -> SimResult:
    """A result with NaN references and zero-width arrays, without simulating."""
    rng = np.random.default_rng(seed)
    ee_d = rng.normal(size=(n, 3))
    ee_d[:, 2] = np.nan
    arr = dict(t=np.linspace(0, 1, n), q=rng.normal(size=(n, 5)), eta=rng.normal(size=(n, 4)),
               eta_c=rng.normal(size=(n, 4)), eta_c_dot=rng.normal(size=(n, 4)), tau=rng.normal(size=(n, 4)),
               tau_bar=rng.normal(size=(n, 4)), p_hat=rng.normal(size=(n, p)), ee=rng.normal(size=(n, 3)),
               ee_d=ee_d, base_vel=rng.normal(size=(n, 2)), base_vel_d=np.full((n, 2), np.nan),
               zeta=rng.normal(size=(n, zeta)), zeta_d=rng.normal(size=(n, zeta)))
    meta = {"scenario": "synthetic", "parameter_names": [f"p{j}" for j in range(p)], "tuple": (1, 2),
            "nested": {"a": [1.5, None]}}
    return SimResult(**arr, status="diverged", message="diverged at t = 1 s: q[2] = 1e7", nfev=42,
                     wall_time=0.125, metadata=meta)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("export_run")
    scn = load_scenario("case1").with_overrides({"sim.t_final": 0.5})
    result, _ = run_scenario(scn, folder, figures=False)
    return result, folder


def test_save_load_round_trip_equal_array_by_array(run):
    result, folder = run
    loaded = SimResult.load(folder)
    assert loaded.differences(result) == []
    for name in _ARRAYS:
        a, b = getattr(result, name), getattr(loaded, name)
        assert a.shape == b.shape and a.dtype == b.dtype, name
        np.testing.assert_array_equal(a, b, err_msg=name)   # NaN equal to NaN
    assert loaded.equals(result)


def test_save_load_synthetic_with_zero_widths(tmp_path):
    r = synthetic(zeta=0, p=0)
    r.save(tmp_path)
    back = SimResult.load(tmp_path)
    assert back.differences(r) == []
    assert back.zeta.shape == (7, 0) and back.p_hat.shape == (7, 0)


def test_differences_names_what_differs():
    a, b = synthetic(), synthetic()
    assert a.equals(b)
    b.q[3, 1] += 1e-12
    b.zeta = np.zeros((7, 1))
    b.status = "success"
    b.metadata = {**b.metadata, "scenario": "other"}
    diffs = a.differences(b)
    assert any(d.startswith("q: 1 of 35 values differ") for d in diffs)
    assert any(d.startswith("zeta: shape") for d in diffs)
    assert any(d.startswith("status") for d in diffs)
    assert any(d.startswith("metadata: differs in scenario") for d in diffs)
    assert a.differences(b, arrays_only=True) == [d for d in diffs if d.split(":")[0] in ("q", "zeta")]


def test_to_pandas_columns_and_values(run):
    result, _ = run
    df = result.to_pandas()
    assert len(df) == len(result.t)
    assert list(df.columns[:6]) == ["t", "q_x", "q_y", "q_theta_b", "q_theta_1", "q_theta_2"]
    assert {"ee_x", "ee_d_z", "base_vel_d_y", "eta_c_dot_4", "tau_bar_1"} <= set(df.columns)
    assert sum(c.startswith("p_hat_") for c in df.columns) == result.p_hat.shape[1] == 6
    np.testing.assert_array_equal(df[["ee_x", "ee_y", "ee_z"]].to_numpy(), result.ee)
    np.testing.assert_array_equal(df["t"].to_numpy(), result.t)
    assert df.attrs["status"] == result.status
    assert from_pandas(df).differences(result) == []


def test_p_hat_columns_use_parameter_names():
    r = synthetic(p=3)
    assert column_names(r)["p_hat"] == ["p_hat_p0", "p_hat_p1", "p_hat_p2"]
    r.metadata["parameter_names"] = ["m_t", "m2 L2", "m2*L2^2"]
    assert column_names(r)["p_hat"] == ["p_hat_m_t", "p_hat_m2_L2", "p_hat_m2_L2_2"]


@pytest.mark.parametrize("zeta,p", [(0, 3), (4, 0)])
def test_csv_round_trip(tmp_path, zeta, p):
    r = synthetic(zeta=zeta, p=p)
    path = to_csv(r, tmp_path / "r.csv")
    header = path.read_text().splitlines()[0].split(",")
    assert header[0] == "t" and "ee_d_z" in header
    assert "NaN" in path.read_text().splitlines()[1] or "nan" in path.read_text().splitlines()[1]
    back = read_csv(path)
    assert back.differences(r, arrays_only=True) == []
    assert SimResult.from_csv(path).equals(r, arrays_only=True)


def test_csv_read_with_pandas(run, tmp_path):
    pd = pytest.importorskip("pandas")
    result, _ = run
    result.to_csv(tmp_path / "r.csv")
    df = pd.read_csv(tmp_path / "r.csv")
    assert from_pandas(df).differences(result, arrays_only=True) == []


@pytest.mark.parametrize("zeta,p", [(0, 3), (4, 0)])
def test_mat_round_trip(tmp_path, zeta, p):
    r = synthetic(zeta=zeta, p=p)
    path = to_mat(r, tmp_path / "r.mat")
    back = read_mat(path)
    assert back.differences(r) == []                       # arrays, status, message, metadata
    raw = loadmat(path)
    assert raw["t"].shape == (7, 1)                          # a column for MATLAB
    assert raw["q"].shape == (7, 5) and raw["zeta"].shape == (7, zeta)
    assert json.loads(str(raw["metadata_json"][0]))["scenario"] == "synthetic"
    assert str(raw["status"][0]) == "diverged"


def test_mat_round_trip_of_a_run(run, tmp_path):
    result, _ = run
    back = SimResult.from_mat(result.to_mat(tmp_path / "run.mat"))
    assert back.differences(result) == []


def test_parquet_round_trip(run, tmp_path):
    pytest.importorskip("pyarrow")
    pd = pytest.importorskip("pandas")
    from mobman.sim.result import to_parquet

    result, _ = run
    to_parquet(result, tmp_path / "r.parquet")
    assert from_pandas(pd.read_parquet(tmp_path / "r.parquet")).differences(result, arrays_only=True) == []


def test_read_csv_rejects_other_files(tmp_path):
    (tmp_path / "x.csv").write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="first column must be t"):
        read_csv(tmp_path / "x.csv")
    (tmp_path / "y.csv").write_text("t,bogus_1\n1,2\n")
    with pytest.raises(ValueError, match="bogus_1"):
        read_csv(tmp_path / "y.csv")


# ------------------------------------------------------------------ CLI
@pytest.mark.parametrize("fmt,suffix", [("csv", ".csv"), ("mat", ".mat")])
def test_cli_export(run, tmp_path, capsys, fmt, suffix):
    result, folder = run
    out = tmp_path / f"r{suffix}"
    assert main(["export", fmt, str(folder), "-o", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    back = read_csv(out) if fmt == "csv" else read_mat(out)
    assert back.differences(result, arrays_only=True) == []


def test_cli_export_default_path(run, capsys):
    _, folder = run
    assert main(["export", "mat", str(folder), "--quiet"]) == 0
    assert (folder / "result.mat").is_file()
    assert capsys.readouterr().out == ""


@pytest.mark.parametrize("fmt", ["csv", "mat", "parquet"])
def test_cli_export_bad_folder_exit_2(tmp_path, capsys, fmt):
    assert main(["export", fmt, str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mobman: error:") and "not a run folder" in err[0]
    assert main(["export", fmt, str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not found" in err[0]


def test_cli_export_unknown_format_exit_2(capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(["export", "xlsx", str(tmp_path)])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "xlsx" in err[0]
