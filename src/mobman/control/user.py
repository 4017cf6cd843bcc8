"""Your own controller, compiled: a control law written once as a numba function.

A :class:`LawController` wraps a law

    law(t, q, eta, z, ref, Mbar, bias, gbar, J, J_dot, p_ee, params, tau_bar, z_dot) -> int

written with ``numba.njit`` over arrays. The law sees what a controller sees: time, the
measured state (q, eta), its own state z, the packed reference sample
(:meth:`mobman.reference.RefSample.packed`), and the controller model's quantities at
(q, eta) with the controller model's own parameter values: Mbar(q), bias = Cbar(q, eta)
eta + Gbar(q), Gbar(q), the end-effector task Jacobian J = (d p_EE/dq) H (3 x n_eta), its
derivative along eta and the end-effector position. It writes the reduced input tau_bar
(n_eta) and z_dot (n_state) and returns 0 (any other value ends the run as failed).
``params`` is the flat float array given to the controller: a sweep over it reuses the
compiled code.

On the Python path :meth:`LawController.__call__` evaluates those quantities with the
Python model and calls the same function; on the compiled path the generated glue calls it
inside the loop. The loop's module refers to the law by a hash only (no name of the
user's in generated source); it is found in this process's registry, or, in a child
process compiling the loop, imported from the module that defines it (a law defined in
``__main__`` or in an exec'ed namespace is compiled in this process instead).
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import json
import warnings
from typing import Any, Callable

import numpy as np

from mobman.numerics import status as st
from mobman.control.base import ControlOutput
from mobman.model import Model
from mobman.reference import RefSample

__all__ = ["LawController", "registered"]

_EMPTY = np.zeros(0)
_REGISTRY: dict[str, Any] = {}


def _law_key(law) -> str:
    fn = getattr(law, "py_func", law)
    try:
        text = inspect.getsource(fn)
    except (OSError, TypeError):
        code = fn.__code__
        text = repr((code.co_code, code.co_consts, code.co_names))
    ident = f"{getattr(fn, '__module__', '')}:{getattr(fn, '__qualname__', '')}"
    return hashlib.sha256((ident + "\x00" + text).encode()).hexdigest()[:20]


def _record_path(key: str):
    from mobman.fast.cache import fast_cache_dir

    return fast_cache_dir() / "user" / f"{key}.json"


def registered(key: str):
    """The law registered under ``key`` (the generated glue's only way to name it).

    Raises
    ------
    KeyError
        If no law of that key is registered here and its module cannot be imported.
    """
    law = _REGISTRY.get(key)
    if law is not None:
        return law
    path = _record_path(key)
    if path.exists():
        rec = json.loads(path.read_text())
        obj: Any = importlib.import_module(rec["module"])
        for part in rec["qualname"].split("."):
            obj = getattr(obj, part)
        if _law_key(obj) == key:
            _REGISTRY[key] = obj
            return obj
    raise KeyError(f"controller law {key}: not registered in this process and not importable")


def importable(key: str) -> bool:
    """True if a child process can import the law of ``key`` from its module."""
    path = _record_path(key)
    if not path.exists():
        return False
    mod = json.loads(path.read_text())["module"]
    return mod not in ("__main__", "builtins", "") and importlib.util.find_spec(mod) is not None


class LawController:
    """A controller given as one numba-compiled law (see the module docstring).

    Parameters
    ----------
    model : Model
        The controller's own model (geometry and its own parameter values).
    law : numba dispatcher
        The law, decorated with :func:`mobman.numerics.jit.jit` (``numba.njit`` with ``cache``,
        ``fastmath`` and ``error_model`` set; a law without the last two is compiled with the
        flags of its first caller, and warns).
    params : array_like
        Its run-time parameters, a flat float array.
    n_state : int
        Size of the controller's internal state z.
    z0 : array_like, optional
        z(0) (zeros by default).
    name : str
        A name for the metadata.
    """

    def __init__(self, model: Model, law: Callable, params: Any = (), *, n_state: int = 0, z0: Any = None,
                 name: str = "user law") -> None:
        if not isinstance(model, Model):
            raise ValueError(f"model: expected a mobman Model, got {type(model).__name__}")
        if not hasattr(law, "py_func"):
            raise ValueError(f"law: expected a numba.njit function, got {type(law).__name__}")
        unset = [k for k in ("fastmath", "error_model") if k not in getattr(law, "targetoptions", {})]
        if unset:
            warnings.warn(f"law: {' and '.join(unset)} not set: numba then compiles it with the flags of whichever "
                          "caller compiles it first (the loop's fastmath, or none from Python), so its numbers "
                          "depend on that; decorate it with mobman.numerics.jit.jit", UserWarning, stacklevel=2)
        p = np.ascontiguousarray(np.atleast_1d(np.asarray(params, dtype=float)).ravel())
        if not np.all(np.isfinite(p)):
            raise ValueError(f"params: expected finite numbers, got {p.tolist()}")
        if isinstance(n_state, bool) or not isinstance(n_state, (int, np.integer)) or n_state < 0:
            raise ValueError(f"n_state: expected a non-negative integer, got {n_state!r}")
        z = np.zeros(int(n_state)) if z0 is None else np.asarray(z0, dtype=float).ravel()
        if z.shape != (int(n_state),) or not np.all(np.isfinite(z)):
            raise ValueError(f"z0: expected {int(n_state)} finite numbers, got {np.asarray(z0).tolist()}")
        self.model = model
        self.law = law
        self.params = p if p.size else np.zeros(1)
        self.n_state = int(n_state)
        self._z0 = z
        self.name = str(name)

    def initial_state(self) -> np.ndarray:
        """z(0)."""
        return self._z0.copy()

    def describe(self) -> dict:
        """Options, JSON-ready."""
        fn = getattr(self.law, "py_func", self.law)
        return {"kind": "user_law", "name": self.name, "law": f"{fn.__module__}.{fn.__qualname__}",
                "params": self.params.tolist(), "n_state": self.n_state}

    def law_inputs(self) -> dict[str, np.ndarray]:
        """The run-time inputs of the compiled law, by name."""
        return {"user": self.params, "pc": self.model.parameter_vector()}

    def law_key(self) -> str:
        """Register the law; the hash the generated glue names it by."""
        from mobman._io import atomic_write_text

        key = _law_key(self.law)
        _REGISTRY[key] = self.law
        fn = self.law.py_func
        path = _record_path(key)
        if not path.exists():
            atomic_write_text(path, json.dumps({"module": fn.__module__, "qualname": fn.__qualname__}))
        return key

    def __call__(self, t: float, q: np.ndarray, eta: np.ndarray, z: np.ndarray, ref: RefSample) -> ControlOutput:
        m = self.model
        q = np.ascontiguousarray(q, dtype=float)
        eta = np.ascontiguousarray(eta, dtype=float)
        mbar, cbar, gbar = m.reduced_dynamics(q, eta)
        bias = np.ascontiguousarray(cbar @ eta + gbar, dtype=float)
        J = np.ascontiguousarray(m.task_jacobian(q), dtype=float)
        Jd = np.ascontiguousarray(m.task_jacobian_dot(q, eta), dtype=float)
        pe = np.ascontiguousarray(m.ee_position(q), dtype=float)
        tau_bar, z_dot = np.zeros(m.n_eta), np.zeros(self.n_state)
        code = self.law(float(t), q, eta, np.ascontiguousarray(z, dtype=float), ref.packed(),
                        np.ascontiguousarray(mbar, dtype=float), bias, np.ascontiguousarray(gbar, dtype=float), J, Jd,
                        pe, self.params, tau_bar, z_dot)
        if code != 0:
            raise st.error_of(st.LAW_FAILED)
        zeros = np.zeros(m.n_eta)
        return ControlOutput(tau_bar, z_dot, zeros, zeros, _EMPTY, _EMPTY)
