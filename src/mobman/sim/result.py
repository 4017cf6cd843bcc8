"""SimResult: the arrays, metadata and status of one closed-loop run; save, load and export.

A result's own folder format is :meth:`SimResult.save` (``result.npz`` and
``metadata.json``); the exports (pandas, CSV, MATLAB .mat, Parquet) are this module's
functions, which the result's methods call.

Column names are ``t`` and ``<array>_<component>``: ``q_x, q_y, q_theta_b, q_theta_1, ...``,
``ee_x, ee_y, ee_z``, ``ee_d_x, ...``, ``base_vel_x, base_vel_y``, ``p_hat_<name>`` (the
estimated parameters' names where the run recorded them) and 1-based indices elsewhere
(``eta_1, tau_1, ...``). The same names label the columns in the .mat file, where every
array is one variable (``t`` is a column vector), so MATLAB users can ``load run.mat`` and
``plot(t, ee)`` right away.

Every export reads back into a result equal to the original array by array
(:func:`from_pandas`, :func:`read_csv`, :func:`read_mat`; :meth:`SimResult.differences`).
"""

from __future__ import annotations

import io
import json
import re
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from mobman._io import atomic_write_bytes, atomic_write_text

__all__ = ["SimResult", "column_names", "to_pandas", "from_pandas", "to_csv", "read_csv", "to_mat", "read_mat",
           "to_parquet", "FORMATS", "export"]

_ARRAYS = ("t", "q", "eta", "eta_c", "eta_c_dot", "tau", "tau_bar", "p_hat", "ee", "ee_d",
           "base_vel", "base_vel_d", "zeta", "zeta_d")
_EXTRA = "extra__"


@dataclass
class SimResult:
    """Result of :func:`mobman.simulate`, on a uniform time grid.

    Attributes
    ----------
    t : (N,) ndarray
        Output times.
    q : (N, nq) ndarray
        Coordinates [x, y, theta_b, theta_1..theta_n].
    eta : (N, n_eta) ndarray
        Reduced velocities.
    eta_c, eta_c_dot : (N, n_eta) ndarray
        Commanded velocity of the kinematic level and its derivative (zeros for
        controllers without a kinematic level).
    tau : (N, n_eta) ndarray
        Actuator torques [tau_R, tau_L, tau_1..tau_n].
    tau_bar : (N, n_eta) ndarray
        Reduced input H^T B tau.
    p_hat : (N, n_p) ndarray
        Parameter estimates (width 0 without adaptation).
    ee, ee_d : (N, 3) ndarray
        End-effector position, actual and desired (NaN where the reference has none).
    base_vel, base_vel_d : (N, 2) ndarray
        (x_dot, y_dot) of the axle midpoint, actual and desired (NaN where none).
    zeta, zeta_d : (N, k) ndarray
        Joint-space tracking coordinates of the model-based controller (width 0 otherwise).
    status : str
        "success", "diverged" or "failed".
    message : str
        What happened; for a diverged run, the time and the quantity.
    nfev : int
        Number of closed-loop right-hand-side evaluations.
    wall_time : float
        Seconds spent integrating.
    metadata : dict
        Scenario, robot, gains, integrator, tolerances, versions.
    extras : dict of str to ndarray
        What a plant records beyond the model's state, one row per sample (an engine
        plant's roll and pitch, wheel slip, constraint violation, wheel loads: see
        :mod:`mobman.plants.mujoco`); empty for the ideal plant. Saved as ``extra__NAME``
        entries of ``result.npz``.
    """

    t: np.ndarray
    q: np.ndarray
    eta: np.ndarray
    eta_c: np.ndarray
    eta_c_dot: np.ndarray
    tau: np.ndarray
    tau_bar: np.ndarray
    p_hat: np.ndarray
    ee: np.ndarray
    ee_d: np.ndarray
    base_vel: np.ndarray
    base_vel_d: np.ndarray
    zeta: np.ndarray
    zeta_d: np.ndarray
    status: str = "success"
    message: str = ""
    nfev: int = 0
    wall_time: float = 0.0
    metadata: dict[str, Any] = field(default_factory=dict)
    extras: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def success(self) -> bool:
        """True if the run reached its final time."""
        return self.status == "success"

    @property
    def eta_error(self) -> np.ndarray:
        """eta - eta_c, (N, n_eta)."""
        return self.eta - self.eta_c

    @property
    def ee_error(self) -> np.ndarray:
        """p_EE - p_EEd, (N, 3)."""
        return self.ee - self.ee_d

    def save(self, folder: str | Path) -> None:
        """Write ``result.npz`` and ``metadata.json`` into ``folder`` atomically."""
        folder = Path(folder)
        buf = io.BytesIO()
        np.savez_compressed(buf, **{k: getattr(self, k) for k in _ARRAYS},
                            **{f"{_EXTRA}{k}": np.asarray(v) for k, v in self.extras.items()})
        atomic_write_bytes(folder / "result.npz", buf.getvalue())
        meta = {"status": self.status, "message": self.message, "nfev": int(self.nfev),
                "wall_time": float(self.wall_time), **self.metadata}
        atomic_write_text(folder / "metadata.json", json.dumps(meta, indent=2, default=_jsonable))

    @classmethod
    def load(cls, folder: str | Path) -> "SimResult":
        """Load a result written by :meth:`save`."""
        folder = Path(folder)
        with np.load(folder / "result.npz") as data:
            arrays = {k: data[k] for k in _ARRAYS}
            extras = {k[len(_EXTRA):]: data[k] for k in data.files if k.startswith(_EXTRA)}
        meta = json.loads((folder / "metadata.json").read_text())
        status, message = meta.pop("status"), meta.pop("message")
        nfev, wall = meta.pop("nfev"), meta.pop("wall_time")
        return cls(**arrays, status=status, message=message, nfev=nfev, wall_time=wall, metadata=meta,
                   extras=extras)

    # ------------------------------------------------------------------ exports
    def to_pandas(self):
        """All arrays as a :class:`pandas.DataFrame` (see :func:`column_names`)."""

        return to_pandas(self)

    def to_csv(self, path: str | Path) -> Path:
        """Write the arrays as CSV (see :func:`to_csv`)."""

        return to_csv(self, path)

    def to_mat(self, path: str | Path) -> Path:
        """Write a MATLAB .mat file (see :func:`to_mat`)."""

        return to_mat(self, path)

    @classmethod
    def from_mat(cls, path: str | Path) -> "SimResult":
        """Read a .mat file written by :meth:`to_mat`."""

        return read_mat(path)

    @classmethod
    def from_csv(cls, path: str | Path, metadata: dict | None = None) -> "SimResult":
        """Read a CSV file written by :meth:`to_csv` (metadata is not in the CSV)."""

        return read_csv(path, metadata=metadata)

    # ----------------------------------------------------------------- equality
    def differences(self, other: "SimResult", *, arrays_only: bool = False) -> list[str]:
        """What differs from ``other``, one line each (empty if equal).

        Arrays must have equal shapes and equal values (NaN equal to NaN). Unless
        ``arrays_only``, status, message, nfev, wall_time and metadata must be equal too,
        metadata compared as JSON (tuples and lists alike).
        """
        out = []
        if sorted(self.extras) != sorted(other.extras):
            out.append(f"extras: {sorted(self.extras)} vs {sorted(other.extras)}")
        pairs = [(k, getattr(self, k), getattr(other, k)) for k in _ARRAYS]
        pairs += [(f"extras[{k!r}]", self.extras[k], other.extras[k]) for k in sorted(self.extras)
                  if k in other.extras]
        for k, a, b in pairs:
            a, b = np.asarray(a), np.asarray(b)
            if a.shape != b.shape:
                out.append(f"{k}: shape {a.shape} vs {b.shape}")
            elif not np.array_equal(a, b, equal_nan=True):
                bad = np.flatnonzero(~((a == b) | (np.isnan(a) & np.isnan(b))).ravel())
                out.append(f"{k}: {bad.size} of {a.size} values differ (first at flat index {bad[0]})")
        if arrays_only:
            return out
        for k in ("status", "message", "nfev", "wall_time"):
            if getattr(self, k) != getattr(other, k):
                out.append(f"{k}: {getattr(self, k)!r} vs {getattr(other, k)!r}")
        ma, mb = (json.loads(json.dumps(m, default=_jsonable, sort_keys=True))
                  for m in (self.metadata, other.metadata))
        if ma != mb:
            keys = sorted(k for k in set(ma) | set(mb) if ma.get(k) != mb.get(k))
            out.append(f"metadata: differs in {', '.join(keys)}")
        return out

    def equals(self, other: "SimResult", *, arrays_only: bool = False) -> bool:
        """True if :meth:`differences` finds nothing."""
        return not self.differences(other, arrays_only=arrays_only)


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    return str(x)


assert {f.name for f in fields(SimResult)} >= set(_ARRAYS)


#: Formats of :func:`export`: name -> file suffix.
FORMATS = {"csv": ".csv", "mat": ".mat", "parquet": ".parquet"}

_SERIES = tuple(a for a in _ARRAYS if a != "t")


def _clean(name: str) -> str:
    s = re.sub(r"[^0-9A-Za-z_]+", "_", str(name)).strip("_")
    return s or "p"


def _components(result: SimResult, name: str, width: int) -> list[str]:
    """Component labels of array ``name`` (width ``width``)."""
    if name in ("ee", "ee_d") and width == 3:
        return ["x", "y", "z"]
    if name in ("base_vel", "base_vel_d") and width == 2:
        return ["x", "y"]
    if name == "q" and width >= 3:
        return ["x", "y", "theta_b"] + [f"theta_{i}" for i in range(1, width - 2)]
    if name in ("zeta", "zeta_d") and width >= 2:
        return ["y", "theta_b"] + [f"theta_{i}" for i in range(1, width - 1)]
    if name == "p_hat":
        names = (result.metadata or {}).get("parameter_names")
        if isinstance(names, (list, tuple)) and len(names) == width:
            labels = [_clean(n) for n in names]
            if len(set(labels)) == width:
                return labels
    return [str(i) for i in range(1, width + 1)]


def column_names(result: SimResult) -> dict[str, list[str]]:
    """Array name -> its column names (``t`` first, then the arrays of :data:`_ARRAYS`)."""
    out = {"t": ["t"]}
    for name in _SERIES:
        a = np.asarray(getattr(result, name))
        width = a.shape[1] if a.ndim == 2 else 1
        out[name] = [f"{name}_{c}" for c in _components(result, name, width)]
    return out


def _widths_from_columns(columns: list[str]) -> dict[str, list[str]]:
    """Group column names by array (longest matching array prefix wins)."""
    groups: dict[str, list[str]] = {name: [] for name in _SERIES}
    by_length = sorted(_SERIES, key=len, reverse=True)
    for col in columns:
        if col == "t":
            continue
        for name in by_length:
            if col.startswith(name + "_"):
                groups[name].append(col)
                break
        else:
            raise ValueError(f"column {col!r}: not a SimResult column (expected t or <array>_<component>)")
    return groups


# --------------------------------------------------------------------------- pandas
def to_pandas(result: SimResult):
    """All arrays as one :class:`pandas.DataFrame`, one row per output time.

    ``t`` is a column (not the index) so that CSV and Parquet keep it; metadata, status
    and message are in ``DataFrame.attrs``.
    """
    import pandas as pd

    cols = column_names(result)
    data: dict[str, np.ndarray] = {"t": np.asarray(result.t, dtype=float)}
    for name in _SERIES:
        a = np.asarray(getattr(result, name), dtype=float)
        a = a.reshape(len(result.t), -1)
        for j, c in enumerate(cols[name]):
            data[c] = a[:, j]
    df = pd.DataFrame(data)
    df.attrs.update({"status": result.status, "message": result.message, "nfev": int(result.nfev),
                     "wall_time": float(result.wall_time), "metadata": _json_normal(result.metadata)})
    return df


def from_pandas(df, *, metadata: dict | None = None, status: str | None = None,
                message: str | None = None) -> SimResult:
    """A SimResult from a frame written by :func:`to_pandas` (or read back from CSV/Parquet)."""
    columns = [str(c) for c in df.columns]
    if "t" not in columns:
        raise ValueError("frame: no column 't'")
    groups = _widths_from_columns(columns)
    n = len(df)
    arrays = {"t": df["t"].to_numpy(dtype=float)}
    for name in _SERIES:
        cols = groups[name]
        arrays[name] = df[cols].to_numpy(dtype=float) if cols else np.zeros((n, 0))
    attrs = dict(getattr(df, "attrs", {}) or {})
    return SimResult(**arrays, status=status or attrs.get("status", "success"),
                     message=message if message is not None else attrs.get("message", ""),
                     nfev=int(attrs.get("nfev", 0)), wall_time=float(attrs.get("wall_time", 0.0)),
                     metadata=dict(metadata if metadata is not None else attrs.get("metadata", {})))


# --------------------------------------------------------------------------- CSV
def to_csv(result: SimResult, path: str | Path) -> Path:
    """Write the arrays as CSV (header row of column names, full float precision).

    NaN (a component without a reference) is written as ``NaN``. Metadata is not part
    of the CSV; keep ``metadata.json`` beside it.
    """
    path = Path(path)
    cols = column_names(result)
    header = [c for name in ("t", *_SERIES) for c in cols[name]]
    n = len(result.t)
    block = np.hstack([np.asarray(result.t, dtype=float).reshape(n, 1)] +
                      [np.asarray(getattr(result, name), dtype=float).reshape(n, -1) for name in _SERIES])
    buf = io.StringIO()
    buf.write(",".join(header) + "\n")
    np.savetxt(buf, block, delimiter=",", fmt="%.17g")
    atomic_write_text(path, buf.getvalue())
    return path


def read_csv(path: str | Path, *, metadata: dict | None = None) -> SimResult:
    """Read a file written by :func:`to_csv` back into a SimResult (numpy only)."""
    path = Path(path)
    with path.open() as fh:
        header = fh.readline().strip().split(",")
    if not header or header[0] != "t":
        raise ValueError(f"{path}: not a mobman CSV export (first column must be t)")
    block = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if block.shape[0] and block.shape[1] != len(header):
        raise ValueError(f"{path}: {block.shape[1]} values per row for {len(header)} columns")
    groups = _widths_from_columns(header)
    index = {c: j for j, c in enumerate(header)}
    n = block.shape[0]
    arrays = {"t": block[:, 0].copy()}
    for name in _SERIES:
        cols = groups[name]
        arrays[name] = block[:, [index[c] for c in cols]] if cols else np.zeros((n, 0))
    return SimResult(**arrays, metadata=dict(metadata or {}))


# --------------------------------------------------------------------------- MATLAB
def to_mat(result: SimResult, path: str | Path) -> Path:
    """Write a MATLAB .mat file (v5, compressed) with scipy.io.savemat.

    Variables: every array (``t`` as an N x 1 column), ``status``, ``message``, ``nfev``,
    ``wall_time``, ``metadata_json`` (the metadata as JSON text) and ``columns``, a struct
    with the column labels of each array (a cell array of char).
    """
    from scipy.io import savemat

    path = Path(path)
    n = len(result.t)
    data: dict[str, Any] = {"t": np.asarray(result.t, dtype=float).reshape(n, 1)}
    for name in _SERIES:
        data[name] = np.asarray(getattr(result, name), dtype=float).reshape(n, -1)
    data.update(status=result.status, message=result.message, nfev=float(result.nfev),
                wall_time=float(result.wall_time),
                metadata_json=json.dumps(result.metadata, default=_jsonable))
    data["columns"] = {name: np.array(cols, dtype=object) for name, cols in column_names(result).items()}
    buf = io.BytesIO()
    savemat(buf, data, do_compression=True, oned_as="column")
    atomic_write_bytes(path, buf.getvalue())
    return path


def _mat_str(x: Any) -> str:
    a = np.asarray(x)
    if a.size == 0:
        return ""
    return str(a.ravel()[0])


def read_mat(path: str | Path) -> SimResult:
    """Read a file written by :func:`to_mat` back into a SimResult."""
    from scipy.io import loadmat

    d = loadmat(Path(path), squeeze_me=False)
    missing = [k for k in _ARRAYS if k not in d]
    if missing:
        raise ValueError(f"{path}: not a mobman .mat export (missing {', '.join(missing)})")
    t = np.asarray(d["t"], dtype=float).ravel()
    n = t.size
    arrays = {"t": t}
    for name in _SERIES:
        arrays[name] = np.asarray(d[name], dtype=float).reshape(n, -1)
    meta_text = _mat_str(d.get("metadata_json", ""))
    return SimResult(**arrays, status=_mat_str(d.get("status", "success")) or "success",
                     message=_mat_str(d.get("message", "")),
                     nfev=int(np.asarray(d.get("nfev", 0)).ravel()[0]),
                     wall_time=float(np.asarray(d.get("wall_time", 0.0)).ravel()[0]),
                     metadata=json.loads(meta_text) if meta_text else {})


# --------------------------------------------------------------------------- Parquet
def to_parquet(result: SimResult, path: str | Path) -> Path:
    """Write the frame of :func:`to_pandas` as Parquet (needs pyarrow: ``pip install mobman[parquet]``)."""
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        raise ValueError("parquet export needs pyarrow (pip install 'mobman[parquet]')") from None
    path = Path(path)
    df = to_pandas(result)
    df.attrs.clear()  # attrs are not portable in Parquet; keep metadata.json beside it
    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    atomic_write_bytes(path, buf.getvalue())
    return path


def export(result: SimResult, fmt: str, path: str | Path) -> Path:
    """Write ``result`` in format ``fmt`` (a key of :data:`FORMATS`) to ``path``."""
    writers = {"csv": to_csv, "mat": to_mat, "parquet": to_parquet}
    if fmt not in writers:
        raise ValueError(f"format: expected one of {', '.join(FORMATS)}, got {fmt!r}")
    return writers[fmt](result, path)


def _json_normal(x: Any) -> Any:
    """``x`` as it comes back from JSON (tuples become lists, arrays lists, ...)."""
    return json.loads(json.dumps(x, default=_jsonable))
