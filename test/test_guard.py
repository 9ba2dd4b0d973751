"""The node's last guard (ros/guard.py) and the oracle functions it uses, without DDS:
the fast pose and angle are held to scipy's; the guard passes true answers and refuses
answers off the request's own pose, outside the limits, or with a bad trajectory."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from conftest import config_path

pytest.importorskip("rclpy")
from geometry_msgs.msg import Pose  # noqa: E402

from ros2_residual_ik import Solver, load_robot  # noqa: E402
from ros2_residual_ik.oracle import pose_errors, pose_matrix, pose_matrix_fast, rotation_angle  # noqa: E402
from ros2_residual_ik.ros.guard import AnswerRejected, check_answer, guard_frames, tolerances  # noqa: E402

ROBOT = load_robot(config_path("panda"))
scales = st.sampled_from([1.0, -3.0, 1e-300, 1e-320, 1e154, 1e300])
quaternions = st.tuples(*[st.floats(-1.0, 1.0)] * 4).filter(
    lambda q: max(abs(v) for v in q) > 1e-3)


@settings(max_examples=300, deadline=None)
@given(quaternions, scales)
def test_pose_matrix_scales_any_finite_quaternion_exactly(q, scale):
    raw = np.array(q) * scale
    T = pose_matrix([1.0, 2.0, 3.0], raw)
    unit = np.array(q) / np.linalg.norm(q)
    if abs(scale) >= 1e-300:   # denormals (1e-320) carry fewer digits than q
        assert np.allclose(T[:3, :3], Rotation.from_quat(unit).as_matrix(), atol=1e-12)
    assert np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-12)
    assert np.allclose(pose_matrix_fast([1.0, 2.0, 3.0], raw), T, atol=1e-12)


@pytest.mark.parametrize("q", [[0, 0, 0, 0], [math.nan, 0, 0, 1], [0, math.inf, 0, 1]])
def test_pose_matrix_refuses_what_is_not_a_rotation(q):
    for make in (pose_matrix, pose_matrix_fast):
        with pytest.raises(ValueError):
            make([0.0, 0.0, 0.0], q)


@settings(max_examples=300, deadline=None)
@given(st.tuples(*[st.floats(-1.0, 1.0)] * 3).filter(lambda v: np.linalg.norm(v) > 1e-3),
       st.sampled_from([0.0, 1e-12, 1e-8, 1e-5, 0.3, 2.0, math.pi - 1e-7, math.pi]),
       quaternions)
def test_rotation_angle_is_scipys_from_zero_to_pi(axis, angle, q):
    R0 = Rotation.from_quat(q).as_matrix()
    axis = np.array(axis) / np.linalg.norm(axis)
    R1 = R0 @ Rotation.from_rotvec(axis * angle).as_matrix()
    T0, T1 = np.eye(4), np.eye(4)
    T0[:3, :3], T1[:3, :3] = R0, R1
    assert rotation_angle(R0, R1) == pytest.approx(pose_errors(T0, T1)[1], abs=1e-12)
    assert rotation_angle(R0, R1) == pytest.approx(angle, abs=1e-12)


def pose_of(T):
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in T[:3, 3])
    x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = \
        float(x), float(y), float(z), float(w)
    return pose


@pytest.fixture(scope="module")
def solver():
    return Solver(ROBOT, tolerance=1e-5)


def test_the_guard_passes_a_true_answer_and_refuses_a_wrong_one(solver):
    q = ROBOT.random_q(np.random.default_rng(4))
    T = ROBOT.fk(q)
    check_answer(ROBOT, solver.settings, pose_of(T), np.eye(4), q)
    with pytest.raises(AnswerRejected, match="request's own pose"):
        check_answer(ROBOT, solver.settings, pose_of(T), np.eye(4), q + 1e-3)
    shifted = T.copy()
    shifted[2, 3] += 2e-5                      # 2x the tolerance
    with pytest.raises(AnswerRejected, match="position error"):
        check_answer(ROBOT, solver.settings, pose_of(shifted), np.eye(4), q)
    # position-only answers ignore the orientation
    turned = T.copy()
    turned[:3, :3] = T[:3, :3] @ Rotation.from_rotvec([0, 0, 0.5]).as_matrix()
    check_answer(ROBOT, solver.with_options(position_only=True).settings, pose_of(turned),
                 np.eye(4), q)
    with pytest.raises(AnswerRejected):
        check_answer(ROBOT, solver.settings, pose_of(turned), np.eye(4), q)


def test_the_guard_places_the_pose_by_its_frame(solver):
    frames = guard_frames(["table"], [0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    q = ROBOT.random_q(np.random.default_rng(5))
    T = ROBOT.fk(q)
    in_table = T.copy()
    in_table[0, 3] -= 0.5
    check_answer(ROBOT, solver.settings, pose_of(in_table), frames["table"], q)
    with pytest.raises(AnswerRejected):
        check_answer(ROBOT, solver.settings, pose_of(T), frames["table"], q)


def test_the_guard_refuses_limits_and_bad_trajectories(solver):
    q = ROBOT.mid.copy()
    T = ROBOT.fk(q)
    outside = q.copy()
    outside[3] = ROBOT.upper[3] + 1e-4
    with pytest.raises(AnswerRejected, match="limit"):
        check_answer(ROBOT, solver.settings, pose_of(ROBOT.fk(outside)), np.eye(4), outside)
    path = np.linspace(q - 0.1, q, 20)
    check_answer(ROBOT, solver.settings, pose_of(T), np.eye(4), q, path)
    bad = path.copy()
    bad[5, 3] = ROBOT.upper[3] + 1e-6
    with pytest.raises(AnswerRejected, match="trajectory point"):
        check_answer(ROBOT, solver.settings, pose_of(T), np.eye(4), q, bad)
    bad = path.copy()
    bad[7, 0] = math.nan
    with pytest.raises(AnswerRejected, match="NaN"):
        check_answer(ROBOT, solver.settings, pose_of(T), np.eye(4), q, bad)
    with pytest.raises(AnswerRejected, match="does not end"):
        check_answer(ROBOT, solver.settings, pose_of(T), np.eye(4), q, path[:-1])
    with pytest.raises(AnswerRejected, match="shape"):
        check_answer(ROBOT, solver.settings, pose_of(T), np.eye(4), q, path[:, :3])


def test_tolerances_follow_the_solver_settings():
    assert tolerances(Solver(ROBOT, tolerance=1e-4).settings) == (1e-4, 1e-4)
    assert tolerances(Solver(ROBOT, position_only=True).settings) == (1e-5, None)
    axes = Solver(ROBOT, tolerances=(1e-3, 1e-3, 1e-3, 0.01, 0.01, math.inf)).settings
    position, rotation = tolerances(axes)
    assert position == pytest.approx(math.sqrt(3) * 1e-3) and rotation is None
    weighted = Solver(ROBOT, tolerances=(1e-3,) * 6, weights=(1, 1, 0, 1, 1, 1)).settings
    assert tolerances(weighted)[0] == math.inf


def test_the_guard_refuses_knots_above_the_rate_limits(solver):
    q = ROBOT.mid.copy()
    T = ROBOT.fk(q)
    path = np.linspace(q - 0.1, q, 20)
    v = np.zeros_like(path)
    a = np.zeros_like(path)
    check_answer(ROBOT, solver.settings, pose_of(T), np.eye(4), q, path, None, v, a)
    v[4, 2] = ROBOT.max_velocity[2] * (1 + 1e-7)       # within Ruckig's precision
    check_answer(ROBOT, solver.settings, pose_of(T), np.eye(4), q, path, None, v, a)
    v[4, 2] = ROBOT.max_velocity[2] * 1.01
    with pytest.raises(AnswerRejected, match="velocity"):
        check_answer(ROBOT, solver.settings, pose_of(T), np.eye(4), q, path, None, v, a)
    v[4, 2] = 0.0
    a[9, 6] = -ROBOT.max_acceleration[6] * 1.01
    with pytest.raises(AnswerRejected, match="acceleration"):
        check_answer(ROBOT, solver.settings, pose_of(T), np.eye(4), q, path, None, v, a)
    a[9, 6] = math.inf
    with pytest.raises(AnswerRejected, match="not finite"):
        check_answer(ROBOT, solver.settings, pose_of(T), np.eye(4), q, path, None, v, a)
