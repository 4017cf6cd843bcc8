"""Symbolic derivation of the mobile manipulator's model (symengine).

From a :class:`~mobman.robots.spec.RobotSpec` (revolute and prismatic joints) this builds,
without typing a single matrix:

- the forward kinematics of every link frame and of the end effector, the end-effector
  Jacobian (geometric: joint axis x lever arm, or the axis of a prismatic joint) and its
  time derivative;
- M(q) and G(q) by recursions over the chain (:mod:`mobman.model.dynamics`: composite
  rigid bodies, composite first moments), linear in the standard inertial parameters of
  each body (mass m, first moment h = m c and inertia J_o about the link frame origin,
  both in the link frame); C(q, q_dot) in Christoffel form and the regressor come from the
  same module's symmetrised Newton-Euler pass (:mod:`mobman.model.model`);
- the rolling constraint A(q) and its null-space basis H(q) in the wheel-rate or the
  (v, omega) form, H_dot, the input map B and the wheel-rate map Hw.

Scaling. Expressions are written in terms of *frame symbols*: the entries of each body's
rotation R_i and origin o_i are symbols with their own definitions (R_i = R_parent C_i
Rot(a_i, q_i), or o_i = o_joint + R_i a_i q_i for a prismatic joint), so that nothing is
ever expanded along the chain; the dynamics' recursion quantities are definitions too.
Derivatives with respect to q follow the chain rule through the exact rules
dR_i/dq_k = [w_k]x R_i and do_i/dq_k = w_k x (o_i - o_k) (w_k the world axis of revolute
coordinate k), do_i/dq_k = w_k (prismatic), which keeps every expression polynomial in
size. :mod:`mobman.model.codegen` evaluates the definitions in order: no generated
expression is large, whatever the geometry.

Geometry (link origins, axes, R, D, g) enters as numbers; inertial parameters are symbols
p[k], so one generated model serves every robot with the same geometry. The spin inertia
of the wheels is not a q-space term: the wheel angles are not coordinates, and the wheels'
kinetic energy 1/2 Iw (phi_R_dot^2 + phi_L_dot^2) enters the reduced dynamics exactly as
Iw Hw^T Hw, with Hw the constant map from eta to wheel rates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import symengine as se

from mobman.model.dynamics import Chain
from mobman.model.symbolic import num as _num, nummat as _nummat, numvec as _numvec
from mobman.robots.spec import RobotSpec

__all__ = ["SymbolicModel", "derive", "parameter_names", "parameter_values", "VELOCITY_FORMS"]

VELOCITY_FORMS = ("wheels", "vw")
_LINK_PARAMS = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")
_BASE_PARAMS = ("m_b", "mx_b", "my_b", "Izz_b", "Iw")


def parameter_names(robot: RobotSpec) -> list[str]:
    """Names of the standard inertial parameters, in the order of the parameter vector.

    Parameters
    ----------
    robot : RobotSpec

    Returns
    -------
    list of str
        The base's mass, first moments and yaw inertia about the axle midpoint, and the
        wheel spin inertia; for link i its mass, first moments m c and the six entries of
        its inertia about the joint frame origin (in the link frame).
    """
    names = list(_BASE_PARAMS)
    for i in range(robot.n_links):
        names += [f"{p}_{i + 1}" for p in _LINK_PARAMS]
    return names


def parameter_values(robot: RobotSpec) -> np.ndarray:
    """The standard parameter vector of ``robot``, ordered as :func:`parameter_names`."""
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


def rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    """Rotation matrix Rz(yaw) Ry(pitch) Rx(roll) of URDF roll-pitch-yaw angles."""
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _axis_rotation(axis, angle: se.Basic) -> se.DenseMatrix:
    """Rodrigues' rotation about a numeric unit axis, exact for coordinate axes."""
    k = np.asarray(axis, dtype=float)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    c, s = se.cos(angle), se.sin(angle)
    eye, kk = np.eye(3), kx @ kx
    return se.DenseMatrix(3, 3, [se.expand(_num(eye[i, j]) + s * _num(kx[i, j]) + (1 - c) * _num(kk[i, j]))
                                 for i in range(3) for j in range(3)])


def _skew(v) -> se.DenseMatrix:
    return se.DenseMatrix([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def _cross(a, b) -> se.DenseMatrix:
    return se.DenseMatrix([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                           a[0] * b[1] - a[1] * b[0]])


def _mat(rows: int, cols: int, f) -> se.DenseMatrix:
    return se.DenseMatrix(rows, cols, [f(i, j) for i in range(rows) for j in range(cols)])


@dataclass
class SymbolicModel:
    """The symbolic model of one robot.

    Expressions are in the coordinates ``q``, velocities ``qd`` (full) or ``eta``
    (reduced), the regressor's ``eta_r``, ``eta_r_dot``, the parameters ``p``, and the
    frame symbols defined, in order, by ``defs`` (symbol, expression) pairs. Use
    :meth:`expand` to substitute the definitions and get expressions in q alone.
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
    defs: list = field(default_factory=list)
    frames: list = field(default_factory=list)      # (R, o) of the base, then each link
    ee: se.DenseMatrix | None = None                 # (3, 1)
    points: se.DenseMatrix | None = None             # (n + 2, 3): axle midpoint, joints, EE
    J_ee: se.DenseMatrix | None = None               # (3, nq) d p_EE / dq
    J_ee_dot: se.DenseMatrix | None = None           # (3, nq) along q_dot = qd
    M: se.DenseMatrix | None = None                  # in terms of the definitions (recursive)
    G: se.DenseMatrix | None = None
    A: se.DenseMatrix | None = None                  # (1, nq)
    H: se.DenseMatrix | None = None                  # (nq, n_eta)
    H_dot: se.DenseMatrix | None = None              # along q_dot = H eta
    Hw: se.DenseMatrix | None = None                 # (2, n_eta) wheel rates = Hw eta
    B: se.DenseMatrix | None = None                  # (nq, n_eta) input map of [tau_R, tau_L, tau_arm]

    @property
    def nq(self) -> int:
        """Number of coordinates."""
        return len(self.q)

    @property
    def n_eta(self) -> int:
        """Number of reduced velocities."""
        return len(self.eta)

    @property
    def n_p(self) -> int:
        """Number of standard parameters."""
        return len(self.p)

    def expand(self, expr):
        """Substitute the frame definitions into ``expr`` (last first): an expression in q."""
        for sym, val in reversed(self.defs):
            expr = expr.subs({sym: val})
        return expr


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
        raise ValueError(f"velocities: expected one of {', '.join(VELOCITY_FORMS)}, got {velocities!r}")
    n = robot.n_links
    nq, ne = n + 3, n + 2
    sy = lambda base, k: list(se.symbols(" ".join(f"{base}{i}" for i in range(k)) + " "))  # noqa: E731
    q, qd = sy("q", nq), sy("qd", nq)
    names = parameter_names(robot)
    sm = SymbolicModel(robot=robot, velocities=velocities, q=q, qd=qd, eta=sy("e", ne),
                       eta_r=sy("er", ne), eta_r_dot=sy("erd", ne), p=sy("p", len(names)),
                       param_names=names)
    p = sm.p
    ez = se.DenseMatrix([0, 0, 1])

    # ------------------------------------------------------------ kinematics
    # derivative rules of frame symbols: deriv[sym] = {k: d sym / d q_k}
    deriv: dict = {}

    def define_frame(i: int, rot_expr: se.DenseMatrix, org_expr: se.DenseMatrix,
                     moved_by: list[tuple[int, se.DenseMatrix, se.DenseMatrix | None]]):
        # entries that are constant (e.g. the base's vertical axis) stay numbers
        const = lambda e: isinstance(e, se.Number)  # noqa: E731
        rs = _mat(3, 3, lambda a, b: rot_expr[a, b] if const(rot_expr[a, b]) else se.Symbol(f"R{i}_{a}{b}"))
        os_ = se.DenseMatrix([org_expr[a] if const(org_expr[a]) else se.Symbol(f"o{i}_{a}") for a in range(3)])
        for a in range(3):
            for b in range(3):
                if not const(rot_expr[a, b]):
                    sm.defs.append((rs[a, b], rot_expr[a, b]))
        for a in range(3):
            if not const(org_expr[a]):
                sm.defs.append((os_[a], org_expr[a]))
        for k, w, pivot in moved_by:
            dr = _skew(w) * rs if w is not None else se.zeros(3, 3)
            if pivot is None:       # translation coordinate: w is the direction
                do = w
                dr = se.zeros(3, 3)
            else:
                do = _cross(w, os_ - pivot)
            for a in range(3):
                for b in range(3):
                    if dr[a, b] != 0 and isinstance(rs[a, b], se.Symbol):
                        deriv.setdefault(rs[a, b], {})[k] = dr[a, b]
                if do[a] != 0 and isinstance(os_[a], se.Symbol):
                    deriv.setdefault(os_[a], {})[k] = do[a]
        sm.frames.append((rs, os_))
        return rs, os_

    th = q[2]
    rb_expr = se.DenseMatrix([[se.cos(th), -se.sin(th), 0], [se.sin(th), se.cos(th), 0], [0, 0, 1]])
    rb, ob = define_frame(0, rb_expr, se.DenseMatrix([q[0], q[1], 0]),
                          [(0, se.DenseMatrix([1, 0, 0]), None), (1, se.DenseMatrix([0, 1, 0]), None)])
    # rotation about theta_b: the base frame's own origin is the pivot
    for a in range(3):
        for b in range(3):
            d = (_skew(ez) * rb)[a, b]
            if d != 0 and isinstance(rb[a, b], se.Symbol):
                deriv.setdefault(rb[a, b], {})[2] = d
    # (coordinate, world axis, pivot): pivot None for a translation along the axis
    moves = [(0, se.DenseMatrix([1, 0, 0]), None), (1, se.DenseMatrix([0, 1, 0]), None), (2, ez, ob)]
    r_par = rb * _nummat(rpy_matrix(*robot.mount_rpy))
    o_par = ob + rb * _numvec(robot.mount_xyz)
    for i, link in enumerate(robot.links):
        rj = r_par * _nummat(rpy_matrix(*link.origin_rpy))
        oj = o_par + r_par * _numvec(link.origin_xyz)
        prismatic = link.joint == "prismatic"
        if prismatic:
            rot, org = rj, oj + rj * _numvec(link.axis) * q[3 + i]
        else:
            rot, org = rj * _axis_rotation(link.axis, q[3 + i]), oj
        ri, oi = define_frame(i + 1, rot, org, list(moves))
        w = ri * _numvec(link.axis)          # world axis (invariant under its own motion)
        if prismatic:
            for a in range(3):
                if isinstance(oi[a], se.Symbol) and w[a] != 0:
                    deriv.setdefault(oi[a], {})[3 + i] = w[a]
        else:
            for a in range(3):
                for b in range(3):
                    d = (_skew(w) * ri)[a, b]
                    if d != 0 and isinstance(ri[a, b], se.Symbol):
                        deriv.setdefault(ri[a, b], {})[3 + i] = d
        moves.append((3 + i, w, None if prismatic else oi))
        r_par, o_par = ri, oi
    r_n, o_n = sm.frames[-1]
    sm.ee = o_n + r_n * _numvec(robot.ee_xyz)
    pts = [ob] + [f[1] for f in sm.frames[1:]] + [sm.ee]
    sm.points = _mat(n + 2, 3, lambda a, b: pts[a][b])

    def ddq(expr, k: int):
        """Total derivative of ``expr`` with respect to q_k through the frame symbols."""
        out = se.diff(expr, q[k])
        for s in expr.free_symbols:
            rule = deriv.get(s)
            if rule and k in rule:
                out += se.diff(expr, s) * rule[k]
        return out

    jv = se.zeros(3, nq)
    for k, w, piv in moves:
        v = w if piv is None else _cross(w, sm.ee - piv)
        for a in range(3):
            jv[a, k] = v[a]
    sm.J_ee = jv
    sm.J_ee_dot = _mat(3, nq, lambda a, b: sum((ddq(sm.J_ee[a, b], k) * qd[k] for k in range(nq)),
                                               se.Integer(0)))

    # -------------------------------------------------------------- dynamics
    # recursive (composite rigid bodies), every recursion quantity a definition
    chain = Chain(sm, sm.defs, "m_")
    mrows = chain.mass_matrix(p)
    sm.M = _mat(nq, nq, lambda a, b: mrows[a][b])
    sm.G = se.DenseMatrix(chain.gravity(p, _num(robot.gravity)))

    # --------------------------------------------- constraint and reduction
    R, D = _num(robot.base.wheel_radius), _num(robot.base.half_track)
    c, s = se.cos(th), se.sin(th)
    sm.A = se.zeros(1, nq)
    sm.A[0, 0], sm.A[0, 1] = s, -c
    hb_vw = se.DenseMatrix([[c, 0], [s, 0], [0, 1]])
    if velocities == "wheels":
        to_vw = se.DenseMatrix([[R / 2, R / 2], [R / (2 * D), -R / (2 * D)]])
        hw = se.eye(2)
    else:
        to_vw = se.eye(2)
        hw = se.DenseMatrix([[1 / R, D / R], [1 / R, -D / R]])
    blk = hb_vw * to_vw
    sm.H = _mat(nq, ne, lambda a, b: blk[a, b] if a < 3 and b < 2 else
                (se.Integer(1) if a >= 3 and b == a - 1 else se.Integer(0)))
    sm.Hw = _mat(2, ne, lambda a, b: hw[a, b] if b < 2 else se.Integer(0))
    bb = se.DenseMatrix([[c / R, c / R], [s / R, s / R], [D / R, -D / R]])
    sm.B = _mat(nq, ne, lambda a, b: bb[a, b] if a < 3 and b < 2 else
                (se.Integer(1) if a >= 3 and b == a - 1 else se.Integer(0)))
    qd_eta = sm.H * se.DenseMatrix(sm.eta)
    sm.H_dot = _mat(nq, ne, lambda a, b: se.diff(sm.H[a, b], th) * qd_eta[2])
    return sm
