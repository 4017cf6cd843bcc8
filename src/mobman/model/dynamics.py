"""Recursive symbolic dynamics on the frame symbols of a symbolic model.

The rigid-body dynamics of the base and the serial arm (revolute and prismatic joints),
written as recursions over the chain in which every recursion quantity is an intermediate
definition (a symbol with its own expression), so that no generated expression grows with
the chain: the generated code is straight-line code whose length grows about
quadratically with the number of links, and no single expression is large.

Conventions. Everything is in world-aligned coordinates. Spatial quantities are taken
about the base reference point P0 (the axle midpoint, ``o_0``), so that nothing depends
on x, y (the model is translation invariant). The motion axis of coordinate k is
``S_k = (s_w, s_v)``: angular part and the velocity of the point at P0; x, y: (0, e_x),
(0, e_y); theta: (e_z, 0); a revolute joint with world axis w through o_i: (w, d_i x w),
d_i = o_i - P0; a prismatic joint: (0, w).

- :meth:`Chain.mass_matrix`: the composite-rigid-body algorithm, M_kj = S_k . (I^c S_j)
  with I^c the composite inertia (about P0) of the subtree of the later of the two;
- :meth:`Chain.gravity`: G_k = g (s_w . (h^c x e_z) + m^c (s_v)_z) from the composite mass
  and first moment;
- :meth:`Chain.invdyn`: M(q) u + C(q, a) b + g G(q) by a Newton-Euler pass in which every
  product of two velocities is symmetrised (1/2 (X(a) Y(b) + X(b) Y(a))): the symmetric
  bilinear form of the Coriolis and centrifugal forces, which is C(q, a) b with C in
  Christoffel form (the Christoffel symbols are symmetric in their last two indices);
- :meth:`Chain.regressor`: the columns d/dp of the same, body by body, each body's wrench
  being linear in its ten standard parameters (in its own frame);
- :meth:`Chain.power_regressor`: the columns d/dp of sum_b V_b . W_b, the body velocities
  V_b (of velocity ``v``) dotted with the body wrenches of a pass; with the pass
  (u = 0, a = qd, b = e_i) it is (C(q, qd)^T qd)_i.

The parameters are those of :func:`mobman.model.derive.parameter_names`: the base's mass,
first moments and yaw inertia about the axle midpoint (its wheel spin inertia is not a
q-space term), each link's mass, first moment m c and inertia about its frame origin, in
its own frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import symengine as se

from mobman.model.symbolic import num as _num

__all__ = ["LOCAL_PARAMETERS", "Chain"]

_Z = se.Integer(0)
_ONE = se.Integer(1)
LOCAL_PARAMETERS = 10
"""Standard parameters of one link: m, m c (3), inertia about the frame origin (6)."""


def _cross(a, b) -> list:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _add(*vs) -> list:
    return [sum((v[i] for v in vs), _Z) for i in range(3)]


def _scale(v, s) -> list:
    return [s * x for x in v]


def _dot(a, b):
    return sum((a[i] * b[i] for i in range(3)), _Z)


def _matvec(m, v) -> list:
    return [sum((m[a][b] * v[b] for b in range(3)), _Z) for a in range(3)]


def _is_zero(v) -> bool:
    return all(se.sympify(x) == 0 for x in v)


class Chain:
    """The base and the serial arm of a symbolic model, for recursive algorithms.

    Parameters
    ----------
    sm : SymbolicModel
        Its frames (``sm.frames``: (R, o) of the base, then of each link) and robot.
    defs : list
        Intermediate definitions (symbol, expression) are appended here, in order.
    ns : str
        Prefix of every symbol this chain defines, so that chains on the same model
        never define one name twice.
    """

    def __init__(self, sm: Any, defs: list, ns: str) -> None:
        self.sm = sm
        self.defs = defs
        self.ns = ns
        self.n = sm.robot.n_links
        self.nq = self.n + 3
        self.prismatic = [False] + [link.joint == "prismatic" for link in sm.robot.links]
        self.R = [f[0] for f in sm.frames]
        self.o = [list(f[1]) for f in sm.frames]
        self._count = 0
        ez = [_Z, _Z, _ONE]
        self.w = [ez]
        self.r = [None]
        self.d = [[_Z, _Z, _Z]]
        for i, link in enumerate(sm.robot.links, start=1):
            ax = link.axis
            w = [sum((self.R[i][a, b] * _num(ax[b]) for b in range(3)), _Z) for a in range(3)]
            self.w.append(self.vec(f"wax{i}", w))
            self.r.append(self.vec(f"rr{i}", [self.o[i][a] - self.o[i - 1][a] for a in range(3)]))
            self.d.append(self.vec(f"dd{i}", [self.o[i][a] - self.o[0][a] for a in range(3)]))
        # motion axes about P0 of the coordinates
        self.S = [([_Z, _Z, _Z], [_ONE, _Z, _Z]), ([_Z, _Z, _Z], [_Z, _ONE, _Z]), (ez, [_Z, _Z, _Z])]
        for i in range(1, self.n + 1):
            if self.prismatic[i]:
                self.S.append(([_Z, _Z, _Z], self.w[i]))
            else:
                self.S.append((self.w[i], self.vec(f"sv{i}", _cross(self.d[i], self.w[i]))))

    # ---------------------------------------------------------------- helpers
    def vec(self, name: str, exprs: Sequence) -> list:
        """Symbols ``ns name_0..2`` for the entries that are not a number or a symbol."""
        return [self.scalar(f"{name}_{a}", e) for a, e in enumerate(exprs)]

    def scalar(self, name: str, e: Any) -> Any:
        """A symbol ``ns name`` defined as ``e``, or ``e`` itself if it is a number or a symbol."""
        e = se.sympify(e)
        if e.is_Number or e.is_Symbol:
            return e
        s = se.Symbol(self.ns + name)
        self.defs.append((s, e))
        return s

    def tag(self, base: str) -> str:
        """A fresh name stem."""
        self._count += 1
        return f"{base}{self._count}"

    @staticmethod
    def body_of(k: int) -> int:
        """The body moved by coordinate k (0: the base, for x, y and theta)."""
        return max(0, k - 2)

    def coordinates_of(self, b: int) -> list[int]:
        """Coordinates whose motion moves body b (the base's three and the joints up to b)."""
        return list(range(3 + b))

    # ---------------------------------------------------------------- parameters
    def local_parameters(self, p: Sequence, b: int) -> tuple[Any, list, list]:
        """(m, h, J) of body b in its own frame: mass, first moment, inertia about its origin."""
        p = [se.sympify(x) for x in p]
        if b == 0:
            return p[0], [p[1], p[2], _Z], [[_Z, _Z, _Z], [_Z, _Z, _Z], [_Z, _Z, p[3]]]
        k = 5 + LOCAL_PARAMETERS * (b - 1)
        J = [[p[k + 4], p[k + 5], p[k + 6]], [p[k + 5], p[k + 7], p[k + 8]], [p[k + 6], p[k + 8], p[k + 9]]]
        return p[k], [p[k + 1], p[k + 2], p[k + 3]], J

    def parameter_index(self, b: int) -> list[int]:
        """Indices in p of body b's parameters (the base: m, mx, my, Izz)."""
        if b == 0:
            return [0, 1, 2, 3]
        k = 5 + LOCAL_PARAMETERS * (b - 1)
        return list(range(k, k + LOCAL_PARAMETERS))

    def _world(self, b: int, m, hl, Jl, tg: str) -> tuple[Any, list, list]:
        """Body b's (m, h, J) about its origin in world-aligned coordinates."""
        R = self.R[b]
        h = self.vec(f"{tg}h{b}", [sum((R[a, k] * hl[k] for k in range(3)), _Z) for a in range(3)])
        if b == 0:      # turns about the vertical only: R diag(0, 0, Izz) R^T = diag(0, 0, Izz)
            return m, h, Jl
        RJ = [[sum((R[a, k] * Jl[k][c] for k in range(3)), _Z) for c in range(3)] for a in range(3)]
        J = [[None] * 3 for _ in range(3)]
        for a in range(3):
            for c in range(a, 3):
                J[a][c] = J[c][a] = self.scalar(f"{tg}J{b}_{a}{c}", sum((RJ[a][k] * R[c, k] for k in range(3)), _Z))
        return m, h, J

    def composite(self, p: Sequence, tag: str = "cmp") -> list[tuple[Any, list, list]]:
        """Composite (m, h, J) about P0 of the subtree of every body, world-aligned."""
        tg = self.tag(tag)
        out: list = [None] * (self.n + 1)
        acc = None
        for b in range(self.n, -1, -1):
            m, h_o, J_o = self._world(b, *self.local_parameters(p, b), tg)
            d = self.d[b]
            if b == 0:
                h, J = h_o, J_o
            else:
                hd = _dot(h_o, d)
                dd = _dot(d, d)
                h = _add(_scale(d, m), h_o)
                J = [[J_o[a][c] + (2 * hd + m * dd if a == c else _Z) - d[a] * h_o[c] - h_o[a] * d[c]
                      - m * d[a] * d[c] for c in range(3)] for a in range(3)]
            if acc is not None:
                m = m + acc[0]
                h = _add(h, acc[1])
                J = [[J[a][c] + acc[2][a][c] for c in range(3)] for a in range(3)]
            mc = self.scalar(f"{tg}m{b}", m)
            hc = self.vec(f"{tg}h{b}c", h)
            Jc = [[None] * 3 for _ in range(3)]
            for a in range(3):
                for c in range(a, 3):
                    Jc[a][c] = Jc[c][a] = self.scalar(f"{tg}J{b}c_{a}{c}", J[a][c])
            acc = out[b] = (mc, hc, Jc)
        return out

    # ---------------------------------------------------------------- algorithms
    def mass_matrix(self, p: Sequence, tag: str = "crba") -> list[list]:
        """M(q) by composite rigid bodies.

        Parameters
        ----------
        p : sequence
            Standard parameters (symbols or numbers), :func:`~mobman.model.derive.parameter_names` order.
        tag : str
            Stem of the names of the definitions made.

        Returns
        -------
        list of list
            The rows of M (nq x nq), symmetric, in terms of the definitions.
        """
        comp = self.composite(p, tag)
        tg = self.tag(tag)
        M = [[None] * self.nq for _ in range(self.nq)]
        for j in range(self.nq):
            m, h, J = comp[self.body_of(j)]
            sw, sv = self.S[j]
            n = self.vec(f"{tg}n{j}", _add(_matvec(J, sw), _cross(h, sv)))
            f = self.vec(f"{tg}f{j}", _add(_scale(sv, m), _cross(sw, h)))
            for k in range(j + 1):
                skw, skv = self.S[k]
                M[k][j] = M[j][k] = _dot(skw, n) + _dot(skv, f)
        return M

    def gravity(self, p: Sequence, g: Any, tag: str = "grav") -> list:
        """G(q) = dV/dq for gravity g along -z, from the composite masses and first moments.

        Parameters
        ----------
        p : sequence
            Standard parameters.
        g : number
            Gravitational acceleration.
        tag : str
            Stem of the names of the definitions made.

        Returns
        -------
        list
            nq expressions.
        """
        comp = self.composite(p, tag)
        ez = [_Z, _Z, _ONE]
        out = []
        for k in range(self.nq):
            m, h, _ = comp[self.body_of(k)]
            sw, sv = self.S[k]
            out.append(g * (_dot(sw, _cross(h, ez)) + m * sv[2]))
        return out

    def velocities(self, v: Sequence, tag: str = "om") -> list[list]:
        """Angular velocity of every body for coordinate rates v."""
        tg = self.tag(tag)
        om = [self.vec(f"{tg}w0", [_Z, _Z, v[2]])]
        for i in range(1, self.n + 1):
            if self.prismatic[i]:
                om.append(om[i - 1])
            else:
                om.append(self.vec(f"{tg}w{i}", _add(om[i - 1], _scale(self.w[i], v[2 + i]))))
        return om

    def spatial_velocities(self, v: Sequence, om: list, tag: str = "sv") -> list[tuple[list, list]]:
        """(omega_b, velocity of the body point at P0) of every body for rates v."""
        tg = self.tag(tag)
        vo = [self.vec(f"{tg}o0", [v[0], v[1], _Z])]
        out = [(om[0], vo[0])]
        for i in range(1, self.n + 1):
            vi = _add(vo[i - 1], _cross(om[i - 1], self.r[i]))
            if self.prismatic[i]:
                vi = _add(vi, _scale(self.w[i], v[2 + i]))
            vo.append(self.vec(f"{tg}o{i}", vi))
            out.append((om[i], self.vec(f"{tg}p{i}", _add(vo[i], _cross(self.d[i], om[i])))))
        return out

    def accelerations(self, u: Sequence, a: Sequence, wa: list, b: Sequence, wb: list, g: Any,
                      tag: str = "ac") -> tuple[list, list]:
        """Angular acceleration and origin acceleration (gravity as an upward acceleration of
        the base) of every body: the part of u, and the symmetrised products of a and b."""
        tg = self.tag(tag)
        same = a is b
        al = [self.vec(f"{tg}a0", [_Z, _Z, u[2]])]
        ac = [self.vec(f"{tg}c0", [u[0], u[1], g])]
        for i in range(1, self.n + 1):
            w, r, k = self.w[i], self.r[i], 2 + i
            pa, pb = wa[i - 1], wb[i - 1]
            if same:
                wwr = _cross(pa, _cross(pa, r))
            else:
                wwr = _scale(_add(_cross(pa, _cross(pb, r)), _cross(pb, _cross(pa, r))), se.Rational(1, 2))
            acc = _add(ac[i - 1], _cross(al[i - 1], r), wwr)
            if self.prismatic[i]:
                al.append(al[i - 1])
                cor = _cross(pa, w) if same else None
                extra = _scale(cor, 2 * a[k]) if same else _add(_scale(_cross(pa, w), b[k]), _scale(_cross(pb, w), a[k]))
                acc = _add(acc, _scale(w, u[k]), extra)
            else:
                if same:
                    rot = _scale(_cross(pa, w), a[k])
                else:
                    rot = _scale(_add(_scale(_cross(pa, w), b[k]), _scale(_cross(pb, w), a[k])), se.Rational(1, 2))
                al.append(self.vec(f"{tg}a{i}", _add(al[i - 1], _scale(w, u[k]), rot)))
            ac.append(self.vec(f"{tg}c{i}", acc))
        return al, ac

    def _body_wrench(self, m, h, J, wa: list, wb: list, al: list, ac: list, same: bool) -> tuple[list, list]:
        """Force and moment about the body origin of a body of (m, h, J) in one frame."""
        if same:
            wwh = _cross(wa, _cross(wa, h))
            gyro = _cross(wa, _matvec(J, wa))
        else:
            half = se.Rational(1, 2)
            wwh = _scale(_add(_cross(wa, _cross(wb, h)), _cross(wb, _cross(wa, h))), half)
            gyro = _scale(_add(_cross(wa, _matvec(J, wb)), _cross(wb, _matvec(J, wa))), half)
        f = _add(_scale(ac, m), _cross(al, h), wwh)
        n = _add(_matvec(J, al), gyro, _cross(h, ac))
        return f, n

    def _kinematics(self, u, a, b, g, tag):
        wa = self.velocities(a, tag + "wa")
        wb = wa if b is a else self.velocities(b, tag + "wb")
        al, ac = self.accelerations(u, a, wa, b, wb, g, tag + "k")
        return wa, wb, al, ac

    def invdyn(self, p: Sequence, u: Sequence, a: Sequence, b: Sequence, g: Any, tag: str = "id",
               kin: tuple | None = None) -> list:
        """M(q) u + C(q, a) b + (g / gravity) G(q) as generalized forces, C in Christoffel form.

        Parameters
        ----------
        p : sequence
            Standard parameters (symbols or numbers).
        u : sequence
            Coordinate accelerations (nq).
        a, b : sequence
            Coordinate rates (nq); pass the same object twice for M u + c(q, a) + G (no
            symmetrisation needed).
        g : number
            Gravity (0 for none).
        tag : str
            Stem of the names of the definitions made.
        kin : tuple, optional
            The forward pass of :meth:`forward` with the same u, a, b, g, to share it.

        Returns
        -------
        list
            nq expressions.
        """
        wa, wb, al, ac = kin if kin is not None else self._kinematics(u, a, b, g, tag)
        same = wa is wb
        tg = self.tag(tag)
        F = N = None
        tau: list = [None] * self.nq
        for i in range(self.n, -1, -1):
            m, h, J = self._world(i, *self.local_parameters(p, i), tg)
            f, n = self._body_wrench(m, h, J, wa[i], wb[i], al[i], ac[i], same)
            n = _add(n, _cross(self.d[i], f))          # about P0
            if F is not None:
                f, n = _add(f, F), _add(n, N)
            F = self.vec(f"{tg}F{i}", f)
            N = self.vec(f"{tg}N{i}", n)
            ks = [2 + i] if i else [0, 1, 2]
            for k in ks:
                sw, sv = self.S[k]
                tau[k] = _dot(sw, N) + _dot(sv, F)
        return tau

    def forward(self, u: Sequence, a: Sequence, b: Sequence, g: Any, tag: str = "fw") -> tuple:
        """The forward pass of :meth:`invdyn`, to share between several parameter vectors.

        Parameters
        ----------
        u, a, b, g, tag
            As for :meth:`invdyn`.

        Returns
        -------
        tuple
            (omega of a, omega of b, angular accelerations, origin accelerations), per body.
        """
        return self._kinematics(u, a, b, g, tag)

    def _to_body(self, b: int, v: Sequence, name: str) -> list:
        """A world vector in body b's frame, R_b^T v."""
        R = self.R[b]
        return self.vec(name, [sum((R[k, c] * v[k] for k in range(3)), _Z) for c in range(3)])

    def _local_wrenches(self, kin: tuple, tag: str):
        """For every body: its parameter indices and, per parameter, the wrench about P0."""
        wa, wb, al, ac = kin
        same = wa is wb
        tg = self.tag(tag)
        out = []
        for i in range(self.n + 1):
            R = self.R[i]
            la = self._to_body(i, wa[i], f"{tg}wa{i}")
            lb = la if same else self._to_body(i, wb[i], f"{tg}wb{i}")
            lal, lac = self._to_body(i, al[i], f"{tg}al{i}"), self._to_body(i, ac[i], f"{tg}ac{i}")
            syms = [se.Symbol(f"{self.ns}{tg}_pi{k}") for k in range(LOCAL_PARAMETERS)]
            m, hl, Jl = self.local_parameters([0] * 5 + syms, 1) if i else \
                (syms[0], [syms[1], syms[2], _Z], [[_Z, _Z, _Z], [_Z, _Z, _Z], [_Z, _Z, syms[3]]])
            f, n = self._body_wrench(m, hl, Jl, la, lb, lal, lac, same)
            idx = self.parameter_index(i)
            cols = []
            for j, k in enumerate(idx):
                fl = [se.diff(x, syms[j]) for x in f]
                nl = [se.diff(x, syms[j]) for x in n]
                if _is_zero(fl) and _is_zero(nl):
                    cols.append((k, None))
                    continue
                fw = self.vec(f"{tg}f{i}_{j}", _matvec([[R[a, c] for c in range(3)] for a in range(3)], fl))
                nw = _add(_matvec([[R[a, c] for c in range(3)] for a in range(3)], nl), _cross(self.d[i], fw))
                cols.append((k, (self.vec(f"{tg}n{i}_{j}", nw), fw)))
            out.append(cols)
        return out

    def regressor(self, u: Sequence, a: Sequence, b: Sequence, g: Any, tag: str = "rg") -> list[list]:
        """Columns d/dp of M(q) u + C(q, a) b + (g / gravity) G(q).

        Parameters
        ----------
        u, a, b, g, tag
            As for :meth:`invdyn`.

        Returns
        -------
        list of list
            nq rows of n_p entries. The wheel spin inertia's column (index 4) is zero: it is
            not a q-space term.
        """
        kin = self._kinematics(u, a, b, g, tag)
        n_p = 5 + LOCAL_PARAMETERS * self.n
        Y = [[_Z] * n_p for _ in range(self.nq)]
        for i, cols in enumerate(self._local_wrenches(kin, tag)):
            for k, wr in cols:
                if wr is None:
                    continue
                nP, f = wr
                for c in self.coordinates_of(i):
                    sw, sv = self.S[c]
                    Y[c][k] = _dot(sw, nP) + _dot(sv, f)
        return Y

    def power_regressor(self, v: Sequence, kin: tuple, tag: str = "pw") -> list:
        """Columns d/dp of sum_b V_b . W_b (the power of the body wrenches).

        Parameters
        ----------
        v : sequence
            Coordinate rates (nq) of the body velocities V_b.
        kin : tuple
            A forward pass (:meth:`forward`) whose body wrenches W_b (about P0) are used.
        tag : str
            Stem of the names of the definitions made.

        Returns
        -------
        list
            n_p expressions.
        """
        om = self.velocities(v, tag + "w")
        V = self.spatial_velocities(v, om, tag + "v")
        n_p = 5 + LOCAL_PARAMETERS * self.n
        row = [_Z] * n_p
        for i, cols in enumerate(self._local_wrenches(kin, tag)):
            for k, wr in cols:
                if wr is not None:
                    row[k] = _dot(V[i][0], wr[0]) + _dot(V[i][1], wr[1])
        return row
