"""Symbolic derivation of the mobile manipulator's model (symengine).

From a :class:`~mobman.robot.RobotSpec` this builds, without ever typing a matrix:

- the forward kinematics of every link frame and of the end effector;
- body Jacobians from the kinematic chain (geometric, no differentiation);
- M(q) = sum_i m Jv^T Jv - Jv^T [R h]x Jw + Jw^T [R h]x Jv + Jwb^T J_o Jwb, linear in the
  standard inertial parameters (mass, first moment h = m c and inertia J_o about the
  link frame origin, both in the link frame);
- C(q, q_dot) from the Christoffel symbols of M, G(q) from the potential energy;
- the rolling constraint A(q) and its null-space basis H(q) in the wheel-rate or the
  (v, omega) form, the reduced Mbar, Cbar, Gbar, and the Slotine-Li regressor.

Geometry (link origins, axes, R, D, g) enters as numbers; inertial parameters are
symbols p[k], so that one generated model serves every robot with the same geometry.
The spin inertia of the wheels is not a q-space term: the wheel angles are not
coordinates, and the wheels' kinetic energy 1/2 Iw (phi_R_dot^2 + phi_L_dot^2) enters
the reduced dynamics exactly as Iw Hw^T Hw, with Hw the constant map eta -> wheel rates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import symengine as se

from mobman.robot import RobotSpec

__all__ = ["SymbolicModel", "derive", "parameter_names", "parameter_values", "VELOCITY_FORMS"]

VELOCITY_FORMS = ("wheels", "vw")
_LINK_PARAMS = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")
_BASE_PARAMS = ("m_b", "mx_b", "my_b", "Izz_b", "Iw")


def parameter_names(robot: RobotSpec) -> list[str]:
    """Names of the standard inertial parameters, in the order of the parameter vector.

    The base contributes its mass, first moments and yaw inertia about the axle
    midpoint, and the wheel spin inertia; link i contributes its mass, first moments
    m c and the six entries of its inertia about the joint frame origin (link frame).
    """
    names = list(_BASE_PARAMS)
    for i in range(robot.n_links):
        names += [f"{p}_{i + 1}" for p in _LINK_PARAMS]
    return names


def parameter_values(robot: RobotSpec) -> np.ndarray:
    """The standard parameter vector of ``robot`` (see :func:`parameter_names`)."""
    b = robot.base
    cx, cy, _ = b.com
    vals = [b.mass, b.mass * cx, b.mass * cy, b.yaw_inertia + b.mass * (cx * cx + cy * cy),
            b.wheel_inertia]
    for link in robot.links:
        m = link.mass
        c = np.asarray(link.com)
        jo = np.asarray(link.inertia) + m * (float(c @ c) * np.eye(3) - np.outer(c, c))
        vals += [m, *(m * c), jo[0, 0], jo[0, 1], jo[0, 2], jo[1, 1], jo[1, 2], jo[2, 2]]
    return np.array(vals, dtype=float)


def _num(x: float) -> se.Basic:
    """A number as a symengine constant; exact integers and round-off zeros made exact."""
    x = float(x)
    if abs(x) < 1e-14:
        return se.Integer(0)
    if x == round(x) and abs(x) < 1e6:
        return se.Integer(int(round(x)))
    return se.RealDouble(x)


def _nummat(a: np.ndarray) -> se.DenseMatrix:
    a = np.asarray(a, dtype=float)
    return se.DenseMatrix(a.shape[0], a.shape[1], [_num(v) for v in a.ravel()])


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _axis_rotation(axis: tuple[float, float, float], angle: se.Basic) -> se.DenseMatrix:
    """Rodrigues' rotation about a numeric unit axis, exact for coordinate axes."""
    k = np.asarray(axis, dtype=float)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    c, s = se.cos(angle), se.sin(angle)
    eye = np.eye(3)
    kk = kx @ kx
    entries = [_num(eye[i, j]) + s * _num(kx[i, j]) + (1 - c) * _num(kk[i, j])
               for i in range(3) for j in range(3)]
    return se.DenseMatrix(3, 3, [se.expand(e) for e in entries])


def _skew(v: se.DenseMatrix) -> se.DenseMatrix:
    return se.DenseMatrix([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def _cross(a: se.DenseMatrix, b: se.DenseMatrix) -> se.DenseMatrix:
    return se.DenseMatrix([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                           a[0] * b[1] - a[1] * b[0]])


@dataclass
class SymbolicModel:
    """The symbolic model of one robot (symengine expressions).

    Attributes hold symbols (``q``, ``qd``, ``eta``, ``eta_r``, ``eta_r_dot``, ``p``) and
    expressions (``ee``, ``J_ee``, ``M``, ``C``, ``G``, ``A``, ``H``, ``H_dot``, ``B``,
    ``Hw``, ``Mbar``, ``Cbar``, ``Gbar``, ``Y``, ``frames``). ``qd`` appears in C; in
    reduced quantities q_dot is replaced by H(q) eta.
    """

    robot: RobotSpec
    velocities: str
    q: list
    qd: list
    eta: list
    eta_r: list
    eta_r_dot: list
    p: list
    param_names: list[str]
    frames: list = field(default_factory=list)  # (R, o) of base, then each link
    ee: se.DenseMatrix | None = None
    J_ee: se.DenseMatrix | None = None
    J_task: se.DenseMatrix | None = None
    J_task_dot: se.DenseMatrix | None = None
    M: se.DenseMatrix | None = None
    C: se.DenseMatrix | None = None
    G: se.DenseMatrix | None = None
    A: se.DenseMatrix | None = None
    H: se.DenseMatrix | None = None
    H_dot: se.DenseMatrix | None = None
    Hw: se.DenseMatrix | None = None
    B: se.DenseMatrix | None = None
    Mbar: se.DenseMatrix | None = None
    Cbar: se.DenseMatrix | None = None
    Gbar: se.DenseMatrix | None = None
    Y: se.DenseMatrix | None = None
    points: se.DenseMatrix | None = None

    @property
    def nq(self) -> int:
        return len(self.q)

    @property
    def n_eta(self) -> int:
        return len(self.eta)


def derive(robot: RobotSpec, velocities: str = "wheels") -> SymbolicModel:
    """Derive the symbolic model of ``robot``.

    Parameters
    ----------
    robot : RobotSpec
        The robot description.
    velocities : {"wheels", "vw"}
        Base part of eta: wheel rates [theta_R_dot, theta_L_dot] or [v, omega].

    Returns
    -------
    SymbolicModel
    """
    if velocities not in VELOCITY_FORMS:
        raise ValueError(f"velocities: expected one of {VELOCITY_FORMS}, got {velocities!r}")
    n = robot.n_links
    nq = n + 3
    q = list(se.symbols(" ".join(f"q{i}" for i in range(nq))))
    qd = list(se.symbols(" ".join(f"qd{i}" for i in range(nq))))
    eta = list(se.symbols(" ".join(f"e{i}" for i in range(n + 2))))
    eta_r = list(se.symbols(" ".join(f"er{i}" for i in range(n + 2))))
    eta_r_dot = list(se.symbols(" ".join(f"erd{i}" for i in range(n + 2))))
    names = parameter_names(robot)
    p = list(se.symbols(" ".join(f"p{i}" for i in range(len(names)))))
    sm = SymbolicModel(robot=robot, velocities=velocities, q=q, qd=qd, eta=eta, eta_r=eta_r,
                       eta_r_dot=eta_r_dot, p=p, param_names=names)
    zero3 = se.zeros(3, 1)
    ez = se.DenseMatrix([0, 0, 1])

    # ---------------------------------------------------------- kinematics
    th = q[2]
    rb = se.DenseMatrix([[se.cos(th), -se.sin(th), 0], [se.sin(th), se.cos(th), 0], [0, 0, 1]])
    ob = se.DenseMatrix([q[0], q[1], 0])
    sm.frames.append((rb, ob))
    rm = rb * _nummat(_rpy(*robot.mount_rpy))
    om = ob + rb * _nummat(np.reshape(robot.mount_xyz, (3, 1)))
    r_prev, o_prev = rm, om
    joint_axes, joint_points = [], []
    for i, link in enumerate(robot.links):
        rj = r_prev * _nummat(_rpy(*link.origin_rpy))
        oj = o_prev + r_prev * _nummat(np.reshape(link.origin_xyz, (3, 1)))
        axis_w = rj * _nummat(np.reshape(link.axis, (3, 1)))
        ri = rj * _axis_rotation(link.axis, q[3 + i])
        joint_axes.append(axis_w)
        joint_points.append(oj)
        sm.frames.append((ri, oj))
        r_prev, o_prev = ri, oj
    r_n, o_n = sm.frames[-1]
    sm.ee = o_n + r_n * _nummat(np.reshape(robot.ee_xyz, (3, 1)))
    sm.points = se.DenseMatrix(n + 2, 3, [*ob, *[c for pt in joint_points for c in pt], *sm.ee])

    def jacobians(point: se.DenseMatrix, upto: int) -> tuple[se.DenseMatrix, se.DenseMatrix]:
        """Linear and angular Jacobians (3 x nq) of ``point`` on the body after joint ``upto``."""
        jv = se.zeros(3, nq)
        jw = se.zeros(3, nq)
        jv[0, 0] = 1
        jv[1, 1] = 1
        col = _cross(ez, point - ob)
        for r in range(3):
            jv[r, 2] = col[r]
            jw[r, 2] = ez[r]
        for j in range(upto):
            col = _cross(joint_axes[j], point - joint_points[j])
            for r in range(3):
                jv[r, 3 + j] = col[r]
                jw[r, 3 + j] = joint_axes[j][r]
        return jv, jw

    sm.J_ee = jacobians(sm.ee, n)[0]

    # ------------------------------------------------------------ dynamics
    g = _num(robot.gravity)
    M = se.zeros(nq, nq)
    V = se.Integer(0)
    # base: planar body, parameters m_b, (mx_b, my_b), Izz_b about the axle midpoint
    jv, jw = jacobians(ob, 0)
    hb = rb * se.DenseMatrix([p[1], p[2], 0])
    M += p[0] * jv.T * jv - jv.T * _skew(hb) * jw + jw.T * _skew(hb) * jv
    M += jw.T * se.DenseMatrix([[0, 0, 0], [0, 0, 0], [0, 0, p[3]]]) * jw
    for i in range(n):
        k = 5 + 10 * i
        m_i = p[k]
        ri, oi = sm.frames[i + 1]
        jv, jw = jacobians(oi, i + 1)
        h = ri * se.DenseMatrix([p[k + 1], p[k + 2], p[k + 3]])
        jo = se.DenseMatrix([[p[k + 4], p[k + 5], p[k + 6]], [p[k + 5], p[k + 7], p[k + 8]],
                             [p[k + 6], p[k + 8], p[k + 9]]])
        jwb = ri.T * jw
        S = _skew(h)
        M += m_i * jv.T * jv - jv.T * S * jw + jw.T * S * jv + jwb.T * jo * jwb
        V += g * (m_i * oi[2] + h[2])
    sm.M = M
    sm.G = se.DenseMatrix([se.diff(V, qi) for qi in q])

    # Christoffel symbols of the first kind; x and y never appear in M
    active = [k for k in range(nq) if any(M[a, b].has(q[k]) for a in range(nq) for b in range(nq))]
    dM = {k: M.diff(q[k]) for k in active}
    C = se.zeros(nq, nq)
    for i in range(nq):
        for j in range(nq):
            acc = se.Integer(0)
            for k in range(nq):
                term = se.Integer(0)
                if k in dM:
                    term += dM[k][i, j]
                if j in dM:
                    term += dM[j][i, k]
                if i in dM:
                    term -= dM[i][j, k]
                if term != 0:
                    acc += term * qd[k]
            C[i, j] = acc / 2
    sm.C = C

    # ------------------------------------------------- constraint and reduction
    R, D = _num(robot.base.wheel_radius), _num(robot.base.half_track)
    c, s = se.cos(th), se.sin(th)
    sm.A = se.zeros(1, nq)
    sm.A[0, 0] = s
    sm.A[0, 1] = -c
    hb_vw = se.DenseMatrix([[c, 0], [s, 0], [0, 1]])
    if velocities == "wheels":
        to_vw = se.DenseMatrix([[R / 2, R / 2], [R / (2 * D), -R / (2 * D)]])
        hw = se.DenseMatrix([[1, 0], [0, 1]])
    else:
        to_vw = se.eye(2)
        hw = se.DenseMatrix([[1 / R, D / R], [1 / R, -D / R]])
    H = se.zeros(nq, n + 2)
    base_block = hb_vw * to_vw
    for r in range(3):
        for col in range(2):
            H[r, col] = base_block[r, col]
    for i in range(n):
        H[3 + i, 2 + i] = 1
    sm.H = H
    Hw = se.zeros(2, n + 2)
    for r in range(2):
        for col in range(2):
            Hw[r, col] = hw[r, col]
    sm.Hw = Hw
    # input map B(q): generalized forces of wheel torques [tau_R, tau_L] and joint torques,
    # such that H^T B = blockdiag(Hw_base^T, I): power tau_w . wheel_rates + tau_a . q_a_dot
    Bq = se.zeros(nq, n + 2)
    bb = se.DenseMatrix([[c / R, c / R], [s / R, s / R], [D / R, -D / R]])
    for r in range(3):
        for col in range(2):
            Bq[r, col] = bb[r, col]
    for i in range(n):
        Bq[3 + i, 2 + i] = 1
    sm.B = Bq

    qd_of_eta = H * se.DenseMatrix(eta)
    sub = {qd[k]: qd_of_eta[k] for k in range(nq)}
    sm.H_dot = se.DenseMatrix(nq, n + 2, [sum((se.diff(H[a, b], q[k]) * qd_of_eta[k]
                                               for k in range(nq)), se.Integer(0))
                                          for a in range(nq) for b in range(n + 2)])
    Iw = p[4]
    Ht = H.T
    sm.Mbar = Ht * M * H + Iw * (Hw.T * Hw)
    C_eta = C.subs(sub)
    sm.Cbar = Ht * (M * sm.H_dot + C_eta * H)
    sm.Gbar = Ht * sm.G

    # task Jacobian of the end effector and its time derivative
    sm.J_task = sm.J_ee * H
    dJ = se.DenseMatrix(3, nq, [sum((se.diff(sm.J_ee[a, b], q[k]) * qd_of_eta[k] for k in range(nq)),
                                    se.Integer(0)) for a in range(3) for b in range(nq)])
    sm.J_task_dot = dJ * H + sm.J_ee * sm.H_dot

    # Slotine-Li regressor: columns are d/dp of Mbar eta_r_dot + Cbar eta_r + Gbar
    tau = sm.Mbar * se.DenseMatrix(eta_r_dot) + sm.Cbar * se.DenseMatrix(eta_r) + sm.Gbar
    sm.Y = se.DenseMatrix(n + 2, len(p), [se.diff(tau[a], p[b]) for a in range(n + 2)
                                          for b in range(len(p))])
    return sm
