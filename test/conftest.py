import importlib
import os
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
CONFIG = os.path.join(ROOT, "config")
SHIPPED = ["seed_7dof", "puma560", "ur5", "panda", "iiwa14"]
# CI sets RESIDUAL_IK_REQUIRE_ROS=1: there a missing rclpy or interface package, or any
# skipped test, is a failure. Locally the ROS tests skip when ROS is not installed.
REQUIRE_ROS = os.environ.get("RESIDUAL_IK_REQUIRE_ROS", "0") not in ("", "0")


def ros_import(module, reason=None):
    """Import a ROS module for a test: skip when it is missing, or fail under
    RESIDUAL_IK_REQUIRE_ROS=1."""
    if not REQUIRE_ROS:
        return pytest.importorskip(module, reason=reason)
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        pytest.fail(f"{module} cannot be imported and RESIDUAL_IK_REQUIRE_ROS is set: {exc}",
                    pytrace=False)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """Under RESIDUAL_IK_REQUIRE_ROS=1 a skipped test counts as failed: CI runs them all."""
    outcome = yield
    report = outcome.get_result()
    if REQUIRE_ROS and report.skipped:
        report.outcome = "failed"
        report.longrepr = f"skipped under RESIDUAL_IK_REQUIRE_ROS=1: {report.longrepr}"


def config_path(name):
    return os.path.join(CONFIG, f"{name}.yaml")


@pytest.fixture(scope="session")
def robots():
    from ros2_residual_ik import load_robot
    return {name: load_robot(config_path(name)) for name in SHIPPED}


def assert_solution(robot, q, target, tol=1e-5, position_only=False):
    """An IK answer is right when independent FK reaches the target and every limit holds."""
    from ros2_residual_ik.oracle import pose_errors
    q = np.asarray(q)
    pe, oe = pose_errors(target, robot.fk(q))
    assert pe <= tol, f"position error {pe:.3e} > {tol}"
    if not position_only:
        assert oe <= tol, f"orientation error {oe:.3e} > {tol}"
    assert_within_limits(robot, q)


def assert_within_limits(robot, q):
    lim = robot.limited
    assert np.all(q[lim] >= robot.lower[lim]), (q, robot.lower)
    assert np.all(q[lim] <= robot.upper[lim]), (q, robot.upper)
    assert np.all(q[~lim] > -np.pi - 1e-12) and np.all(q[~lim] <= np.pi + 1e-12)


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels():
    """Compile (or load) the numba kernels once, before any test: every solver option is a
    runtime flag of the same compiled functions, so this one warm-up covers all of them,
    and no test's timeout is spent compiling on a fresh machine."""
    from ros2_residual_ik import load_robot, warmup
    warmup(load_robot(config_path("seed_7dof")))
