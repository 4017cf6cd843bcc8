"""The straightforward implementation of case 1 that a user writes without mobman.

sympy derives the Lagrangian dynamics of the robot (M from the kinetic energy's Hessian,
C from the Christoffel symbols, G from the potential), the end-effector kinematics and
the regressor with respect to the inertial parameters; ``sympy.lambdify`` turns them into
numpy functions; the controller (damped least-squares backstepping kinematic level with
its exact derivative, adaptive torque law in the thesis's 6 parameters) is numpy, and
``scipy.integrate.solve_ivp(method="RK45", t_eval=...)`` integrates. Nothing here uses
mobman's derivation or generated code: only the robot's numbers (a RobotSpec) come from
mobman.
"""

from __future__ import annotations

import math
import time

import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

__all__ = ["Baseline"]


def _rpy(r: float, p: float, y: float) -> sp.Matrix:
    cr, sr, cp, s_p, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    rx = sp.Matrix([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = sp.Matrix([[cp, 0, s_p], [0, 1, 0], [-s_p, 0, cp]])
    rz = sp.Matrix([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz * ry * rx


def _axis_rot(axis, angle) -> sp.Matrix:
    k = sp.Matrix(axis)
    kx = sp.Matrix([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return sp.eye(3) + sp.sin(angle) * kx + (1 - sp.cos(angle)) * kx * kx


def _skew(v):
    return sp.Matrix([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


class Baseline:
    """Case 1 (seed adaptive controller, wheel-rate velocities, thesis6 parameters) with sympy + numpy + scipy.

    Parameters
    ----------
    robot : RobotSpec
        The thesis robot (``mobman.robots.thesis_5dof()``).
    """

    def __init__(self, robot) -> None:
        t0 = time.perf_counter()
        n = len(robot.links)
        nq = n + 3
        q = sp.symbols(f"q0:{nq}")
        qd = sp.symbols(f"qd0:{nq}")
        np_ = 5 + 10 * n
        p = sp.symbols(f"p0:{np_}")
        g = robot.gravity
        # kinematics: base frame, mount, links (R: rotation, o: origin, w: angular velocity, world frame)
        th = q[2]
        R = sp.Matrix([[sp.cos(th), -sp.sin(th), 0], [sp.sin(th), sp.cos(th), 0], [0, 0, 1]])
        o = sp.Matrix([q[0], q[1], 0])
        w = sp.Matrix([0, 0, qd[2]])
        qdv = sp.Matrix(qd)
        vel = lambda pt: pt.jacobian(sp.Matrix(q)) * qdv  # noqa: E731
        hb = R * sp.Matrix([p[1], p[2], 0])
        vo = vel(o)
        T = p[0] * (vo.T * vo)[0] / 2 + (vo.T * w.cross(hb))[0] + p[3] * qd[2] ** 2 / 2
        V = sp.Integer(0)
        Rp = R * _rpy(*robot.mount_rpy)
        op = o + R * sp.Matrix(robot.mount_xyz)
        for i, link in enumerate(robot.links):
            Rj = Rp * _rpy(*link.origin_rpy)
            oi = op + Rp * sp.Matrix(link.origin_xyz)
            Ri = Rj * _axis_rot(link.axis, q[3 + i])
            w = w + (Ri * sp.Matrix(link.axis)) * qd[3 + i]
            k = 5 + 10 * i
            h = Ri * sp.Matrix([p[k + 1], p[k + 2], p[k + 3]])
            J = sp.Matrix([[p[k + 4], p[k + 5], p[k + 6]], [p[k + 5], p[k + 7], p[k + 8]],
                           [p[k + 6], p[k + 8], p[k + 9]]])
            vo = vel(oi)
            wb = Ri.T * w
            T += p[k] * (vo.T * vo)[0] / 2 + (vo.T * w.cross(h))[0] + (wb.T * J * wb)[0] / 2
            V += g * (p[k] * oi[2] + h[2])
            Rp, op = Ri, oi
        ee = op + Rp * sp.Matrix(robot.ee_xyz)
        # dynamics: M = d2T/dqd2, Christoffel C, G = dV/dq
        dT = [sp.diff(T, v) for v in qd]
        M = sp.Matrix(nq, nq, lambda i, j: sp.expand(sp.diff(dT[i], qd[j])))
        dM = [M.diff(qk) for qk in q]
        C = sp.Matrix(nq, nq, lambda i, j: sum((dM[k][i, j] + dM[j][i, k] - dM[i][j, k]) * qd[k]
                                                for k in range(nq)) / 2)
        G = sp.Matrix([sp.diff(V, qk) for qk in q])
        u = sp.symbols(f"u0:{nq}")
        z = sp.symbols(f"z0:{nq}")
        tau = M * sp.Matrix(u) + C * sp.Matrix(z) + G
        Yq = tau.jacobian(sp.Matrix(p))
        Je = ee.jacobian(sp.Matrix(q))
        Jed = sp.Matrix(3, nq, lambda a, b: sum(sp.diff(Je[a, b], q[k]) * qd[k] for k in range(nq)))
        self.M = sp.lambdify([q, p], M, modules="numpy", cse=True)
        self.C = sp.lambdify([q, qd, p], C, modules="numpy", cse=True)
        self.G = sp.lambdify([q, p], G, modules="numpy", cse=True)
        self.Yq = sp.lambdify([q, qd, u, z], Yq, modules="numpy", cse=True)
        self.ee = sp.lambdify([q], ee, modules="numpy", cse=True)
        self.Je = sp.lambdify([q], Je, modules="numpy", cse=True)
        self.Jed = sp.lambdify([q, qd], Jed, modules="numpy", cse=True)
        self.nq, self.ne = nq, nq - 1
        b = robot.base
        self.R_w, self.D = b.wheel_radius, b.half_track
        # standard parameters: base (m, m c_x, m c_y, Izz about the axle midpoint, Iw), links (m, m c, J_o)
        cx, cy, _ = b.com
        vals = [b.mass, b.mass * cx, b.mass * cy, b.yaw_inertia + b.mass * (cx * cx + cy * cy), b.wheel_inertia]
        for link in robot.links:
            mm = link.mass
            c = np.asarray(link.com)
            jo = np.asarray(link.inertia) + mm * (float(c @ c) * np.eye(3) - np.outer(c, c))
            vals += [mm, *(mm * c), jo[0, 0], jo[0, 1], jo[0, 2], jo[1, 1], jo[1, 2], jo[2, 2]]
        self.p = np.array(vals)
        # the thesis's six parameters [m_t, m2 L2, m2 L2^2, I_b, I1, I2] (Appendix A.3) as Y_std Pi
        names = ["m_b", "mx_b", "my_b", "Izz_b", "Iw"] + [f"{s}_{i + 1}" for i in range(n) for s in
                                                         ("m", "mx", "my", "mz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")]
        ix = {nm: i for i, nm in enumerate(names)}
        Pi = np.zeros((np_, 6))
        Pi[ix["m_b"], 0] = 1
        Pi[ix["mx_2"], 1] = 1
        for nm in ("Iyy_2", "Izz_2"):
            Pi[ix[nm], 2] = 1
            Pi[ix[nm], 5] = 1
        Pi[ix["Ixx_2"], 5] = 1
        Pi[ix["Izz_b"], 3] = 1
        Pi[ix["Izz_1"], 4] = 1
        self.Pi = Pi
        self.setup_s = time.perf_counter() - t0

    # ------------------------------------------------------------------ model
    def H(self, q):
        c, s = np.cos(q[2]), np.sin(q[2])
        r, d = self.R_w, self.D
        h = np.zeros((self.nq, self.ne))
        h[0, :2] = [r / 2 * c, r / 2 * c]
        h[1, :2] = [r / 2 * s, r / 2 * s]
        h[2, :2] = [r / (2 * d), -r / (2 * d)]
        h[3:, 2:] = np.eye(self.nq - 3)
        return h

    def H_dot(self, q, eta):
        c, s = np.cos(q[2]), np.sin(q[2])
        r, d = self.R_w, self.D
        thd = r / (2 * d) * (eta[0] - eta[1])
        hd = np.zeros((self.nq, self.ne))
        hd[0, :2] = [-r / 2 * s * thd] * 2
        hd[1, :2] = [r / 2 * c * thd] * 2
        return hd

    def reduced(self, q, eta):
        h, hd = self.H(q), self.H_dot(q, eta)
        M = self.M(q, self.p)
        C = self.C(q, h @ eta, self.p)
        G = self.G(q, self.p).ravel()
        mbar = h.T @ M @ h
        mbar[:2, :2] += self.p[4] * np.eye(2)
        return mbar, h.T @ (M @ hd + C @ h), h.T @ G

    def regressor(self, q, eta, er, erd):
        h, hd = self.H(q), self.H_dot(q, eta)
        Y = h.T @ self.Yq(q, h @ eta, h @ erd + hd @ er, h @ er)
        Y[:2, 4] += erd[:2]
        return Y @ self.Pi

    # ------------------------------------------------------------------ case 1
    def run(self, *, t_final=10.0, dt=0.01, rtol=1e-6, atol=1e-9, K=2.6, damping=1.01, K1=80.0, Gamma=10.0):
        """Case 1 with solve_ivp RK45; returns (t, states, seconds, nfev)."""
        ts = sp.Symbol("t")
        exprs = [0.1 + 0.05 * sp.sin(ts), 0.1 + 0.05 * sp.cos(ts),
                 0.1 * ts - 0.05 * sp.cos(ts) + 0.05 + 1, 0.1 * ts + 0.05 * sp.sin(ts) + 1, sp.Integer(2)]
        ref = sp.lambdify(ts, [[e, sp.diff(e, ts), sp.diff(e, ts, 2)] for e in exprs], modules="numpy")
        nq, ne = self.nq, self.ne
        K1m = K1 * np.eye(ne)
        Gi = np.linalg.inv(Gamma * np.eye(6))
        counter = [0]

        def rhs(t, x):
            counter[0] += 1
            q, eta, th = x[:nq], x[nq:nq + ne], x[nq + ne:]
            r = np.array(ref(t), dtype=float)
            h, hd = self.H(q), self.H_dot(q, eta)
            Je, Jed = self.Je(q), self.Jed(q, h @ eta)
            J = np.vstack([h[:2], Je @ h])
            Jd = np.vstack([hd[:2], Jed @ h + Je @ hd])
            pe = self.ee(q).ravel()
            pdot = Je @ h @ eta
            nu = np.concatenate([r[:2, 0], r[2:, 1] + K * (r[2:, 0] - pe)])
            nud = np.concatenate([r[:2, 1], r[2:, 2] + K * (r[2:, 1] - pdot)])
            S = J @ J.T + damping ** 2 * np.eye(5)
            Si = np.linalg.inv(S)
            A = J.T @ Si
            Ad = Jd.T @ Si - A @ (Jd @ J.T + J @ Jd.T) @ Si
            ec, ecd = A @ nu, Ad @ nu + A @ nud
            Y = self.regressor(q, eta, ec, ecd)
            e = eta - ec
            tau_bar = Y @ th - K1m @ e
            mbar, cbar, gbar = self.reduced(q, eta)
            eta_dot = np.linalg.solve(mbar, tau_bar - cbar @ eta - gbar)
            return np.concatenate([h @ eta, eta_dot, -Gi @ (Y.T @ e)])

        x0 = np.concatenate([[0.0, 1.0, 0.0, 0.0, math.pi / 2], np.zeros(ne), np.zeros(6)])
        grid = np.linspace(0.0, t_final, int(round(t_final / dt)) + 1)
        t0 = time.perf_counter()
        sol = solve_ivp(rhs, (0.0, t_final), x0, method="RK45", t_eval=grid, rtol=rtol, atol=atol)
        return sol.t, sol.y.T, time.perf_counter() - t0, counter[0]
