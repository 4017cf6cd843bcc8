"""The numeric model of a robot: generated functions with a checked, documented API."""

from __future__ import annotations

import json
import logging
import time
from functools import cached_property
from typing import Any

import numpy as np

from mobman.model import codegen
from mobman.model.derive import VELOCITY_FORMS, SymbolicModel, derive, parameter_names, parameter_values
from mobman.model.params import ParameterSet, minimal_set, named_set, PARAMETER_SETS
from mobman.model.sources import part_sources as _sources   # Model._load calls it by this name (tests patch it)
from mobman.robots.spec import RobotSpec

__all__ = ["Model"]

log = logging.getLogger(__name__)

_PARTS = {
    "kin": ("ee_position", "joint_points", "ee_jacobian", "ee_jacobian_dot"),
    "dyn": ("mass_matrix", "coriolis_matrix", "gravity"),
    "regressor": ("regressor_full",),
    "momentum": ("momentum_full",),
    "basis": ("constraint_basis", "constraint_basis_dot", "input_matrix", "wheel_rates"),
}


def _geometry_key(robot: RobotSpec, velocities: str) -> str:
    """Hash of what the generated code depends on: geometry, g, velocity form (not inertias)."""
    geo = {
        "R": robot.base.wheel_radius, "D": robot.base.half_track, "g": robot.gravity,
        "mount": [robot.mount_xyz, robot.mount_rpy], "ee": robot.ee_xyz,
        "links": [[lk.origin_xyz, lk.origin_rpy, lk.axis] + ([lk.joint] if lk.joint != "revolute" else [])
                  for lk in robot.links],
        "velocities": velocities,
    }
    return codegen.digest(json.dumps(geo, sort_keys=True), codegen.GENERATOR_VERSION)


_MODULES: dict[str, tuple[tuple[int, int, int], Any]] = {}
"""Generated modules loaded in this process: path -> ((inode, size, mtime_ns) of the file, module)."""


def _module(path: Any, name: str) -> Any:
    """The generated module at ``path``, imported once per process while the file stays the same.

    A module's content is a function of its cache key (geometry and generator version), so
    every Model of that geometry shares one import: compiling the source costs milliseconds,
    a sweep builds a model per run. A file replaced since (another inode, size or time) is
    imported again.
    """
    st = path.stat()
    sig = (st.st_ino, st.st_size, st.st_mtime_ns)
    hit = _MODULES.get(str(path))
    if hit is not None and hit[0] == sig:
        return hit[1]
    mod = codegen.load_module(path, name)
    _MODULES[str(path)] = (sig, mod)
    return mod


class Model:
    """Numeric model of a mobile manipulator, generated from its symbolic derivation.

    Parameters
    ----------
    robot : RobotSpec
        The robot description; its inertial parameters are the model's default
        parameters (:meth:`parameter_vector`).
    velocities : {"wheels", "vw"}
        Base part of eta: wheel rates [theta_R_dot, theta_L_dot] (default) or [v, omega].

    Notes
    -----
    q = [x, y, theta_b, theta_1, ..., theta_n]; eta = [base velocities, joint rates],
    q_dot = H(q) eta. Generated code is cached on disk (see :func:`codegen.cache_dir`)
    under a hash of the geometry, so models that differ only in inertial parameters share
    it and a second build takes milliseconds. Every method that takes parameters accepts
    ``p`` (standard parameters, :attr:`param_names` order); it defaults to the robot's.
    """

    def __init__(self, robot: RobotSpec, *, velocities: str = "wheels") -> None:
        if not isinstance(robot, RobotSpec):
            raise TypeError(f"robot: expected a RobotSpec, got {type(robot).__name__}")
        if velocities not in VELOCITY_FORMS:
            raise ValueError(f"velocities: expected one of {', '.join(VELOCITY_FORMS)}, got {velocities!r}")
        self.robot = robot
        self.velocities = velocities
        self.nq = robot.nq
        self.n_eta = robot.nq - 1
        self.param_names = parameter_names(robot)
        self.n_p = len(self.param_names)
        self._p = parameter_values(robot)
        self._p.setflags(write=False)
        self.key = _geometry_key(robot, velocities)
        self._sym: SymbolicModel | None = None
        self._fn: dict[str, Any] = {}
        self._sets: dict[str, ParameterSet] = {}
        self.timings: dict[str, float] = {}
        for part in ("kin", "dyn"):
            self._load(part)

    # ------------------------------------------------------------ plumbing
    @property
    def symbolic(self) -> SymbolicModel:
        """The symbolic model (derived on first access)."""
        if self._sym is None:
            t0 = time.perf_counter()
            self._sym = derive(self.robot, self.velocities)
            self.timings["derive"] = time.perf_counter() - t0
        return self._sym

    def _load(self, part: str) -> None:
        path = codegen.module_path(self.key, part)
        t0 = time.perf_counter()
        if not path.exists():
            sources = _sources(self.symbolic, part)
            codegen.write_module(path, codegen.header(self.key, self.velocities), sources)
            self.timings[f"generate_{part}"] = time.perf_counter() - t0
            t0 = time.perf_counter()
        mod = _module(path, f"mobman_generated_{self.key}_{part}")
        self.timings[f"load_{part}"] = time.perf_counter() - t0
        for name in _PARTS[part]:
            self._fn[name] = getattr(mod, name)

    def _f(self, name: str):
        if name not in self._fn:
            part = next(k for k, v in _PARTS.items() if name in v)
            self._load(part)
        return self._fn[name]

    def _vec(self, x: Any, name: str, n: int) -> np.ndarray:
        arr = np.asarray(x, dtype=float)
        if arr.shape != (n,):
            raise ValueError(f"{name}: expected shape ({n},), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name}: expected finite values, got {arr.tolist()}")
        return arr

    def _params(self, p: Any) -> np.ndarray:
        return self._p if p is None else self._vec(p, "p", self.n_p)

    # ----------------------------------------------------------- parameters
    def parameter_vector(self, parameter_set: str = "standard") -> np.ndarray:
        """The robot's parameter vector in a parameter set.

        Parameters
        ----------
        parameter_set : {"standard", "minimal", "thesis6", "thesis8"}
            Standard inertial parameters (:attr:`param_names`), the minimal identifiable
            set, or the thesis's sets (6 of Appendix A.3, 8 of Eq. A.10; thesis robot only).
        """
        if parameter_set == "standard":
            return self._p.copy()
        return self.parameter_set(parameter_set).from_standard(self._p)

    def with_parameters(self, p: Any) -> "Model":
        """A model of the same geometry with other standard parameters (shares generated code).

        Parameters
        ----------
        p : array_like
            Standard parameters, :attr:`param_names` order.
        """
        import copy

        new = copy.copy(self)
        new._p = self._vec(p, "p", self.n_p).copy()
        new._p.setflags(write=False)
        new._sets = {}
        new.__dict__.pop("_minimal", None)
        return new

    def parameter_set(self, name: str) -> ParameterSet:
        """The :class:`~mobman.model.params.ParameterSet` called ``name`` for this model."""
        if name == "minimal":
            return self._minimal
        if name in PARAMETER_SETS:
            if name not in self._sets:
                self._sets[name] = named_set(self, name)
            return self._sets[name]
        raise ValueError(f"parameter_set: expected one of standard, minimal, "
                         f"{', '.join(PARAMETER_SETS)}, got {name!r}")

    @cached_property
    def _minimal(self) -> ParameterSet:
        return minimal_set(self)

    # ---------------------------------------------------------- kinematics
    def ee_position(self, q: Any) -> np.ndarray:
        """End-effector position p_EE(q), shape (3,)."""
        return self._f("ee_position")(self._vec(q, "q", self.nq))

    def joint_points(self, q: Any) -> np.ndarray:
        """Axle midpoint, joint origins and end effector, shape (n + 2, 3)."""
        return self._f("joint_points")(self._vec(q, "q", self.nq))

    def ee_jacobian(self, q: Any) -> np.ndarray:
        """d p_EE / dq, shape (3, nq)."""
        return self._f("ee_jacobian")(self._vec(q, "q", self.nq))

    def ee_jacobian_dot(self, q: Any, q_dot: Any) -> np.ndarray:
        """Time derivative of d p_EE / dq along q_dot, shape (3, nq)."""
        return self._f("ee_jacobian_dot")(self._vec(q, "q", self.nq), self._vec(q_dot, "q_dot", self.nq))

    def constraint_matrix(self, q: Any) -> np.ndarray:
        """A(q) of the rolling constraint A q_dot = 0 (x_dot sin theta - y_dot cos theta = 0), (1, nq)."""
        q = self._vec(q, "q", self.nq)
        a = np.zeros((1, self.nq))
        a[0, 0], a[0, 1] = np.sin(q[2]), -np.cos(q[2])
        return a

    def constraint_basis(self, q: Any) -> np.ndarray:
        """H(q) with q_dot = H eta, spanning the null space of A(q), shape (nq, n_eta) (derived)."""
        return self._f("constraint_basis")(self._vec(q, "q", self.nq))

    def constraint_basis_dot(self, q: Any, eta: Any) -> np.ndarray:
        """Time derivative of H(q) along q_dot = H eta, shape (nq, n_eta) (derived)."""
        return self._f("constraint_basis_dot")(self._vec(q, "q", self.nq), self._vec(eta, "eta", self.n_eta))

    def input_matrix(self, q: Any) -> np.ndarray:
        """B(q): generalized forces of [tau_R, tau_L, tau_1..tau_n], shape (nq, n_eta) (derived).

        H^T B maps the actuator torques to the reduced input tau_bar: the identity for
        wheel-rate velocities, [[1/R, 1/R], [D/R, -D/R]] on the base block for (v, omega)
        (:meth:`reduced_input_map`).
        """
        return self._f("input_matrix")(self._vec(q, "q", self.nq))[0]

    def reduced_input_map(self, q: Any) -> np.ndarray:
        """H(q)^T B(q), shape (n_eta, n_eta): tau_bar = H^T B tau (derived)."""
        return self._f("input_matrix")(self._vec(q, "q", self.nq))[1]

    @cached_property
    def wheel_map(self) -> np.ndarray:
        """Hw, (2, n_eta): the wheel rates [theta_R_dot, theta_L_dot] = Hw eta (derived, read-only)."""
        hw = np.array(self._f("wheel_rates")(np.zeros(self.nq)), dtype=float)
        hw.setflags(write=False)
        return hw

    @cached_property
    def _to_vw(self) -> np.ndarray:
        h = self.constraint_basis(np.zeros(self.nq))     # theta = 0: x_dot = v, theta_dot = omega
        return np.array([h[0, :2], h[2, :2]], dtype=float)

    @property
    def to_vw(self) -> np.ndarray:
        """The map of the base velocities in eta to (v, omega), (2, 2), read off the derived H."""
        return self._to_vw.copy()

    def base_velocity(self, q: Any, eta: Any) -> np.ndarray:
        """(x_dot, y_dot) of the axle midpoint for velocities eta."""
        return self.constraint_basis(q)[:2] @ self._vec(eta, "eta", self.n_eta)

    def task_jacobian(self, q: Any) -> np.ndarray:
        """End-effector task Jacobian (d p_EE / dq) H(q), shape (3, n_eta)."""
        return self.ee_jacobian(q) @ self.constraint_basis(q)

    def task_jacobian_dot(self, q: Any, eta: Any) -> np.ndarray:
        """Time derivative of the task Jacobian along q_dot = H eta, shape (3, n_eta)."""
        h = self.constraint_basis(q)
        qd = h @ self._vec(eta, "eta", self.n_eta)
        return self.ee_jacobian_dot(q, qd) @ h + self.ee_jacobian(q) @ self.constraint_basis_dot(q, eta)

    # ------------------------------------------------------------ dynamics
    def mass_matrix(self, q: Any, p: Any = None) -> np.ndarray:
        """M(q), shape (nq, nq), without the wheels' spin inertia (see :meth:`reduced_dynamics`)."""
        return self._f("mass_matrix")(self._vec(q, "q", self.nq), self._params(p))

    def coriolis_matrix(self, q: Any, q_dot: Any, p: Any = None) -> np.ndarray:
        """C(q, q_dot) in Christoffel form, shape (nq, nq); M_dot - 2 C is skew-symmetric."""
        return self._f("coriolis_matrix")(self._vec(q, "q", self.nq), self._vec(q_dot, "q_dot", self.nq),
                                          self._params(p))

    def gravity(self, q: Any, p: Any = None) -> np.ndarray:
        """G(q) = dV/dq, shape (nq,)."""
        return self._f("gravity")(self._vec(q, "q", self.nq), self._params(p))

    def kinetic_energy(self, q: Any, eta: Any, p: Any = None) -> float:
        """Kinetic energy 1/2 eta^T Mbar eta, wheels included."""
        mbar = self.reduced_dynamics(q, eta, p)[0]
        eta = np.asarray(eta, float)
        return 0.5 * float(eta @ mbar @ eta)

    def potential_energy(self, q: Any, p: Any = None) -> float:
        """Potential energy V(q) = sum_i g (m_i z_i + (R_i h_i)_z), zero at height 0."""
        return float(self._potential(self._vec(q, "q", self.nq), self._params(p)))

    def _potential(self, q: np.ndarray, p: np.ndarray) -> float:
        from mobman.model.derive import rpy_matrix

        g = self.robot.gravity
        th = q[2]
        c, s = np.cos(th), np.sin(th)
        r = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        o = np.array([q[0], q[1], 0.0])
        o = o + r @ np.asarray(self.robot.mount_xyz)
        r = r @ rpy_matrix(*self.robot.mount_rpy)
        v = 0.0
        for i, link in enumerate(self.robot.links):
            o = o + r @ np.asarray(link.origin_xyz)
            r = r @ rpy_matrix(*link.origin_rpy)
            k = np.asarray(link.axis)
            a = q[3 + i]
            if link.joint == "prismatic":
                o = o + r @ k * a
            else:
                kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
                r = r @ (np.eye(3) + np.sin(a) * kx + (1 - np.cos(a)) * kx @ kx)
            j = 5 + 10 * i
            v += g * (p[j] * o[2] + (r @ p[j + 1:j + 4])[2])
        return v

    def reduced_dynamics(self, q: Any, eta: Any, p: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reduced dynamics Mbar eta_dot + Cbar eta + Gbar = tau_bar.

        Mbar = H^T M H + Iw Hw^T Hw, Cbar = H^T (M H_dot + C H), Gbar = H^T G, evaluated at
        q_dot = H(q) eta.

        Returns
        -------
        Mbar : (n_eta, n_eta) ndarray
        Cbar : (n_eta, n_eta) ndarray
        Gbar : (n_eta,) ndarray
        """
        q = self._vec(q, "q", self.nq)
        eta = self._vec(eta, "eta", self.n_eta)
        pp = self._params(p)
        h = self.constraint_basis(q)
        hd = self.constraint_basis_dot(q, eta)
        m = self._fn["mass_matrix"](q, pp)
        c = self._fn["coriolis_matrix"](q, h @ eta, pp)
        g = self._fn["gravity"](q, pp)
        cbar = h.T @ (m @ hd + c @ h)
        return self._reduced_mass(h, m, pp), cbar, h.T @ g

    def _reduced_mass(self, h: np.ndarray, m: np.ndarray, pp: np.ndarray) -> np.ndarray:
        return h.T @ m @ h + pp[4] * (self.wheel_map.T @ self.wheel_map)

    def reduced_mass(self, q: Any, p: Any = None) -> np.ndarray:
        """Mbar(q) = H^T M H + Iw Hw^T Hw alone (:meth:`reduced_dynamics`'s first output, without
        the Coriolis and gravity terms).

        Returns
        -------
        (n_eta, n_eta) ndarray
        """
        q = self._vec(q, "q", self.nq)
        pp = self._params(p)
        return self._reduced_mass(self.constraint_basis(q), self._fn["mass_matrix"](q, pp), pp)

    def regressor(self, q: Any, eta: Any, eta_r: Any, eta_r_dot: Any,
                  parameter_set: str = "standard") -> np.ndarray:
        """Slotine-Li regressor: Y p = Mbar(q) eta_r_dot + Cbar(q, H eta) eta_r + Gbar(q).

        Parameters
        ----------
        q, eta : array_like
            State: coordinates (nq,) and reduced velocities (n_eta,).
        eta_r, eta_r_dot : array_like
            Reference velocity and acceleration (n_eta,).
        parameter_set : str
            See :meth:`parameter_vector`; Y's columns follow that set.

        Returns
        -------
        (n_eta, n_params) ndarray
        """
        q = self._vec(q, "q", self.nq)
        eta = self._vec(eta, "eta", self.n_eta)
        er = self._vec(eta_r, "eta_r", self.n_eta)
        erd = self._vec(eta_r_dot, "eta_r_dot", self.n_eta)
        h = self.constraint_basis(q)
        hd = self.constraint_basis_dot(q, eta)
        yq = self._f("regressor_full")(q, h @ eta, h @ erd + hd @ er, h @ er)
        y = h.T @ yq
        y[:, 4] += self.wheel_map.T @ (self.wheel_map @ erd)
        if parameter_set == "standard":
            return y
        return self.parameter_set(parameter_set).regressor(y)

    def momentum_regressor(self, q: Any, eta: Any,
                           parameter_set: str = "standard") -> tuple[np.ndarray, np.ndarray]:
        """Regressors of the momentum form of the reduced dynamics: tau_bar = d/dt (Y_m p) + Y_r p.

        Y_m(q, eta) p = Mbar(q) eta is the generalized momentum and
        Y_r(q, eta) p = Gbar(q) - Cbar(q, H eta)^T eta the rest (Mbar_dot = Cbar + Cbar^T), so
        the dynamics need no acceleration: a filtered version of this identity (composite
        adaptation, identification) differentiates only Y_m p, inside the filter.

        Parameters
        ----------
        q, eta : array_like
            Coordinates (nq,) and reduced velocities (n_eta,).
        parameter_set : str
            See :meth:`parameter_vector`; the columns follow that set.

        Returns
        -------
        Y_m, Y_r : (n_eta, n_params) ndarray

        Notes
        -----
        Cbar^T eta = H_dot^T M q_dot + H^T C(q, q_dot)^T q_dot with C^T q_dot = 1/2 d/dq
        (q_dot^T M q_dot), the body velocities dotted with the body wrenches of a Newton-Euler pass
        (mobman.model.dynamics); the wheels' constant inertia term
        Iw Hw^T Hw adds to Mbar only.
        """
        q = self._vec(q, "q", self.nq)
        eta = self._vec(eta, "eta", self.n_eta)
        h = self.constraint_basis(q)
        hd = self.constraint_basis_dot(q, eta)
        ym_q, yk_q = self._f("momentum_full")(q, h @ eta)
        zero = np.zeros(self.nq)
        yg_q = self._f("regressor_full")(q, zero, zero, zero)
        ym = h.T @ ym_q
        ym[:, 4] += self.wheel_map.T @ (self.wheel_map @ eta)
        yr = h.T @ (yg_q - yk_q) - hd.T @ ym_q
        if parameter_set == "standard":
            return ym, yr
        ps = self.parameter_set(parameter_set)
        return ps.regressor(ym), ps.regressor(yr)

    def to_urdf(self, *, wheels: bool = True, base: str = "planar") -> str:
        """The robot as URDF: the base as a planar x, y, yaw chain (or physical), then the arm.

        Parameters
        ----------
        wheels : bool
            ``base="planar"``: add the two wheel joints when the wheels have spin inertia.
        base : {"planar", "wheels"}
            Virtual planar base joints (for Pinocchio), or the physical root link with
            continuous wheel joints, casters and positive masses (for simulators and
            :func:`mobman.robots.from_urdf`); see :mod:`mobman.model.urdf`.

        Returns
        -------
        str
            URDF XML; gravity is not part of URDF (set it in the loading tool).
        """
        from mobman.model.urdf import robot_to_urdf

        return robot_to_urdf(self.robot, wheels=wheels, base=base)

    def to_mjcf(self, **options: Any) -> str:
        """The robot as MJCF for MuJoCo: a free base with wheels and casters on a ground plane.

        Parameters
        ----------
        **options
            Fields of :class:`mobman.plants.mjcf.MjcfOptions` (friction, cone, solref, solimp,
            noslip_iterations, timestep, integrator, home, ...).

        Returns
        -------
        str
            MJCF XML of :attr:`robot` (its own inertial parameters, not those of
            :meth:`with_parameters`); its reduced dynamics equal this model's for
            ``mobman.plants.mjcf.equivalent_robot(robot)`` (the wheel spin inertia raised to
            the export's floor where it is smaller).

        Raises
        ------
        ValueError
            On invalid options or a robot MuJoCo cannot represent (every problem named).
        """
        from mobman.plants.mjcf import MjcfOptions, robot_to_mjcf

        return robot_to_mjcf(self.robot, options=MjcfOptions(**options))

    def __repr__(self) -> str:
        return (f"Model({self.robot.name!r}, velocities={self.velocities!r}, nq={self.nq}, "
                f"n_eta={self.n_eta}, n_p={self.n_p})")
