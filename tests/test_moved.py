"""Old module paths (0.1) keep working until 0.3 with a DeprecationWarning; the root stays small."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import pytest

import mobman
from mobman._moved import MOVED

PACKAGE = Path(mobman.__file__).resolve().parent


@pytest.mark.parametrize("old", sorted(MOVED))
def test_an_old_path_is_the_new_module_with_a_warning(old):
    new = importlib.import_module(MOVED[old])
    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=rf"^{old.replace('.', '[.]')} moved to {MOVED[old]}"):
        alias = importlib.import_module(old)
    assert alias is new
    assert new.__spec__.name == MOVED[old]          # the module keeps its own spec


def test_old_from_imports_give_the_same_objects():
    with pytest.warns(DeprecationWarning):
        sys.modules.pop("mobman.robot", None)
        from mobman.robot import RobotSpec
    assert RobotSpec is mobman.RobotSpec


def test_new_paths_and_the_public_api_import_without_a_warning():
    code = ("import warnings; warnings.simplefilter('error');"
            "import mobman, mobman.cli, mobman.robots, mobman.metrics, mobman.numerics.jit, mobman.sim;"
            "from mobman import Model, RobotSpec, DiffDriveBase, Link, robots;"
            "robots.thesis_5dof(); robots.get('thesis_5dof')")
    import subprocess

    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_an_unknown_name_is_still_an_import_error():
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("mobman.no_such_module")


def test_the_package_root_holds_at_most_six_modules():
    modules = sorted(p.name for p in PACKAGE.glob("*.py") if p.name not in ("__init__.py", "__main__.py"))
    assert len(modules) <= 6, modules
