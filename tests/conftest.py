"""Shared test fixtures."""

from __future__ import annotations

import logging

import pytest

from mobman.robots.spec import DiffDriveBase, Link, RobotSpec


def three_link_robot() -> RobotSpec:
    """A deliberately irregular 3-link mobile manipulator.

    Mount offset with a non-zero rotation, joint axes z, y and x, non-zero joint origin
    rotations, off-axis CoMs, non-diagonal inertia tensors, the base CoM away from the
    axle midpoint and a non-zero wheel spin inertia. Importable as a plain function
    (``from conftest import three_link_robot``) and available as the pytest fixture
    ``three_link_robot``.
    """
    base = DiffDriveBase(wheel_radius=0.15, half_track=0.25, mass=20.0, yaw_inertia=1.5,
                         com=(-0.1, 0.05, 0.2), wheel_inertia=0.02)
    link1 = Link(name="shoulder", mass=4.0, com=(0.02, -0.01, 0.15),
                 inertia=((0.05, 0.004, -0.003), (0.004, 0.06, 0.002), (-0.003, 0.002, 0.03)),
                 origin_xyz=(0.0, 0.0, 0.05), origin_rpy=(0.05, 0.1, -0.15), axis=(0.0, 0.0, 1.0))
    link2 = Link(name="upper_arm", mass=2.5, com=(0.2, 0.03, -0.02),
                 inertia=((0.02, -0.003, 0.001), (-0.003, 0.025, 0.004), (0.001, 0.004, 0.012)),
                 origin_xyz=(0.05, 0.02, 0.3), origin_rpy=(0.2, 0.0, 0.1), axis=(0.0, 1.0, 0.0))
    link3 = Link(name="forearm", mass=1.2, com=(0.15, -0.02, 0.01),
                 inertia=((0.008, 0.001, 0.0015), (0.001, 0.006, -0.0007), (0.0015, -0.0007, 0.009)),
                 origin_xyz=(0.4, 0.0, -0.03), origin_rpy=(0.0, 0.3, -0.2), axis=(1.0, 0.0, 0.0))
    return RobotSpec(name="three_link", base=base, links=(link1, link2, link3),
                     mount_xyz=(0.3, 0.1, 0.4), mount_rpy=(0.1, -0.2, 0.3),
                     ee_xyz=(0.3, 0.02, -0.05), gravity=9.81)


#: The longest files (cold cache, two workers), longest first: under ``--dist loadfile
#: --no-loadscope-reorder`` (pyproject.toml) the workers take whole files in collection order,
#: so these start first and the many short files fill in at the end (xdist's default order, by
#: number of tests, left the fuzz's 3 tests for last). Files not named keep their order.
LONGEST_FIRST = ("test_fast.py", "test_user_guide.py", "test_fuzz.py", "test_traction.py", "test_sweep.py",
                 "test_budget.py", "test_interface.py", "test_kinematic.py", "test_composite.py",
                 "test_mujoco_plant.py", "test_user_law.py", "test_anti_windup.py", "test_report.py", "test_cli.py",
                 "test_wholebody.py")


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))   # stable: within a file, as written


@pytest.fixture(scope="session")
def _session_logger_levels() -> dict:
    return {name: logging.getLogger(name).level for name in (None, "mobman", "numba")}


@pytest.fixture(autouse=True)
def _logger_levels(_session_logger_levels):
    """Every test runs with the root, mobman and numba loggers at the levels the session
    started with: ``mobman --quiet`` (cli.main) sets the root logger to ERROR and a serial
    sweep (sweep.run_task) sets mobman's and numba's, in this process and for good (a
    module-scoped sweep fixture before the test's own fixtures), which hid the driver's
    warnings from test_driver when it ran after test_cli or test_sweep in a worker."""
    def reset() -> None:
        for name, level in _session_logger_levels.items():
            logging.getLogger(name).setLevel(level)

    reset()
    yield
    reset()


@pytest.fixture(name="three_link_robot")
def _three_link_robot_fixture() -> RobotSpec:
    return three_link_robot()
