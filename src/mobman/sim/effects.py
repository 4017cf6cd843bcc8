"""What the real world adds to the ideal loop: disturbances, sensor noise, saturation.

All are deterministic functions of time (noise is a seeded sum of sinusoids, band-limited),
so adaptive integrators see a smooth right-hand side and runs are reproducible.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass, field
from typing import Any, Mapping

import math

import numpy as np

from mobman import expr as _expr
from mobman.numerics import status as st
from mobman.numerics.jit import jit
from mobman.numerics.linalg import matvec, solve

__all__ = ["Disturbance", "SensorNoise", "Effects", "sensor_noise", "actuate", "actuator_command",
           "actuator_output"]


# ---------------------------------------------------------------- the laws (compiled, called from both paths)
@jit
def sensor_noise(t: float, x: np.ndarray, w: np.ndarray, ph: np.ndarray, amp: np.ndarray, xm: np.ndarray) -> None:
    """What the sensors report: xm_i = x_i + a_i sum_k sin(w_ik t + phi_ik) on the first
    ``amp.size`` entries (q and eta), the rest (the controller's own state) copied.

    Parameters
    ----------
    t : float
    x : ndarray
        The true state.
    w, ph : (n_channels, n_components) ndarray
        Angular frequencies and phases (:meth:`SensorNoise.tables`).
    amp : (n_channels,) ndarray
        Amplitude per channel.
    xm : ndarray
        Output, the size of x.
    """
    nc, nk = w.shape
    for i in range(nc):
        acc = 0.0
        for k in range(nk):
            acc += amp[i] * math.sin(w[i, k] * t + ph[i, k])
        xm[i] = x[i] + acc
    for i in range(nc, x.shape[0]):
        xm[i] = x[i]


@jit
def actuator_command(HB: np.ndarray, tau_bar: np.ndarray, saturation: np.ndarray, tau: np.ndarray,
                     work: np.ndarray) -> int:
    """The actuator torques of a reduced input: tau = clip(solve(H^T B, tau_bar), -s, s).

    The first half of :func:`actuate`; a sampled controller computes it once per control
    period and the actuators hold it (zero-order hold).

    Parameters
    ----------
    HB : (n, n) ndarray
        H^T B, the map of actuator torques to the reduced input.
    tau_bar : (n,) ndarray
        The controller's reduced input.
    saturation : (n,) ndarray
        Limits |tau_i| <= s_i (inf: none).
    tau : (n,) ndarray
        Output: the saturated actuator torques.
    work : (>= n * n + n,) ndarray

    Returns
    -------
    int
        OK, or SINGULAR (H^T B singular).
    """
    n = tau_bar.shape[0]
    if solve(HB, tau_bar, tau, work, 0.0) != 0:
        return st.SINGULAR
    for i in range(n):
        tau[i] = min(max(tau[i], -saturation[i]), saturation[i])
    return st.OK


@jit
def actuator_output(HB: np.ndarray, tau: np.ndarray, disturbance: np.ndarray, tau_bar_applied: np.ndarray,
                    work: np.ndarray) -> None:
    """What reaches the plant from actuator torques tau: H^T B (tau + disturbance).

    The second half of :func:`actuate`.

    Parameters
    ----------
    HB : (n, n) ndarray
    tau : (n,) ndarray
        The (saturated) actuator torques.
    disturbance : (n,) ndarray
        Torques added at the actuators after saturation.
    tau_bar_applied : (n,) ndarray
        Output: the reduced input reaching the plant.
    work : (>= n,) ndarray
    """
    n = tau.shape[0]
    applied = work[0:n]
    for i in range(n):
        applied[i] = tau[i] + disturbance[i]
    matvec(HB, applied, tau_bar_applied)


@jit
def actuate(HB: np.ndarray, tau_bar: np.ndarray, saturation: np.ndarray, disturbance: np.ndarray,
            tau: np.ndarray, tau_bar_applied: np.ndarray, work: np.ndarray) -> int:
    """The actuators: tau = clip(solve(H^T B, tau_bar), -s, s) and what reaches the plant,
    H^T B (tau + disturbance): :func:`actuator_command`, then :func:`actuator_output`.

    Parameters
    ----------
    HB : (n, n) ndarray
        H^T B, the map of actuator torques to the reduced input.
    tau_bar : (n,) ndarray
        The controller's reduced input.
    saturation : (n,) ndarray
        Limits |tau_i| <= s_i (inf: none).
    disturbance : (n,) ndarray
        Torques added at the actuators after saturation.
    tau : (n,) ndarray
        Output: the saturated actuator torques.
    tau_bar_applied : (n,) ndarray
        Output: the reduced input reaching the plant.
    work : (>= n * n + 2 n,) ndarray

    Returns
    -------
    int
        OK, or SINGULAR (H^T B singular).
    """
    n = tau_bar.shape[0]
    if actuator_command(HB, tau_bar, saturation, tau, work[n:]) != st.OK:
        return st.SINGULAR
    actuator_output(HB, tau, disturbance, tau_bar_applied, work)
    return st.OK


def _compile_exprs(exprs, name: str):
    return [_expr.compile_derivatives(e, f"{name}[{i}]", order=0) for i, e in enumerate(exprs)]


@dataclass(frozen=True)
class Disturbance:
    """External torques added at the actuators, [tau_R, tau_L, tau_1..tau_n], as expressions of t."""

    torque: tuple[str, ...]

    def __post_init__(self) -> None:
        if isinstance(self.torque, (str, bytes)) or not isinstance(self.torque, (list, tuple)):
            raise ValueError(f"disturbance.torque: expected an array of expressions, got {type(self.torque).__name__}")
        object.__setattr__(self, "torque", tuple(_expr.expression_text(x, f"disturbance.torque[{i}]")
                                                 for i, x in enumerate(self.torque)))
        object.__setattr__(self, "_fns", _compile_exprs(self.torque, "disturbance.torque"))

    def __call__(self, t: float) -> np.ndarray:
        return np.array([f(t)[0] for f in self._fns], dtype=float)  # type: ignore[attr-defined]

    def check_span(self, t_final: float) -> None:
        """Refuse torques that are not finite and real on [0, t_final] (ValueError naming the entry)."""
        for i, fn in enumerate(self._fns):  # type: ignore[attr-defined]
            _expr.check_span(fn, f"disturbance.torque[{i}]", t_final)


@dataclass(frozen=True)
class SensorNoise:
    """Band-limited pseudo-random measurement noise on q and eta.

    Each channel is sum_k a_k sin(2 pi f_k t + phi_k) with ``components`` frequencies
    drawn uniformly in [0.1, ``bandwidth``] Hz and amplitudes giving standard deviation
    ``q_std`` (resp. ``eta_std``), from ``seed``.
    """

    q_std: float = 0.0
    eta_std: float = 0.0
    bandwidth: float = 10.0
    components: int = 24
    seed: int = 0

    def __post_init__(self) -> None:
        for k in ("q_std", "eta_std", "bandwidth", "components", "seed"):
            v = getattr(self, k)
            if not isinstance(v, numbers.Real) or isinstance(v, (bool, np.bool_)):
                raise ValueError(f"noise.{k}: expected a number, got {v!r:.40}")
        for k in ("q_std", "eta_std", "bandwidth"):
            v = float(getattr(self, k))
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"noise.{k}: expected a non-negative number, got {v}")
        if self.bandwidth <= 0.1:
            raise ValueError(f"noise.bandwidth: expected > 0.1 Hz, got {self.bandwidth}")
        for k, hi in (("components", 1000), ("seed", 2**63 - 1)):
            v = getattr(self, k)
            if not float(v).is_integer() or not (k == "seed" or v >= 1) or v < 0 or v > hi:
                raise ValueError(f"noise.{k}: expected an integer in [{0 if k == 'seed' else 1}, {hi}], got {v!r}")
            object.__setattr__(self, k, int(v))

    def tables(self, nq: int, ne: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(frequencies, phases, amplitudes) per channel for q and eta channels."""
        rng = np.random.default_rng(self.seed)
        n = nq + ne
        f = rng.uniform(0.1, self.bandwidth, (n, self.components))
        ph = rng.uniform(0, 2 * np.pi, (n, self.components))
        std = np.r_[np.full(nq, self.q_std), np.full(ne, self.eta_std)]
        amp = np.sqrt(2.0 / self.components) * std
        return 2 * np.pi * f, ph, amp, std


@dataclass
class Effects:
    """Disturbance, sensor noise and actuator saturation of one run."""

    disturbance: Disturbance | None = None
    noise: SensorNoise | None = None
    saturation: np.ndarray | None = None      # per-actuator limits |tau| <= s
    _tables: Any = field(default=None, repr=False)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], n_act: int) -> "Effects":
        """From the scenario's [disturbance], [noise] and [actuators] tables."""
        dist = data.get("disturbance")
        noise = data.get("noise")
        act = data.get("actuators", {})
        d = None
        if dist:
            unknown = set(dist) - {"torque"}
            if unknown:
                raise ValueError(f"disturbance.{sorted(unknown)[0]}: unknown key (allowed: torque)")
            tq = dist["torque"]
            if len(tq) != n_act:
                raise ValueError(f"disturbance.torque: expected {n_act} expressions, got {len(tq)}")
            d = Disturbance(tuple(tq))
        nz = None
        if noise:
            allowed = {"q_std", "eta_std", "bandwidth", "components", "seed"}
            unknown = set(noise) - allowed
            if unknown:
                raise ValueError(f"noise.{sorted(unknown)[0]}: unknown key (allowed: {', '.join(sorted(allowed))})")
            nz = SensorNoise(**noise)
        sat = None
        if act:
            unknown = set(act) - {"saturation"}
            if unknown:
                raise ValueError(f"actuators.{sorted(unknown)[0]}: unknown key (allowed: saturation)")
            s = np.asarray(act["saturation"], dtype=float)
            s = np.full(n_act, float(s)) if s.ndim == 0 else s
            if s.shape != (n_act,) or np.any(~np.isfinite(s)) or np.any(s <= 0):
                raise ValueError(f"actuators.saturation: expected a positive number or {n_act} of them")
            sat = s
        return cls(disturbance=d, noise=nz, saturation=sat)

    @property
    def active(self) -> bool:
        """True if any effect is configured."""
        return self.disturbance is not None or self.noise is not None or self.saturation is not None

    def measure(self, t: float, q: np.ndarray, eta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """What the sensors report."""
        if self.noise is None or (self.noise.q_std == 0 and self.noise.eta_std == 0):
            return q, eta
        if self._tables is None:
            self._tables = self.noise.tables(q.size, eta.size)
        w, ph, amp, _ = self._tables
        x = np.concatenate([q, eta]).astype(float)
        xm = np.empty_like(x)
        sensor_noise(float(t), x, w, ph, amp, xm)
        return xm[:q.size], xm[q.size:]

    def actuate(self, t: float, HB: np.ndarray, tau_bar: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(saturated actuator torques, reduced input reaching the plant) for the controller's
        reduced input tau_bar (:func:`actuate`, the disturbance added after saturation)."""
        n = tau_bar.size
        sat = np.full(n, np.inf) if self.saturation is None else np.asarray(self.saturation, dtype=float)
        dist = np.zeros(n) if self.disturbance is None else self.disturbance(t)
        tau, applied = np.zeros(n), np.zeros(n)
        code = actuate(np.ascontiguousarray(HB, dtype=float), np.ascontiguousarray(tau_bar, dtype=float), sat,
                       dist, tau, applied, np.zeros(n * n + 2 * n))
        if code != st.OK:
            raise st.error_of(code)
        return tau, applied

    def describe(self) -> dict:
        """JSON-ready description."""
        out: dict[str, Any] = {}
        if self.disturbance is not None:
            out["disturbance"] = list(self.disturbance.torque)
        if self.noise is not None:
            out["noise"] = {k: getattr(self.noise, k) for k in ("q_std", "eta_std", "bandwidth", "components", "seed")}
        if self.saturation is not None:
            out["saturation"] = self.saturation.tolist()
        return out
