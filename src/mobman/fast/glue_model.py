"""The generated loop's derived-model functions, its reference and its disturbance, as source
text (part of :mod:`mobman.fast.glue`, which assembles the loop module): each model piece is
emitted once per structure and cached (:func:`_piece`), then bound to the loop's arrays."""

from __future__ import annotations

import json
import logging
import time
from typing import Any

from mobman._io import atomic_write_text
from mobman.model import codegen


__all__ = ["model_sources", "reference_source", "disturbance_source"]

log = logging.getLogger("mobman.fast.glue")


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


model_sources, reference_source, disturbance_source = _model_sources, _reference_source, _disturbance_source
