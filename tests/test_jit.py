"""Compiled library code does not depend on who compiled it first (mobman.numerics.jit; issue 11 item 7).

numba compiles a function without its own ``fastmath`` / ``error_model`` with the flags of the
caller that first needs it, and caches that code for everyone. Measured before mobman.numerics.jit:
``linalg.lu_factor`` first compiled inside the fastmath loop carried fused multiply-adds and
differed from IEEE arithmetic by 4e-13, and the ROS34PW2 run of case1-z1 differed at 4e-7 between
processes (the flaky bit-for-bit test of test_stiff).

- Every compiled function of the library sets both flags (a census of the modules).
- Independent truth: with fastmath off, the compiled LU factorisation and solve must reproduce
  Python's IEEE arithmetic (their ``py_func``) bit for bit, even when a fastmath caller is the
  first to compile them, in a process with a cold numba cache.
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
import textwrap

import pytest
from numba.core.registry import CPUDispatcher

from mobman.numerics import jit as mjit
from mobman.numerics.jit import FLAGS

MODULES = ("mobman.numerics.linalg", "mobman.control.kinematic", "mobman.control.priority", "mobman.control.damping",
           "mobman.control.adaptive", "mobman.control.laws", "mobman.control.computed_torque", "mobman.fast.kernels",
           "mobman.control.priority_law", "mobman.sim.integrators.core", "mobman.sim.integrators.steps",
           "mobman.sim.integrators.runge_kutta", "mobman.sim.integrators.rosenbrock",
           "mobman.sim.effects", "mobman.plants.ode")


def _dispatchers():
    for name in MODULES:
        mod = importlib.import_module(name)
        for attr, obj in vars(mod).items():
            if isinstance(obj, CPUDispatcher) and obj.py_func.__module__ == name:
                yield f"{name}.{attr}", obj


def test_every_library_function_sets_the_inherited_flags():
    found = dict(_dispatchers())
    assert len(found) >= 40                                  # the census sees the library
    bad = {k: {o: d.targetoptions.get(o, "unset") for o in ("fastmath", "error_model")}
           for k, d in found.items()
           if any(d.targetoptions.get(o, "unset") != FLAGS[o] for o in ("fastmath", "error_model"))}
    assert not bad
    uncached = [k for k, d in found.items() if type(d._cache).__name__ == "NullCache"]
    assert not uncached


def test_the_library_cache_is_stamped_with_all_its_sources():
    """numba stamps a cache with its own file only; a law would keep old helpers inlined after
    linalg changed. Every file with compiled functions is in LIBRARY, and their caches carry the
    digest of all of LIBRARY; other code keeps numba's own locators."""
    from pathlib import Path

    root = Path(mjit.__file__).parents[1]          # the package folder (jit.py is in mobman/numerics/)
    with_jit = sorted(p.relative_to(root).as_posix() for p in root.rglob("*.py")
                      if "\n@jit" in p.read_text() and p.name != "glue.py")
    assert with_jit and set(with_jit) <= set(mjit.LIBRARY)
    for name, d in _dispatchers():
        assert d._cache._impl.locator.get_source_stamp() == "mobman-library-" + mjit.library_digest(), name
    from numba import njit

    plain = njit(cache=True)(test_the_library_cache_is_stamped_with_all_its_sources)
    assert not type(plain._cache._impl.locator).__name__.startswith("MobmanLibrary")


_CHILD = textwrap.dedent("""
    import numpy as np
    from numba import njit
    from mobman.numerics.linalg import lu_factor, lu_solve

    @njit(fastmath=True, error_model="numpy")
    def first(A, piv, b):            # a fastmath caller compiles them first, as the loop does
        lu_factor(A, piv, A.shape[0], 0.0)
        lu_solve(A, piv, A.shape[0], b)

    rng = np.random.default_rng(0)
    first(np.eye(3) + 0.1, np.empty(3), np.ones(3))
    bad = 0
    for _ in range(30):
        A0 = rng.standard_normal((12, 12)) * 10.0 ** rng.uniform(-3, 3, (12, 12))
        b0 = rng.standard_normal(12)
        A, piv, b = A0.copy(), np.empty(12), b0.copy()
        lu_factor(A, piv, 12, 0.0)
        lu_solve(A, piv, 12, b)
        Ap, pp, bp = A0.copy(), np.empty(12), b0.copy()
        lu_factor.py_func(Ap, pp, 12, 0.0)
        lu_solve.py_func(Ap, pp, 12, bp)
        bad += int(not (np.array_equal(A, Ap) and np.array_equal(b, bp)))
    print(bad)
""")


@pytest.mark.parametrize("cached", [False, True], ids=["fresh", "from-cache"])
def test_compiled_lu_is_ieee_whoever_compiles_it_first(tmp_path, cached):
    """Fresh: a cold numba cache, compiled under the fastmath caller; from-cache: a second
    process loads what the first one wrote."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    runs = 2 if cached else 1
    for _ in range(runs):
        proc = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True, env=env)
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert proc.stdout.split()[-1] == "0"


_RUN = textwrap.dedent("""
    import hashlib, sys
    import numpy as np
    from mobman.scenarios import load_scenario
    from mobman.sim import simulate

    plant, ctrl, ref, kw = load_scenario("case1-z1").build("improved")
    kw = {**kw, "method": "ROS34PW2", "t_final": 0.1}
    order = ("reference", "fast") if sys.argv[1] == "python-first" else ("fast", "reference")
    out = {}
    for b in order:
        r = simulate(plant, ctrl, ref, **kw, backend=b)
        assert r.metadata["backend"] == b and r.status == "success", r.message
        x = np.column_stack([r.t, r.q, r.eta, r.p_hat, r.tau])
        out[b] = hashlib.sha256(x.tobytes()).hexdigest()[:16] + f"/{r.nfev}"
    print(out["fast"], out["reference"])
""")


@pytest.mark.slow   # three processes, two of them compiling everything on cold caches (about 40 s each)
def test_a_run_is_the_same_whichever_path_compiles_first(tmp_path):
    """Issue 11 item 7: the compiled and the Python run of case1-z1's improved controller give
    the same numbers bit for bit whether the Python path (laws compiled from Python) or the
    compiled loop (laws compiled inside it) came first on a cold cache, and from a warm one."""
    def run(folder, order):
        env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / folder / "numba"),
               "MOBMAN_CACHE": str(tmp_path / folder / "mobman")}
        proc = subprocess.run([sys.executable, "-c", _RUN, order], capture_output=True, text=True, env=env)
        assert proc.returncode == 0, proc.stderr[-2000:]
        return proc.stdout.split()[-2:]

    a = run("a", "python-first")
    b = run("b", "compiled-first")
    c = run("b", "python-first")                 # warm: b's caches
    assert a == b == c
