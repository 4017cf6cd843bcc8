"""Parameter sets: the minimal (identifiable) set and the thesis's own sets.

A parameter set theta is a linear image of the standard parameters pi: theta = T pi,
with a map Pi back (pi ~ Pi theta) such that the dynamics cannot tell Pi T pi from pi.
The regressor in the set is then Y_theta = Y_pi Pi, and Y_theta theta = Y_pi pi.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg

if TYPE_CHECKING:  # pragma: no cover
    from mobman.model.model import Model

__all__ = ["ParameterSet", "minimal_set", "named_set", "PARAMETER_SETS", "random_states"]

PARAMETER_SETS = ("thesis6", "thesis8")


@dataclass(frozen=True)
class ParameterSet:
    """A parameter set: names, the map T from standard parameters and the map Pi back.

    Attributes
    ----------
    name : str
    names : tuple of str
        Human-readable name of each parameter (for the minimal set, the linear
        combination of standard parameters it stands for).
    T : (n_set, n_std) ndarray
        theta = T pi.
    Pi : (n_std, n_set) ndarray
        Y_theta = Y_pi Pi.
    """

    name: str
    names: tuple[str, ...]
    T: np.ndarray
    Pi: np.ndarray

    @property
    def size(self) -> int:
        """Number of parameters in the set."""
        return len(self.names)

    def from_standard(self, pi: np.ndarray) -> np.ndarray:
        """theta = T pi."""
        return self.T @ np.asarray(pi, dtype=float)

    def regressor(self, y_standard: np.ndarray) -> np.ndarray:
        """Y_theta = Y_pi Pi."""
        return y_standard @ self.Pi


def random_states(model: "Model", count: int, seed: int = 0):
    """Seeded random states (q, eta, eta_r, eta_r_dot) for identification and tests."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = rng.uniform(-np.pi, np.pi, model.nq)
        q[:2] = rng.uniform(-3, 3, 2)
        yield (q, rng.normal(size=model.n_eta), rng.normal(size=model.n_eta),
               rng.normal(size=model.n_eta))


_REGRESSORS: dict[tuple[str, int, int], tuple[np.ndarray, ...]] = {}
_MAX_REGRESSORS = 64


def _regressors(model: "Model", count: int, seed: int) -> tuple[np.ndarray, ...]:
    """The standard regressors at :func:`random_states` ``(model, count, seed)``, read-only.

    They depend on the geometry only (the regressor has no parameters; the states are
    seeded), so models of one geometry key share them within a process: a sweep over
    masses and inertias builds a model and its parameter sets per run.
    """
    key = getattr(model, "key", None)
    hit = _REGRESSORS.get((key, count, seed)) if isinstance(key, str) else None
    if hit is not None:
        return hit
    ys = tuple(model.regressor(*s) for s in random_states(model, count, seed))
    for y in ys:
        y.setflags(write=False)
    if isinstance(key, str):
        if len(_REGRESSORS) >= _MAX_REGRESSORS:
            _REGRESSORS.pop(next(iter(_REGRESSORS)))
        _REGRESSORS[(key, count, seed)] = ys
    return ys


def _stacked(model: "Model", count: int = 40, seed: int = 12345) -> np.ndarray:
    return np.vstack(_regressors(model, count, seed))


def _combination_name(coeffs: dict[str, float]) -> str:
    parts = []
    for name, c in coeffs.items():
        if abs(c - 1.0) < 1e-12:
            term = name
        elif abs(c + 1.0) < 1e-12:
            term = f"-{name}"
        else:
            term = f"{c:.12g}*{name}"
        parts.append(term)
    return " + ".join(parts).replace("+ -", "- ")


def minimal_set(model: "Model", *, rtol: float = 1e-9) -> ParameterSet:
    """The minimal (base) parameter set by QR with column pivoting of a stacked regressor.

    Columns of Y_pi sampled at random states are split into an independent set S and a
    dependent set D with Y_D = Y_S W; the base parameters are beta = pi_S + W pi_D, and
    Y_beta = Y_pi[:, S]. Standard parameters that never enter the dynamics drop out.
    """
    y = _stacked(model)
    scale = np.linalg.norm(y, axis=0)
    used = np.flatnonzero(scale > rtol * max(scale.max(), 1.0))
    ys = y[:, used] / scale[used]
    _, r, piv = scipy.linalg.qr(ys, mode="economic", pivoting=True)
    diag = np.abs(np.diag(r))
    rank = int(np.sum(diag > rtol * diag[0]))
    s_idx = np.sort(used[piv[:rank]])
    d_idx = np.setdiff1d(used, s_idx)
    w = np.linalg.lstsq(y[:, s_idx], y[:, d_idx], rcond=None)[0] if d_idx.size else np.zeros((rank, 0))
    w[np.abs(w) < 1e-10] = 0.0
    n_std = model.n_p
    T = np.zeros((rank, n_std))
    T[np.arange(rank), s_idx] = 1.0
    T[:, d_idx] = w
    Pi = np.zeros((n_std, rank))
    Pi[s_idx, np.arange(rank)] = 1.0
    names = []
    for j in range(rank):
        coeffs = {model.param_names[s_idx[j]]: 1.0}
        for k, d in enumerate(d_idx):
            if w[j, k] != 0.0:
                coeffs[model.param_names[d]] = float(w[j, k])
        names.append(_combination_name(coeffs))
    return ParameterSet("minimal", tuple(names), T, Pi)


def named_set(model: "Model", name: str) -> ParameterSet:
    """The thesis's parameter sets, for a robot with the structure of ``thesis_5dof``.

    ``thesis6`` = [m_t, m2 L2, m2 L2^2, I_b, I1, I2] (Appendix A.3, wheel-rate form);
    ``thesis8`` = [m_b, m1, m2, m2 L2, m2 L2^2, I_b, I1, I2] (Eq. A.10). Here L2 is the CoM
    distance of link 2, I2 its inertia about its CoM (times the identity), I1 link 1's
    moment about the vertical and I_b the base's yaw inertia.

    Raises
    ------
    ValueError
        If the robot's dynamics cannot be written in that set.
    """
    if name not in PARAMETER_SETS:
        raise ValueError(f"parameter_set: expected one of {', '.join(PARAMETER_SETS)}, got {name!r}")
    idx = {n: i for i, n in enumerate(model.param_names)}
    if model.robot.n_links != 2:
        raise ValueError(f"parameter_set {name!r}: defined for the thesis's 2-link arm, "
                         f"robot {model.robot.name!r} has {model.robot.n_links} links")
    rows: list[tuple[str, dict[str, float]]] = []
    masses = [("m_t", {"m_b": 1, "m_1": 1, "m_2": 1})] if name == "thesis6" else \
        [("m_b", {"m_b": 1}), ("m1", {"m_1": 1}), ("m2", {"m_2": 1})]
    rows += masses
    rows += [("m2 L2", {"mx_2": 1}), ("m2 L2^2", {"Iyy_2": 1, "Ixx_2": -1}), ("I_b", {"Izz_b": 1}),
             ("I1", {"Izz_1": 1}), ("I2", {"Ixx_2": 1})]
    T = np.zeros((len(rows), model.n_p))
    for j, (_, comb) in enumerate(rows):
        for k, c in comb.items():
            T[j, idx[k]] = c
    Pi = np.zeros((model.n_p, len(rows)))
    col = {n: j for j, (n, _) in enumerate(rows)}
    if name == "thesis6":
        Pi[idx["m_b"], col["m_t"]] = 1
    else:
        for n_, k in (("m_b", "m_b"), ("m1", "m_1"), ("m2", "m_2")):
            Pi[idx[k], col[n_]] = 1
    Pi[idx["mx_2"], col["m2 L2"]] = 1
    for k in ("Iyy_2", "Izz_2"):
        Pi[idx[k], col["m2 L2^2"]] = 1
        Pi[idx[k], col["I2"]] = 1
    Pi[idx["Ixx_2"], col["I2"]] = 1
    Pi[idx["Izz_b"], col["I_b"]] = 1
    Pi[idx["Izz_1"], col["I1"]] = 1
    pset = ParameterSet(name, tuple(n for n, _ in rows), T, Pi)
    pi = model.parameter_vector()
    for y in _regressors(model, 8, 7):
        ref = y @ pi
        got = y @ (Pi @ (T @ pi))
        if np.linalg.norm(got - ref) > 1e-9 * max(1.0, np.linalg.norm(ref)):
            raise ValueError(f"parameter_set {name!r}: robot {model.robot.name!r} does not have the "
                             "thesis robot's structure (its dynamics are not linear in this set)")
    return pset
