"""The source of a compiled loop: the derived model as numba functions, and glue.

A loop module holds two kinds of code and nothing else:

- **the derived model** of the plan's plant and controller model, emitted from the
  symbolic pieces of :mod:`mobman.fast.pieces` as straight-line numba functions over
  arrays (``ctrl_task``, ``ctrl_regressor``, ``ctrl_invdyn``, ``plant_dyn``, ``plant_ee``,
  ``plant_basis``, ``plant_input_map``), the reference and disturbance expressions
  (``reference``, ``disturbance``, printed from :mod:`mobman.expr`'s parse);
- **glue** (``control``, ``rhs``, ``output``): slices of the run-time array P and the work
  array W handed to the laws, which are imported from where they are written once:
  :mod:`mobman.control.kinematic`, :mod:`mobman.control.priority`,
  :mod:`mobman.control.adaptive`, :mod:`mobman.control.computed_torque`,
  :mod:`mobman.sim.effects` and :mod:`mobman.plants.ode`. The same functions run on the
  Python path, called by the controller classes.

No control law is written here; no name or other text of the user's reaches the source.
"""

from __future__ import annotations

import json
import logging
import time
from typing import Any

import numpy as np

from mobman._io import atomic_write_text
from mobman.model import codegen

__all__ = ["generate_source", "work_layout"]

log = logging.getLogger(__name__)


# ------------------------------------------------------------------ derived-model pieces
def _piece(kind: str, key_parts: list, build) -> list[str]:
    """A generated block's lines, cached as text under a key of everything it depends on."""
    from mobman.fast.cache import fast_cache_dir, sources_digest, versions

    key = codegen.digest(json.dumps([kind, key_parts, sources_digest(), versions()],
                                    sort_keys=True))
    path = fast_cache_dir() / "pieces" / f"{kind}_{key}.txt"
    if path.exists():
        return path.read_text().splitlines()
    t0 = time.perf_counter()
    lines = build()
    atomic_write_text(path, "\n".join(lines))
    log.info("generated %s in %.2f s", kind, time.perf_counter() - t0)
    return lines


def _bind(block, **sources) -> dict:
    """Bindings of a block's input groups: sources[name] is a function of the entry index."""
    out = {}
    for name, syms in block.inputs.items():
        f = sources.get(name)
        if f is None:
            continue
        for i, s in enumerate(syms):
            out[s] = f(i)
    return out


def _emit(block, bindings: dict, targets: dict, prefix: str) -> list[str]:
    """Lines assigning the block's outputs to array entries ``target[i]`` / ``target[i, j]``."""
    from mobman.fast.emit import emit_block

    outs = []
    for name, (shape, exprs) in block.outputs.items():
        tname = targets[name]
        for idx, e in enumerate(exprs):
            if len(shape) == 1:
                outs.append((f"{tname}[{idx}]", e))
            else:
                outs.append((f"{tname}[{idx // shape[1]}, {idx % shape[1]}]", e))
    return emit_block(bindings, block.defs, outs, prefix)


def _trig(nq: int) -> dict:
    """sin/cos of the coordinates from the trig array T = [sin q, cos q]."""
    return {"sq": lambda k: f"T[{k}]" if k >= 2 else "0.0", "cq": lambda k: f"T[{nq + k}]" if k >= 2 else "1.0"}


def _function(signature: str, doc: str, body: list[str]) -> str:
    return "\n".join(["@njit(cache=True, error_model='numpy', fastmath=_FM)", f"def {signature}:",
                      f'    """{doc}"""', *body, "    return 0"])


def _model_sources(plan) -> list[str]:
    """The derived model of the plan as numba functions."""
    from mobman.fast import pieces as pc

    nq = plan.nq
    cm, plant = plan.extra["ctrl_model"], plan.extra["plant"]
    out = []
    def dyn_function(name: str, model, zero: tuple, whose: str) -> str:
        def build():
            sm = model.symbolic
            blk = pc.dyn_block(sm, pc.specialisation(sm, zero))
            return _emit(blk, _bind(blk, q=lambda k: f"x[{k}]", e=lambda k: f"eta[{k}]", p=lambda k: f"p[{k}]",
                                    **_trig(nq)), {"Mb": "Mb", "bias": "bias"}, "d_")
        return _function(f"{name}(x, eta, T, p, Mb, bias)",
                         f"The {whose} Mbar(q) and bias = Cbar(q, eta) eta + Gbar(q) for parameters p.",
                         _piece("dyn", [model.key, zero], build))

    # plant: reduced dynamics, end effector, H and H^T B
    out.append(dyn_function("plant_dyn", plant, plan.plant_zero, "plant's"))

    def ee():
        sm = plant.symbolic
        blk = pc.ee_block(sm)
        return _emit(blk, _bind(blk, q=lambda k: f"x[{k}]", **_trig(nq)), {"out": "out"}, "o_")
    out.append(_function("plant_ee(x, T, out)", "The plant's end-effector position.",
                         _piece("ee", [plan.plant_key], ee)))

    for who, model in (("plant", plant), ("ctrl", cm)):
        def basis(model=model):
            sm = model.symbolic
            blk = pc.basis_block(sm)
            return _emit(blk, _bind(blk, q=lambda k: f"x[{k}]", **_trig(nq)), {"H": "H", "HB": "HB"}, "b_")
        out.append(_function(f"{who}_basis(x, T, H, HB)",
                             "H(q) (q_dot = H eta) and the reduced input map H^T B, from the derivation.",
                             _piece("basis", [model.key], basis)))
    if plan.kind in ("adaptive", "known") and plan.kin == "backstepping":
        def kin():
            sm = cm.symbolic
            blk = pc.kin_block(sm, plan.base_rows, plan.ee_rows, pc.specialisation(sm, ()))
            b = _bind(blk, q=lambda k: f"x[{k}]", e=lambda k: f"eta[{k}]", tr=lambda k: f"x[{k}]", **_trig(nq))
            return _emit(blk, b, {"J": "J", "Jd": "Jd", "pe": "pe"}, "k_")
        out.append(_function("ctrl_task(x, eta, T, J, Jd, pe)",
                             "The task rows (base rows first), their derivative along eta, the ee coordinates.",
                             _piece("kin", [plan.ctrl_key, plan.base_rows, plan.ee_rows], kin)))
    if plan.kin == "priority":
        def kinv():
            sm = cm.symbolic
            blk = pc.kin_block(sm, False, plan.ee_rows, pc.specialisation(sm, ()))
            blk = pc.Block(blk.inputs, blk.defs, {k: v for k, v in blk.outputs.items() if k != "Jd"})
            b = _bind(blk, q=lambda k: f"x[{k}]", e=lambda k: f"_no_eta{k}", tr=lambda k: f"x[{k}]", **_trig(nq))
            return _emit(blk, b, {"J": "J", "pe": "pe"}, "kv_")
        out.append(_function("ctrl_task_at(x, T, J, pe)", "The end-effector task rows and coordinates at x.",
                             _piece("kinv", [plan.ctrl_key, plan.ee_rows], kinv)))

        def kind():
            sm = cm.symbolic
            blk = pc.kin_block(sm, False, plan.ee_rows, pc.specialisation(sm, ()))
            b = _bind(blk, q=lambda k: f"x[{k}]", e=lambda k: f"e[{k}]", tr=lambda k: f"x[{k}]", **_trig(nq))
            return _emit(blk, b, {"J": "J", "Jd": "Jd", "pe": "pe"}, "kd_")
        out.append(_function("ctrl_task_dot_at(x, e, T, J, Jd, pe)",
                             "The end-effector task rows at x, their derivative along q_dot = H e, the coordinates.",
                             _piece("kind", [plan.ctrl_key, plan.ee_rows], kind)))
    if plan.kind == "adaptive":
        def reg():
            sm = cm.symbolic
            blk = pc.reg_block(sm, plan.extra["Pi"], pc.specialisation(sm, ()))
            b = _bind(blk, q=lambda k: f"x[{k}]", e=lambda k: f"eta[{k}]", er=lambda k: f"v[{k}]",
                      erd=lambda k: f"a[{k}]", **_trig(nq))
            return _emit(blk, b, {"Y": "Y"}, "g_")
        out.append(_function("ctrl_regressor(x, eta, T, v, a, Y)",
                             "The regressor Y(q, eta, v, a) of the controller model in its parameter set.",
                             _piece("reg", [plan.ctrl_key, plan.pi_digest], reg)))
        if _composite(plan):
            def mom():
                sm = cm.symbolic
                blk = pc.mom_block(sm, plan.extra["Pi"], pc.specialisation(sm, ()))
                b = _bind(blk, q=lambda k: f"x[{k}]", e=lambda k: f"eta[{k}]", **_trig(nq))
                return _emit(blk, b, {"Ym": "Ym", "Yr": "Yr"}, "m_")
            out.append(_function("ctrl_momentum(x, eta, T, Ym, Yr)",
                                 "The momentum-form regressors Y_m (Mbar eta) and Y_r (Gbar - Cbar^T eta) of the "
                                 "controller model in its parameter set.",
                                 _piece("mom", [plan.ctrl_key, plan.pi_digest], mom)))
    if plan.kind in ("known", "computed_torque", "user"):
        def invdyn():
            sm = cm.symbolic
            blk = pc.invdyn_block(sm, pc.specialisation(sm, plan.ctrl_zero))
            b = _bind(blk, q=lambda k: f"x[{k}]", e=lambda k: f"eta[{k}]", v=lambda k: f"v[{k}]",
                      a=lambda k: f"a[{k}]", p=lambda k: f"p[{k}]", **_trig(nq))
            return _emit(blk, b, {"out": "out"}, "v_")
        out.append(_function("ctrl_invdyn(x, eta, T, v, a, p, out)",
                             "The controller model's Mbar(q) a + Cbar(q, eta) v + Gbar(q) for parameters p.",
                             _piece("invdyn", [plan.ctrl_key, plan.ctrl_zero], invdyn)))
    if plan.kind == "user" or plan.scheduled:
        out.append(dyn_function("ctrl_dyn", cm, plan.ctrl_zero, "controller model's"))
    if plan.kind == "user":

        def ckin():
            sm = cm.symbolic
            blk = pc.kin_block(sm, False, (0, 1, 2), pc.specialisation(sm, ()))
            b = _bind(blk, q=lambda k: f"x[{k}]", e=lambda k: f"eta[{k}]", tr=lambda k: f"x[{k}]", **_trig(nq))
            return _emit(blk, b, {"J": "J", "Jd": "Jd", "pe": "pe"}, "k_")
        out.append(_function("ctrl_task(x, eta, T, J, Jd, pe)",
                             "The end-effector task Jacobian (3 rows), its derivative along eta, the position.",
                             _piece("kin", [plan.ctrl_key, False, (0, 1, 2)], ckin)))
    return out


def _texpr(expr: str) -> str:
    """Python source of an expression of t as mobman.reference and mobman.sim.effects evaluate
    it (parsed by mobman.expr, printed by sympy; no user text reaches the source)."""
    from sympy.printing.pycode import PythonCodePrinter

    from mobman import expr as _expr

    pr = PythonCodePrinter({"fully_qualified_modules": True, "inline": True, "allow_unknown_functions": False})
    return "float(" + pr.doprint(_expr.parse(expr, "disturbance.torque")) + ")"


def _reference_source(plan) -> str:
    """``reference(t, R)``: the packed reference sample (RefSample.packed) at t, NaN where absent."""
    from sympy.printing.pycode import PythonCodePrinter

    from mobman import expr as _expr

    pr = PythonCodePrinter({"fully_qualified_modules": True, "inline": True, "allow_unknown_functions": False})
    ref = dict(plan.reference)
    slots: dict[int, Any] = {}
    for i, key in enumerate(("x_dot", "y_dot")):
        if key in ref:
            d = _expr.derivatives(ref[key], "reference")
            slots[i], slots[2 + i] = d[0], d[1]
    for i, key in enumerate(("ee_x", "ee_y", "ee_z")):
        if key in ref:
            slots[4 + i], slots[7 + i], slots[10 + i] = _expr.derivatives(ref[key], "reference")
    k = plan.nrz
    for i in range(k):
        slots[13 + i], slots[13 + k + i], slots[13 + 2 * k + i] = _expr.derivatives(ref[f"zeta{i}"], "reference")
    body = [f"    R[{s}] = {'float(' + pr.doprint(slots[s]) + ')' if s in slots else 'np.nan'}"
            for s in range(13 + 3 * k)]
    return _function("reference(t, R)", "The reference sample at t, packed as RefSample.packed.", body)


def _disturbance_source(plan) -> str:
    dist = plan.effects[0] if plan.effects else ()
    body = [f"    d[{i}] = {_texpr(e)}" for i, e in enumerate(dist)] or ["    d[:] = 0.0"]
    return _function("disturbance(t, d)", "The disturbance torques at t (zero without a disturbance).", body)


def _composite(plan) -> bool:
    """Composite adaptation: its controller hands the filter's inputs (``law_inputs()``: kappa, lam)."""
    return any(name == "kappa" for name, _ in plan.inputs)


# ------------------------------------------------------------------ work array
def work_layout(plan):
    """The work array W of a plan: slots the glue hands to the laws as outputs and scratch."""
    from mobman.fast.layout import Layout

    nq, ne, nz = plan.nq, plan.ne, plan.nz
    W = Layout()
    W.add("diag", 3)                       # divergence report: t, index, value
    W.add("R", 13 + 3 * plan.nrz)          # the reference sample
    W.add("T", 2 * nq)                     # sin/cos of the controller's measured coordinates
    W.add("Tp", 2 * nq)                    # ... of the plant's coordinates
    W.add("xm", nq + ne + nz)              # the measured state
    for name in ("ec", "ecd", "tb", "err", "tau", "tba", "dist", "bias", "taum", "v", "a", "r"):
        W.add(name, ne)
    W.add("zd", max(nz, 1))
    W.add("hold", ne)                      # sampled control: the actuator torques held
    W.add("zz", max(nz, 1))                # ... and the controller state's zero derivative between samples
    W.add("zeta", max(plan.nzeta, 1))
    W.add("upd", max(nz, 1))
    W.add("Mb", ne, ne)
    W.add("H", nq, ne)
    W.add("HB", ne, ne)
    W.add("Hc", nq, ne)
    W.add("HBc", ne, ne)
    m = max(plan.m, 1)
    W.add("J", m, ne)
    W.add("Jd", m, ne)
    W.add("pe", 3)
    W.add("nu", m)
    W.add("nud", m)
    if plan.kin == "zeta":
        W.add("zk", ne)                    # zeta of the zeta kinematic level (not recorded, as on the Python path)
    if plan.kind == "adaptive":
        W.add("Y", ne, plan.n_set)
        if plan.scheduled:
            W.add("K1w", ne, ne)
            W.add("K1iw", ne, ne)
            W.add("gwork", ne * ne + 2 * ne)
        if _composite(plan):
            n_s = plan.n_set
            W.add("Ym", ne, n_s)
            W.add("Yr", ne, n_s)
            W.add("cwork", ne * n_s + ne + 3 * n_s + n_s * n_s)
    if plan.kin == "priority":
        nsh = 2 if plan.prio[2] == 2 else 4
        W.add("F", nsh, ne)
        W.add("qs", nq)
        W.add("Ts", 2 * nq)
        W.add("Rs", 13 + 3 * plan.nrz)
        W.add("qd", nq)
        W.add("grad", ne)
        W.add("Jd1", ne * m, ne)
        W.add("ej", ne)
        W.add("Jt", m, ne)
        W.add("pet", 3)
        from mobman.control.priority import velocity_work_size

        W.add("pwork", velocity_work_size(len(plan.ee_rows), ne))
    if plan.kind == "user":
        W.add("J3", 3, ne)
        W.add("Jd3", 3, ne)
        W.add("gbar", ne)
        W.add("zero", ne)
    n = max(ne, plan.m, 3)
    W.add("work", 4 * n * n + 12 * n + 8)
    return W


# ------------------------------------------------------------------ glue
_HEADER = """\"\"\"Generated by mobman.fast (version {version}): compiled closed loop, plan {key}.

kind {kind}, plant {plant_key}, controller model {ctrl_key}. The derived model and glue
only: every law is imported from where it is written. Do not edit; regenerated when
anything it depends on changes (the file name is a hash of all of it).
\"\"\"
import math
import numpy as np
from numba import njit
from math import sin, cos, tan, exp, log, sqrt, asin, acos, atan, sinh, cosh, tanh

from mobman.numerics import status as st
from mobman.numerics.linalg import matrix_view, matvec, unmanaged
from mobman.control.kinematic import task_velocity, dls_command, exact_command, pinv_command
from mobman.control.priority import priority_velocity, joint_limit_gradient, fd_combine
from mobman.control.laws import (adaptive_torque, adaptation_rate, composite_rate, configuration_gain, known_torque,
                                 normalised_share, saturation_share)
from mobman.control.computed_torque import computed_torque_reference, computed_torque_output
from mobman.sim.effects import sensor_noise, actuate, actuator_command, actuator_output
from mobman.plants.ode import check_state, ode_rhs
{user_import}
# re-association, contraction (FMA), no signed zeros, reciprocals; never "no NaN / no inf":
# the divergence checks and the LDL pivot tests must see non-finite values
_FM = {{"reassoc", "contract", "nsz", "arcp"}}
"""


class _Slots:
    """Source text of the slices of P and W."""

    def __init__(self, P, W) -> None:
        self.P, self.W = P, W

    @staticmethod
    def _text(arr: str, lay, name: str) -> str:
        off, shape = lay.slots[name]
        n = int(np.prod(shape))
        flat = f"{arr}[{off}:{off + n}]"
        return flat if len(shape) == 1 else f"matrix_view({arr}[{off}:], {shape[0]}, {shape[1]})"

    def p(self, name: str) -> str:
        return self._text("P", self.P, name)

    def p0(self, name: str) -> str:
        return f"P[{self.P.off(name)}]"

    def w(self, name: str) -> str:
        return self._text("W", self.W, name)


def _control_source(plan, S: _Slots) -> str:
    """``control(t, x, P, W)``: the controller at the (measured) state x, outputs into W."""
    nq, ne, nz = plan.nq, plan.ne, plan.nz
    b = [f"    q = x[0:{nq}]", f"    eta = x[{nq}:{nq + ne}]", f"    z = x[{nq + ne}:{nq + ne + nz}]",
         f"    T = {S.w('T')}", f"    for k in range(2, {nq}):", "        T[k] = math.sin(x[k])",
         f"        T[{nq} + k] = math.cos(x[k])", f"    R = {S.w('R')}", "    reference(t, R)",
         f"    ec = {S.w('ec')}", f"    ecd = {S.w('ecd')}", f"    tb = {S.w('tb')}", f"    zd = {S.w('zd')}",
         f"    work = {S.w('work')}"]
    if plan.kind in ("adaptive", "known"):
        if plan.kin == "backstepping":
            b += [f"    J = {S.w('J')}", f"    Jd = {S.w('Jd')}", f"    pe = {S.w('pe')}",
                  "    ctrl_task(x, eta, T, J, Jd, pe)", f"    nu = {S.w('nu')}", f"    nud = {S.w('nud')}",
                  f"    s = task_velocity(R, J, pe, eta, {S.p('gain')}, BASE_ROWS, EE_IDX, nu, nud)",
                  "    if s != 0:", "        return s",
                  {"dls": f"    s = dls_command(J, Jd, nu, nud, {S.p0('damp')}, ec, ecd, work)",
                   "exact": "    s = exact_command(J, Jd, nu, nud, ec, ecd, work)",
                   "pinv": "    s = pinv_command(J, Jd, nu, nud, ec, ecd)"}[plan.inverse],
                  "    if s != 0:", "        return s"]
        elif plan.kin == "priority":
            b += ["    s = priority_command(t, x, eta, P, W, ec, ecd)", "    if s != 0:", "        return s"]
        else:   # zeta: the computed-torque law's reference velocity and its derivative as eta_c, eta_c_dot
            b += [f"    zk = {S.w('zk')}", f"    r = {S.w('r')}",
                  f"    s = computed_torque_reference(q, eta, R, {S.p('Wc')}, {S.p('Kz')}, zk, r, ec, ecd, work)",
                  "    if s != 0:", "        W[0] = x[2]", "        return s"]
        b += [f"    err = {S.w('err')}", f"    for i in range({ne}):", "        err[i] = eta[i] - ec[i]",
              f"    K1 = {S.p('K1')}"]
        if plan.kind == "adaptive":
            b += [f"    K1i = {S.p('K1i')}"]
        if plan.scheduled:   # K1(q) = w Mbar(q) of the controller model at its nominal parameters
            b += [f"    Mb = {S.w('Mb')}", f"    ctrl_dyn(x, eta, T, {S.p('pn')}, Mb, {S.w('bias')})",
                  f"    K1 = {S.w('K1w')}", f"    K1i = {S.w('K1iw')}",
                  f"    if configuration_gain(Mb, {S.p0('gbw')}, K1, K1i, {S.w('gwork')}) != 0:",
                  "        return st.SINGULAR"]
        if plan.kind == "adaptive" and _composite(plan):
            b += [f"    Y = {S.w('Y')}", "    ctrl_regressor(x, eta, T, ec, ecd, Y)",
                  "    adaptive_torque(Y, z, K1, err, tb)",
                  f"    if {S.p0('adapt')} != 0.0:",
                  f"        Ym = {S.w('Ym')}", f"        Yr = {S.w('Yr')}", "        ctrl_momentum(x, eta, T, Ym, Yr)",
                  f"        s = composite_rate(Y, err, tb, Ym, Yr, z, {S.p0('lam')}, {S.p0('kappa')}, {S.w('cwork')}, zd)",
                  "        if s != 0:", "            return s",
                  "    else:", "        zd[:] = 0.0"]
        elif plan.kind == "adaptive":
            b += [f"    Y = {S.w('Y')}", "    ctrl_regressor(x, eta, T, ec, ecd, Y)",
                  "    adaptive_torque(Y, z, K1, err, tb)",
                  f"    if {S.p0('adapt')} != 0.0:",
                  f"        adaptation_rate(Y, err, z, {S.p('Gi')}, {S.p0('gdiag')} != 0.0, {S.p0('dz')}, {S.p0('sigma')}, "
                  f"{S.p0('emod')} != 0.0, {S.p('p0')}, {S.p0('bounded')} != 0.0, {S.p('lo')}, {S.p('hi')}, "
                  f"{S.w('upd')}, zd)",
                  f"        if {S.p0('nh')} > 0.0:",
                  f"            f = normalised_share(Y, {S.p('Gi')}, {S.p0('gdiag')} != 0.0, K1i, {S.p0('nh')}, "
                  f"{S.w('upd')})",
                  f"            for j in range({nz}):", "                zd[j] *= f",
                  "    else:", "        zd[:] = 0.0"]
        else:
            b += [f"    taum = {S.w('taum')}", f"    ctrl_invdyn(x, eta, T, ec, ecd, {S.p('pc')}, taum)",
                  "    known_torque(taum, K1, err, tb)"]
        if plan.kind == "adaptive":     # anti-windup: the update scaled by the share the limits leave
            b += [f"    if {S.p0('wband')} > 0.0 and {S.p0('adapt')} != 0.0:",
                  f"        HBc = {S.w('HBc')}", f"        ctrl_basis(x, T, {S.w('Hc')}, HBc)",
                  f"        f = saturation_share(HBc, tb, {S.p('tmax')}, {S.p0('wband')}, work)",
                  f"        for j in range({plan.n_set}):", "            zd[j] *= f"]
    elif plan.kind == "computed_torque":
        b += [f"    zeta = {S.w('zeta')}", f"    r = {S.w('r')}", f"    v = {S.w('v')}", f"    a = {S.w('a')}",
              f"    s = computed_torque_reference(q, eta, R, {S.p('Wc')}, {S.p('Kz')}, zeta, r, v, a, work)",
              "    if s != 0:", "        W[0] = x[2]", "        return s",
              f"    taum = {S.w('taum')}", f"    ctrl_invdyn(x, eta, T, v, a, {S.p('pc')}, taum)",
              f"    s = computed_torque_output(q, {S.p('Wc')}, taum, r, z, {S.p('Kp')}, {S.p('Ki')}, "
              f"{S.p0('integral')} != 0.0, tb, work)",
              "    if s != 0:", "        return s", "    ec[:] = 0.0", "    ecd[:] = 0.0"]
        if nz:
            b += [f"    for i in range({nz}):", "        zd[i] = r[i]"]
    else:   # a user's law on the controller model's quantities
        b += [f"    Mb = {S.w('Mb')}", f"    bias = {S.w('bias')}", f"    ctrl_dyn(x, eta, T, {S.p('pc')}, Mb, bias)",
              f"    gbar = {S.w('gbar')}", f"    zero = {S.w('zero')}", "    zero[:] = 0.0",
              f"    ctrl_invdyn(x, eta, T, zero, zero, {S.p('pc')}, gbar)",
              f"    J3 = {S.w('J3')}", f"    Jd3 = {S.w('Jd3')}", f"    pe = {S.w('pe')}",
              "    ctrl_task(x, eta, T, J3, Jd3, pe)", "    ec[:] = 0.0", "    ecd[:] = 0.0",
              f"    s = user_law(t, q, eta, z, R, Mb, bias, gbar, J3, Jd3, pe, {S.p('user')}, tb, zd)",
              "    if s != 0:", "        return st.LAW_FAILED"]
    return "\n".join(["@njit(cache=True, error_model='numpy', fastmath=_FM)", "def control(t, x, P, W):",
                      '    """The controller at (t, x): eta_c, eta_c_dot, tau_bar, z_dot into W; a status."""',
                      "    x = unmanaged(x)", "    P = unmanaged(P)", "    W = unmanaged(W)", *b, "    return 0"])


def _priority_source(plan, S: _Slots) -> str:
    """``priority_command``: eta_c = f(q, t) and its central difference along (H eta, 1)."""
    nq = plan.nq
    obj = plan.prio[1] == "joint_limits"
    at = ["    T = Ts", f"    for k in range(2, {nq}):", "        T[k] = math.sin(qq[k])", f"        T[{nq} + k] = math.cos(qq[k])",
          "    reference(tt, Rs)", "    ctrl_task_at(qq, T, J, pe)"]
    if obj:
        at += [f"    joint_limit_gradient(qq, {S.p('jl')}, grad)"]
    ne, m = plan.ne, len(plan.ee_rows)
    jd0 = S.W.off("Jd1")
    at += [f"    Jd1 = {S.w('Jd1')}", f"    if {S.p0('ksing')} > 0.0 and {S.p0('margin')} > 0.0:",
           f"        ej = {S.w('ej')}", f"        for j in range({ne}):",
           f"            for i in range({ne}):", "                ej[i] = 0.0", "            ej[j] = 1.0",
           (f"            ctrl_task_dot_at(qq, ej, T, {S.w('Jt')}, matrix_view(W[{jd0} + j * {m * ne}:], {m}, {ne}), "
            f"{S.w('pet')})")]
    at += [f"    return priority_velocity(tt, qq, J, pe, Rs, EE_IDX, {S.p0('K')}, {S.p0('Kth')}, {S.p('J2')}, "
           f"{S.p('w')}, KEEP, {S.p0('eps')}, {S.p0('lmax')}, grad, {S.p0('kobj')}, {S.p0('ramp')}, Jd1, "
           f"{S.p0('ksing')}, {S.p0('margin')}, {S.p('plim')}, {S.p0('klim')}, out, {S.w('pwork')})"]
    f1 = "\n".join(["@njit(cache=True, error_model='numpy', fastmath=_FM)",
                    "def priority_at(tt, qq, P, W, out):",
                    '    """The task-priority velocity f(qq, tt) into out; a status."""',
                    "    P = unmanaged(P)", "    W = unmanaged(W)",
                    f"    Ts = {S.w('Ts')}", f"    Rs = {S.w('Rs')}", f"    J = {S.w('J')}", f"    pe = {S.w('pe')}",
                    f"    grad = {S.w('grad')}", "    grad[:] = 0.0", *at])
    b = [f"    q = x[0:{nq}]", f"    Hc = {S.w('Hc')}", f"    HBc = {S.w('HBc')}", f"    T = {S.w('T')}",
         "    ctrl_basis(x, T, Hc, HBc)", f"    qd = {S.w('qd')}", "    matvec(Hc, eta, qd)",
         "    s = priority_at(t, q, P, W, ec)", "    if s != 0:", "        return s",
         f"    h = {S.p0('fdh')}", f"    qs = {S.w('qs')}", f"    F = {S.w('F')}",
         "    for k in range(FD_SHIFTS.shape[0]):", "        sh = FD_SHIFTS[k] * h",
         f"        for i in range({nq}):", "            qs[i] = q[i] + sh * qd[i]",
         "        s = priority_at(t + sh, qs, P, W, F[k])", "        if s != 0:", "            return s",
         "    fd_combine(F, FD_WEIGHTS, h, ecd)"]
    f2 = _function("priority_command(t, x, eta, P, W, ec, ecd)",
                   "eta_c and eta_c_dot of the task-priority level at (t, x); a status.", b)
    return f1 + "\n\n\n" + f2


def _rhs_source(plan, S: _Slots) -> str:
    nq, ne, nz = plan.nq, plan.ne, plan.nz
    nx = nq + ne + nz
    noise = bool(plan.effects and plan.effects[1])
    b = ["    x = unmanaged(x)", "    P = unmanaged(P)", "    W = unmanaged(W)", "    out = unmanaged(out)",
         f"    if not check_state(t, x, {S.p0('bound')}, W):", "        return st.DIVERGED"]
    if noise:
        b += [f"    xm = {S.w('xm')}", f"    sensor_noise(t, x, {S.p('nw')}, {S.p('nph')}, {S.p('namp')}, xm)",
              "    s = control(t, xm, P, W)"]
    else:
        b += ["    s = control(t, x, P, W)"]
    b += ["    if s != 0:", "        return s", f"    eta = x[{nq}:{nq + ne}]"]
    if noise:   # the controller saw the measured state: the plant's own sin/cos
        b += [f"    T = {S.w('Tp')}", f"    for k in range(2, {nq}):", "        T[k] = math.sin(x[k])",
              f"        T[{nq} + k] = math.cos(x[k])"]
    else:       # control() left sin/cos of x in W
        b += [f"    T = {S.w('T')}"]
    b += [
          f"    Mb = {S.w('Mb')}", f"    bias = {S.w('bias')}", f"    plant_dyn(x, eta, T, {S.p('pp')}, Mb, bias)",
          f"    H = {S.w('H')}", f"    HB = {S.w('HB')}", "    plant_basis(x, T, H, HB)", f"    tb = {S.w('tb')}"]
    if plan.effects:
        b += [f"    d = {S.w('dist')}", "    disturbance(t, d)", f"    tba = {S.w('tba')}",
              f"    if actuate(HB, tb, {S.p('sat') if plan.effects[2] else 'SAT_NONE'}, d, {S.w('tau')}, tba, "
              f"{S.w('work')}) != 0:",
              "        return st.SINGULAR", "    tb = tba"]
    b += [f"    return ode_rhs(H, eta, Mb, bias, tb, {S.w('zd')}[0:{nz}], out, {S.w('work')})"]
    text = "\n".join(["@njit(cache=True, error_model='numpy', fastmath=_FM)", "def rhs(t, x, P, W, out):",
                      '    """The closed-loop right-hand side into out; a status (DIVERGED: W[0:3] = t, index, value)."""',
                      *b])
    n_p, n_w = S.P.size, S.W.size
    text += ("\n\n\n@njit(cache=True)\ndef rhs_packed(t, x, B):\n"
             '    """rhs with P, W and out packed in one array B (fewer arguments: cheaper from Python)."""\n'
             f"    return rhs(t, x, B[0:{n_p}], B[{n_p}:{n_p + n_w}], B[{n_p + n_w}:{n_p + n_w + nx}])")
    return text


def _output_source(plan, S: _Slots) -> str:
    """``output(t, x, P, W, o)``: one row of the result (see kernels.assemble for the layout)."""
    nq, ne, nzeta = plan.nq, plan.ne, plan.nzeta
    noise = bool(plan.effects and plan.effects[1])
    sat = bool(plan.effects and plan.effects[2])
    o_ee = 4 * ne + nzeta
    b = ["    x = unmanaged(x)", "    P = unmanaged(P)", "    W = unmanaged(W)", "    o = unmanaged(o)",
         f"    T = {S.w('Tp')}", f"    for k in range(2, {nq}):", "        T[k] = math.sin(x[k])",
         f"        T[{nq} + k] = math.cos(x[k])", f"    plant_ee(x, T, o[{o_ee}:{o_ee + 3}])",
         f"    H = {S.w('H')}", f"    HB = {S.w('HB')}", "    plant_basis(x, T, H, HB)",
         "    for i in range(2):", "        acc = 0.0", f"        for j in range({ne}):",
         f"            acc += H[i, j] * x[{nq} + j]", f"        o[{o_ee + 3} + i] = acc"]
    if noise:
        b += [f"    xm = {S.w('xm')}", f"    sensor_noise(t, x, {S.p('nw')}, {S.p('nph')}, {S.p('namp')}, xm)",
              "    s = control(t, xm, P, W)"]
    else:
        b += ["    s = control(t, x, P, W)"]
    R = S.W.off("R")
    b += [f"    o[{o_ee + 5}] = W[{R}]", f"    o[{o_ee + 6}] = W[{R + 1}]"]
    b += [f"    o[{o_ee + 7 + i}] = W[{R + 4 + i}]" for i in range(3)]
    b += [f"    o[{o_ee + 10 + i}] = W[{R + 13 + i}]" for i in range(nzeta)]
    b += ["    if s != 0:", "        return s"]
    # element copies: a slice assignment compiles numba's shape-mismatch error path (seconds)
    b += [f"    ec = {S.w('ec')}", f"    ecd = {S.w('ecd')}", f"    for i in range({ne}):", "        o[i] = ec[i]",
          f"        o[{ne} + i] = ecd[i]"]
    # tau = solve(H^T B, tau_bar), saturated; with saturation tau_bar is what reaches the plant
    b += [f"    d = {S.w('dist')}", "    d[:] = 0.0", f"    tba = {S.w('tba')}",
          f"    if actuate(HB, {S.w('tb')}, {S.p('sat') if sat else 'SAT_NONE'}, d, o[{3 * ne}:{4 * ne}], tba, "
          f"{S.w('work')}) != 0:", "        return st.SINGULAR"]
    b += [f"    tbr = {'tba' if plan.effects else S.w('tb')}",     # as simulate._assemble records it
          f"    for i in range({ne}):", f"        o[{2 * ne} + i] = tbr[i]"]
    if nzeta:
        b += [f"    zeta = {S.w('zeta')}", f"    for i in range({nzeta}):", f"        o[{4 * ne} + i] = zeta[i]"]
    text = _function("output(t, x, P, W, o)", "One row of the result; the controller's status.", b)
    text += "\n".join(["", "", "", "def _rhs_c(t, x, P, W, out):", "    return rhs(t, x, P, W, out)", "", "",
                       "def _output_c(t, x, P, W, o):", "    return output(t, x, P, W, o)", "", "",
                       "def make_cfuncs():",
                       '    """First-class (cfunc) versions of rhs and output for the kernels; cached by numba."""',
                       "    from numba import cfunc",
                       "    from mobman.fast.kernels import RHS_SIG",
                       "    return cfunc(RHS_SIG, cache=True)(_rhs_c), cfunc(RHS_SIG, cache=True)(_output_c)"])
    return text


def _sampled_source(plan, S: _Slots) -> str:
    """Sampled-data control: ``sample`` (the controller once per control period) and
    ``plant_rhs`` (the plant between samples, the actuator torques held)."""
    nq, ne, nz, nzeta = plan.nq, plan.ne, plan.nz, plan.nzeta
    noise = bool(plan.effects and plan.effects[1])
    sat = bool(plan.effects and plan.effects[2])
    b = ["    x = unmanaged(x)", "    P = unmanaged(P)", "    W = unmanaged(W)", "    out = unmanaged(out)"]
    if noise:
        b += [f"    xm = {S.w('xm')}", f"    sensor_noise(t, x, {S.p('nw')}, {S.p('nph')}, {S.p('namp')}, xm)",
              "    s = control(t, xm, P, W)"]
    else:
        b += ["    xm = x", "    s = control(t, x, P, W)"]
    b += ["    if s != 0:", "        return s",
          # control() left sin/cos of the measured coordinates in W: H^T B where the controller sees the robot
          f"    T = {S.w('T')}", f"    H = {S.w('H')}", f"    HB = {S.w('HB')}", "    plant_basis(xm, T, H, HB)",
          f"    hold = {S.w('hold')}",
          f"    if actuator_command(HB, {S.w('tb')}, {S.p('sat') if sat else 'SAT_NONE'}, hold, {S.w('work')}) != 0:",
          "        return st.SINGULAR",
          f"    zd = {S.w('zd')}", f"    ec = {S.w('ec')}", f"    ecd = {S.w('ecd')}",
          f"    for i in range({ne}):", "        out[i] = hold[i]", f"        out[{ne + nz} + i] = ec[i]",
          f"        out[{2 * ne + nz} + i] = ecd[i]",
          f"    for i in range({nz}):", f"        out[{ne} + i] = zd[i]"]
    if nzeta:
        R = S.W.off("R")
        b += [f"    zeta = {S.w('zeta')}", f"    for i in range({nzeta}):", f"        out[{3 * ne + nz} + i] = zeta[i]",
              f"        out[{3 * ne + nz + nzeta} + i] = W[{R + 13} + i]"]
    f1 = _function("sample(t, x, P, W, out)",
                   "The sampled controller at (t, measured x): out = [tau held, z_dot, eta_c, eta_c_dot, zeta, "
                   "zeta_d]; the torques also into W's hold slot; a status.", b)
    c = ["    x = unmanaged(x)", "    P = unmanaged(P)", "    W = unmanaged(W)", "    out = unmanaged(out)",
         f"    if not check_state(t, x, {S.p0('bound')}, W):", "        return st.DIVERGED",
         f"    T = {S.w('Tp')}", f"    for k in range(2, {nq}):", "        T[k] = math.sin(x[k])",
         f"        T[{nq} + k] = math.cos(x[k])", f"    eta = x[{nq}:{nq + ne}]",
         f"    Mb = {S.w('Mb')}", f"    bias = {S.w('bias')}", f"    plant_dyn(x, eta, T, {S.p('pp')}, Mb, bias)",
         f"    H = {S.w('H')}", f"    HB = {S.w('HB')}", "    plant_basis(x, T, H, HB)", f"    d = {S.w('dist')}"]
    c += ["    disturbance(t, d)"] if plan.effects else ["    d[:] = 0.0"]
    c += [f"    tba = {S.w('tba')}", f"    actuator_output(HB, {S.w('hold')}, d, tba, {S.w('work')})",
          f"    zz = {S.w('zz')}", "    zz[:] = 0.0",
          f"    return ode_rhs(H, eta, Mb, bias, tba, zz[0:{nz}], out, {S.w('work')})"]
    f2 = "\n".join(["@njit(cache=True, error_model='numpy', fastmath=_FM)", "def plant_rhs(t, x, P, W, out):",
                    '    """The plant between samples, the torques of W\'s hold slot applied (and the disturbance): '
                    'x_dot with z_dot = 0; a status."""', *c])
    tail = "\n".join(["", "", "", "def _sample_c(t, x, P, W, out):", "    return sample(t, x, P, W, out)", "", "",
                      "def _plant_rhs_c(t, x, P, W, out):", "    return plant_rhs(t, x, P, W, out)", "", "",
                      "def make_sampled_cfuncs():",
                      '    """First-class (cfunc) versions of sample and plant_rhs for the sampled-data kernel."""',
                      "    from numba import cfunc",
                      "    from mobman.fast.kernels import RHS_SIG",
                      "    return cfunc(RHS_SIG, cache=True)(_sample_c), cfunc(RHS_SIG, cache=True)(_plant_rhs_c)"])
    return f1 + "\n\n\n" + f2 + tail


def generate_source(plan) -> str:
    """The full source of a plan's module (see the module docstring)."""
    from mobman.fast.cache import FAST_VERSION

    P, W = plan.layout(), work_layout(plan)
    S = _Slots(P, W)
    consts = [f"NQ = {plan.nq}", f"NE = {plan.ne}", f"NZ = {plan.nz}", f"NX = {plan.nq + plan.ne + plan.nz}",
              f"NZETA = {plan.nzeta}", f"N_OUT = {4 * plan.ne + 2 * plan.nzeta + 10}",
              f"N_U = {3 * plan.ne + plan.nz + 2 * plan.nzeta}",
              f"LAYOUT_JSON = {json.dumps({'P': P.to_dict(), 'W': W.to_dict()})!r}",
              f"SAT_NONE = np.full({plan.ne}, np.inf)"]
    if plan.kind in ("adaptive", "known"):
        from mobman.control.priority import fd_stencil

        consts += [f"BASE_ROWS = {plan.base_rows}", f"EE_IDX = np.array({list(plan.ee_rows)}, dtype=np.int64)"]
        if plan.kin == "priority":
            shifts, weights = fd_stencil(plan.prio[2])
            consts += [f"KEEP = np.array({list(plan.prio[0])}, dtype=np.bool_)",
                       f"FD_SHIFTS = np.array({[repr(float(v)) for v in shifts]}, dtype=np.float64)".replace("'", ""),
                       f"FD_WEIGHTS = np.array({[repr(float(v)) for v in weights]}, dtype=np.float64)".replace("'", "")]
    user_import = ""
    if plan.kind == "user":
        user_import = f"from mobman.control.user import registered as _registered\nuser_law = _registered({plan.user!r})\n"
    parts = [_HEADER.format(version=FAST_VERSION, key=plan.key, kind=plan.kind, plant_key=plan.plant_key,
                            ctrl_key=plan.ctrl_key, user_import=user_import),
             "\n".join(consts) + "\n", *_model_sources(plan), _reference_source(plan), _disturbance_source(plan)]
    if plan.kin == "priority":
        parts.append(_priority_source(plan, S))
    parts += [_control_source(plan, S), _rhs_source(plan, S), _output_source(plan, S), _sampled_source(plan, S)]
    return "\n\n\n".join(parts) + "\n"
