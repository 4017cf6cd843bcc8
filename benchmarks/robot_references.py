"""A seeded generator of random feasible references for a robot described by a RobotSpec (issue 15
item 6: TIAGo), where the arm's geometry has no closed form.

Each reference is a base path b(t) of :mod:`references` (line, arc, circle, figure-eight at half
the thesis set's rate, or a smooth spline-like sum of sinusoids), its velocity b_dot(t) as the base velocity reference,
and the end effector at

    p(t) = (b(t), 0) + Rz(heading(t)) c(t),    c(t) = c0 + (a_i sin(w_i t + phi_i))_i,

an offset c(t) in the base's frame that drifts smoothly (amplitudes up to 8 cm on each axis)
around a point c0 drawn in a box in front of the robot. With the base on b(t) heading along
b_dot(t), the reference is met exactly when the arm puts the end effector at c(t); each draw is
kept only if it can, inside the joint ranges:

- damped-least-squares inverse kinematics of the arm (base fixed) at 301 times over the 30 s
  span, warm-started along the path and pulled towards the middle of each range in the null
  space, reaches c(t) to 1e-9 m at every time with every joint at least MARGIN of its range
  from either end (the controller's joint-limit barrier keeps 5 %);
- the joint rates of that solution (difference quotients) stay below RATE_SHARE of the
  URDF's velocity limits;
- the base and end-effector speeds stay at most 0.3 m/s and the base speed at least 0.02 m/s
  (the heading is defined).

The robot starts on the reference at rest: base at b(0) heading along b_dot(0), the arm on the
inverse-kinematics solution at t = 0. There is no collision model: the box keeps the end effector
in front of the base and above it, and nothing checks the arm's links against the body.

    python benchmarks/robot_references.py --robot tiago --n 30 --seed 16 --out /tmp/refs
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import sympy as sp

import references as thesis_refs

from mobman._io import atomic_write_text

__all__ = ["BOX", "MARGIN", "RATE_SHARE", "generate", "generate_for_spec", "random_reference", "scenario_toml",
           "scenario_toml_for_file", "solve_ik"]

T_FINAL = thesis_refs.T_FINAL
V_MAX = thesis_refs.V_MAX
#: The box c0 is drawn in, per robot (m, in the base frame; origin at the axle midpoint on the floor).
BOX = {"tiago": ((0.5, 0.7), (-0.1, 0.3), (0.55, 0.95))}
AMPLITUDE = 0.08
MARGIN = 0.1
"""Share of a joint's range the inverse-kinematics solution keeps from either end."""
RATE_SHARE = 0.5
"""Share of a joint's URDF velocity limit the solution's rates may use."""
N_CHECK = 301
IK_STARTS = 8
"""Random starts of the inverse kinematics at t = 0."""
_t = sp.Symbol("t")
_num = thesis_refs._num


def _n_check(t_final: float) -> int:
    """Check samples over ``t_final``: N_CHECK over T_FINAL, the same spacing over another span."""
    if not (math.isfinite(t_final) and t_final > 0):
        raise ValueError(f"t_final: expected a positive number of seconds, got {t_final!r}")
    return max(2, round((N_CHECK - 1) * t_final / T_FINAL) + 1)


def solve_ik(model, q_base: np.ndarray, target: np.ndarray, qa0: np.ndarray, lo: np.ndarray, hi: np.ndarray,
             *, iters: int = 200, tol: float = 1e-9) -> tuple[np.ndarray, float]:
    """The arm's joints that put the end effector at ``target`` with the base at ``q_base``.

    Damped least squares, the step clipped to the box [lo, hi], with a pull towards its middle in the
    null space of the end-effector Jacobian.

    Parameters
    ----------
    model : mobman.Model
    q_base : (3,) ndarray
        x, y, theta of the base.
    target : (3,) ndarray
        The end effector's position in the world, m.
    qa0 : (n,) ndarray
        Start (the previous solution along a path).
    lo, hi : (n,) ndarray
        The box the joints must stay in.
    iters : int
    tol : float
        Stop when the position error is below ``tol`` (m).

    Returns
    -------
    tuple
        (joints, position error in m).
    """
    qa = np.clip(np.asarray(qa0, float), lo, hi)
    mid = 0.5 * (lo + hi)
    err = math.inf
    for _ in range(iters):
        q = np.concatenate([q_base, qa])
        e = target - model.ee_position(q)
        err = float(np.linalg.norm(e))
        if err < tol:
            break
        J = model.ee_jacobian(q)[:, 3:]
        Jp = J.T @ np.linalg.inv(J @ J.T + 1e-6 * np.eye(3))
        # the pull fades with the error: its second-order effect on the position would set a floor
        pull = 0.1 * min(1.0, err / 1e-3)
        dq = Jp @ e + pull * (np.eye(qa.size) - np.linalg.pinv(J) @ J) @ ((mid - qa) / (hi - lo))
        qa = np.clip(qa + dq, lo, hi)
    return qa, err


def _offset(rng: np.random.Generator, box) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    """c(t) = c0 + (a_i sin(w_i t + phi_i)) in the base frame."""
    out = []
    for lo, hi in box:
        a = rng.uniform(0.0, AMPLITUDE)
        c0 = rng.uniform(lo + a, hi - a) if hi - lo > 2 * a else 0.5 * (lo + hi)
        w = rng.uniform(0.1, 0.5)
        out.append(_num(c0) + _num(a) * sp.sin(_num(w) * _t + _num(rng.uniform(0, 2 * math.pi))))
    return tuple(out)


def random_reference(kind: str, rng: np.random.Generator, model, spec, box, *, draws: int = 400,
                     t_final: float = T_FINAL) -> dict:
    """One feasible reference of a base-path family for ``model``.

    Parameters
    ----------
    kind : {"line", "arc", "circle", "figure8", "spline"}
    rng : numpy.random.Generator
    model : mobman.Model
    spec : mobman.RobotSpec
        Its position and velocity limits bound the inverse-kinematics solution.
    box : sequence of 3 (low, high)
        Where c0 is drawn, base frame, m.
    draws : int
        Draws before giving up.
    t_final : float
        The span the draw is checked over, s (samples every 0.1 s as over the default 30 s).

    Returns
    -------
    dict
        ``reference`` (x_dot, y_dot, ee_x, ee_y, ee_z as strings), ``q0``, ``kind``, ``arm``
        ("base"), ``max_speed`` (base and end effector, m/s), ``joint_margin`` (the solution's
        smallest distance to a range's end, share of the range), ``rate_share`` (its largest
        joint rate, share of the velocity limit), ``draws`` (how many it took).

    Raises
    ------
    ValueError
        kind: expected one of KINDS.
    RuntimeError
        No feasible draw in ``draws``.
    """
    if kind not in thesis_refs.KINDS:
        raise ValueError(f"kind: expected one of {', '.join(thesis_refs.KINDS)}, got {kind!r}")
    L = spec.position_limits()
    lo_r, hi_r = L[:, 0], L[:, 1]
    width = hi_r - lo_r
    lo, hi = lo_r + MARGIN * width, hi_r - MARGIN * width
    vlim = spec.velocity_limits()[model.n_eta - L.shape[0]:]
    t = _t
    ts = np.linspace(0.0, t_final, _n_check(t_final))
    why = {"speed": 0, "reach": 0, "rate": 0}
    for k in range(draws):
        # a figure-eight at half the thesis set's rate: with the end effector some 0.6 m ahead of
        # the axle, the thesis's lemniscate turns the base so fast at its lobes that the end
        # effector exceeds 0.3 m/s on most draws
        bx, by = thesis_refs._base_path(kind, rng, figure8_turns=(0.25, 0.5))
        cx, cy, cz = _offset(rng, box)
        vx, vy = sp.diff(bx, t), sp.diff(by, t)
        speed = sp.sqrt(vx ** 2 + vy ** 2)
        ex = bx + (vx * cx - vy * cy) / speed
        ey = by + (vy * cx + vx * cy) / speed
        ez = cz
        f = sp.lambdify(t, [vx, vy, sp.diff(ex, t), sp.diff(ey, t), sp.diff(ez, t), ex, ey, ez, bx, by], "numpy")
        vals = [np.broadcast_to(np.asarray(v, float), ts.shape) for v in f(ts)]
        vb = np.hypot(vals[0], vals[1])
        ve = np.sqrt(vals[2] ** 2 + vals[3] ** 2 + vals[4] ** 2)
        if vb.max() > V_MAX or ve.max() > V_MAX or vb.min() < 0.02:
            why["speed"] += 1
            continue
        heading = np.unwrap(np.arctan2(vals[1], vals[0]))
        sol, ok = [], True
        for i in range(ts.size):
            qb = np.array([vals[8][i], vals[9][i], heading[i]])
            target = np.array([vals[5][i], vals[6][i], vals[7][i]])
            # the start from a few random interior configurations; then along the path from the last
            starts = [lo + rng.uniform(size=lo.size) * (hi - lo) for _ in range(IK_STARTS)] if i == 0 else [sol[-1]]
            for qs in starts:
                qa, err = solve_ik(model, qb, target, qs, lo, hi)
                if err <= 1e-9:
                    break
            if err > 1e-9:
                ok = False
                break
            sol.append(qa)
        if not ok:
            why["reach"] += 1
            continue
        sol = np.array(sol)
        rates = np.abs(np.diff(sol, axis=0)) / np.diff(ts)[:, None]
        share = float((rates / vlim).max())
        if share > RATE_SHARE:
            why["rate"] += 1
            continue
        margin = float(np.min(np.minimum(sol - lo_r, hi_r - sol) / width))
        q0 = [float(vals[8][0]), float(vals[9][0]), float(heading[0]), *map(float, sol[0])]
        ref = {"x_dot": str(vx), "y_dot": str(vy), "ee_x": str(ex), "ee_y": str(ey), "ee_z": str(ez)}
        return {"kind": kind, "arm": "base", "reference": ref, "q0": q0,
                "max_speed": [float(vb.max()), float(ve.max())], "joint_margin": margin, "rate_share": share,
                "draws": k + 1}
    raise RuntimeError(f"no feasible {kind} reference in {draws} draws (rejected: {why})")


def generate(robot: str = "tiago", n: int = 30, seed: int = 16) -> list[dict]:
    """``n`` references for the preset ``robot``, the families in turn, from one seeded generator.

    Parameters
    ----------
    robot : str
        A preset with a box in :data:`BOX`.
    n : int
    seed : int

    Returns
    -------
    list of dict
        :func:`random_reference`'s, each with its ``name`` (``ref00`` ...).
    """
    from mobman import robots

    if robot not in BOX:
        raise ValueError(f"robot: expected one of {', '.join(BOX)}, got {robot!r}")
    return generate_for_spec(robots.get(robot), BOX[robot], n, seed)


def generate_for_spec(spec, box, n: int = 30, seed: int = 16, *, t_final: float = T_FINAL, model=None) -> list[dict]:
    """``n`` references for any robot (a RobotSpec, e.g. read from a robot file) with the box ``box``.

    Parameters
    ----------
    spec : mobman.RobotSpec
    box : sequence of 3 (low, high)
        Where c0 is drawn, base frame, m (as :data:`BOX`'s entries).
    n : int
    seed : int
    t_final : float
        The span each draw is checked over, s.
    model : mobman.Model, optional
        The model of ``spec`` if already built.

    Returns
    -------
    list of dict
        As :func:`generate`.
    """
    import mobman

    model = mobman.Model(spec) if model is None else model
    return thesis_refs.generate(n, seed, lambda kind, rng: random_reference(kind, rng, model, spec, box,
                                                                            t_final=t_final))


def scenario_toml(ref: dict, robot: str = "tiago", *, t_final: float = T_FINAL) -> str:
    """A scenario file of the preset ``robot`` on ``ref``: the thesis's law with the thesis set's
    gains (case1-z1's: DLS k = 1.01, K = 2.6, K1 = 80, Gamma = 10; the robot's minimal
    parameters) on its five rows in [controller] (for comparison), the URDF's effort limits in
    [actuators], no [improved] table.

    Parameters
    ----------
    ref : dict
        One of :func:`generate`'s.
    robot : str
    t_final : float

    Returns
    -------
    str
    """
    from mobman import robots

    summary = (f"issue 15 random reference for {robot}: {ref['kind']}, the end effector drifting in the "
               "base frame, 30 s")
    return _scenario_text(ref, f"{robot}-{ref['name']}", summary, f'preset = "{robot}"',
                          robots.get(robot).effort_limits(), t_final)


def scenario_toml_for_file(ref: dict, robot_file: str, spec, *, name: str | None = None,
                           t_final: float = T_FINAL) -> str:
    """A scenario file on ``ref`` for a robot read from a robot TOML (``[robot] file``), otherwise as
    :func:`scenario_toml`: the thesis set's seed law in [controller], the robot's effort limits
    in [actuators], no [improved] table.

    Parameters
    ----------
    ref : dict
        One of :func:`generate_for_spec`'s.
    robot_file : str
        The robot file's path as the scenario names it (relative to the scenario file).
    spec : mobman.RobotSpec
        The robot in that file (its effort limits go to [actuators]).
    name : str, optional
        The scenario's name (default: the robot's name and the reference's).
    t_final : float

    Returns
    -------
    str
    """
    import json

    summary = (f"random reference for {spec.name}: {ref['kind']}, the end effector drifting in the base frame, "
               f"{float(t_final):g} s")
    return _scenario_text(ref, name or f"{spec.name}-{ref['name']}", summary, f"file = {json.dumps(robot_file)}",
                          spec.effort_limits(), t_final)


def _scenario_text(ref: dict, name: str, summary: str, robot_line: str, sat, t_final: float) -> str:
    """The scenario TOML of :func:`scenario_toml` with its name, summary, [robot] line and saturation."""
    r = ref["reference"]
    lines = [f'name = "{name}"', f'summary = "{summary}"', "", "[robot]", robot_line, "", "[reference]"]
    lines += [f'{k} = "{r[k]}"' for k in ("x_dot", "y_dot", "ee_x", "ee_y", "ee_z")]
    lines += ["", "[initial]", f"q = [{', '.join(repr(float(v)) for v in ref['q0'])}]", "",
              "[controller]", 'kind = "backstepping_adaptive"', 'rows = ["x_dot", "y_dot", "x", "y", "z"]',
              'inverse = "dls"', "damping = 1.01", "K = 2.6", "K1 = 80.0", "Gamma = 10.0", "", "[sim]", f"t_final = {float(t_final)}", 'method = "ROS34PW2"',
              "rtol = 1e-6", "atol = 1e-9", "", "[actuators]",
              f"saturation = [{', '.join(repr(float(v)) for v in sat)}]", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="tiago", choices=sorted(BOX))
    ap.add_argument("--n", type=int, default=30)
    ap.add_argument("--seed", type=int, default=16)
    ap.add_argument("--out", default="/tmp/issue15_robot_refs")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    for ref in generate(a.robot, a.n, a.seed):
        atomic_write_text(out / f"{ref['name']}.toml", scenario_toml(ref, a.robot))
        print(ref["name"], ref["kind"], "speeds {:.3f} {:.3f}".format(*ref["max_speed"]),
              f"joint margin {ref['joint_margin']:.3f} rate share {ref['rate_share']:.2f} draws {ref['draws']}")


if __name__ == "__main__":
    main()
