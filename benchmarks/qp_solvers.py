"""Which QP solver the whole-body controller uses, by measurement (issue 24).

The QPs are the controller's own: every control step of ``panda-base-circle`` (100 Hz, 20 s,
the kinematic plant: 2001 problems of 12 variables, 3 equality rows, 2 wheel rows and the
bounds) is captured as it is solved, then each problem is solved again by each solver of
:data:`mobman.control.qp.SOLVERS` in one run: DAQP directly (as the controller calls it), ProxQP,
quadprog and OSQP through qpsolvers. Reported per solver: the mean and 95th percentile wall time of a solve, and the largest
difference of its solution from DAQP's (OSQP at its default tolerances).

    python benchmarks/qp_solvers.py [--scenario panda-base-circle] [--repeat 3]

Measured (2026-12-24, 2 shared cores, the best of 3 per problem):

| solver | mean | p95 | max difference from DAQP | no solution |
|---|---|---|---|---|
| daqp | 10 us | 11 us | 0 | 0 |
| proxqp | 51 us | 53 us | 2e-3 | 0 |
| quadprog | 46 us | 47 us | 6e-11 | 0 |
| osqp | 648 us | 693 us | 5e-3 | 27 |

(DAQP warm-started from the last step's active set: 12 us, no gain; the controller starts it cold.)

DAQP: the fastest by a factor of 4.6 and exact to round-off (an active-set method, as quadprog
is); ProxQP and OSQP at their default tolerances are 2e-3 and 5e-3 off, and OSQP found no
solution ("solved inaccurate") for 27 of the 2002 problems.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

from mobman.control import qp
from mobman.scenarios import load_scenario
from mobman.sim import simulate


def capture(scenario: str) -> list[tuple]:
    """The QPs of every control step of ``scenario`` on the kinematic plant, as solve()'s arguments.

    Parameters
    ----------
    scenario : str

    Returns
    -------
    list of tuple
        (P, c, A, lo, hi, lb, ub) per step.
    """
    problems = []
    real = qp.solve

    def spy(*args, **kwargs):
        problems.append(tuple(np.array(a, copy=True) for a in args))
        return real(*args, **kwargs)

    qp.solve = spy
    try:
        plant, ctrl, ref, kw = load_scenario(scenario, {"plant.engine": "kinematic"}).build()
        r = simulate(plant, ctrl, ref, **kw)
    finally:
        qp.solve = real
    if not r.success:
        raise SystemExit(f"qp_solvers: the run failed: {r.message}")
    return problems


def measure(problems: list[tuple], repeat: int) -> list[dict]:
    """Each solver on every problem, ``repeat`` times (the best of the repeats per problem).

    Parameters
    ----------
    problems : list of tuple
    repeat : int

    Returns
    -------
    list of dict
        ``solver``, ``mean_us``, ``p95_us``, ``max_diff`` (over the solved ones), ``failed``
        (problems without a solution).
    """
    ref = [qp.solve(*p, solver="daqp") for p in problems]
    rows = []
    for solver in ("daqp", "proxqp", "quadprog", "osqp"):
        name = solver
        try:
            qp.require(solver)
        except ValueError as exc:
            print(f"  {name}: skipped ({exc})")
            continue
        times = np.full(len(problems), np.inf)
        diff = 0.0
        failed = set()
        for _ in range(repeat):
            for k, p in enumerate(problems):
                t0 = time.perf_counter()
                try:
                    y = qp.solve(*p, solver=solver)
                except qp.QpFailed:
                    failed.add(k)
                    continue
                finally:
                    times[k] = min(times[k], time.perf_counter() - t0)
                diff = max(diff, float(np.abs(y - ref[k]).max()))
        rows.append({"solver": name, "mean_us": 1e6 * times.mean(), "p95_us": 1e6 * np.percentile(times, 95),
                     "max_diff": diff, "failed": len(failed)})
    return rows


def main(argv: list[str] | None = None) -> int:
    """Print the table (module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="panda-base-circle")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")       # qpsolvers' sparse-conversion notes
    problems = capture(args.scenario)
    print(f"{len(problems)} QPs of {args.scenario} ({problems[0][0].shape[0]} variables, "
          f"{problems[0][2].shape[0]} rows)")
    rows = measure(problems, args.repeat)
    print("| solver | mean | p95 | max difference from DAQP | no solution |\n|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['solver']} | {r['mean_us']:.0f} us | {r['p95_us']:.0f} us | {r['max_diff']:.1g} | "
              f"{r['failed']} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
