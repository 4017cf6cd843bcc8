"""Readable symbolic description of a model (``mobman model show``)."""

from __future__ import annotations

import sympy

from mobman.model.derive import derive, parameter_values
from mobman.robots.spec import RobotSpec

__all__ = ["describe", "symbolic_matrix"]


def _q_symbols(n_links: int) -> dict[str, sympy.Symbol]:
    names = ["x", "y", "theta_b"] + [f"theta_{i + 1}" for i in range(n_links)]
    return {f"q{i}": sympy.Symbol(nm) for i, nm in enumerate(names)}


def symbolic_matrix(robot: RobotSpec, which: str, *, velocities: str = "wheels",
                    simplify: bool = True) -> sympy.Matrix:
    """M, G or H of ``robot`` as a sympy matrix in named coordinates and parameters.

    Parameters that are zero for this robot are set to zero; the others keep their
    names (see :func:`mobman.model.derive.parameter_names`).

    Parameters
    ----------
    robot : RobotSpec
    which : {"M", "G", "H"}
    velocities : {"wheels", "vw"}
    simplify : bool
        Apply ``sympy.trigsimp`` to each entry (slow for long arms).
    """
    if which not in ("M", "G", "H"):
        raise ValueError(f"which: expected 'M', 'G' or 'H', got {which!r}")
    sm = derive(robot, velocities)
    mat = {"M": sm.M, "G": sm.G, "H": sm.H}[which]
    values = parameter_values(robot)
    names = {f"p{k}": (sympy.Integer(0) if values[k] == 0 else sympy.Symbol(nm))
             for k, nm in enumerate(sm.param_names)}
    names.update(_q_symbols(robot.n_links))
    rows, cols = mat.nrows(), mat.ncols()
    out = sympy.zeros(rows, cols)
    for i in range(rows):
        for j in range(cols):
            e = sympy.sympify(str(sm.expand(mat[i, j])), locals=names)
            e = sympy.nsimplify(e, tolerance=1e-12, rational=True) if e.has(sympy.Float) else e
            out[i, j] = sympy.trigsimp(sympy.expand(e)) if simplify else e
    return out


def describe(robot: RobotSpec, *, velocities: str = "wheels", simplify: bool = True) -> str:
    """A text description of the model: coordinates, parameters, M, G and H."""
    lines = [f"robot {robot.name}: n = {robot.n_links} links, nq = {robot.nq}, velocities = {velocities}"]
    qs = list(_q_symbols(robot.n_links).values())
    lines.append("q = [" + ", ".join(map(str, qs)) + "]")
    values = parameter_values(robot)
    sm_names = derive(robot, velocities).param_names
    lines.append("parameters (standard, non-zero for this robot):")
    for nm, v in zip(sm_names, values):
        if v != 0:
            lines.append(f"  {nm:8s} = {v:.10g}")
    for which in ("M", "G", "H"):
        mat = symbolic_matrix(robot, which, velocities=velocities, simplify=simplify)
        lines.append(f"{which}:")
        for i in range(mat.rows):
            for j in range(mat.cols):
                if which == "M" and j < i:
                    continue
                e = mat[i, j]
                if e != 0:
                    idx = f"[{i + 1}]" if mat.cols == 1 else f"[{i + 1},{j + 1}]"
                    lines.append(f"  {which}{idx} = {e}")
    lines.append("(all other entries are zero; M is symmetric)")
    return "\n".join(lines)
