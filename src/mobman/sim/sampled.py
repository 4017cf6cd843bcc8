"""Sampled-data control: the controller runs every 1/control_rate s and the actuators hold its
torques until the next sample (zero-order hold), on any plant.

One loop (:class:`SampledLoop`, run by the closed-loop driver :func:`mobman.sim.driver.drive`) serves
every combination: the ODE plant advanced by fixed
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

Pieces the loop composes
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

__all__ = ["SampledPlant", "PlantStop", "OdePlant", "PythonSampler", "SampledLoop", "sampled_loop", "u_size",
           "period_steps"]


class SampledPlant(Protocol):
    """What :class:`SampledLoop` needs of a plant (see the module docstring)."""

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


class SampledLoop:
    """A sampled-data closed loop (a :class:`mobman.sim.driver.Loop`; see the module docstring):
    the controller every ``period`` on the reading ``delay_steps`` periods old, the plant
    advancing itself in between, recorded on the output grid.

    Made by :func:`sampled_loop`, which chooses the pieces; the plant is already reset.

    Parameters
    ----------
    plant : SampledPlant
        What advances: the ideal plant (Python or compiled RK4), an engine, or the velocity
        interface's servo around one.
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
    describe_error : callable
        The words of a failed run for an exception of the sampler.
    finish, describe : callable
        ``finish(xs, U, n) -> SimResult`` and ``describe(metadata, calls, timings)``: what the
        run's builder makes of the arrays and adds to the metadata.
    backend : str
        "fast" (the compiled sampler) or "reference".

    A plant with a ``command(t, eta_c, eta_c_dot)`` method (the velocity interface,
    :class:`mobman.sim.interface.ServoPlant`) gets the controller's kinematic level in place of
    its torques, and the controller's state stays where it is (its torque level does not run).
    """

    #: Control periods between two returns to the driver when it reads the clock.
    WALL_PERIODS = 100

    def __init__(self, plant: SampledPlant, sampler: Callable[[float, np.ndarray, np.ndarray], None], *,
                 z0: np.ndarray, grid: np.ndarray, period: float, delay_steps: int, u_len: int, bound: float,
                 describe_error: Callable[[BaseException], str], finish: Callable, describe: Callable,
                 backend: str) -> None:
        self.plant, self.sampler, self.grid, self.period = plant, sampler, grid, float(period)
        self.bound, self.backend, self.message = float(bound), backend, ""
        self._err, self._finish, self._describe = describe_error, finish, describe
        nq, ne = plant.nq, plant.ne
        self.nq, self.ne, self.nz = nq, ne, z0.size
        N = grid.size
        self.xs = np.empty((N, nq + ne + self.nz))
        self.U = np.zeros((N, u_len))
        self.z = np.array(z0, dtype=float)
        self.u = np.zeros(u_len)
        self.xm = np.empty(nq + ne + self.nz)
        self.delay_steps = delay_steps
        self.ring = [plant.reading().copy() for _ in range(delay_steps + 1)]
        self.head = 0
        self.commands = getattr(plant, "command", None)
        self.calls = 0
        self.timings: list[float] = []
        self.times = grid.tolist()
        self.t, self.j, self.k = 0.0, 0, 0
        self._Wz = np.zeros(3)

    @property
    def evaluations(self) -> int:
        """The plant's right-hand-side calls or engine steps so far."""
        return int(self.plant.evaluations)

    def _sample(self, t_now: float) -> None:
        plant, nq, ne, nz, u, xm = self.plant, self.nq, self.ne, self.nz, self.u, self.xm
        if self.delay_steps:
            self.ring[self.head] = plant.reading().copy()     # the newest reading replaces the oldest
            self.head = (self.head + 1) % len(self.ring)
            xm[:nq + ne] = self.ring[self.head]              # ... which is delay_steps periods old
        else:
            xm[:nq + ne] = plant.reading()
        xm[nq + ne:] = self.z
        c0 = time.perf_counter()
        self.sampler(t_now, xm, u)
        self.timings.append(time.perf_counter() - c0)
        if self.commands is not None:
            u[ne:ne + nz] = 0.0
            self.commands(t_now, u[ne + nz:2 * ne + nz], u[2 * ne + nz:3 * ne + nz])
        else:
            plant.hold(u[:ne])                               # the plant copies what it holds
        self.calls += 1

    def _record(self, i: int) -> None:
        self.xs[i, :self.nq + self.ne] = self.plant.state()
        self.xs[i, self.nq + self.ne:] = self.z
        self.U[i] = self.u
        self.plant.record(i)

    def _try_sample(self, t_now: float) -> bool:
        """Sample at t_now; False (and the message) when the sampler cannot act there."""
        try:
            self._sample(t_now)
        except (Diverged, PlantStop):
            raise
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            self.message = f"failed at t = {t_now:.6g} s: {self._err(exc)}"
            return False
        return True

    def start(self) -> int:
        """The first sample at t = 0 and output sample 0."""
        try:
            if not self._try_sample(0.0):
                return 0
        except (Diverged, PlantStop) as exc:
            self.message = str(exc)
            return 0
        self._record(0)
        self.k = 1
        return 1

    def advance(self, target: int, chunked: bool) -> int:
        """Run control periods until ``target`` output samples are done or the loop stops; with
        ``chunked``, return after :data:`WALL_PERIODS` periods."""
        plant, ne, nz, period = self.plant, self.ne, self.nz, self.period
        tol = 1e-9 * period
        times = self.times
        periods = 0
        try:
            while self.k < target and not (chunked and periods >= self.WALL_PERIODS):
                t_c = (self.j + 1) * period
                t_o = times[self.k]
                if t_c <= t_o + tol:
                    plant.advance(self.t, t_c)
                    self.t = t_c
                    self.j += 1
                    periods += 1
                    self.z += period * self.u[ne:ne + nz]
                    if nz and not check_state(self.t, self.z, self.bound, self._Wz):
                        raise Diverged(self.t, f"z[{int(self._Wz[1])}] = {self._Wz[2]:.6g}")
                    if not self._try_sample(self.t):
                        return self.k
                    if abs(t_o - t_c) <= tol:
                        self._record(self.k)
                        self.k += 1
                else:
                    plant.advance(self.t, t_o)
                    self.t = t_o
                    self._record(self.k)
                    self.k += 1
        except (Diverged, PlantStop) as exc:
            self.message = str(exc)
        return self.k

    def time(self) -> float:
        """The time reached, s."""
        return self.t

    def state(self, k: int) -> np.ndarray:
        """Output sample k's state [q, eta, z]."""
        return self.xs[k]

    def finish(self, n: int) -> tuple[Any, str]:
        """The SimResult of the first n samples (:func:`assemble`, by the run's builder)."""
        return self._finish(self.xs, self.U, n), ""

    def describe(self, metadata: dict) -> None:
        """The sampling, the interface, the controller's step times and the plant."""
        self._describe(metadata, self.calls, np.asarray(self.timings, dtype=float))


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


def sampled_loop(plant: Any, controller: Any, reference: Any, a: dict, *, control_rate: float, delay: float,
                 effects: Any, backend: str, interface: Any = None) -> SampledLoop:
    """The :class:`SampledLoop` of :func:`mobman.sim.simulate` with a sampled controller
    (``control_rate`` given) or an engine plant: its pieces chosen, the plant reset.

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
    effects : Effects or None
    backend : {"auto", "fast", "reference"}
        The controller (and the ODE plant) compiled where possible, required, or Python.
    interface : Interface, optional
        The command interface (:mod:`mobman.sim.interface`; None: torque), its rate already
        checked against ``control_rate`` (``Interface.check_rate``, by simulate()).

    Returns
    -------
    SampledLoop
    """
    from mobman.numerics.status import numeric_failure
    from mobman.sim import backends
    from mobman.sim.arguments import budget_of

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

    def describe_error(exc: BaseException) -> str:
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

        if engine:
            period_steps(1.0 / interface.servo_rate, plant.timestep, "interface.servo_rate (its period)")
        effort = (np.full(ne, np.inf) if effects is None or effects.saturation is None
                  else np.asarray(effects.saturation, dtype=float))
        servo = target = ServoPlant(target, model, interface, effort=effort, n_out=grid.size)
    target.reset(a["q0"], a["eta0"])
    if engine:
        plant.set_disturbance(effects.disturbance if effects is not None else None)

    def finish(xs: np.ndarray, U: np.ndarray, n_ok: int) -> Any:
        extra = plant.recorded(n_ok) if engine else {}
        if servo is not None:   # the torques the servo applied, and the base's limited setpoint
            U[:n_ok, :ne] = servo.taus[:n_ok]
            extra["base_command"] = servo.base_cmd[:n_ok].copy()
        res = assemble(model, reference, effects, grid[:n_ok], xs, U, nzeta=nzeta, ee=extra.pop("ee", None),
                       base_vel=extra.pop("base_vel", None))
        res.extras = extra
        return res

    def describe(md: dict, calls: int, steps: np.ndarray) -> None:
        md["sampled"] = {"control_rate": float(control_rate), "delay": float(delay), "samples": int(calls),
                         "hold": "zero-order" if servo is None else "velocity setpoint, first-order"}
        md["interface"] = (interface.describe(getattr(model, "robot", None)) if interface is not None
                           else {"command": "torque"})
        if engine == "kinematic":
            md["interface"] = {"command": "velocity", "servo": None,
                               "hold": "first-order (eta_c + (t - t_k) eta_c_dot), carried out exactly"}
        md["control"] = control_timing(steps)
        if engine:
            md["plant"] = plant.describe()
            md["integrator"] = {"method": f"{engine} ({plant.integrator})", "timestep": plant.timestep,
                                "dt": a["dt"], **budget_of(a)}
        else:
            md["integrator"]["substeps_per_period"] = int(a["substeps"])

    return SampledLoop(target, sampler, z0=z0, grid=grid, period=period, delay_steps=delay_steps,
                       u_len=u_size(ne, z0.size, nzeta), bound=a["bound"], describe_error=describe_error,
                       finish=finish, describe=describe, backend="fast" if parts is not None else "reference")
