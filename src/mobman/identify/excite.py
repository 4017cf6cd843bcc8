"""Exciting trajectories: finite Fourier series optimised for the stacked regressor's condition.

The trajectory is designed in zeta = [y, theta_b, theta_1, ..., theta_n] (the coordinates of
the computed-torque law and of :class:`~mobman.control.computed_torque.ZetaKinematic`): each
coordinate is a finite Fourier series of one fundamental period T,

    zeta_j(t) = c_j + sum_k (a_jk sin(k w t) + b_jk cos(k w t)),   w = 2 pi / T,

with sum_k k a_jk = 0 so that the robot starts at rest. The base's forward speed follows
from the rolling constraint, v = y_dot / sin(theta_b), omega = theta_b_dot, and x from
integrating v cos(theta_b) (it does not enter the regressor, which is invariant under
translations). The coefficients minimise the condition number of the regressor of the
minimal parameters stacked over a period, Y(q, eta, eta, eta_dot) at N samples, subject to
joint position and rate limits, a heading band that keeps sin(theta_b) away from zero (the
zeta map is singular there), base speed and yaw-rate limits and wheel-rate limits
(scipy's SLSQP; the limits are sampled at max(4 N, 1000) points per period, so between
samples they can be exceeded by about 1e-4 of the amplitude). This is Swevers et al.'s design
(IEEE TRA 1997) for a mobile base: any robot, any number of joints, as the same series.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["ExciteOptions", "ExcitingTrajectory", "excite_scenario", "exciting_trajectory"]


@dataclass(frozen=True, kw_only=True)
class ExciteOptions:
    """Options of :func:`exciting_trajectory`.

    Parameters
    ----------
    period : float
        Fundamental period T, s (the series repeats every T).
    harmonics : int
        Number of harmonics (frequencies 1/T .. harmonics/T).
    joint_limits : tuple of (lo, hi), optional
        Arm joint limits, rad; None: (-pi/2, pi/2) for every joint.
    joint_rate : float
        |theta_i_dot| limit, rad/s.
    heading : (lo, hi)
        Band of theta_b, rad (sin(theta_b) must stay away from zero).
    speed : float
        |v| limit of the base, m/s.
    yaw_rate : float
        |omega| limit of the base, rad/s.
    wheel_rate : float
        |wheel rate| limit, rad/s.
    samples : int
        Regressor samples per period in the objective.
    max_iter : int
        SLSQP iterations.
    seed : int
        Seed of the initial coefficients.
    """

    period: float = 10.0
    harmonics: int = 4
    joint_limits: tuple[tuple[float, float], ...] | None = None
    joint_rate: float = 1.5
    heading: tuple[float, float] = (math.pi / 6, 5 * math.pi / 6)
    speed: float = 0.6
    yaw_rate: float = 1.0
    wheel_rate: float = 10.0
    samples: int = 120
    max_iter: int = 150
    seed: int = 0

    def __post_init__(self) -> None:
        errs = []
        for name in ("period", "joint_rate", "speed", "yaw_rate", "wheel_rate"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                errs.append(f"{name}: expected a positive number, got {v!r}")
        for name, lo in (("harmonics", 1), ("samples", 20), ("max_iter", 1)):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= lo):
                errs.append(f"{name}: expected an integer >= {lo}, got {v!r}")
        h = self.heading
        if not (len(h) == 2 and 0 < h[0] < h[1] < math.pi):
            errs.append(f"heading: expected (lo, hi) with 0 < lo < hi < pi, got {h!r}")
        if self.joint_limits is not None:
            for i, lim in enumerate(self.joint_limits):
                if not (len(lim) == 2 and all(math.isfinite(float(x)) for x in lim) and lim[0] < lim[1]):
                    errs.append(f"joint_limits[{i}]: expected (lo, hi) with lo < hi, got {lim!r}")
        if errs:
            raise ValueError("; ".join(errs))


@dataclass(frozen=True)
class ExcitingTrajectory:
    """A designed trajectory: Fourier coefficients of zeta and what they give.

    Attributes
    ----------
    period : float
    offsets : (n_eta,) ndarray
        c_j.
    sin, cos : (n_eta, harmonics) ndarray
        a_jk and b_jk.
    condition_number : float
        Of the stacked minimal-parameter regressor over a period (``samples`` x 4 points).
    velocities : str
        The model's velocity form (eta).
    info : dict
        The optimiser's outcome and the largest use of each limit (fraction of it).
    """

    period: float
    offsets: np.ndarray
    sin: np.ndarray
    cos: np.ndarray
    condition_number: float
    velocities: str
    info: dict = field(default_factory=dict)

    def zeta(self, t: Any, order: int = 0) -> np.ndarray:
        """The ``order``-th derivative of zeta at times t.

        Parameters
        ----------
        t : float or array_like
            Times, s.
        order : int
            Derivative order (0: zeta itself).

        Returns
        -------
        (len(t), n_eta) ndarray
        """
        return _series(self.offsets, self.sin, self.cos, 2 * math.pi / self.period, np.atleast_1d(t), order)

    def expressions(self, digits: int = 12) -> list[str]:
        """zeta_j(t) as expressions of t (:mod:`mobman.expr`), one per coordinate.

        Parameters
        ----------
        digits : int
            Significant digits of the coefficients and frequencies.

        Returns
        -------
        list of str
        """
        w = 2 * math.pi / self.period
        out = []
        for j in range(self.offsets.size):
            terms = [f"{self.offsets[j]:.{digits}g}"]
            for k in range(self.sin.shape[1]):
                fk = f"{(k + 1) * w:.{digits}g}*t"
                terms += [f"{self.sin[j, k]:.{digits}g}*sin({fk})", f"{self.cos[j, k]:.{digits}g}*cos({fk})"]
            out.append(" + ".join(terms).replace("+ -", "- "))
        return out

    def states(self, model: Any, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, eta, eta_dot) of the series at times t (x = 0: the regressor does not depend on it).

        Parameters
        ----------
        model : Model
            Its velocity form maps (v, omega) to eta.
        t : float or array_like
            Times, s.

        Returns
        -------
        q : (len(t), nq) ndarray
        eta, eta_dot : (len(t), n_eta) ndarray
        """
        return _states(model, self, np.atleast_1d(np.asarray(t, dtype=float)))

    def initial_state(self, model: Any) -> tuple[np.ndarray, np.ndarray]:
        """q(0) (x = 0) and eta(0) (= 0: the series starts at rest).

        Parameters
        ----------
        model : Model

        Returns
        -------
        q0 : (nq,) ndarray
        eta0 : (n_eta,) ndarray
        """
        q, eta, _ = self.states(model, [0.0])
        return q[0], eta[0]


def _series(c, a, b, w, t, order):
    k = np.arange(1, a.shape[1] + 1) * w          # (h,)
    ph = np.outer(t, k)                           # (N, h)
    s, co = np.sin(ph), np.cos(ph)
    # d^n/dt^n of sin and cos: cycle with factor k^n
    cyc = [(s, co), (co, -s), (-s, -co), (-co, s)][order % 4]
    f = k ** order
    out = cyc[0] @ (a * f).T + cyc[1] @ (b * f).T
    if order == 0:
        out = out + c
    return out


def _base_map(model) -> np.ndarray:
    w = np.eye(model.n_eta)
    w[:2, :2] = np.linalg.inv(model.to_vw)
    return w


def _states(model, traj: ExcitingTrajectory, t: np.ndarray):
    z0, z1, z2 = (traj.zeta(t, k) for k in range(3))
    th, thd, thdd = z0[:, 1], z1[:, 1], z2[:, 1]
    sn, cs = np.sin(th), np.cos(th)
    v = z1[:, 0] / sn
    vd = (z2[:, 0] * sn - z1[:, 0] * cs * thd) / sn ** 2
    n = t.size
    q = np.zeros((n, model.nq))
    q[:, 1:] = z0
    wm = _base_map(model)
    ve = np.column_stack([v, thd, z1[:, 2:]])
    ae = np.column_stack([vd, thdd, z2[:, 2:]])
    return q, ve @ wm.T, ae @ wm.T


def _pack(x, n, h):
    """Decision vector -> offsets (n,), sin (n, h), cos (n, h); a_j1 = -sum_k>=2 k a_jk (rest at 0)."""
    c = x[:n]
    a_rest = x[n:n + n * (h - 1)].reshape(n, h - 1)
    b = x[n + n * (h - 1):].reshape(n, h)
    a1 = -(a_rest * np.arange(2, h + 1)).sum(axis=1)
    return c, np.column_stack([a1, a_rest]), b


def exciting_trajectory(model: Any, options: ExciteOptions | None = None) -> ExcitingTrajectory:
    """Design an exciting trajectory for ``model`` (see the module docstring).

    Parameters
    ----------
    model : Model
        The robot's model (geometry; its parameter values do not matter).
    options : ExciteOptions, optional

    Returns
    -------
    ExcitingTrajectory

    Raises
    ------
    ValueError
        If ``options.joint_limits`` does not have one pair per arm joint.
    """
    import scipy.optimize

    opt = options or ExciteOptions()
    n, h = model.n_eta, opt.harmonics
    n_arm = n - 2
    lims = np.array(opt.joint_limits if opt.joint_limits is not None else [(-math.pi / 2, math.pi / 2)] * n_arm,
                    dtype=float)
    if lims.shape != (n_arm, 2):
        raise ValueError(f"joint_limits: expected {n_arm} (lo, hi) pairs, got {len(lims)}")
    w = 2 * math.pi / opt.period
    pset = model.parameter_set("minimal")
    t_obj = np.arange(opt.samples) * opt.period / opt.samples
    n_lim = max(4 * opt.samples, 1000)
    t_lim = np.arange(n_lim) * opt.period / n_lim
    lo = np.r_[-np.inf, opt.heading[0], lims[:, 0]]
    hi = np.r_[np.inf, opt.heading[1], lims[:, 1]]
    wm = _base_map(model)
    wheel = np.asarray(model.wheel_map, dtype=float)

    def traj_of(x):
        c, a, b = _pack(x, n, h)
        return ExcitingTrajectory(opt.period, c, a, b, float("nan"), model.velocities)

    def stacked(tr, t):
        q, eta, etad = _states(model, tr, t)
        return np.vstack([model.regressor(q[k], eta[k], eta[k], etad[k]) for k in range(t.size)]) @ pset.Pi

    def objective(x):
        y = stacked(traj_of(x), t_obj)
        sv = np.linalg.svd(y, compute_uv=False)
        return float(np.log(sv[0] / max(sv[-1], 1e-300)))

    def constraints(x):
        tr = traj_of(x)
        z0, z1 = tr.zeta(t_lim, 0), tr.zeta(t_lim, 1)
        g = [(z0[:, 1:] - lo[1:]).ravel(), (hi[1:] - z0[:, 1:]).ravel(),
             (opt.joint_rate - np.abs(z1[:, 2:])).ravel()]
        sn = np.sin(z0[:, 1])
        v = z1[:, 0] / sn
        g += [opt.speed - np.abs(v), opt.yaw_rate - np.abs(z1[:, 1])]
        eta = np.column_stack([v, z1[:, 1:]]) @ wm.T
        g.append((opt.wheel_rate - np.abs(eta @ wheel.T)).ravel())
        return np.concatenate(g)

    rng = np.random.default_rng(opt.seed)
    mid, half = 0.5 * (lo[1:] + hi[1:]), 0.5 * (hi[1:] - lo[1:])
    c0 = np.r_[0.0, mid]
    scale = np.r_[0.3 * opt.speed / w, 0.3 * half]              # amplitude scales per coordinate
    best = None
    for attempt in range(40):      # the largest random start inside the limits (shrunk until it is)
        f = 0.8 ** attempt
        x0 = np.r_[c0, (rng.uniform(-1, 1, (n, h - 1)) * f * scale[:, None] / (4 * h)).ravel(),
                   (rng.uniform(-1, 1, (n, h)) * f * scale[:, None] / (2 * h)).ravel()]
        if np.all(constraints(x0) >= 0):
            best = x0
            break
    if best is None:
        raise ValueError("excite: no feasible start inside the limits (widen joint_limits, heading or the rates)")
    # SLSQP's iterates need not be feasible until it converges: keep the best feasible one seen
    kept = {"x": best, "f": objective(best)}

    def keep(xk):
        if constraints(xk).min() >= -1e-9:
            f = objective(xk)
            if f < kept["f"]:
                kept.update(x=np.array(xk, dtype=float), f=f)

    res = scipy.optimize.minimize(objective, best, method="SLSQP",
                                  constraints=[{"type": "ineq", "fun": constraints}],
                                  options={"maxiter": opt.max_iter, "ftol": 1e-6}, callback=keep)
    for a in (1.0, 0.8, 0.6, 0.4, 0.2, 0.1):     # or a feasible point on the way to SLSQP's last iterate
        keep(best + a * (res.x - best))
    x = kept["x"]
    tr = traj_of(x)
    t_fine = t_lim
    y = stacked(tr, t_fine)
    sv = np.linalg.svd(y, compute_uv=False)
    g = constraints(x)
    info = {"optimizer": "scipy SLSQP", "success": bool(res.success), "message": str(res.message),
            "iterations": int(getattr(res, "nit", 0)), "initial_condition_number": float(np.exp(objective(best))),
            "min_constraint_margin": float(g.min()), "samples": int(t_fine.size),
            "joint_limits": lims.tolist(), "heading": list(opt.heading)}
    return ExcitingTrajectory(opt.period, tr.offsets, tr.sin, tr.cos, float(sv[0] / sv[-1]), model.velocities, info)


def excite_scenario(robot_table: dict, model: Any, traj: ExcitingTrajectory, *, t_final: float, name: str = "excite",
                    adaptation: str = "composite") -> Any:
    """A scenario (:class:`~mobman.scenarios.config.ScenarioConfig`) that tracks ``traj``.

    The controller is the adaptive law on zeta (kind ``zeta_adaptive``: Slotine-Li on the
    joint-space reference, estimates from zero) with ``adaptation``; its data serve
    ``mobman identify`` and its estimates show composite adaptation's convergence.

    Parameters
    ----------
    robot_table : dict
        The scenario's [robot] table (``{"preset": ...}`` or ``{"spec": ...}``).
    model : Model
        The robot's model (initial state, velocity form).
    traj : ExcitingTrajectory
    t_final : float
        Length of the run, s.
    name : str
    adaptation : {"composite", "gradient"}

    Returns
    -------
    ScenarioConfig
    """
    from mobman.scenarios.config import ScenarioConfig

    q0, eta0 = traj.initial_state(model)
    data = {
        "name": name,
        "summary": (f"Exciting trajectory (finite Fourier series, period {traj.period:g} s, "
                    f"{traj.sin.shape[1]} harmonics): condition number {traj.condition_number:.4g} of the stacked "
                    "minimal regressor; written by mobman excite"),
        "robot": robot_table,
        "model": {"velocities": model.velocities},
        "reference": {"zeta": traj.expressions()},
        "initial": {"q": [float(v) for v in q0], "eta": [float(v) for v in eta0]},
        "controller": {"kind": "zeta_adaptive", "Kzeta": 5.0, "K1": 50.0, "Gamma": 0.1, "composite_gain": 100.0,
                       "parameter_set": "minimal", "p_hat0": "zero", "adaptation": adaptation},
        "sim": {"t_final": float(t_final), "dt": 0.01, "method": "RK45", "rtol": 1e-7, "atol": 1e-9},
    }
    return ScenarioConfig.from_dict(data)
