"""The ``mobman`` command: one module per command group (run, bench, sweep, view, robot, identify).

``main`` is the console script's entry point (``mobman = "mobman.cli:main"``).
"""
from mobman.cli.common import CLIError as CLIError
from mobman.cli.main import build_parser as build_parser, main as main

__all__ = ["main", "build_parser", "CLIError"]
