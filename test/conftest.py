import importlib
import math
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
    if REQUIRE_ROS and report.skipped and not hasattr(report, "wasxfail"):   # xfail: kept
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
def dds_domain():
    """The session's DDS domain, with discovery on this machine only: set once, before any
    test makes an rclpy context (session fixtures come first)."""
    from support.dds import isolate
    return isolate()


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels():
    """Compile (or load) the numba kernels once, before any test: every solver option is a
    runtime flag of the same compiled functions, so this one warm-up covers all of them,
    and no test's timeout is spent compiling on a fresh machine."""
    from ros2_residual_ik import load_robot, warmup
    warmup(load_robot(config_path("seed_7dof")))


def rest_to_rest_time(d, v, a, j):
    """By hand: the time-optimal rest-to-rest move of |d| under |velocity| <= v,
    |acceleration| <= a and |jerk| <= j: the seven-phase S-curve, or one of its shorter
    forms when a limit is not reached. (Rest to rest, a synchronised multi-joint move
    lasts as long as its slowest joint's.)"""
    d = abs(d)
    if d == 0.0:
        return 0.0
    if v * j >= a * a:                     # a is reached on the way up to v
        t_acc = v / a + a / j              # from rest to v
        if d >= v * t_acc:
            return d / v + t_acc           # with a cruise at v
        # v is not reached: peak speed w with w^2 / a + w a / j = d, if a still is
        w = 0.5 * (-a * a / j + math.sqrt((a * a / j) ** 2 + 4 * a * d))
        if w >= a * a / j:
            return 2.0 * (w / a + a / j)
    else:                                  # v is reached before a: jerk up, then down
        t1 = math.sqrt(v / j)
        if d >= 2 * v * t1:
            return d / v + 2 * t1
    return 4.0 * (d / (2 * j)) ** (1 / 3)  # neither limit is reached


@pytest.fixture(scope="module")
def ros_context():
    """An rclpy context of the test module's own, shut down after the module."""
    rclpy = pytest.importorskip("rclpy")
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.fixture(scope="module")
def context(ros_context):
    """The rclpy context the node tests' fixtures take (``ros_context`` by that name)."""
    return ros_context
