"""Recursive (Newton-Euler) symbolic dynamics on the frame symbols of the symbolic model.

The same dynamics as :mod:`mobman.model.derive` (same bodies, standard parameters,
gravity along -z, the wheels' spin inertia Iw Hw^T Hw), written so that the generated
code grows about quadratically with the number of links instead of the expanded
Lagrangian's M, Christoffel C and G:

- ``rnea(qd, qdd, gravity)`` = M(q) qdd + c(q, qd) + gravity * G(q), with c(q, qd) = C(q, qd) qd
  the Coriolis/centrifugal forces, by a forward pass over the chain (angular velocity and
  acceleration, acceleration of each body origin; gravity as an upward acceleration of
  the base) and a backward pass accumulating forces and moments about the joint origins;
- M(q) column by column (qdd = e_j, qd = 0, no gravity);
- the Christoffel form C(q, qd) v, which the Slotine-Li regressor and the model-based
  laws use with v != qd, by polarization of the symmetric bilinear form
  B(a, b) = C(q, a) b: C(q, qd) v = (c(qd + v) - c(qd - v)) / 4.

Everything is in world coordinates, in terms of the frame symbols R_i, o_i (``sm.defs``)
and the world joint axes, with an intermediate definition for each recursion quantity.
"""

from __future__ import annotations

import symengine as se

from mobman.model.derive import SymbolicModel, _num, _numvec

__all__ = ["Chain"]

_Z = se.Integer(0)


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _add(*vs):
    return [sum((v[i] for v in vs), _Z) for i in range(3)]


def _scale(v, s):
    return [s * x for x in v]


def _dot(a, b):
    return sum((a[i] * b[i] for i in range(3)), _Z)


class Chain:
    """The base and the serial arm of a symbolic model, for recursive algorithms.

    Parameters
    ----------
    sm : SymbolicModel
    defs : list
        Definitions are appended here (after the model's frame definitions).
    """

    def __init__(self, sm: SymbolicModel, defs: list) -> None:
        self.sm = sm
        self.defs = defs
        self.n = sm.robot.n_links
        self.R = [f[0] for f in sm.frames]
        self.o = [list(f[1]) for f in sm.frames]
        self.ez = [_Z, _Z, se.Integer(1)]
        self.w = [self.ez]
        self.r = [None]
        for i, link in enumerate(sm.robot.links, start=1):
            w = self.R[i] * _numvec(link.axis)
            self.w.append(self.vec(f"wax{i}", list(w)))
            self.r.append(self.vec(f"rr{i}", [self.o[i][a] - self.o[i - 1][a] for a in range(3)]))
        self._count = 0

    # ---------------------------------------------------------------- helpers
    def vec(self, name: str, exprs) -> list:
        """Define symbols name_0..2 for non-trivial entries."""
        out = []
        for a, e in enumerate(exprs):
            e = se.sympify(e)
            if e.is_Number or e.is_Symbol:
                out.append(e)
            else:
                s = se.Symbol(f"{name}_{a}")
                self.defs.append((s, e))
                out.append(s)
        return out

    def scalar(self, name: str, e):
        e = se.sympify(e)
        if e.is_Number or e.is_Symbol:
            return e
        s = se.Symbol(name)
        self.defs.append((s, e))
        return s

    def tag(self, base: str) -> str:
        self._count += 1
        return f"{base}{self._count}"

    # ---------------------------------------------------------------- bodies
    def bodies(self, p, name: str) -> list:
        """(m, c, I) of every body: mass, first moment and inertia about the body origin, world frame."""
        out = []
        tg = self.tag(name)
        # base: (p0, (p1, p2, 0), diag(0, 0, p3)); it turns about the vertical only
        c = self.vec(f"{tg}c0", list(self.R[0] * se.DenseMatrix([p[1], p[2], 0])))
        I0 = [[_Z, _Z, _Z], [_Z, _Z, _Z], [_Z, _Z, se.sympify(p[3])]]
        out.append((se.sympify(p[0]), c, I0))
        for i in range(1, self.n + 1):
            k = 5 + 10 * (i - 1)
            R = self.R[i]
            c = self.vec(f"{tg}c{i}", list(R * se.DenseMatrix([p[k + 1], p[k + 2], p[k + 3]])))
            J = se.DenseMatrix([[p[k + 4], p[k + 5], p[k + 6]], [p[k + 5], p[k + 7], p[k + 8]],
                                [p[k + 6], p[k + 8], p[k + 9]]])
            RJ = R * J
            Iw = {}
            for a in range(3):
                for b in range(a, 3):
                    Iw[a, b] = Iw[b, a] = self.scalar(f"{tg}I{i}_{a}{b}",
                                                      sum((RJ[a, k_] * R[b, k_] for k_ in range(3)), _Z))
            out.append((se.sympify(p[k]), c, [[Iw[a, b] for b in range(3)] for a in range(3)]))
        return out

    # ---------------------------------------------------------------- passes
    def forward(self, qd, qdd, g) -> tuple[list, list, list]:
        """Angular velocity, angular acceleration and origin acceleration of every body."""
        tg = self.tag("fw")
        om = [self.vec(f"{tg}w0", [_Z, _Z, qd[2]])]
        al = [self.vec(f"{tg}a0", [_Z, _Z, qdd[2]])]
        ac = [self.vec(f"{tg}c0", [qdd[0], qdd[1], g])]
        for i in range(1, self.n + 1):
            w, r = self.w[i], self.r[i]
            wq = _scale(w, qd[2 + i])
            om.append(self.vec(f"{tg}w{i}", _add(om[i - 1], wq)))
            al.append(self.vec(f"{tg}a{i}", _add(al[i - 1], _scale(w, qdd[2 + i]), _cross(om[i - 1], wq))))
            ac.append(self.vec(f"{tg}c{i}", _add(ac[i - 1], _cross(al[i - 1], r),
                                                 _cross(om[i - 1], _cross(om[i - 1], r)))))
        return om, al, ac

    def backward(self, kin, bodies) -> list:
        """Generalized forces [x, y, theta, joints] of the body forces of a forward pass."""
        om, al, ac = kin
        tg = self.tag("bw")
        F = N = None
        tau = [None] * (self.n + 3)
        for i in range(self.n, -1, -1):
            m, c, I = bodies[i]
            Iom = [sum((I[a][b] * om[i][b] for b in range(3)), _Z) for a in range(3)]
            Ial = [sum((I[a][b] * al[i][b] for b in range(3)), _Z) for a in range(3)]
            f = _add(_scale(ac[i], m), _cross(al[i], c), _cross(om[i], _cross(om[i], c)))
            nn = _add(Ial, _cross(om[i], Iom), _cross(c, ac[i]))
            if F is not None:
                f = _add(f, F)
                nn = _add(nn, N, _cross(self.r[i + 1], F))
            F = self.vec(f"{tg}F{i}", f)
            N = self.vec(f"{tg}N{i}", nn)
            if i >= 1:
                tau[2 + i] = _dot(self.w[i], N)
        tau[0], tau[1], tau[2] = F[0], F[1], N[2]
        return tau

    def rnea(self, qd, qdd, g, bodies) -> list:
        """M qdd + c(q, qd) + (g / gravity) G, generalized forces (nq)."""
        return self.backward(self.forward(qd, qdd, g), bodies)

    def coriolis(self, qd, bodies) -> list:
        """c(q, qd) = C(q, qd) qd."""
        z = [_Z] * len(qd)
        return self.rnea(qd, z, _Z, bodies)

    def mass_matrix(self, bodies) -> list:
        """M(q) as a list of rows (symmetric: the upper triangle mirrored)."""
        nq = self.n + 3
        z = [_Z] * nq
        cols = []
        for j in range(nq):
            e = [se.Integer(1) if k == j else _Z for k in range(nq)]
            cols.append(self.rnea(z, e, _Z, bodies))
        return [[cols[max(i, j)][min(i, j)] for j in range(nq)] for i in range(nq)]

    def gravity_value(self):
        return _num(self.sm.robot.gravity)
