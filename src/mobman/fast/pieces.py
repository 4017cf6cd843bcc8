"""The symbolic pieces of the compiled closed loop.

Every piece is a :class:`Block` (inputs, definitions, outputs) built from a
:class:`~mobman.model.derive.SymbolicModel` and emitted inline by
:func:`mobman.fast.emit.emit_block`; velocities enter through intermediate definitions
(q_dot = H eta and friends), so nothing is expanded. sin and cos of the coordinates are
inputs (``sq``, ``cq``), computed once per call and shared by all blocks. Pieces:

- ``dyn``: the plant's reduced dynamics, Mbar(q) and bias = Cbar(q, eta) eta + Gbar(q),
  for parameters p;
- ``invdyn``: Mbar(q) a + Cbar(q, eta) v + Gbar(q) (the known-parameter and computed-torque
  laws);
- ``reg``: the Slotine-Li regressor in a parameter set, Y_set = Y_std Pi, column j being
  the inverse dynamics with p = Pi[:, j] (the dynamics are linear in p);
- ``mom``: the momentum-form regressors of composite adaptation in a parameter set,
  Y_m = d/dp (Mbar eta) and Y_r = d/dp (Gbar - Cbar^T eta) (as
  :meth:`mobman.model.Model.momentum_regressor`);
- ``kin``: the task Jacobian rows (base velocity rows H[0:2], end-effector rows of
  (d p_EE/dq) H), their time derivative along eta, and the end-effector coordinates;
- ``ee``: the end-effector position.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import symengine as se

from mobman.model.dynamics import Chain
from mobman.model.derive import SymbolicModel

__all__ = ["Block", "dyn_block", "invdyn_block", "reg_block", "mom_block", "kin_block", "ee_block", "basis_block",
           "specialisation"]


@dataclass
class Block:
    """Inputs (name -> symbols), ordered definitions and outputs (name -> (shape, flat exprs))."""

    inputs: dict
    defs: list
    outputs: dict


def fold_constants(defs, outputs, sub: dict):
    """Propagate constants and aliases through ordered definitions.

    Each definition is substituted with what is known so far (``sub`` plus earlier
    definitions that turned out to be numbers or plain symbols); such definitions are
    dropped and substituted into the rest. Returns (defs, outputs) with outputs a list
    of lists of expressions.
    """
    known = dict(sub)
    kept = []
    for s, e in defs:
        e2 = e.subs(known) if known else e
        if e2.is_Number or e2.is_Symbol:
            known[s] = e2
        else:
            kept.append((s, e2))
    outs = [[se.sympify(e).subs(known) if known else se.sympify(e) for e in ex] for ex in outputs]
    return kept, outs


def trig_symbols(sm: SymbolicModel) -> tuple[list, list]:
    """Symbols standing for sin(q_k) and cos(q_k)."""
    return _syms("sq", sm.nq), _syms("cq", sm.nq)


def specialisation(sm: SymbolicModel, p_zero=(), translate: bool = True) -> dict:
    """Substitutions: x = y = 0 (for translation-invariant quantities), zero parameters,
    and sin/cos of the coordinates as input symbols."""
    sub = {sm.p[k]: se.Integer(0) for k in p_zero}
    if translate:
        sub[sm.q[0]] = se.Integer(0)
        sub[sm.q[1]] = se.Integer(0)
    sq, cq = trig_symbols(sm)
    for k in range(2, sm.nq):
        sub[se.sin(sm.q[k])] = sq[k]
        sub[se.cos(sm.q[k])] = cq[k]
    return sub


def _syms(base: str, n: int) -> list:
    return [se.Symbol(f"{base}{i}") for i in range(n)]


def _block(sm: SymbolicModel, inputs: dict, defs, outputs, sub) -> Block:
    defs, outs = fold_constants(defs, [o[2] for o in outputs], sub)
    sq, cq = trig_symbols(sm)
    inputs = {**inputs, "sq": sq, "cq": cq}
    return Block(inputs, defs, {o[0]: (o[1], ex) for o, ex in zip(outputs, outs)})


def _zero():
    return se.Integer(0)


def _velocity_defs(sm: SymbolicModel, v: list | None, a: list | None):
    """Definitions qd = H eta, and (with v, a) zq = H v, uq = H a + H_dot v."""
    nq, ne = sm.nq, sm.n_eta
    H, Hd = sm.H, sm.H_dot
    defs = list(sm.defs)
    for k in range(nq):
        defs.append((sm.qd[k], sum((H[k, j] * sm.eta[j] for j in range(ne)), _zero())))
    zq = uq = None
    if v is not None:
        zq = _syms("zq", nq)
        uq = _syms("uq", nq)
        for k in range(nq):
            defs.append((zq[k], sum((H[k, j] * v[j] for j in range(ne)), _zero())))
            acc = sum((H[k, j] * a[j] for j in range(ne)), _zero()) if a is not None else _zero()
            acc += sum((Hd[k, j] * v[j] for j in range(ne)), _zero())
            defs.append((uq[k], acc))
    return defs, zq, uq


def _reduce(sm: SymbolicModel, tq: list, a: list | None, iw) -> list:
    """H^T tq + Iw Hw^T Hw a."""
    nq, ne = sm.nq, sm.n_eta
    out = []
    hw = sm.Hw
    for i in range(ne):
        acc = sum((sm.H[k, i] * tq[k] for k in range(nq)), _zero())
        if a is not None:
            ww = [sum((hw[r, i] * hw[r, j] for r in range(2)), _zero()) for j in range(ne)]
            acc += iw * sum((ww[j] * a[j] for j in range(ne) if ww[j] != 0), _zero())
        out.append(acc)
    return out


def dyn_block(sm: SymbolicModel, sub: dict) -> Block:
    """Inputs q, e, p; outputs Mb (n_eta, n_eta) = Mbar and bias (n_eta,) = Cbar eta + Gbar.

    bias = H^T (M H_dot eta + c(q, H eta) + G), one Newton-Euler pass; M by composite rigid
    bodies.
    """
    nq, ne = sm.nq, sm.n_eta
    defs, _, _ = _velocity_defs(sm, None, None)
    p = sm.p
    ch = Chain(sm, defs, "f_")
    Mq = ch.mass_matrix(p)
    mq = {}
    for i in range(nq):
        for j in range(i, nq):
            mq[i, j] = mq[j, i] = ch.scalar(f"Mq{i}_{j}", Mq[i][j])
    uq = [ch.scalar(f"uq{k}", sum((sm.H_dot[k, j] * sm.eta[j] for j in range(ne)), _zero())) for k in range(nq)]
    tq = ch.invdyn(p, uq, sm.qd, sm.qd, _gravity(sm))
    tqs = [ch.scalar(f"tq{k}", tq[k]) for k in range(nq)]
    bias = [sum((sm.H[k, i] * tqs[k] for k in range(nq)), _zero()) for i in range(ne)]
    hw = sm.Hw
    mbar = []
    for i in range(ne):
        for j in range(ne):
            acc = _zero()
            for k in range(nq):
                if sm.H[k, i] == 0:
                    continue
                for l_ in range(nq):
                    if sm.H[l_, j] != 0:
                        acc += sm.H[k, i] * mq[k, l_] * sm.H[l_, j]
            ww = sum((hw[r, i] * hw[r, j] for r in range(2)), _zero())
            if ww != 0:
                acc += p[4] * ww
            mbar.append(acc)
    return _block(sm, {"q": sm.q, "e": sm.eta, "p": p}, defs,
                  [("Mb", (ne, ne), mbar), ("bias", (ne,), bias)], sub)


def _gravity(sm: SymbolicModel):
    """g as a symengine number."""
    from mobman.model.symbolic import num as _num

    return _num(sm.robot.gravity)


def invdyn_block(sm: SymbolicModel, sub: dict) -> Block:
    """Inputs q, e, v, a, p; output out (n_eta,) = Mbar(q) a + Cbar(q, e) v + Gbar(q).

    One symmetrised Newton-Euler pass: M uq + C(q, qd) zq + G with qd = H e, zq = H v,
    uq = H a + H_dot v.
    """
    ne = sm.n_eta
    v, a = _syms("va", ne), _syms("aa", ne)
    defs, zq, uq = _velocity_defs(sm, v, a)
    ch = Chain(sm, defs, "f_")
    tq = ch.invdyn(sm.p, uq, sm.qd, zq, _gravity(sm))
    tqs = [ch.scalar(f"tq{k}", tq[k]) for k in range(sm.nq)]
    out = _reduce(sm, tqs, a, sm.p[4])
    return _block(sm, {"q": sm.q, "e": sm.eta, "v": v, "a": a, "p": sm.p}, defs, [("out", (ne,), out)], sub)


def reg_block(sm: SymbolicModel, Pi: np.ndarray, sub: dict) -> Block:
    """Inputs q, e, er, erd; output Y (n_eta, n_set): the regressor in a parameter set, Y_std Pi.

    The standard columns come body by body from each body's wrench in its own frame
    (:meth:`~mobman.model.dynamics.Chain.regressor`, one forward pass); column j of the set
    is their combination by Pi[:, j] (a selection for the minimal set), then reduced by H^T
    with the wheels' term.
    """
    from mobman.model.symbolic import num as _num

    nq, ne = sm.nq, sm.n_eta
    Pi = np.asarray(Pi, dtype=float)
    n_set = Pi.shape[1]
    er, erd = _syms("va", ne), _syms("aa", ne)
    defs, zq, uq = _velocity_defs(sm, er, erd)
    ch = Chain(sm, defs, "f_")
    yq = ch.regressor(uq, sm.qd, zq, _gravity(sm))
    cols = []
    for j in range(n_set):
        nz = [(k, _num(Pi[k, j])) for k in range(sm.n_p) if Pi[k, j] != 0.0]
        tq = [sum((c * yq[r][k] for k, c in nz if yq[r][k] != 0), _zero()) for r in range(nq)]
        tqs = [ch.scalar(f"t{j}_{r}", tq[r]) for r in range(nq)]
        cols.append(_reduce(sm, tqs, erd, _num(Pi[4, j])))
    Y = [cols[j][i] for i in range(ne) for j in range(n_set)]
    return _block(sm, {"q": sm.q, "e": sm.eta, "er": er, "erd": erd}, defs, [("Y", (ne, n_set), Y)], sub)


def mom_block(sm: SymbolicModel, Pi: np.ndarray, sub: dict) -> Block:
    """Inputs q, e; outputs Ym, Yr (n_eta, n_set): Y_m p = Mbar eta, Y_r p = Gbar - Cbar^T eta.

    Cbar^T eta = H_dot^T M q_dot + H^T C^T q_dot with C^T q_dot = 1/2 d/dq (q_dot^T M q_dot),
    whose entry a is sum_b V_b . W_b, the body velocities dotted with the body wrenches of the
    symmetrised pass (u, a, b) = (0, q_dot, e_a) (:meth:`~mobman.model.dynamics.Chain.power_regressor`);
    the wheels' Iw Hw^T Hw eta adds to Y_m. Columns in the set: Y_std Pi.
    """
    from mobman.model.symbolic import num as _num

    nq, ne, npar = sm.nq, sm.n_eta, sm.n_p
    Pi = np.asarray(Pi, dtype=float)
    n_set = Pi.shape[1]
    defs, _, _ = _velocity_defs(sm, None, None)
    qd = sm.qd
    ch = Chain(sm, defs, "f_")
    zero = [_zero()] * nq
    dm = ch.regressor(qd, zero, zero, _zero(), "mq")             # d/dp (M qd)
    dg = ch.regressor(zero, zero, zero, _gravity(sm), "gq")      # d/dp G
    dk = []                                                      # d/dp (C^T qd)_a = sum_b V_b . W_b(qd, e_a)
    for a in range(nq):
        kin = ch.forward(zero, qd, [se.Integer(int(k == a)) for k in range(nq)], _zero(), f"ct{a}_")
        dk.append(ch.power_regressor(qd, kin, f"pw{a}_"))
    hw = sm.Hw
    ww = [sum((sum((hw[r, i] * hw[r, j] for r in range(2)), _zero()) * sm.eta[j] for j in range(ne)), _zero())
          for i in range(ne)]
    ym_std = [[None] * npar for _ in range(ne)]
    yr_std = [[None] * npar for _ in range(ne)]
    for k in range(npar):
        dmk = [dm[a][k] for a in range(nq)]
        dr = [dg[a][k] - dk[a][k] for a in range(nq)]
        for i in range(ne):
            ym = sum((sm.H[a, i] * dmk[a] for a in range(nq) if sm.H[a, i] != 0), _zero())
            if k == 4:
                ym += ww[i]
            ym_std[i][k] = ym
            yr_std[i][k] = (sum((sm.H[a, i] * dr[a] for a in range(nq) if sm.H[a, i] != 0), _zero())
                            - sum((sm.H_dot[a, i] * dmk[a] for a in range(nq) if sm.H_dot[a, i] != 0), _zero()))
    ym_set, yr_set = [], []
    for i in range(ne):
        for j in range(n_set):
            ym_set.append(sum((_num(Pi[k, j]) * ym_std[i][k] for k in range(npar) if Pi[k, j] != 0), _zero()))
            yr_set.append(sum((_num(Pi[k, j]) * yr_std[i][k] for k in range(npar) if Pi[k, j] != 0), _zero()))
    return _block(sm, {"q": sm.q, "e": sm.eta}, defs, [("Ym", (ne, n_set), ym_set), ("Yr", (ne, n_set), yr_set)],
                  sub)


def kin_block(sm: SymbolicModel, base_rows: bool, ee_rows: tuple[int, ...], sub: dict) -> Block:
    """Inputs q, e (and tr = x, y); outputs J, Jd (rows, n_eta): task rows (base rows first) and
    their derivative along e; pe: the end-effector coordinates of the rows.

    d p_EE/dq column k is w_k x (p_EE - o_k) (e_x, e_y for x, y); its time derivative
    (w_k-dot x (p_EE - o_k) + w_k x (p_EE-dot - o_k-dot), w_k-dot = omega_parent x w_k)
    comes from a forward velocity pass.
    """
    nq, ne = sm.nq, sm.n_eta
    defs, _, _ = _velocity_defs(sm, None, None)
    H, Hd = sm.H, sm.H_dot
    ch = Chain(sm, defs, "f_")
    n = ch.n
    pee = ch.vec("pee", list(sm.ee))
    # forward velocity pass: omega_i and origin velocities
    om = [ch.vec("vw0", [_zero(), _zero(), sm.qd[2]])]
    vo = [ch.vec("vo0", [sm.qd[0], sm.qd[1], _zero()])]
    for i in range(1, n + 1):
        if ch.prismatic[i]:
            om.append(om[i - 1])
        else:
            om.append(ch.vec(f"vw{i}", [om[i - 1][a] + ch.w[i][a] * sm.qd[2 + i] for a in range(3)]))
        cr = _cross3(om[i - 1], ch.r[i])
        if ch.prismatic[i]:
            cr = [cr[a] + ch.w[i][a] * sm.qd[2 + i] for a in range(3)]
        vo.append(ch.vec(f"vo{i}", [vo[i - 1][a] + cr[a] for a in range(3)]))
    dpe = [pee[a] - ch.o[n][a] for a in range(3)]
    cr = _cross3(om[n], dpe)
    pdot = ch.vec("pdot", [vo[n][a] + cr[a] for a in range(3)])
    je = [[None] * nq for _ in range(3)]
    jed = [[None] * nq for _ in range(3)]
    ex = [[se.Integer(1), _zero(), _zero()], [_zero(), se.Integer(1), _zero()]]
    for k in range(2):
        for a in range(3):
            je[a][k] = ex[k][a]
            jed[a][k] = _zero()
    for k in range(2, nq):
        i = k - 2
        w = ch.w[i]
        wd = _cross3(om[i - 1], w) if i else [_zero()] * 3
        if ch.prismatic[i]:       # column w, its derivative omega_parent x w
            col, dcol = w, ch.vec(f"jd{i}", wd)
        else:
            d = ch.vec(f"dp{i}", [pee[a] - ch.o[i][a] for a in range(3)])
            col = ch.vec(f"jc{i}", _cross3(w, d))
            dv = [pdot[a] - vo[i][a] for a in range(3)]
            dcol = _cross3(w, dv) if i == 0 else [x + y for x, y in zip(_cross3(wd, d), _cross3(w, dv))]
            dcol = ch.vec(f"jd{i}", dcol)
        for a in range(3):
            je[a][k] = col[a]
            jed[a][k] = dcol[a]
    J, Jd = [], []
    if base_rows:
        for r in range(2):
            J += [H[r, j] for j in range(ne)]
            Jd += [Hd[r, j] for j in range(ne)]
    for a in ee_rows:
        J += [sum((je[a][k] * H[k, j] for k in range(nq) if H[k, j] != 0), _zero()) for j in range(ne)]
        Jd += [sum((jed[a][k] * H[k, j] for k in range(nq) if H[k, j] != 0), _zero())
               + sum((je[a][k] * Hd[k, j] for k in range(nq) if Hd[k, j] != 0), _zero()) for j in range(ne)]
    m = (2 if base_rows else 0) + len(ee_rows)
    # with x = y = 0 substituted, add them back to the coordinates (p_EE = (x, y, 0) + f(theta))
    shift = [sm.q[a] if a < 2 and sub.get(sm.q[a]) is not None else _zero() for a in range(3)]
    pe = [pee[a] + se.Symbol(f"tr{a}") if shift[a] != 0 else pee[a] for a in ee_rows]
    outs = [("J", (m, ne), J), ("Jd", (m, ne), Jd)]
    if ee_rows:
        outs.append(("pe", (len(ee_rows),), pe))
    inputs = {"q": sm.q, "e": sm.eta, "tr": [se.Symbol("tr0"), se.Symbol("tr1")]}
    return _block(sm, inputs, defs, outs, sub)


def _cross3(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def ee_block(sm: SymbolicModel) -> Block:
    """Input q; output out (3,): the end-effector position."""
    return _block(sm, {"q": sm.q}, list(sm.defs), [("out", (3,), list(sm.ee))], specialisation(sm, (), False))


def basis_block(sm: SymbolicModel) -> Block:
    """Input q; outputs H (nq, n_eta), the basis of the rolling constraint's null space, and
    HB (n_eta, n_eta) = H^T B, the map of the actuator torques to the reduced input, both as
    derived."""
    H = sm.H
    HB = sm.H.T * sm.B
    nq, ne = sm.nq, sm.n_eta
    outs = [("H", (nq, ne), [H[i, j] for i in range(nq) for j in range(ne)]),
            ("HB", (ne, ne), [HB[i, j] for i in range(ne) for j in range(ne)])]
    return _block(sm, {"q": sm.q}, [], outs, specialisation(sm, (), False))
