"""A seeded generator of random feasible references for the thesis robot (issue 15).

Each reference is a base path b(t) (line, arc, circle, figure-eight or a smooth spline-like
sum of sinusoids), its velocity b_dot(t) as the base velocity reference, and the end
effector at p(t) = b(t) + r(z(t)) (cos phi(t), sin phi(t)) at height z(t): the arm reaches a
horizontal distance r(z) = l2 cos(asin((z - l1) / l2)) from the axle midpoint, so with the
base on b(t) heading along b_dot(t) the reference is met exactly, with theta_1 = phi -
heading. The arm's direction phi is either fixed in the base's frame (phi = heading +
alpha(t)) or in the world (phi(t) slowly varying); in the second family the base turns under
the arm and theta_1 crosses +-pi/2, where the end-effector Jacobian of this robot loses rank
if the base heads along its velocity reference.

Inside the workspace interior: |z - l1| in [0.3, 0.75] l2 (the arm neither straight up nor
horizontal at full reach), z between 0.25 and 1.75. Speeds (base and end effector) at most
0.3 m/s, checked on 3001 samples over the 30 s span (a draw that exceeds it is redrawn).
The robot starts on the reference at rest: base at b(0) heading along b_dot(0), the arm on
p(0).

    python benchmarks/references.py --n 30 --seed 15 --out /tmp/refs   # writes scenario TOMLs

The scenarios carry no [improved] table: ``mobman run FILE --controller improved`` uses the
controller's defaults derived from the robot.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import sympy as sp

from mobman._io import atomic_write_text

__all__ = ["KINDS", "generate", "random_reference", "scenario_toml"]

KINDS = ("line", "arc", "circle", "figure8", "spline")
T_FINAL = 30.0
V_MAX = 0.3
L1 = L2 = 1.0
_t = sp.Symbol("t")


def _num(x: float) -> sp.Float:
    return sp.Float(float(f"{x:.6g}"), 8)


def _base_path(kind: str, rng: np.random.Generator, figure8_turns: tuple[float, float] = (0.5, 1.0)
               ) -> tuple[sp.Expr, sp.Expr]:
    """b(t) = (bx, by) of one family, starting near the origin; a figure-eight makes between
    ``figure8_turns`` of its loops in the 30 s."""
    t = _t
    psi = rng.uniform(-math.pi, math.pi)
    c, s = math.cos(psi), math.sin(psi)
    if kind == "line":
        v = rng.uniform(0.05, 0.25)
        return _num(v * c) * t, _num(v * s) * t
    if kind in ("arc", "circle"):
        v = rng.uniform(0.05, 0.2)
        turns = rng.uniform(0.15, 0.45) if kind == "arc" else rng.uniform(1.0, 2.0)
        w = 2 * math.pi * turns / T_FINAL * rng.choice([-1.0, 1.0])
        Rc = v / abs(w)
        # a circle through the origin, tangent to (c, s) there
        sg = math.copysign(1.0, w)
        bx = Rc * (sp.sin(_num(w) * t + _num(psi)) - math.sin(psi)) / sg
        by = Rc * (-sp.cos(_num(w) * t + _num(psi)) + math.cos(psi)) / sg
        return sp.nsimplify(0) + _num(1) * bx, by
    if kind == "figure8":   # Gerono's lemniscate: (A sin wt, B sin 2wt), rotated by psi
        A = rng.uniform(0.5, 1.5)
        B = rng.uniform(0.3, 0.8)
        w = 2 * math.pi * rng.uniform(*figure8_turns) / T_FINAL
        u = _num(A) * sp.sin(_num(w) * t)
        vv = _num(B) * sp.sin(_num(2 * w) * t)
        return _num(c) * u - _num(s) * vv, _num(s) * u + _num(c) * vv
    # spline: a drift plus two smooth harmonics (curvature bounded, speed kept positive)
    v = rng.uniform(0.08, 0.18)
    bx, by = _num(v * c) * t, _num(v * s) * t
    for _ in range(2):
        w = rng.uniform(0.1, 0.35)
        a = rng.uniform(0.05, 0.4) * v / w
        ph = rng.uniform(0, 2 * math.pi)
        nx, ny = -s, c
        bx += _num(a * nx) * sp.sin(_num(w) * t + _num(ph))
        by += _num(a * ny) * sp.sin(_num(w) * t + _num(ph))
    return bx, by


def random_reference(kind: str, rng: np.random.Generator) -> dict:
    """One reference of a family: expressions, initial state and a description.

    Parameters
    ----------
    kind : {"line", "arc", "circle", "figure8", "spline"}
    rng : numpy.random.Generator

    Returns
    -------
    dict
        ``reference`` (x_dot, y_dot, ee_x, ee_y, ee_z as strings), ``q0`` (5 numbers),
        ``kind``, ``arm`` ("base" or "world"), ``max_speed`` (base and end effector, m/s),
        ``theta1_range`` (of the exact solution).

    Raises
    ------
    ValueError
        kind: expected one of KINDS.
    """
    if kind not in KINDS:
        raise ValueError(f"kind: expected one of {', '.join(KINDS)}, got {kind!r}")
    t = _t
    for _ in range(200):
        bx, by = _base_path(kind, rng)
        vx, vy = sp.diff(bx, t), sp.diff(by, t)
        up = rng.choice([-1.0, 1.0])
        dz0 = rng.uniform(0.35, 0.65)
        dza = rng.uniform(0.0, 0.1)
        z = L1 + up * L2 * (_num(dz0) + _num(dza) * sp.sin(_num(rng.uniform(0.1, 0.5)) * t + _num(rng.uniform(0, 6.3))))
        r = L2 * sp.sqrt(1 - ((z - L1) / L2) ** 2)
        arm = "base" if rng.uniform() < 0.5 else "world"
        speed = sp.sqrt(vx ** 2 + vy ** 2)
        if arm == "base":
            alpha = _num(rng.uniform(-math.pi, math.pi)) + _num(rng.uniform(0, 0.6)) * sp.sin(
                _num(rng.uniform(0.05, 0.3)) * t)
            ca, sa = sp.cos(alpha), sp.sin(alpha)
            dx = r * (vx * ca - vy * sa) / speed
            dy = r * (vy * ca + vx * sa) / speed
        else:
            phi = _num(rng.uniform(-math.pi, math.pi)) + _num(rng.uniform(0, 1.0)) * sp.sin(
                _num(rng.uniform(0.05, 0.2)) * t)
            dx, dy = r * sp.cos(phi), r * sp.sin(phi)
        ex, ey = bx + dx, by + dy
        f = sp.lambdify(t, [vx, vy, sp.diff(ex, t), sp.diff(ey, t), sp.diff(z, t), ex, ey, z, bx, by], "numpy")
        ts = np.linspace(0.0, T_FINAL, 3001)
        vals = [np.broadcast_to(np.asarray(v, float), ts.shape) for v in f(ts)]
        vb = np.hypot(vals[0], vals[1])
        ve = np.sqrt(vals[2] ** 2 + vals[3] ** 2 + vals[4] ** 2)
        if vb.max() > V_MAX or ve.max() > V_MAX or vb.min() < 0.02:
            continue
        heading = np.arctan2(vals[1], vals[0])
        th1 = np.arctan2(vals[6] - vals[9], vals[5] - vals[8]) - heading
        th1 = (th1 + math.pi) % (2 * math.pi) - math.pi
        th0 = float(heading[0])
        q2 = math.asin((float(vals[7][0]) - L1) / L2)
        q0 = [float(vals[8][0]), float(vals[9][0]), th0, float(th1[0]), q2]
        ref = {"x_dot": str(vx), "y_dot": str(vy), "ee_x": str(ex), "ee_y": str(ey), "ee_z": str(z)}
        return {"kind": kind, "arm": arm, "reference": ref, "q0": q0,
                "max_speed": [float(vb.max()), float(ve.max())],
                "theta1_range": [float(th1.min()), float(th1.max())],
                "min_abs_cos_theta1": float(np.abs(np.cos(th1)).min())}
    raise RuntimeError(f"no {kind} reference within {V_MAX} m/s in 200 draws")


def generate(n: int = 30, seed: int = 15, draw=None) -> list[dict]:
    """``n`` references, the families in turn, from one seeded generator.

    Parameters
    ----------
    n : int
    seed : int
    draw : callable, optional
        ``draw(kind, rng) -> dict``, one reference of a family (default
        :func:`random_reference`, the thesis robot's).

    Returns
    -------
    list of dict
        ``draw``'s, each with its ``name`` (``ref00`` ...).
    """
    if n < 1:
        raise ValueError(f"n: expected a whole number >= 1, got {n}")
    draw = random_reference if draw is None else draw
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        r = draw(KINDS[i % len(KINDS)], rng)
        r["name"] = f"ref{i:02d}"
        out.append(r)
    return out


def scenario_toml(ref: dict, *, t_final: float = T_FINAL) -> str:
    """A scenario file of the thesis robot on ``ref``, with the seed controller of case1-z1
    in [controller] and no [improved] table.

    Parameters
    ----------
    ref : dict
        One of :func:`generate`'s.
    t_final : float

    Returns
    -------
    str
    """
    r = ref["reference"]
    lines = [f'name = "{ref["name"]}"',
             f'summary = "issue 15 random reference: {ref["kind"]}, arm fixed in the {ref["arm"]} frame, 30 s"',
             "", "[robot]", 'preset = "thesis_5dof"', "", "[model]", 'velocities = "wheels"', "", "[reference]"]
    lines += [f'{k} = "{r[k]}"' for k in ("x_dot", "y_dot", "ee_x", "ee_y", "ee_z")]
    lines += ["", "[initial]", f"q = [{', '.join(repr(float(v)) for v in ref['q0'])}]", "eta = [0.0, 0.0, 0.0, 0.0]",
              "", "[controller]", 'kind = "backstepping_adaptive"', 'rows = ["x_dot", "y_dot", "x", "y", "z"]',
              'inverse = "dls"', "damping = 1.01", "K = 2.6", "K1 = 80.0", "Gamma = 10.0", 'parameter_set = "thesis6"',
              "", "[sim]", f"t_final = {float(t_final)}", "dt = 0.01", 'method = "ROS34PW2"', "rtol = 1e-6",
              "atol = 1e-9", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=30)
    ap.add_argument("--seed", type=int, default=15)
    ap.add_argument("--out", default="/tmp/issue15_refs")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    for ref in generate(a.n, a.seed):
        atomic_write_text(out / f"{ref['name']}.toml", scenario_toml(ref))
        print(ref["name"], ref["kind"], ref["arm"], "speeds {:.3f} {:.3f}".format(*tuple(ref["max_speed"])),
              "theta1 [{:.2f}, {:.2f}]".format(*tuple(ref["theta1_range"])), "min|cos th1| {:.3f}".format(ref["min_abs_cos_theta1"]))


if __name__ == "__main__":
    main()
