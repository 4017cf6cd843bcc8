"""The source of each generated part of a numeric model (``kin``, ``dyn``, ``regressor``,
``momentum``, ``basis``): the functions code generation writes from a :class:`SymbolicModel`,
each with a docstring that states its arguments' order."""

from __future__ import annotations

from mobman.model import codegen
from mobman.model.derive import SymbolicModel

__all__ = ["part_sources"]


def _g(sm: SymbolicModel):
    from mobman.model.symbolic import num as _num

    return _num(sm.robot.gravity)


def part_sources(sm: SymbolicModel, part: str) -> list[str]:
    """The generated functions' sources of one part of the model.

    Parameters
    ----------
    sm : SymbolicModel
    part : {"kin", "dyn", "regressor", "momentum", "basis"}

    Returns
    -------
    list of str
        One source text per function (see :data:`mobman.model.model._PARTS` for their names).
    """
    import symengine as se

    from mobman.model.dynamics import Chain

    q, qd, p = sm.q, sm.qd, sm.p
    nq, ne, npar = sm.nq, sm.n_eta, sm.n_p
    O = codegen.Output
    gen = codegen.generate_function
    defs = sm.defs
    if part == "kin":
        return [
            gen("ee_position", [("q", q)], defs, [O("ee", (3,), list(sm.ee))],
                "ee_position(q) -> (3,): end-effector position in the world frame."),
            gen("joint_points", [("q", q)], defs, [O("pts", (sm.robot.n_links + 2, 3), list(sm.points))],
                "joint_points(q) -> (n+2, 3): axle midpoint, joint origins, end effector."),
            gen("ee_jacobian", [("q", q)], defs, [O("J", (3, nq), list(sm.J_ee))],
                "ee_jacobian(q) -> (3, nq): d p_EE / dq."),
            gen("ee_jacobian_dot", [("q", q), ("qd", qd)], defs, [O("Jd", (3, nq), list(sm.J_ee_dot))],
                "ee_jacobian_dot(q, qd) -> (3, nq): time derivative of d p_EE / dq along qd."),
        ]
    if part == "dyn":
        # C(q, qd) column j = the symmetrised Newton-Euler pass with (a, b) = (qd, e_j)
        cdefs = list(defs)
        ch = Chain(sm, cdefs, "c_")
        zero = [se.Integer(0)] * nq
        cols = [ch.invdyn(p, zero, qd, [se.Integer(int(k == j)) for k in range(nq)], se.Integer(0), f"cc{j}_")
                for j in range(nq)]
        return [
            gen("mass_matrix", [("q", q), ("p", p)], defs, [O("M", (nq, nq), list(sm.M))],
                "mass_matrix(q, p) -> (nq, nq): M(q) for standard parameters p."),
            gen("coriolis_matrix", [("q", q), ("qd", qd), ("p", p)], cdefs,
                [O("C", (nq, nq), [cols[j][i] for i in range(nq) for j in range(nq)])],
                "coriolis_matrix(q, qd, p) -> (nq, nq): C(q, qd) from Christoffel symbols."),
            gen("gravity", [("q", q), ("p", p)], defs, [O("G", (nq,), list(sm.G))],
                "gravity(q, p) -> (nq,): G(q)."),
        ]
    if part == "regressor":
        u = list(se.symbols(" ".join(f"u{i}" for i in range(nq)) + " "))
        z = list(se.symbols(" ".join(f"z{i}" for i in range(nq)) + " "))
        rdefs = list(defs)
        Y = Chain(sm, rdefs, "r_").regressor(u, qd, z, _g(sm))
        return [gen("regressor_full", [("q", q), ("qd", qd), ("u", u), ("z", z)], rdefs,
                    [O("Yq", (nq, npar), [Y[i][k] for i in range(nq) for k in range(npar)])],
                    "regressor_full(q, qd, u, z) -> (nq, n_p): columns d/dp of M u + C(q, qd) z + G.")]
    if part == "momentum":
        # M qd: the pass with u = qd and no velocity; (C(q, qd)^T qd)_i = sum_b V_b . W_b of
        # the pass (u, a, b) = (0, qd, e_i) (V_b the body velocities)
        mdefs = list(defs)
        ch = Chain(sm, mdefs, "k_")
        zero = [se.Integer(0)] * nq
        ym = ch.regressor(qd, zero, zero, se.Integer(0), "mq")
        yk = []
        for i in range(nq):
            kin = ch.forward(zero, qd, [se.Integer(int(k == i)) for k in range(nq)], se.Integer(0), f"ct{i}_")
            yk.append(ch.power_regressor(qd, kin, f"pw{i}_"))
        return [gen("momentum_full", [("q", q), ("qd", qd)], mdefs,
                    [O("YM", (nq, npar), [ym[i][k] for i in range(nq) for k in range(npar)]),
                     O("YK", (nq, npar), [yk[i][k] for i in range(nq) for k in range(npar)])],
                    "momentum_full(q, qd) -> ((nq, n_p), (nq, n_p)): columns d/dp of M(q) qd and of "
                    "C(q, qd)^T qd = 1/2 d/dq (qd^T M(q) qd).")]
    if part == "basis":
        HB = sm.H.T * sm.B
        return [
            gen("constraint_basis", [("q", q)], [], [O("H", (nq, ne), list(sm.H))],
                "constraint_basis(q) -> (nq, n_eta): H(q), q_dot = H eta."),
            gen("constraint_basis_dot", [("q", q), ("eta", sm.eta)], [], [O("Hd", (nq, ne), list(sm.H_dot))],
                "constraint_basis_dot(q, eta) -> (nq, n_eta): dH/dt along q_dot = H eta."),
            gen("input_matrix", [("q", q)], [], [O("B", (nq, ne), list(sm.B)), O("HB", (ne, ne), list(HB))],
                "input_matrix(q) -> ((nq, n_eta), (n_eta, n_eta)): B(q) and H(q)^T B(q)."),
            gen("wheel_rates", [("q", q)], [], [O("Hw", (2, ne), list(sm.Hw))],
                "wheel_rates(q) -> (2, n_eta): the constant map Hw of eta to the wheel rates."),
        ]
    raise KeyError(part)  # pragma: no cover
