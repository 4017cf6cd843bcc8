"""Old import paths of modules that moved, kept for one release (0.2) with a DeprecationWarning.

:data:`MOVED` maps each old dotted name to its new home. A finder at the front of
``sys.meta_path`` answers for the old names only: importing one imports the new module,
warns once per old name, and binds the old name to the very same module object (so
``mobman.robot.RobotSpec is mobman.robots.spec.RobotSpec``). Everything else is left to
Python's own finders. Remove this module, and its import in ``mobman/__init__.py``, in 0.3.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings
from types import ModuleType

__all__ = ["MOVED", "REMOVED_IN", "install"]

REMOVED_IN = "0.3"
"""The release that drops the old paths."""

MOVED: dict[str, str] = {
    "mobman.cli_bench": "mobman.cli.bench",
    "mobman.cli_identify": "mobman.cli.identify",
    "mobman.cli_robot": "mobman.cli.robot",
    "mobman.cli_run": "mobman.cli.run",
    "mobman.cli_sweep": "mobman.cli.sweep",
    "mobman.cli_view": "mobman.cli.view",
    "mobman.robot": "mobman.robots.spec",
    "mobman.urdf_import": "mobman.robots.urdf_import",
    "mobman._urdf_xml": "mobman.robots._urdf_xml",
    "mobman.compare": "mobman.metrics.compare",
    "mobman.verdict": "mobman.metrics.verdict",
    "mobman.feasibility": "mobman.model.feasibility",
    "mobman.jit": "mobman.numerics.jit",
    "mobman.linalg": "mobman.numerics.linalg",
    "mobman.status": "mobman.numerics.status",
    "mobman.fast.stiff": "mobman.sim.integrators.rosenbrock",
    "mobman.fast.stiff_drive": "mobman.sim.integrators.drive",
}
"""Old dotted module name -> new dotted module name."""


def _stacklevel() -> int:
    """The ``warnings.warn`` stack level of the first frame outside the import machinery."""
    frame, level = sys._getframe(2), 2
    while frame is not None and (frame.f_code.co_filename.startswith("<frozen importlib")
                                 or frame.f_code.co_filename == __file__):
        frame, level = frame.f_back, level + 1
    return level


class _AliasLoader(importlib.abc.Loader):
    """Loads an old name as the module that now holds its code."""

    def __init__(self, new: str) -> None:
        self.new = new
        self._spec: importlib.machinery.ModuleSpec | None = None

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        warnings.warn(f"{spec.name} moved to {self.new}; the old path goes in mobman {REMOVED_IN}",
                      DeprecationWarning, stacklevel=_stacklevel())
        module = importlib.import_module(self.new)
        self._spec = module.__spec__
        return module

    def exec_module(self, module: ModuleType) -> None:
        module.__spec__ = self._spec        # the import system set the alias's spec; keep the module's own


class _MovedFinder(importlib.abc.MetaPathFinder):
    """Finds the old names of :data:`MOVED`, and nothing else."""

    def find_spec(self, fullname: str, path, target=None) -> importlib.machinery.ModuleSpec | None:
        new = MOVED.get(fullname)
        if new is None:
            return None
        return importlib.machinery.ModuleSpec(fullname, _AliasLoader(new))


def install() -> None:
    """Put the finder at the front of ``sys.meta_path`` (once)."""
    if not any(isinstance(f, _MovedFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, _MovedFinder())
