"""What the real world adds to the ideal loop: disturbances, sensor noise, saturation.

All are deterministic functions of time (noise is a seeded sum of sinusoids, band-limited),
so adaptive integrators see a smooth right-hand side and runs are reproducible.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from mobman import expr as _expr

__all__ = ["Disturbance", "SensorNoise", "Effects"]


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
        n = amp[:, None] * np.sin(w * t + ph)
        s = n.sum(axis=1)
        return q + s[:q.size], eta + s[q.size:]

    def actuate(self, t: float, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(saturated commanded torque, torque reaching the plant including disturbances)."""
        sat = tau if self.saturation is None else np.clip(tau, -self.saturation, self.saturation)
        applied = sat if self.disturbance is None else sat + self.disturbance(t)
        return sat, applied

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
