"""Sampled-data control: the controller runs every 1/control_rate s and the actuators hold its
torques until the next sample (zero-order hold), on any plant.

One driver (:func:`run_sampled`) serves every combination: the ODE plant advanced by fixed
RK4 steps between samples or an engine that steps itself (MuJoCo,
:mod:`mobman.plants.mujoco`), and a controller that is the compiled glue's ``sample``
(:mod:`mobman.fast.sampled`) or the Python controller object (:class:`PythonSampler`).

At each control instant t_j = j T (T = 1 / control_rate) the controller sees the sensor
reading taken ``delay`` seconds earlier (an integer number of periods; before t = delay
it sees the initial reading), its own state z_j and the reference at t_j. It returns the
actuator torques tau_j = clip((H^T B)^-1 tau_bar) at the measured state, held over
[t_j, t_j+1), and z_dot_j; its state advances as a discrete controller's does,
z_j+1 = z_j + T z_dot_j. Between samples the plant sees H^T B (tau_j + disturbance(t)).

The result is recorded on the output grid: the plant's state and end effector at each
output time, the controller's outputs (eta_c, eta_c_dot, tau, zeta) of its latest sample
at or before it, and tau_bar the reduced input reaching the plant then.

Pieces a driver composes
------------------------
A **plant** (:class:`SampledPlant`) holds the true state and advances itself:
``reset(q0, eta0)``, ``reading()`` (the sensors' [q, eta] before noise), ``hold(tau)``,
``advance(t0, t1)`` (raising :class:`~mobman.status.Diverged` or :class:`PlantStop`),
``state()`` ([q, eta] now), ``record(k)`` (its extra outputs at output sample k) and
``evaluations`` (right-hand-side calls or engine steps so far).
A **sampler** is ``sampler(t, xm, u) -> None`` filling u = [tau, z_dot, eta_c, eta_c_dot,
zeta, zeta_d] for the measured state xm = [q, eta, z], raising what the controller raises.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Protocol

import numpy as np

from mobman.numerics.status import Diverged
from mobman.plants.ode import check_state
from mobman.sim.sampled_parts import OdePlant, PlantStop, PythonSampler

__all__ = ["SampledPlant", "PlantStop", "OdePlant", "PythonSampler", "run_sampled", "u_size", "period_steps"]


class SampledPlant(Protocol):
    """What :func:`run_sampled` needs of a plant (see the module docstring)."""

    nq: int
    ne: int
    evaluations: int

    def reset(self, q0: np.ndarray, eta0: np.ndarray) -> None:
        """Put the plant at (q0, eta0) (standing on the ground, for an engine); evaluations from 0."""

    def reading(self) -> np.ndarray:
        """What the sensors read now, [q, eta] (the controller's measurement before noise)."""

    def hold(self, tau: np.ndarray) -> None:
        """Hold the actuator torques tau (n_eta,) until the next call."""

    def advance(self, t0: float, t1: float) -> None:
        """Advance from t0 to t1 s with the held torques; raises Diverged or PlantStop."""

    def state(self) -> np.ndarray:
        """The plant's state now, [q, eta] (what the result records)."""

    def record(self, k: int) -> None:
        """Record what the plant keeps beyond its state for output sample k."""


def u_size(ne: int, nz: int, nzeta: int) -> int:
    """Length of a sampler's output u = [tau, z_dot, eta_c, eta_c_dot, zeta, zeta_d]."""
    return 3 * ne + nz + 2 * nzeta


def period_steps(span: float, step: float, name: str, what: str = "") -> int:
    """``span / step`` as a whole number of steps, or ValueError naming ``name``.

    Parameters
    ----------
    span, step : float
        Seconds.
    name : str
        What ``span`` is, for the message.
    what : str
        What ``step`` is, for the message.

    Returns
    -------
    int
    """
    n = span / step
    k = int(round(n))
    if k < 1 or abs(n - k) > 1e-6 * max(1.0, n):
        of = f"{what} = {step:.6g} s" if what else f"{step:.6g} s"
        raise ValueError(f"{name}: expected a whole multiple of {of}, got {span:.6g} s ({n:.6g} steps)")
    return k


def run_sampled(plant: SampledPlant, sampler: Callable[[float, np.ndarray, np.ndarray], None], *, z0: np.ndarray,
                grid: np.ndarray, period: float, delay_steps: int, u_len: int, bound: float = 1e6,
                max_wall_time: float | None = None, progress: Callable[[float], None] | None = None,
                describe_error: Callable[[BaseException], str] | None = None, timings: list | None = None
                ) -> tuple[np.ndarray, np.ndarray, int, str, int]:
    """Run a sampled-data closed loop over the output grid (see the module docstring).

    Parameters
    ----------
    plant : SampledPlant
        Already reset to the initial state.
    sampler : callable
        ``sampler(t, xm, u)``.
    z0 : ndarray
        The controller's initial state.
    grid : ndarray
        Output times from 0.
    period : float
        Control period T, s.
    delay_steps : int
        Measurement delay in control periods.
    u_len : int
        Length of the sampler's output (:func:`u_size`).
    bound : float
        The controller state's divergence bound (the plant checks its own).
    max_wall_time : float, optional
        Wall-clock budget, s (checked every control period).
    progress : callable, optional
        Called with the time reached, about every 1 % of the run; its ``sample(t, x)``, if it
        has one, with the latest output sample's time and state [q, eta, z]
        (:mod:`mobman.sim.hooks`).
    describe_error : callable, optional
        The words of a failed run for an exception of the sampler (default ``str``).
    timings : list, optional
        Appended with the wall time of each controller call, s.

    A plant with a ``command(t, eta_c, eta_c_dot)`` method (the velocity interface,
    :class:`mobman.sim.interface.ServoPlant`) gets the controller's kinematic level in place of
    its torques, and the controller's state stays where it is (its torque level does not run).

    Returns
    -------
    tuple
        (xs (N, nq + ne + nz) states at the output times reached, U (N, u_len) the
        controller's outputs held at them, output samples done, "" or the stop message,
        controller calls).
    """
    nq, ne = plant.nq, plant.ne
    nz = z0.size
    N = grid.size
    xs = np.empty((N, nq + ne + nz))
    U = np.zeros((N, u_len))
    z = np.array(z0, dtype=float)
    u = np.zeros(u_len)
    xm = np.empty(nq + ne + nz)
    tau = u[:ne]                                      # a view: the plant copies what it holds
    ring = [plant.reading().copy() for _ in range(delay_steps + 1)]
    head = 0
    tol = 1e-9 * period
    clock = time.perf_counter
    commands = getattr(plant, "command", None)
    t_start = clock()
    every = max(1, N // 100)
    from mobman.sim.hooks import sample_hook

    hook = sample_hook(progress)
    calls = 0
    Wz = np.zeros(3)
    t = 0.0
    j = 0
    k = 0

    def sample(t_now: float) -> None:
        nonlocal head, calls
        if delay_steps:
            ring[head] = plant.reading().copy()       # the newest reading replaces the oldest
            head = (head + 1) % len(ring)
            xm[:nq + ne] = ring[head]                # ... which is delay_steps periods old
        else:
            xm[:nq + ne] = plant.reading()
        xm[nq + ne:] = z
        c0 = clock()
        sampler(t_now, xm, u)
        if timings is not None:
            timings.append(clock() - c0)
        if commands is not None:
            u[ne:ne + nz] = 0.0
            commands(t_now, u[ne + nz:2 * ne + nz], u[2 * ne + nz:3 * ne + nz])
        else:
            plant.hold(tau)
        calls += 1

    def record(i: int) -> None:
        xs[i, :nq + ne] = plant.state()
        xs[i, nq + ne:] = z
        U[i] = u
        plant.record(i)

    err = describe_error or (lambda e: str(e))
    try:
        try:
            sample(0.0)
        except (Diverged, PlantStop):
            raise
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            return xs[:0], U[:0], 0, f"failed at t = 0 s: {err(exc)}", calls
        record(0)
        k = 1
        times = grid.tolist()
        while k < N:
            if max_wall_time is not None and clock() - t_start > max_wall_time:
                return xs[:k], U[:k], k, (f"failed at t = {t:.6g} s: wall time {max_wall_time:g} s "
                                          "(max_wall_time) exceeded"), calls
            t_c = (j + 1) * period
            t_o = times[k]
            if t_c <= t_o + tol:
                plant.advance(t, t_c)
                t = t_c
                j += 1
                z += period * u[ne:ne + nz]
                if nz and not check_state(t, z, bound, Wz):
                    raise Diverged(t, f"z[{int(Wz[1])}] = {Wz[2]:.6g}")
                try:
                    sample(t)
                except (Diverged, PlantStop):
                    raise
                except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
                    return xs[:k], U[:k], k, f"failed at t = {t:.6g} s: {err(exc)}", calls
                if abs(t_o - t_c) <= tol:
                    record(k)
                    k += 1
            else:
                plant.advance(t, t_o)
                t = t_o
                record(k)
                k += 1
            if progress is not None and k % every == 0:
                progress(t)
                if hook is not None:
                    hook(float(grid[k - 1]), xs[k - 1])
    except Diverged as exc:
        return xs[:k], U[:k], k, str(exc), calls
    except PlantStop as exc:
        return xs[:k], U[:k], k, str(exc), calls
    return xs, U, N, "", calls


def assemble(model: Any, reference: Any, effects: Any, t: np.ndarray, xs: np.ndarray, U: np.ndarray, *,
             nzeta: int, ee: np.ndarray | None = None, base_vel: np.ndarray | None = None) -> Any:
    """The SimResult of a sampled run from its states and the controller's held outputs.

    Parameters
    ----------
    model : Model
        The robot's model: H^T B, the end effector and the base velocity where the plant
        gives none.
    reference : Reference
    effects : Effects or None
        Its disturbance is part of what reaches the plant.
    t : (N,) ndarray
    xs : (N, nq + ne + nz) ndarray
    U : (N, u_len) ndarray
        The sampler's outputs held at each output time.
    nzeta : int
    ee, base_vel : ndarray, optional
        The plant's own end-effector positions (N, 3) and base velocities (N, 2) (an engine
        plant's, which may rock off the model's plane).

    Returns
    -------
    SimResult
    """
    from mobman.sim.result import SimResult

    nq, ne = model.nq, model.n_eta
    N = t.size
    nz = xs.shape[1] - nq - ne
    q, eta, z = xs[:N, :nq], xs[:N, nq:nq + ne], xs[:N, nq + ne:]
    tau = U[:N, :ne]
    eta_c, eta_c_dot = U[:N, ne + nz:2 * ne + nz], U[:N, 2 * ne + nz:3 * ne + nz]
    zeta = U[:N, 3 * ne + nz:3 * ne + nz + nzeta]
    zeta_d = U[:N, 3 * ne + nz + nzeta:3 * ne + nz + 2 * nzeta]
    dist = effects.disturbance if effects is not None and effects.disturbance is not None else None
    tau_bar = np.empty((N, ne))
    ee_a = np.empty((N, 3)) if ee is None else ee[:N]
    bv = np.empty((N, 2)) if base_vel is None else base_vel[:N]
    ee_d, bv_d = np.empty((N, 3)), np.empty((N, 2))
    for k in range(N):
        applied = tau[k] if dist is None else tau[k] + dist(t[k])
        tau_bar[k] = model.reduced_input_map(q[k]) @ applied
        if ee is None:
            ee_a[k] = model.ee_position(q[k])
        if base_vel is None:
            bv[k] = model.constraint_basis(q[k])[:2] @ eta[k]
        ref = reference(t[k])
        ee_d[k], bv_d[k] = ref.ee, ref.base_vel
    return SimResult(t=t[:N].copy(), q=q.copy(), eta=eta.copy(), eta_c=eta_c.copy(), eta_c_dot=eta_c_dot.copy(),
                     tau=tau.copy(), tau_bar=tau_bar, p_hat=z.copy(), ee=ee_a.copy(), ee_d=ee_d, base_vel=bv.copy(),
                     base_vel_d=bv_d, zeta=zeta.copy(), zeta_d=zeta_d.copy())


def _zeta_size(controller: Any, reference: Any, model: Any, x0: np.ndarray, effects: Any) -> int:
    """The size of the controller's zeta output, from one evaluation at the initial state (0 if
    it cannot act there: the run then stops at its first sample with the controller's words)."""
    nq, ne = model.nq, model.n_eta
    try:
        q, eta = x0[:nq], x0[nq:nq + ne]
        if effects is not None:
            q, eta = effects.measure(0.0, q, eta)
        return int(np.size(controller(0.0, q, eta, x0[nq + ne:], reference(0.0)).zeta))
    except (ValueError, ArithmeticError, np.linalg.LinAlgError, Diverged):
        return 0


def control_timing(steps: np.ndarray) -> dict:
    """The controller's wall time per call: the first (it loads and compiles what it needs) on its
    own, the mean and 95th percentile over the others, s.

    Parameters
    ----------
    steps : ndarray
        The wall time of each call, s, in order.

    Returns
    -------
    dict
        ``step_mean_s``, ``step_p95_s``, ``step_first_s`` (None without calls), ``steps``.
    """
    rest = steps[1:] if steps.size > 1 else steps
    return {"step_mean_s": float(rest.mean()) if rest.size else None,
            "step_p95_s": float(np.percentile(rest, 95)) if rest.size else None,
            "step_first_s": float(steps[0]) if steps.size else None, "steps": int(steps.size)}


def simulate_sampled(plant: Any, controller: Any, reference: Any, a: dict, *, control_rate: float, delay: float,
                     effects: Any, metadata: dict | None, progress: Callable[[float], None] | None, backend: str,
                     options: dict, interface: Any = None) -> Any:
    """:func:`mobman.sim.simulate` with a sampled controller (``control_rate`` given) or an
    engine plant: the pieces of the run chosen and composed by :func:`run_sampled`.

    Parameters
    ----------
    plant : Model or engine plant
        A Model is the ideal plant (RK4, ``a["substeps"]`` steps per control period); an
        engine plant (:class:`mobman.plants.mujoco.MujocoPlant`) steps itself.
    controller, reference : Any
    a : dict
        The checked arguments (:func:`mobman.sim.arguments.check_arguments`).
    control_rate : float
        Hz.
    delay : float
        Measurement delay, s (a whole number of control periods).
    effects, metadata, progress : Any
        As :func:`mobman.sim.simulate` takes them.
    backend : {"auto", "fast", "reference"}
        The controller (and the ODE plant) compiled where possible, required, or Python.
    options : dict
        The caller's integrator options (for the metadata).
    interface : Interface, optional
        The command interface (:mod:`mobman.sim.interface`; None: torque).

    Returns
    -------
    SimResult
    """
    import logging

    from mobman.sim import backends
    from mobman.sim.arguments import budget_of
    from mobman.sim.metadata import run_metadata
    from mobman.numerics.status import numeric_failure

    engine = getattr(plant, "engine", None)
    model = plant.model if engine else plant
    ne = model.n_eta
    period = 1.0 / control_rate
    delay_steps = 0 if delay == 0 else period_steps(delay, period, "delay", "the control period 1 / control_rate")
    n = a["n_samples"]
    grid = np.linspace(0.0, (n - 1) * a["dt"], n)
    if engine:
        period_steps(period, plant.timestep, "control_rate (its period)")
        period_steps(a["dt"], plant.timestep, "dt")
    x0 = a["x0"]
    z0 = a["z0"]
    parts = None
    if backend != "reference":
        make = backends.get("fast.sampled")
        parts = None if make is None else make(model, controller, reference, a, effects=effects,
                                               ode_plant=not engine, step=period / a["substeps"],
                                               require=backend == "fast")
        if make is None and backend == "fast":
            raise ValueError("fast path: no compiled back end is registered")
    if parts is not None:
        sampler, ode, nzeta = parts
    else:
        sampler = PythonSampler(model, controller, reference, effects)
        nzeta = _zeta_size(controller, reference, model, x0, effects)
        ode = None if engine else OdePlant(model, a["p_plant"], step=period / a["substeps"], bound=a["bound"],
                                           effects=effects, max_nfev=a["max_nfev"])

    def describe(exc: BaseException) -> str:
        if isinstance(exc, (np.linalg.LinAlgError, ArithmeticError)):
            return numeric_failure(exc)
        return str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    target = plant if engine else ode
    servo = None
    if engine == "kinematic":   # it carries out the velocity command itself, no servo
        if interface is None or interface.command != "velocity":
            raise ValueError("plant.engine: 'kinematic' carries out velocity commands; expected "
                             "[interface] command = 'velocity' (--set interface.command=velocity)")
    elif interface is not None and interface.command == "velocity":
        from mobman.sim.interface import ServoPlant

        interface.check_rate(control_rate)
        if engine:
            period_steps(1.0 / interface.servo_rate, plant.timestep, "interface.servo_rate (its period)")
        effort = (np.full(ne, np.inf) if effects is None or effects.saturation is None
                  else np.asarray(effects.saturation, dtype=float))
        servo = target = ServoPlant(target, model, interface, effort=effort, n_out=grid.size)
    target.reset(a["q0"], a["eta0"])
    if engine:
        plant.set_disturbance(effects.disturbance if effects is not None else None)
    t0 = time.perf_counter()
    timings: list[float] = []
    with np.errstate(all="ignore"):
        xs, U, n_ok, msg, calls = run_sampled(target, sampler, z0=z0, grid=grid, period=period,
                                              delay_steps=delay_steps, u_len=u_size(ne, z0.size, nzeta),
                                              bound=a["bound"], max_wall_time=a["max_wall_time"], progress=progress,
                                              describe_error=describe, timings=timings)
    wall = time.perf_counter() - t0
    extra = plant.recorded(n_ok) if engine else {}
    if servo is not None:   # the torques the servo applied, and the base's limited setpoint
        U[:n_ok, :ne] = servo.taus[:n_ok]
        extra["base_command"] = servo.base_cmd[:n_ok].copy()
    res = assemble(model, reference, effects, grid[:n_ok], xs, U, nzeta=nzeta, ee=extra.pop("ee", None),
                   base_vel=extra.pop("base_vel", None))
    res.extras = extra
    status = "success" if not msg else ("diverged" if msg.startswith("diverged") else "failed")
    if msg:
        logging.getLogger("mobman.sim.simulate").warning("simulation stopped: %s", msg)
    res.status = status
    res.message = msg or f"reached t = {grid[n_ok - 1]:.6g} s"
    res.nfev, res.wall_time = int(target.evaluations), wall
    opts = dict(options)
    if not engine:
        opts["method"] = "RK4"
    res.metadata = run_metadata(controller, effects, metadata, **opts, budget=budget_of(a))
    res.metadata["sampled"] = {"control_rate": float(control_rate), "delay": float(delay), "samples": int(calls),
                               "hold": "zero-order" if servo is None else "velocity setpoint, first-order"}
    res.metadata["interface"] = (interface.describe(getattr(model, "robot", None)) if interface is not None
                                 else {"command": "torque"})
    if engine == "kinematic":
        res.metadata["interface"] = {"command": "velocity", "servo": None,
                                     "hold": "first-order (eta_c + (t - t_k) eta_c_dot), carried out exactly"}
    steps = np.asarray(timings, dtype=float)
    res.metadata["control"] = control_timing(steps)
    if engine:
        res.metadata["plant"] = plant.describe()
        res.metadata["integrator"] = {"method": f"{engine} ({plant.integrator})", "timestep": plant.timestep,
                                      "dt": a["dt"], **budget_of(a)}
    else:
        res.metadata["integrator"]["substeps_per_period"] = int(a["substeps"])
    res.metadata["backend"] = "fast" if parts is not None else "reference"
    return res
