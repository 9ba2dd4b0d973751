"""Trajectory timing (Ruckig), the controller's spline, and Cartesian interpolation (no
ROS). Motions are checked by evaluating them densely, as the controller would."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from ruckig import InputParameter, Ruckig
from ruckig import Trajectory as RuckigTrajectory

from ros2_residual_ik.model.transforms import matrix_to_quaternion, quaternion_to_matrix, slerp
from ros2_residual_ik.motion.trajectory import (
    MotionLimits,
    MotionState,
    TrajectoryError,
    brake_motion,
    cartesian_waypoints,
    interpolate_pose,
    joint_motion,
    path_motion,
    pose_distance,
    quintic,
    sample_times,
)

LIMITS = MotionLimits.of(7, [2.0, 2.0, 2.0, 2.0, 10.0, 10.0, 10.0],
                         [10.0, 10.0, 10.0, 10.0, 25.0, 25.0, 25.0],
                         [200.0, 200.0, 200.0, 200.0, 500.0, 500.0, 500.0])
SLACK = 1.01


def dense(traj, step=5e-4):
    """States every ``step`` through the controller's spline between the knots."""
    return [traj.at(t) for t in np.arange(0.0, traj.duration + step, step)]


def assert_within(traj, limits, step=5e-4):
    step = max(step, traj.duration / 4000)
    states = dense(traj, step)
    V = np.array([s.velocity for s in states])
    A = np.array([s.acceleration for s in states])
    assert np.all(np.abs(V) <= limits.velocity * SLACK)
    assert np.all(np.abs(A) <= limits.acceleration * SLACK)
    jerk = np.abs(np.diff(A, axis=0)) / step
    assert np.all(jerk <= limits.jerk * SLACK), np.max(jerk / limits.jerk)


def reference(start, goal, limits):
    """Ruckig's own evaluation of the same motion (the oracle for the knots)."""
    n = len(goal)
    inp = InputParameter(n)
    inp.current_position, inp.current_velocity = list(start.position), list(start.velocity)
    inp.current_acceleration, inp.target_position = list(start.acceleration), list(goal)
    inp.max_velocity, inp.max_acceleration = list(limits.velocity), list(limits.acceleration)
    inp.max_jerk = list(limits.jerk)
    out = RuckigTrajectory(n)
    Ruckig(n).calculate(inp, out)
    return out


def test_quintic_reproduces_a_cubic_exactly():
    P = lambda t: 1 + 2 * t + 3 * t ** 2 + 4 * t ** 3   # noqa: E731
    V = lambda t: 2 + 6 * t + 12 * t ** 2                # noqa: E731
    A = lambda t: 6 + 24 * t                             # noqa: E731
    h = 0.7
    for tau in (0.0, 0.1, 0.35, 0.6, 0.7):
        p, v, a = quintic(h, P(0), V(0), A(0), P(h), V(h), A(h), tau)
        assert (p, v, a) == pytest.approx((P(tau), V(tau), A(tau)), abs=1e-12)


def test_sample_times():
    np.testing.assert_allclose(sample_times(0.035, 0.01), [0, 0.01, 0.02, 0.03, 0.035])
    np.testing.assert_allclose(sample_times(0.03, 0.01), [0, 0.01, 0.02, 0.03])
    t = sample_times(0.03 + 1e-9, 0.01)
    assert np.all(np.diff(t) > 1e-6) and t[-1] == 0.03 + 1e-9
    np.testing.assert_array_equal(sample_times(0.0, 0.01), [0.0])
    with pytest.raises(ValueError):
        sample_times(1.0, 0.0)


finite = st.floats(-3.0, 3.0, allow_nan=False)
speeds = st.floats(-1.5, 1.5, allow_nan=False)


@settings(max_examples=30, deadline=None)
@given(q0=st.lists(finite, min_size=7, max_size=7), q1=st.lists(finite, min_size=7, max_size=7),
       v0=st.lists(speeds, min_size=7, max_size=7), a0=st.lists(speeds, min_size=7, max_size=7))
def test_joint_motion_from_any_state_is_ruckigs_profile_within_the_limits(q0, q1, v0, a0):
    start = MotionState(np.array(q0), np.array(v0), 5 * np.array(a0))
    goal = np.array(q1)
    traj = joint_motion(start, goal, LIMITS)
    # It starts on the given state and ends at rest on the goal.
    np.testing.assert_allclose(traj.positions[0], start.position, atol=1e-12)
    np.testing.assert_allclose(traj.velocities[0], start.velocity, atol=1e-12)
    np.testing.assert_allclose(traj.accelerations[0], start.acceleration, atol=1e-9)
    np.testing.assert_allclose(traj.positions[-1], goal, atol=1e-8)
    assert np.all(traj.velocities[-1] == 0) and np.all(traj.accelerations[-1] == 0)
    assert np.all(np.diff(traj.times) > 0)
    # Knots at the phase boundaries: the controller's quintics are Ruckig's cubics.
    ruckig = reference(start, goal, LIMITS)
    assert traj.duration == pytest.approx(ruckig.duration, abs=1e-9)   # on whole ns
    for t in np.linspace(0.0, traj.duration, 200):
        np.testing.assert_allclose(traj.at(t).position, ruckig.at_time(t)[0], atol=1e-9)
    assert_within(traj, LIMITS, step=1e-3)


def test_knots_beat_samples_at_reproducing_the_profile():
    """The two message forms: phase boundaries (exact, few points) and samples every 10 ms
    (the controller's quintic strays from Ruckig's profile between samples)."""
    start = MotionState.at_rest(np.zeros(7))
    goal = np.array([1.0, -0.5, 0.3, 0.8, -2.0, 1.0, 0.2])
    traj = joint_motion(start, goal, LIMITS)
    sampled = traj.sampled(0.01)
    ruckig = reference(start, goal, LIMITS)
    t = np.linspace(0.0, traj.duration, 3000)
    exact = max(np.max(np.abs(traj.at(x).position - ruckig.at_time(x)[0])) for x in t)
    loose = max(np.max(np.abs(sampled.at(x).position - ruckig.at_time(x)[0])) for x in t)
    assert exact <= 1e-9 < loose
    assert len(traj) < len(sampled)


def test_joint_motion_is_synchronised():
    traj = joint_motion(MotionState.at_rest(np.zeros(3)), [1.0, 0.1, -0.5],
                        MotionLimits.of(3, 1.0, 2.0, 10.0))
    # Every moving joint is still moving just before the end.
    assert np.all(np.abs(traj.at(traj.duration - 1e-3).velocity) > 0)


def test_no_motion_is_one_knot():
    q = np.array([0.3, -0.1])
    traj = joint_motion(MotionState.at_rest(q), q, MotionLimits.of(2, 1, 1, 1))
    assert len(traj) == 1 and traj.duration == 0.0


def test_bad_limits_and_states_are_refused():
    for bad in ((0.0, 1.0, 1.0), (1.0, np.nan, 1.0), (1.0, 1.0, -1.0)):
        with pytest.raises(TrajectoryError):
            MotionLimits.of(1, *bad)
    with pytest.raises(TrajectoryError):
        joint_motion(MotionState.at_rest([0.0, 1.0]), [1.0], MotionLimits.of(1, 1, 1, 1))
    with pytest.raises(TrajectoryError):
        joint_motion(MotionState.at_rest([np.nan]), [1.0], MotionLimits.of(1, 1, 1, 1))


def test_brake_motion_stops_within_the_limits():
    start = MotionState(np.zeros(7), np.array([1.5, -1.0, 0, 0, 5.0, 0, 0]),
                        np.array([5.0, 0, 0, 0, -10.0, 0, 0]))
    traj = brake_motion(start, LIMITS)
    assert np.all(traj.velocities[-1] == 0)
    assert_within(traj, LIMITS)


def test_window_and_then_keep_the_motion():
    traj = joint_motion(MotionState.at_rest(np.zeros(7)), np.full(7, 0.5), LIMITS)
    part = traj.window(0.05, 0.12)
    assert part.duration == pytest.approx(0.07)
    for t in np.linspace(0.0, 0.07, 50):
        np.testing.assert_allclose(part.at(t).position, traj.at(0.05 + t).position,
                                   atol=1e-12)
    rest = traj.window(0.12, traj.duration)
    joined = part.then(rest)
    for t in np.linspace(0.0, joined.duration, 200):
        np.testing.assert_allclose(joined.at(t).acceleration,
                                   traj.at(0.05 + t).acceleration, atol=1e-9)


def test_path_motion_follows_the_waypoints_within_the_limits():
    W = np.array([[0.0, 0.0], [0.5, 0.1], [1.0, 0.3], [1.2, 0.3]])
    limits = MotionLimits.of(2, [1.0, 0.5], [2.0, 1.0], [10.0, 10.0])
    traj = path_motion(W, limits, 0.005)
    np.testing.assert_array_equal(traj.positions[0], W[0])
    np.testing.assert_array_equal(traj.positions[-1], W[-1])
    assert np.all(traj.velocities[-1] == 0)
    assert_within(traj, limits)
    # It passes through every waypoint (the spline interpolates them) ...
    states = dense(traj, 1e-4)
    path = np.array([s.position for s in states])
    for w in W:
        assert np.min(np.linalg.norm(path - w, axis=1)) < 2e-3
    # ... without stopping at the inner ones.
    mid = traj.at(0.5 * traj.duration)
    assert np.max(np.abs(mid.velocity)) > 0.1


def test_path_motion_two_waypoints_is_a_straight_move():
    q0, q1 = np.zeros(7), np.array([0.5, 0.2, -0.3, 0.0, 1.0, 0.0, 0.1])
    traj = path_motion(np.vstack([q0, q1]), LIMITS, 0.01)
    lam = traj.positions[:, 0] / q1[0]
    np.testing.assert_allclose(traj.positions, np.outer(lam, q1), atol=1e-12)
    assert_within(traj, LIMITS)


def test_path_motion_repeated_waypoints():
    W = np.array([[0.0], [0.0], [1.0], [1.0]])
    traj = path_motion(W, MotionLimits.of(1, 1, 1, 10), 0.01)
    np.testing.assert_array_equal(traj.positions[-1], [1.0])
    assert len(path_motion(np.zeros((3, 2)), MotionLimits.of(2, 1, 1, 1))) == 1


@settings(max_examples=25, deadline=None)
@given(steps=st.lists(st.lists(st.floats(-0.05, 0.05), min_size=3, max_size=3),
                      min_size=1, max_size=20))
def test_path_motion_properties(steps):
    W = np.vstack([np.zeros(3), np.cumsum(np.array(steps), axis=0)])
    limits = MotionLimits.of(3, [1.0, 2.0, 0.5], [3.0, 1.0, 2.0], [30.0, 10.0, 20.0])
    traj = path_motion(W, limits, 0.01)
    if len(traj) == 1:
        return
    assert np.all(np.diff(traj.times) > 0)
    np.testing.assert_array_equal(traj.positions[-1], W[-1])
    assert_within(traj, limits, step=1e-3)


def rot(axis, angle):
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    q = np.append(axis * np.sin(angle / 2), np.cos(angle / 2))
    return quaternion_to_matrix(q)


def pose(R, p):
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


@settings(max_examples=100, deadline=None)
@given(q=st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(
    lambda v: np.linalg.norm(v) > 1e-3))
def test_quaternion_round_trip(q):
    q = np.array(q) / np.linalg.norm(q)
    R = quaternion_to_matrix(q)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    back = matrix_to_quaternion(R)
    assert min(np.linalg.norm(back - q), np.linalg.norm(back + q)) < 1e-9


def test_interpolate_pose():
    T0 = pose(np.eye(3), [0, 0, 0])
    T1 = pose(rot([0, 0, 1], 1.0), [1.0, 2.0, -1.0])
    np.testing.assert_allclose(interpolate_pose(T0, T1, 0.0), T0, atol=1e-12)
    np.testing.assert_allclose(interpolate_pose(T0, T1, 1.0), T1, atol=1e-12)
    mid = interpolate_pose(T0, T1, 0.5)
    np.testing.assert_allclose(mid[:3, 3], [0.5, 1.0, -0.5])
    np.testing.assert_allclose(mid[:3, :3], rot([0, 0, 1], 0.5), atol=1e-12)
    # Shorter arc even when the quaternions have opposite signs.
    q0 = matrix_to_quaternion(rot([1, 0, 0], 0.2))
    q1 = -matrix_to_quaternion(rot([1, 0, 0], 0.4))
    np.testing.assert_allclose(quaternion_to_matrix(slerp(q0, q1, 0.5)),
                               rot([1, 0, 0], 0.3), atol=1e-12)


def test_cartesian_waypoints_spacing():
    T0 = pose(np.eye(3), [0, 0, 0])
    T1 = pose(rot([0, 1, 0], 0.9), [0.3, 0.0, 0.4])
    poses = cartesian_waypoints(T0, T1, max_step=0.01, max_angle_step=0.05)
    assert len(poses) == 50  # 0.5 m at 1 cm
    np.testing.assert_array_equal(poses[-1], T1)
    prev = T0
    for T in poses:
        dp, dr = pose_distance(prev, T)
        assert dp <= 0.01 + 1e-9 and dr <= 0.05 + 1e-9
        # On the straight line between the two positions.
        assert np.linalg.norm(np.cross(T[:3, 3], T1[:3, 3])) < 1e-9
        prev = T
    with pytest.raises(ValueError):
        cartesian_waypoints(T0, T1, 1e-6, 0.05, max_waypoints=100)
    assert len(cartesian_waypoints(T0, T0, 0.01, 0.05)) == 1


def test_inside_a_microsecond_segment_the_state_is_the_cubic_not_float_noise():
    """Ruckig's short phases make knots ~1 us apart. Read by the quintic, the positions'
    float error (~1e-16 of ~1 rad) over h = 2 us became ~1e-2 of acceleration, and a
    motion planned from such a state started above the limit (test_fuzz found it at 5e-5
    over). Inside a segment that short the state is the constant-jerk cubic of the knots."""
    from ros2_residual_ik.motion.trajectory import TINY_SEGMENT, Trajectory
    h = 2e-6
    p0, v0, a0, j = 1.234567890123, 0.8, 14.99, 7500.0

    def cubic(t):
        return (p0 + v0 * t + a0 * t * t / 2 + j * t ** 3 / 6, v0 + a0 * t + j * t * t / 2,
                a0 + j * t)
    assert h < TINY_SEGMENT
    ends = [cubic(0.0), cubic(h)]
    traj = Trajectory(np.array([0.0, h]), np.array([[e[0]] for e in ends]),
                      np.array([[e[1]] for e in ends]), np.array([[e[2]] for e in ends]))
    for tau in np.linspace(0.0, h, 41)[1:-1]:
        state = traj.at(float(tau))
        p, v, a = cubic(tau)
        assert abs(state.acceleration[0] - a) < 1e-9
        assert abs(state.velocity[0] - v) < 1e-12
        assert abs(state.position[0] - p) < 1e-12
        assert min(ends[0][2], ends[1][2]) - 1e-12 <= state.acceleration[0] \
            <= max(ends[0][2], ends[1][2]) + 1e-12
