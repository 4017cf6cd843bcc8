"""The MuJoCo plant: the robot's MJCF (:mod:`mobman.plants.mjcf`) stepped by MuJoCo, with
wheel-ground contact, slip and rocking, behind the plant interface of
:mod:`mobman.sim.sampled` (a plant that steps itself; the controller is sampled).

What the controller sees is what a robot's controller sees: the base pose projected to
(x, y, yaw) (yaw unwrapped continuously), the wheel rates of the hinges (mapped to the
model's base velocities, for (v, omega) models by the wheel map), the arm joint angles
and rates. Nothing of MuJoCo's state beyond that reaches it.

What the result records besides (``SimResult.extras``, one row per output sample):

=================  ======  ===============================================================
name               shape   meaning
=================  ======  ===============================================================
``roll_pitch``     (N, 2)  the base's roll and pitch, rad
``slip``           (N, 4)  longitudinal and lateral slip speed of the right, then the left
                           wheel at its contact point (the lowest point of the wheel), m/s:
                           the velocity of the wheel's material point there, along the
                           heading and along the axle (0 when it rolls without slip)
``constraint``     (N,)    |A(q) q_dot|: the rolling constraint's violation, m/s: the
                           norm of (lateral velocity of the axle midpoint, v + D omega -
                           R phi_R_dot, v - D omega - R phi_L_dot)
``wheel_load``     (N, 2)  normal force of the ground on the right and the left wheel, N
                           (0: the wheel has lost contact)
=================  ======  ===============================================================

``ee`` and ``base_vel`` of the result are MuJoCo's (the site ``ee``, the base origin's
world velocity), which rocking moves off the model's plane.

The plant's model (:attr:`MujocoPlant.model`) is the MJCF's equivalent mobman robot
(:func:`~mobman.plants.mjcf.equivalent_robot`: the wheel spin inertia raised to MuJoCo's
floor), so that the ideal plant of a comparison is the same robot.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from typing import Any, Mapping

import numpy as np

from mobman.numerics.jit import jit
from mobman.plants.mjcf import MjcfOptions, equivalent_robot, robot_to_mjcf
from mobman.numerics.status import Diverged

__all__ = ["MujocoPlant", "PLANT_OPTIONS", "PLANT_DEFAULTS", "EXTRAS", "plant_options"]

#: The plant options a scenario's [plant] table may set (MjcfOptions fields).
PLANT_OPTIONS = ("friction", "timestep", "cone", "noslip_iterations", "solref", "solimp", "impratio", "integrator",
                 "wheel_shape")

#: The MuJoCo plant's defaults where they differ from the MJCF export's (MjcfOptions): fields of
#: MjcfOptions, values or functions of (robot, the other options). See :func:`plant_options`.
PLANT_DEFAULTS: dict[str, Any] = {
    # a single contact point per wheel: two rims scrub when the base turns (issue 13's measurement)
    "wheel_shape": "ellipsoid",
    # stiff contacts (2 ms, critically damped; at least 2 time steps): less creep under load
    "solref": lambda robot, o: (max(0.002, 2 * o.get("timestep", MjcfOptions.timestep)), 1.0),
    # casters 1/5000 of the wheel radius clear: the base rests on three points, it barely rocks
    # (the export's R/50 tips the thesis robot by 0.01 rad)
    "caster_clearance": lambda robot, o: robot.base.wheel_radius / 5000,
    # a wheel spin inertia of a disc of a tenth of the base mass: a sampled wheel-rate loop of gain
    # K at period T needs about Iw >= K T / 2 (contact compliance decouples the wheel from the base
    # at the sampling frequency), 0.4 kg m^2 on the thesis robot
    "min_wheel_inertia": lambda robot, o: 0.05 * robot.base.mass * robot.base.wheel_radius ** 2,
}

#: What a MuJoCo run records in ``SimResult.extras``.
EXTRAS = ("roll_pitch", "slip", "constraint", "wheel_load")


def _mujoco():
    try:
        import mujoco
    except ImportError:
        raise ValueError("plant engine 'mujoco': the mujoco package is not installed "
                         "(pip install \"mobman[mujoco]\")") from None
    if getattr(mujoco, "set_mju_user_warning", None) is not None and not _ROUTED[0]:
        # MuJoCo's warnings (an unstable step, ...) to logging, not to stderr and ./MUJOCO_LOG.TXT:
        # the run's status and message already say what happened
        mujoco.set_mju_user_warning(lambda text: log.warning("MuJoCo: %s", str(text).strip()))
        _ROUTED[0] = True
    return mujoco


_ROUTED = [False]
log = logging.getLogger(__name__)


@jit
def read_sensors(qpos: np.ndarray, qvel: np.ndarray, qb: int, qa: np.ndarray, va: np.ndarray, vw: np.ndarray,
                 F: np.ndarray, yaw: float, X: np.ndarray) -> tuple[float, float]:
    """What the robot's sensors read off MuJoCo's state: X = [x, y, yaw, arm joints, base
    velocities, arm rates] with the yaw unwrapped from ``yaw`` (the previous reading).

    Parameters
    ----------
    qpos, qvel : ndarray
        MuJoCo's state.
    qb : int
        qpos address of the free joint (position, then quaternion w, x, y, z).
    qa, va : (n,) int ndarray
        qpos and qvel addresses of the arm joints.
    vw : (2,) int ndarray
        qvel addresses of the right and the left wheel.
    F : (2, 2) ndarray
        The base velocities of eta from the wheel rates.
    yaw : float
        The previous reading's heading.
    X : ndarray
        Output, nq + n_eta.

    Returns
    -------
    (float, float)
        The heading, and the largest magnitude in X (NaN if one is not finite).
    """
    w, x, y, z = qpos[qb + 3], qpos[qb + 4], qpos[qb + 5], qpos[qb + 6]
    raw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    yaw = yaw + (raw - yaw + math.pi) % (2 * math.pi) - math.pi
    n = qa.shape[0]
    nq = 3 + n
    X[0] = qpos[qb]
    X[1] = qpos[qb + 1]
    X[2] = yaw
    for i in range(n):
        X[3 + i] = qpos[qa[i]]
        X[nq + 2 + i] = qvel[va[i]]
    wr, wl = qvel[vw[0]], qvel[vw[1]]
    X[nq] = F[0, 0] * wr + F[0, 1] * wl
    X[nq + 1] = F[1, 0] * wr + F[1, 1] * wl
    big = 0.0
    for i in range(X.shape[0]):
        v = abs(X[i])
        if not v <= big:          # a NaN stays
            big = v
    return yaw, big


def plant_options(robot: Any, given: Mapping[str, Any] | None = None) -> MjcfOptions:
    """The MJCF options of a MuJoCo plant: ``given`` over :data:`PLANT_DEFAULTS` over
    MjcfOptions' defaults.

    Parameters
    ----------
    robot : RobotSpec
    given : mapping, optional
        MjcfOptions fields.

    Returns
    -------
    MjcfOptions

    Raises
    ------
    ValueError
        Every problem of the options, named.
    """
    given = dict(given or {})
    out = dict(given)
    for k, v in PLANT_DEFAULTS.items():
        if k not in given:
            out[k] = v(robot, given) if callable(v) else v
    return MjcfOptions(**out)


class MujocoPlant:
    """A MuJoCo simulation of a mobman robot, stepped by the sampled-data driver.

    Parameters
    ----------
    model : Model
        The robot (``model.robot``) and the form of its velocities (``model.velocities``).
    options : MjcfOptions or mapping, optional
        How the MJCF is written (friction, timestep, cone, noslip_iterations, ...): an
        MjcfOptions as it is, or a mapping of its fields over the plant's defaults
        (:func:`plant_options`; None: the defaults).
    bound : float
        A reading beyond this magnitude counts as divergence.

    Attributes
    ----------
    engine : str
        "mujoco".
    model : Model
        The equivalent mobman model of the MJCF.
    timestep : float
        MuJoCo's time step, s.
    evaluations : int
        Steps taken.
    """

    engine = "mujoco"

    def __init__(self, model: Any, *, options: MjcfOptions | Mapping[str, Any] | None = None,
                 bound: float = 1e6) -> None:
        from mobman.model import Model

        mj = _mujoco()
        if options is None or isinstance(options, Mapping):
            options = plant_options(model.robot, options)
        elif not isinstance(options, MjcfOptions):
            raise ValueError(f"options: expected MjcfOptions or a table, got {type(options).__name__}")
        self.options = options
        robot = equivalent_robot(model.robot, options)
        self.model = model if robot is model.robot else Model(robot, velocities=model.velocities)
        self.robot = robot
        self.xml = robot_to_mjcf(model.robot, options=options)
        self._mj = mj
        self.m = mj.MjModel.from_xml_string(self.xml)
        self.d = mj.MjData(self.m)
        self.timestep = float(self.m.opt.timestep)
        self.integrator = options.integrator
        self.bound = float(bound)
        self.nq, self.ne = self.model.nq, self.model.n_eta
        m = self.m
        jq = lambda n: int(m.jnt_qposadr[m.joint(n).id])   # noqa: E731
        jv = lambda n: int(m.jnt_dofadr[m.joint(n).id])    # noqa: E731
        self._qb, self._vb = jq("base"), jv("base")
        self._vw = np.array([jv("wheel_right"), jv("wheel_left")], dtype=np.int64)
        names = [link.name for link in robot.links]
        self._qa = np.array([jq(n) for n in names], dtype=np.int64)
        self._va = np.array([jv(n) for n in names], dtype=np.int64)
        self._wheel_body = [m.body("wheel_right").id, m.body("wheel_left").id]
        self._wheel_geom = [m.geom("wheel_right").id, m.geom("wheel_left").id]
        self._floor = m.geom("floor").id
        self._site = m.site("ee").id
        hw = np.asarray(self.model.wheel_map, dtype=float)
        self._from_wheels = np.linalg.inv(hw[:, :2])     # base part of eta from the wheel rates
        self.R, self.D = float(robot.base.wheel_radius), float(robot.base.half_track)
        self._dist = None
        self._tau = np.zeros(self.ne)
        self._yaw = 0.0
        self._x = np.zeros(self.nq + self.ne)
        self._rows: dict[str, list] = {}
        self.evaluations = 0
        self._t = 0.0
        self._v6 = np.zeros(6)
        self._f6 = np.zeros(6)
        self._warn = self.d.warning[mj.mjtWarning.mjWARN_BADQACC]
        self._base_body = m.body("base").id

    @property
    def velocities(self) -> str:
        """The model's form of the base velocities."""
        return self.model.velocities

    # ------------------------------------------------------------------ the plant interface
    def describe(self) -> dict:
        """JSON-ready description: the engine, its version, every MJCF option (as resolved) and the
        wheel spin inertia of the plant's robot."""
        opts = {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(self.options).items()}
        return {"engine": "mujoco", "version": self._mj.__version__, **opts,
                "wheel_inertia": float(self.robot.base.wheel_inertia)}

    def set_disturbance(self, disturbance: Any) -> None:
        """Disturbance torques added at the actuators (a callable of t, or None), held per
        control period."""
        self._dist = disturbance

    def reset(self, q0: np.ndarray, eta0: np.ndarray) -> None:
        """Put the robot at q0 standing on the ground, moving with eta0 on the rolling manifold."""
        mj, m, d = self._mj, self.m, self.d
        mj.mj_resetData(m, d)
        q0, eta0 = np.asarray(q0, dtype=float), np.asarray(eta0, dtype=float)
        b = self._qb
        th = float(q0[2])
        d.qpos[b:b + 7] = [q0[0], q0[1], 0.0, math.cos(th / 2), 0.0, 0.0, math.sin(th / 2)]
        d.qpos[self._qa] = q0[3:]
        h = self.model.constraint_basis(q0)
        qd = h @ eta0
        v = self._vb
        d.qvel[v:v + 3] = [qd[0], qd[1], 0.0]
        d.qvel[v + 3:v + 6] = [0.0, 0.0, qd[2]]
        d.qvel[self._vw] = self.model.wheel_map @ eta0
        d.qvel[self._va] = qd[3:]
        mj.mj_forward(m, d)
        self._yaw = th
        self._t = 0.0
        self.evaluations = 0
        self._rows = {k: [] for k in (*EXTRAS, "ee", "base_vel")}
        self._read()

    def _read(self) -> float:
        """The sensors' reading into self._x; the largest magnitude in it (NaN if non-finite)."""
        d = self.d
        self._yaw, big = read_sensors(d.qpos, d.qvel, self._qb, self._qa, self._va, self._vw, self._from_wheels,
                                      self._yaw, self._x)
        return big

    def reading(self) -> np.ndarray:
        """What the sensors read now, [q, eta] (the controller's measurement before noise)."""
        return self._x

    state = reading

    def hold(self, tau: np.ndarray) -> None:
        """Hold the actuator torques tau (n_eta,) until the next call."""
        self._tau = tau

    def advance(self, t0: float, t1: float) -> None:
        """Advance from t0 to t1 s with the held torques; raises Diverged or PlantStop."""
        n = int(round((t1 - t0) / self.timestep))
        d = self.d
        d.ctrl[:] = self._tau if self._dist is None else self._tau + self._dist(t0)    # copied: held
        if n > 0:
            self._mj.mj_step(self.m, d, n)
        self.evaluations += n
        self._t = t1
        bad = self._warn.number
        big = self._read()
        if bad or not big <= self.bound:
            X = self._x
            i = int(np.argmax(~np.isfinite(X) | (np.abs(X) > self.bound)))
            what = ("MuJoCo reported a bad acceleration (mjWARN_BADQACC)" if bad
                    else f"{'q' if i < self.nq else 'eta'}[{i if i < self.nq else i - self.nq}] = {X[i]:.6g}")
            raise Diverged(t1, what)

    def record(self, k: int) -> None:
        """Record output sample k: tilt, slip, constraint violation, wheel loads, the site ee, base velocity."""
        mj, m, d = self._mj, self.m, self.d
        # mj_step leaves the positions and velocities it derived (site_xpos, xmat, cvel) at the state
        # before its integration: one timestep stale (an EE moving at 0.3 m/s read 0.3 mm behind at
        # 1 ms). Derive them at the state now; the contacts stay the step's (the solver's warm start
        # is untouched, so the run is the same).
        mj.mj_kinematics(m, d)
        mj.mj_comPos(m, d)
        mj.mj_comVel(m, d)
        rows = self._rows
        b, v = self._qb, self._vb
        w, x, y, z = d.qpos[b + 3:b + 7]
        roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
        rows["roll_pitch"].append((roll, pitch))
        c, s = math.cos(self._yaw), math.sin(self._yaw)
        slip = []
        R = self.R
        for body in self._wheel_body:
            mj.mj_objectVelocity(m, d, mj.mjtObj.mjOBJ_BODY, body, self._v6, 0)
            wx, wy, _, vx, vy, _ = self._v6.tolist()
            # the velocity of the wheel's lowest point: v + omega x (0, 0, -R)
            ux, uy = vx - wy * R, vy + wx * R
            slip += [ux * c + uy * s, -ux * s + uy * c]
        rows["slip"].append(slip)
        xd, yd = float(d.qvel[v]), float(d.qvel[v + 1])
        omega = float(d.xmat[self._base_body][6:9] @ d.qvel[v + 3:v + 6])
        vf = xd * c + yd * s
        phi = d.qvel[self._vw]
        viol = (-xd * s + yd * c, vf + self.D * omega - self.R * phi[0], vf - self.D * omega - self.R * phi[1])
        rows["constraint"].append(math.sqrt(sum(e * e for e in viol)))
        load = [0.0, 0.0]
        for i in range(d.ncon):
            con = d.contact[i]
            for side, g in enumerate(self._wheel_geom):
                if {int(con.geom1), int(con.geom2)} == {g, self._floor}:
                    mj.mj_contactForce(m, d, i, self._f6)
                    load[side] += float(self._f6[0])
        rows["wheel_load"].append(load)
        rows["ee"].append(d.site_xpos[self._site].copy())
        rows["base_vel"].append((xd, yd))

    def recorded(self, n: int) -> dict[str, np.ndarray]:
        """The recorded rows of the first n output samples, as arrays (see the module docstring)."""
        out = {}
        for key, rows in self._rows.items():
            arr = np.asarray(rows[:n], dtype=float)
            if key in ("ee",):
                arr = arr.reshape(-1, 3)
            elif key in ("roll_pitch", "wheel_load", "base_vel"):
                arr = arr.reshape(-1, 2)
            elif key == "slip":
                arr = arr.reshape(-1, 4)
            out[key] = arr
        return out
