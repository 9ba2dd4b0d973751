"""The residual_ik node with real rclpy and real DDS on loopback (no mocks).

The node under test spins on a SingleThreadedExecutor in a background thread, as main()
runs it; the test client is a second node on its own executor thread, talking to it
through DDS. Two tests start the node as a subprocess (`python -m ros2_residual_ik.ros.node`).
"""
import signal
import threading
import time

import numpy as np
import pytest

from support.node import (
    CONFIG,
    Q_HOME,
    TABLE,
    C,
    Harness,
    SolveIK,
    assert_good_solution,
    check_controller_rules,
    goal,
    pose_errors,
    pose_msg,
    rclpy,
    request_for,
    wait_for,
)

# support.node skips (or fails) the module before the ROS imports below
# isort: split
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from bench.harness import NodeProcess
from ros2_residual_ik import load_robot
from ros2_residual_ik.model.config import read_parameter_file
from ros2_residual_ik.motion.jtc_model import JointTrajectoryControllerModel, Message
from ros2_residual_ik.motion.trajectory import Trajectory


@pytest.fixture(scope="module")
def ik(context):
    h = Harness(context, cli_args=["--ros-args", "--params-file", CONFIG],
                parameter_overrides=[
                    Parameter("fixed_frames.names", value=["table"]),
                    Parameter("fixed_frames.poses", value=TABLE),
                ])
    yield h
    h.close()


def assert_nothing_more_published(ik, before):
    """The negative check without a fixed sleep: a good request publishes a marker
    trajectory, and once the marker is in, it must be the only trajectory since
    ``before``. joint_trajectory is reliable and ordered, so anything published earlier,
    for a refused request, would have arrived first."""
    T = goal(ik.robot)
    res = ik.call(request_for(T, seed=Q_HOME, publish_trajectory=True))
    assert_good_solution(ik.robot, res, T)
    marker = list(res.trajectory.points[-1].positions)

    def marker_in():
        with ik.traj_lock:
            return any(list(m.points[-1].positions) == marker
                       for _, m in ik.trajectories[before:])
    assert wait_for(marker_in, 10.0), "the marker trajectory did not arrive"
    assert ik.traj_count() == before + 1


# -- service -------------------------------------------------------------------------------

def test_service_solves_from_the_current_state(ik):
    robot = ik.robot
    # A partial message, then the rest: the node merges them.
    ik.hold_state(Q_HOME)
    ik.publish_state(Q_HOME[:3] + 0.01, names=robot.joint_names[:3])
    assert wait_for(lambda: np.allclose(ik.node.joint_states.snapshot()[0][:3],
                                        Q_HOME[:3] + 0.01))
    ik.hold_state(Q_HOME)
    T = goal(robot)
    res = ik.call(request_for(T))
    assert_good_solution(robot, res, T)
    assert len(res.trajectory.points) == 0  # not asked for
    # mode "distance" from this state, position-only, explicit timeout: all fine too.
    res = ik.call(request_for(T, mode="distance", timeout=0.02))
    assert_good_solution(robot, res, T)
    res = ik.call(request_for(T, position_only=True))
    assert res.success and np.linalg.norm(
        robot.fk(np.array(res.solution.position))[:3, 3] - T[:3, 3]) < 1e-4


def test_seed_by_name_in_any_order(ik):
    robot = ik.robot
    T = goal(robot)
    names = robot.joint_names[::-1]
    seed = Q_HOME[::-1]
    res = ik.call(request_for(T, seed=seed, names=names))
    assert_good_solution(robot, res, T)
    res = ik.call(request_for(T, seed=Q_HOME))  # unnamed: robot order
    assert_good_solution(robot, res, T)


def test_fixed_frame_and_non_unit_quaternion(ik):
    robot = ik.robot
    T = goal(robot)
    T_table = T.copy()
    T_table[0, 3] -= 0.5  # the table frame sits at x = 0.5 in base_link
    res = ik.call(request_for(T_table, frame="table", seed=Q_HOME))
    assert_good_solution(robot, res, T)
    req = request_for(T, seed=Q_HOME)
    o = req.target.pose.orientation
    o.x, o.y, o.z, o.w = 2 * o.x, 2 * o.y, 2 * o.z, 2 * o.w
    res = ik.call(req)
    assert_good_solution(robot, res, T)
    assert "normalised" in res.message
    res = ik.call(request_for(T, frame="", seed=Q_HOME))  # empty frame = base frame
    assert_good_solution(robot, res, T)


def _nan_position(req):
    req.target.pose.position.x = float("nan")


def _inf_orientation(req):
    req.target.pose.orientation.w = float("inf")


def _zero_quaternion(req):
    o = req.target.pose.orientation
    o.x = o.y = o.z = o.w = 0.0


def _unknown_frame(req):
    req.target.header.frame_id = "camera_link"


def _unknown_seed_joint(req):
    req.seed.name = ["joint1", "joint2", "joint3", "joint4", "joint5", "joint6", "wrist9"]


def _missing_seed_joint(req):
    req.seed.name = ["joint1", "joint2", "joint3", "joint4", "joint5", "joint6"]
    req.seed.position = req.seed.position[:6]


def _short_unnamed_seed(req):
    req.seed.name = []
    req.seed.position = [0.0, 0.1]


def _nan_seed(req):
    req.seed.position = [float("nan")] + list(req.seed.position[1:])


def _seed_outside_limits(req):
    req.seed.position = [10.0] + list(req.seed.position[1:])


def _negative_timeout(req):
    req.timeout = -1.0


def _nan_timeout(req):
    req.timeout = float("nan")


def _huge_timeout(req):
    req.timeout = 1e6


def _bad_mode(req):
    req.mode = "fastest"


def _objective_mode_without_objective(req):
    req.mode = "objective"


BAD_REQUESTS = [
    (_nan_position, C.INVALID_GOAL_CONSTRAINTS, "NaN"),
    (_inf_orientation, C.INVALID_GOAL_CONSTRAINTS, "NaN or inf"),
    (_zero_quaternion, C.INVALID_GOAL_CONSTRAINTS, "zero quaternion"),
    (_unknown_frame, C.FRAME_TRANSFORM_FAILURE, "camera_link"),
    (_unknown_seed_joint, C.INVALID_ROBOT_STATE, "wrist9"),
    (_missing_seed_joint, C.INVALID_ROBOT_STATE, "joint7"),
    (_short_unnamed_seed, C.INVALID_ROBOT_STATE, "unnamed"),
    (_nan_seed, C.INVALID_ROBOT_STATE, "NaN"),
    (_seed_outside_limits, C.INVALID_ROBOT_STATE, "limits"),
    (_negative_timeout, C.INVALID_GOAL_CONSTRAINTS, "timeout"),
    (_nan_timeout, C.INVALID_GOAL_CONSTRAINTS, "timeout"),
    (_huge_timeout, C.INVALID_GOAL_CONSTRAINTS, "timeout"),
    (_bad_mode, C.INVALID_GOAL_CONSTRAINTS, "fastest"),
    (_objective_mode_without_objective, C.INVALID_GOAL_CONSTRAINTS, "objective"),
]


@pytest.mark.parametrize("spoil, code, text", BAD_REQUESTS,
                         ids=[b[0].__name__.strip("_") for b in BAD_REQUESTS])
def test_bad_request_gets_its_code_and_the_node_keeps_serving(ik, spoil, code, text):
    robot = ik.robot
    T = goal(robot)
    req = request_for(T, seed=Q_HOME, names=robot.joint_names, publish_trajectory=True)
    spoil(req)
    before = ik.traj_count()
    res = ik.call(req)
    assert not res.success
    assert res.error_code == code, res.message
    assert text in res.message
    assert_nothing_more_published(ik, before)  # the node serves; the bad one published nothing


def test_unreachable_target_answers_best_effort_and_publishes_nothing(ik):
    robot = ik.robot
    T = goal(robot)
    T[:3, 3] = [5.0, 0.0, 0.0]  # links add up to 3
    before = ik.traj_count()
    res = ik.call(request_for(T, seed=Q_HOME, publish_trajectory=True, timeout=0.01))
    assert not res.success
    assert res.error_code == C.NO_IK_SOLUTION
    assert len(res.solution.position) == robot.n and robot.within_limits(res.solution.position)
    assert res.position_error > 1.0
    assert len(res.trajectory.points) == 0
    assert_nothing_more_published(ik, before)


def test_service_trajectory_follows_the_controller_rules(ik):
    robot = ik.robot
    T = goal(robot)
    before = ik.traj_count()
    res = ik.call(request_for(T, seed=Q_HOME, publish_trajectory=True))
    assert_good_solution(robot, res, T)
    check_controller_rules(robot, res.trajectory, T)
    assert wait_for(lambda: ik.traj_count() == before + 1, 5.0)
    check_controller_rules(robot, ik.trajectories[-1][1], T)


def test_cartesian_straight_line(ik):
    robot = ik.robot
    assert all(r.successful for r in ik.set_params(trajectory__cartesian=True))
    try:
        ik.wait_idle()
        T0 = robot.fk(Q_HOME)
        T = T0.copy()
        T[:3, 3] += [-0.05, -0.1, -0.08]
        res = ik.call(request_for(T, seed=Q_HOME, publish_trajectory=True))
        assert_good_solution(robot, res, T)
        check_controller_rules(robot, res.trajectory, T, start=Q_HOME)
        # Every sample's tip lies close to the line (waypoints 5 mm apart, joint-space
        # interpolation between them).
        a, b = T0[:3, 3], T[:3, 3]
        for p in res.trajectory.points:
            x = robot.fk(np.array(p.positions))[:3, 3]
            u = np.clip(np.dot(x - a, b - a) / np.dot(b - a, b - a), 0, 1)
            assert np.linalg.norm(x - (a + u * (b - a))) < 1e-3
        # A branch jump is refused: with a tiny allowed jump nothing gets through.
        assert all(r.successful for r in ik.set_params(trajectory__max_joint_jump=1e-4))
        before = ik.traj_count()
        res = ik.call(request_for(T, seed=Q_HOME, publish_trajectory=True))
        assert not res.success and res.error_code == C.PLANNING_FAILED
        assert "branch jump" in res.message
    finally:
        ik.set_params(trajectory__cartesian=False, trajectory__max_joint_jump=0.5)
    assert_nothing_more_published(ik, before)


# -- joint state ---------------------------------------------------------------------------

def test_stale_joint_state(ik):
    robot = ik.robot
    T = goal(robot)
    ik.hold_state(Q_HOME)
    assert all(r.successful for r in ik.set_params(joint_state_timeout=0.2))
    try:
        assert wait_for(lambda: ik.node.joint_states.snapshot()[1] > 0.25, 10.0)
        res = ik.call(request_for(T))
        assert res.error_code == C.INVALID_ROBOT_STATE and "stale" in res.message
        assert_good_solution(robot, ik.call(request_for(T, seed=Q_HOME)), T)  # seed: fine
        ik.hold_state(Q_HOME)
        assert_good_solution(robot, ik.call(request_for(T)), T)
    finally:
        ik.set_params(joint_state_timeout=1.0)


def test_absent_joint_state(context):
    # A namespaced second node; the file's `residual_ik:` key names the root namespace's
    # node, so its parameters are handed over as overrides.
    h = Harness(context, namespace="/nostate",
                parameter_overrides=[Parameter(k, value=v)
                                     for k, v in read_parameter_file(CONFIG).items()])
    try:
        T = goal(h.robot)
        res = h.call(request_for(T))
        assert res.error_code == C.INVALID_ROBOT_STATE and "no joint state" in res.message
        assert_good_solution(h.robot, h.call(request_for(T, seed=Q_HOME)), T)
    finally:
        h.close()


# -- runtime parameters --------------------------------------------------------------------

def test_runtime_parameter_changes_are_validated(ik):
    bad = [dict(solver__tolerance=-1.0), dict(solver__step_rule="sideways"),
           dict(solver__beta=1.5), dict(solver__timeout=0.0),
           dict(trajectory__sample_period=0.0), dict(trajectory__velocity_scaling=2.0),
           dict(joint_state_timeout=-1.0), dict(target_max_age=0.0),
           dict(dh_a=[0.0] * 7), dict(solver__tolerance="tight")]
    for change in bad:
        (result,) = ik.set_params(**change)
        assert not result.successful, change
        assert result.reason, change
    (result,) = ik.set_params(solver__step_rule="sideways")
    assert "step_rule" in result.reason
    # The node still solves with its old settings ...
    assert ik.node.slot.solver.settings.tolerance == 1e-5
    T = goal(ik.robot)
    assert_good_solution(ik.robot, ik.call(request_for(T, seed=Q_HOME)), T)
    # ... and takes a good change.
    (result,) = ik.set_params(solver__timeout=0.01)
    assert result.successful
    assert ik.node.slot.solver.settings.timeout == 0.01
    ik.set_params(solver__timeout=0.005)


# -- teleop topic --------------------------------------------------------------------------

def near_home(robot, dq=0.05):
    return robot.fk(Q_HOME + dq * np.array([1, -1, 1, -1, 1, -1, 1]))


def send_target(ik, T):
    msg = pose_msg(T)
    msg.header.stamp = ik.client_node.get_clock().now().to_msg()
    ik.target_pub.publish(msg)


def message_of(msg):
    """A JointTrajectory as the controller model reads it (integer nanoseconds)."""
    times = np.array([p.time_from_start.sec * 10**9 + p.time_from_start.nanosec
                      for p in msg.points], dtype=np.int64)
    return Message(list(msg.joint_names), msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec,
                   times, np.array([p.positions for p in msg.points]),
                   np.array([p.velocities for p in msg.points]),
                   np.array([p.accelerations for p in msg.points]))


def execute_stream(robot, messages, from_desired, latency_ns=3_000_000, tick_ns=2_000_000):
    """Run the messages through the controller model, each received ``latency_ns`` after
    its stamp, at 500 Hz; the commanded (position, velocity, acceleration) per tick."""
    messages = [message_of(m) for m in messages]
    ctl = JointTrajectoryControllerModel(robot.joint_names, messages[0].positions[0],
                                         interpolate_from_desired_state=from_desired)
    arrivals = [m.stamp + latency_ns for m in messages]
    end = max(m.stamp + int(m.times[-1]) for m in messages) + 20 * tick_ns
    t, k, out = messages[0].stamp, 0, []
    while t < end:
        while k < len(messages) and arrivals[k] <= t:
            ctl.receive(messages[k], t)
            k += 1
        c = ctl.update(t)
        out.append((c.position, c.velocity, c.acceleration))
        t += tick_ns
    return [np.array(x) for x in zip(*out, strict=False)]


def assert_within_motion_limits(robot, P, V, A, tick=0.002):
    assert np.all(np.abs(V) <= robot.max_velocity * 1.01)
    assert np.all(np.abs(A) <= robot.max_acceleration * 1.01)
    jerk = np.abs(np.diff(A, axis=0)) / tick
    assert np.all(jerk <= robot.max_jerk * 1.01), np.max(jerk / robot.max_jerk)
    for q in P:
        assert robot.within_limits(q, tol=1e-9)


def test_topic_target_publishes_a_controller_ready_trajectory(ik):
    robot = ik.robot
    ik.wait_idle()
    assert wait_for(lambda: ik.target_pub.get_subscription_count() > 0)
    T = near_home(robot)
    before = ik.traj_count()
    send_target(ik, T)
    assert wait_for(lambda b=before: ik.traj_count() > b, 5.0)
    traj = ik.trajectories[-1][1]
    check_controller_rules(robot, traj, T, start=Q_HOME)


def test_a_new_target_mid_motion_blends_without_a_jump(ik):
    """Targets sent while the arm moves, then the last one repeated (a held teleop
    device): every replacement starts on the running command, so the controller executes
    the stream within the velocity, acceleration and jerk limits in both bridge modes;
    the repeats, which the running command already ends on, publish nothing."""
    robot = ik.robot
    ik.wait_idle()
    before = ik.traj_count()
    targets = [near_home(robot, dq) for dq in (0.06, 0.09, 0.12)]
    for T in targets:
        send_target(ik, T)
        assert wait_for(lambda b=before: ik.traj_count() > b, 5.0)
        before = ik.traj_count()
        time.sleep(0.03)
    held = ik.stats()["targets_held"]
    for _ in range(2):
        send_target(ik, targets[-1])
        time.sleep(0.03)
    assert wait_for(lambda: ik.stats()["targets_held"] == held + 2)
    assert ik.traj_count() == before
    msgs = [m for _, m in ik.trajectories[-len(targets):]]
    for m in msgs[1:]:   # planned while the previous motion was still running
        assert np.any(np.abs(m.points[0].velocities) > 0)
    for from_desired in (False, True):
        P, V, A = execute_stream(robot, msgs, from_desired)
        assert_within_motion_limits(robot, P, V, A)
        dp, dr = pose_errors(robot, P[-1], targets[-1])
        assert dp < 1e-4 and dr < 1e-4


def test_a_nearby_target_whose_solutions_all_jump_is_refused_as_another_branch(ik):
    """A target one Cartesian step away is not a far target: when even its nearest
    solution moves a joint more than trajectory.max_joint_jump (here made tiny), it is
    refused as a branch jump and nothing is published."""
    robot = ik.robot
    ik.wait_idle()
    stats, before = ik.stats(), ik.traj_count()
    assert all(r.successful for r in ik.set_params(trajectory__max_joint_jump=1e-4))
    try:
        send_target(ik, near_home(robot, 0.002))
        assert wait_for(lambda: ik.stats()["targets_branch_jump"]
                        == stats["targets_branch_jump"] + 1)
    finally:
        assert all(r.successful for r in ik.set_params(trajectory__max_joint_jump=0.5))
    assert ik.stats()["targets_far"] == stats["targets_far"]
    assert_nothing_more_published(ik, before)


def far_target(robot):
    """The arm turned 1.5 rad about its base: every solution moves some joint > 0.5 rad
    from home (trajectory.max_joint_jump), and the tip moves ~0.4 m."""
    return robot.fk(Q_HOME + np.array([1.5, 0, 0, 0, 0, 0, 0]))


def test_a_far_target_on_the_topic_is_reached_along_the_straight_tip_line(ik):
    robot = ik.robot
    ik.wait_idle()
    stats, before = ik.stats(), ik.traj_count()
    T = far_target(robot)
    send_target(ik, T)
    assert wait_for(lambda: ik.traj_count() == before + 1, 10.0)
    assert wait_for(lambda: ik.stats()["targets_far"] == stats["targets_far"] + 1)
    msg = ik.trajectories[-1][1]
    # the same target again while the line runs (seconds): the command already ends on it
    send_target(ik, T)
    assert wait_for(lambda: ik.stats()["targets_held"] > stats["targets_held"])
    assert ik.traj_count() == before + 1
    check_controller_rules(robot, msg, T, start=Q_HOME)
    for from_desired in (False, True):
        P, V, A = execute_stream(robot, [msg], from_desired)
        assert_within_motion_limits(robot, P, V, A)
        dp, dr = pose_errors(robot, P[-1], T)
        assert dp < 1e-4 and dr < 1e-4
    # the commanded tip stays on the line from home to the target (waypoints 5 mm apart,
    # a spline between them)
    p0, p1 = robot.fk(Q_HOME)[:3, 3], T[:3, 3]
    u = (p1 - p0) / np.linalg.norm(p1 - p0)
    off = [np.linalg.norm((x := robot.fk(q)[:3, 3] - p0) - (x @ u) * u) for q in P[::10]]
    assert max(off) < 1e-3, max(off)


def test_a_far_target_whose_line_fails_is_refused_saying_where_and_why(ik):
    robot = ik.robot
    ik.wait_idle()
    stats, before = ik.stats(), ik.traj_count()
    assert all(r.successful for r in ik.set_params(trajectory__cartesian_max_waypoints=5))
    try:
        send_target(ik, far_target(robot))
        assert wait_for(lambda: ik.stats()["targets_far_refused"]
                        == stats["targets_far_refused"] + 1)
    finally:
        assert all(r.successful for r in
                   ik.set_params(trajectory__cartesian_max_waypoints=1000))
    note = ik.node.health.teleop_notes["last far target refused"]
    assert "waypoints" in note, note
    assert ik.stats()["targets_branch_jump"] == stats["targets_branch_jump"]
    assert_nothing_more_published(ik, before)


def test_a_held_target_the_command_rests_on_publishes_nothing(ik):
    """A device republishing a pose the arm has reached: nothing is sent (each message
    would be one more activation for the controller), counted as held; once joint_states
    disagree with the command's end (the arm was moved), the same pose is planned again."""
    robot = ik.robot
    ik.wait_idle()
    T = near_home(robot, 0.04)
    before = ik.traj_count()
    send_target(ik, T)
    assert wait_for(lambda: ik.traj_count() == before + 1)
    end = np.array(ik.trajectories[-1][1].points[-1].positions)
    ik.wait_idle(end)                    # the motion ended; joint_states on its end
    stats = ik.stats()
    for _ in range(3):
        send_target(ik, T)
        time.sleep(0.05)
    assert wait_for(lambda: ik.stats()["targets_held"] == stats["targets_held"] + 3)
    assert ik.traj_count() == before + 1
    ik.hold_state(Q_HOME)                # the arm is elsewhere: replanned
    send_target(ik, T)
    assert wait_for(lambda: ik.traj_count() == before + 2)
    assert ik.stats()["targets_held"] == stats["targets_held"] + 3


def trajectory_of(msg):
    """A JointTrajectory as the node's Trajectory (a quintic between points)."""
    m = message_of(msg)
    return Trajectory(m.times * 1e-9, m.positions, m.velocities, m.accelerations)


def test_joint_states_a_slow_link_delivers_late_still_agree_with_the_command(ik):
    """joint_states stamped mid-motion arrive after the motion has ended (a slow link
    back): compared with the command at their stamp they agree, so the next target is
    planned from the command's end, and the stream stays within the limits; compared
    with the end they would not, and the motion would start from a stale, moving state
    behind a message that holds still until the takeover (a step of many times the
    acceleration limit)."""
    from sensor_msgs.msg import JointState
    robot = ik.robot
    ik.wait_idle()
    before = ik.traj_count()
    send_target(ik, near_home(robot, 0.05))
    assert wait_for(lambda: ik.traj_count() == before + 1)
    first = ik.trajectories[-1][1]
    commander = ik.node.commander
    assert wait_for(lambda: not commander.timeline.running(commander.now()), 10.0)
    traj = trajectory_of(first)
    t_mid = 0.5 * traj.duration
    state = traj.at(t_mid)
    assert np.max(np.abs(state.position - traj.positions[-1])) > 1e-2  # far from the end
    stamp = first.header.stamp.sec * 10**9 + first.header.stamp.nanosec + int(t_mid * 1e9)
    late = JointState()
    late.header.stamp.sec, late.header.stamp.nanosec = stamp // 10**9, stamp % 10**9
    late.name = list(robot.joint_names)
    late.position = state.position.tolist()
    late.velocity = state.velocity.tolist()

    def arrived():
        ik.js_pub.publish(late)
        time.sleep(0.02)
        got, _, _ = ik.node.joint_states.snapshot()
        return np.allclose(got, state.position)
    assert wait_for(arrived, 10.0)
    T = near_home(robot, 0.07)
    send_target(ik, T)
    assert wait_for(lambda: ik.traj_count() == before + 2)
    second = ik.trajectories[-1][1]
    start = trajectory_of(second).at(0.0)
    assert np.allclose(start.position, traj.positions[-1], atol=1e-9)
    assert not np.any(start.velocity) and not np.any(start.acceleration)
    for from_desired in (False, True):
        P, V, A = execute_stream(robot, [first, second], from_desired)
        assert_within_motion_limits(robot, P, V, A)
        dp, dr = pose_errors(robot, P[-1], T)
        assert dp < 1e-4 and dr < 1e-4


def test_the_lead_grows_to_cover_the_delays_measured_up_to_its_maximum(ik):
    """trajectory.max_replan_lead above replan_lead: joint_states stamped 80 ms before they
    arrive (a slow link) make the lead at least that, and a new motion takes over that
    late (the message holds the start until then), within the maximum; reported on
    /diagnostics. With the maximum at 0 the lead is replan_lead again."""
    from sensor_msgs.msg import JointState
    robot = ik.robot
    ik.wait_idle()
    commander = ik.node.commander
    assert all(r.successful for r in ik.set_params(trajectory__max_replan_lead=0.3))
    try:
        for _ in range(60):   # most of the node's window of 500 delays
            old = ik.client_node.get_clock().now().nanoseconds - 80_000_000
            msg = JointState()
            msg.header.stamp.sec, msg.header.stamp.nanosec = old // 10**9, old % 10**9
            msg.name = list(robot.joint_names)
            msg.position = Q_HOME.tolist()
            ik.js_pub.publish(msg)
            time.sleep(0.002)
        window = ik.node.joint_states.link_delay
        assert wait_for(lambda: window.percentile(50) is not None
                        and window.percentile(50) >= 0.08)
        lead = commander.lead()
        assert 0.08 <= lead <= 0.3, lead
        before = ik.traj_count()
        send_target(ik, near_home(robot, 0.03))
        assert wait_for(lambda: ik.traj_count() == before + 1)
        msg = ik.trajectories[-1][1]
        takeover = msg.points[1].time_from_start.sec + msg.points[1].time_from_start.nanosec * 1e-9
        assert list(msg.points[1].positions) == list(msg.points[0].positions)
        assert 0.08 <= takeover <= 0.3, takeover
        notes = ik.node.health._teleop_notes(ik.node.health._settings())
        assert 80.0 <= notes["replan lead in use [ms]"] <= 300.0, notes
    finally:
        assert all(r.successful for r in ik.set_params(trajectory__max_replan_lead=0.0))
    assert commander.lead() == ik.node.get_parameter("trajectory.replan_lead").value


def test_an_unreachable_target_keeps_the_last_goal(ik):
    robot = ik.robot
    ik.wait_idle()
    reachable = near_home(robot, 0.04)
    before = ik.traj_count()
    send_target(ik, reachable)
    assert wait_for(lambda: ik.traj_count() == before + 1)
    stats = ik.stats()
    far = reachable.copy()
    far[:3, 3] += [10.0, 0.0, 0.0]
    send_target(ik, far)
    assert wait_for(lambda: ik.stats()["targets_unreachable"]
                    == stats["targets_unreachable"] + 1)
    assert ik.traj_count() == before + 1
    last = ik.trajectories[-1][1]
    dp, dr = pose_errors(robot, np.array(last.points[-1].positions), reachable)
    assert dp < 1e-4 and dr < 1e-4


def test_stale_and_bad_targets_are_dropped_and_counted(ik):
    robot = ik.robot
    ik.hold_state(Q_HOME)
    stats = ik.stats()
    before = ik.traj_count()
    old = pose_msg(goal(robot))
    t = ik.client_node.get_clock().now().nanoseconds - int(10e9)
    old.header.stamp.sec, old.header.stamp.nanosec = t // 10**9, t % 10**9
    ik.target_pub.publish(old)
    assert wait_for(lambda: ik.stats()["targets_stale"] == stats["targets_stale"] + 1)
    bad = pose_msg(goal(robot), frame="camera_link")
    ik.target_pub.publish(bad)
    assert wait_for(lambda: ik.stats()["targets_failed"] == stats["targets_failed"] + 1)
    assert_nothing_more_published(ik, before)


def test_latest_target_wins_under_a_burst(ik):
    # the solver is held busy below for longer than the default target_max_age
    assert all(r.successful for r in ik.set_params(target_max_age=30.0))
    try:
        _burst(ik)
    finally:
        assert all(r.successful for r in ik.set_params(target_max_age=0.5))


def _burst(ik):
    robot = ik.robot
    ik.hold_state(Q_HOME)
    T0 = robot.fk(Q_HOME)
    targets = []
    for k in range(30):
        T = T0.copy()
        T[:3, 3] += [0.002 * k, 0.001 * k, 0.0]
        targets.append(T)
    stats = ik.stats()
    before = ik.traj_count()
    # Keep the solver busy (as a slow solve would) while the burst arrives: the
    # subscription must keep taking targets meanwhile, without building a backlog.
    with ik.node.slot.lock:
        # the last target twice: the topic is best effort, and a loaded machine may drop one
        for T in targets + targets[-1:]:
            msg = pose_msg(T)
            msg.header.stamp = ik.client_node.get_clock().now().to_msg()
            ik.target_pub.publish(msg)
            time.sleep(0.001)
        assert wait_for(lambda: ik.stats()["targets_received"]
                        >= stats["targets_received"] + 10, 15.0), (ik.stats(), stats)
        # let the whole burst arrive (a loaded machine delivers late) before the solver
        # is freed, so that no target can arrive after the latest was solved
        seen = [-1]

        def settled():
            now = ik.stats()["targets_received"]
            quiet, seen[0] = now == seen[0], now
            return quiet
        assert wait_for(settled, 15.0, period=0.3)
        assert ik.stats()["targets_solved"] == stats["targets_solved"]
    assert wait_for(lambda: ik.stats()["targets_solved"] >= stats["targets_solved"] + 1,
                    15.0), (ik.stats(), stats)

    def accounted():
        """Every target received was solved or superseded, and each solve published."""
        now = ik.stats()
        solved = now["targets_solved"] - stats["targets_solved"]
        return (solved + now["targets_superseded"] - stats["targets_superseded"]
                == now["targets_received"] - stats["targets_received"]
                and ik.traj_count() - before == solved)
    assert wait_for(accounted, 15.0), (ik.stats(), stats)
    after = ik.stats()
    received = after["targets_received"] - stats["targets_received"]
    solved = after["targets_solved"] - stats["targets_solved"]
    superseded = after["targets_superseded"] - stats["targets_superseded"]
    assert 1 <= solved <= 2  # the one taken before the burst, then the latest
    assert solved + superseded == received
    assert ik.traj_count() - before == solved
    last = ik.trajectories[-1][1]
    dp, dr = pose_errors(robot, np.array(last.points[-1].positions), targets[-1])
    assert dp < 1e-4 and dr < 1e-4


# -- the executable ------------------------------------------------------------------------

@pytest.mark.parametrize("line, parameter", [
    ("    dh_a: [0.0, 1.0, 1.0]", "dh_a"),
    ("    joint_state_timeout: -1.0", "joint_state_timeout"),
    ("    kinematics: screw_theory", "kinematics"),
])
def test_invalid_configuration_refuses_to_start(tmp_path, dds_domain, line, parameter):
    lines = open(CONFIG, encoding="utf-8").read().splitlines()
    key = line.split(":")[0]
    lines = [ln for ln in lines if ln.split(":")[0] != key]
    at = lines.index("  ros__parameters:") + 1
    lines.insert(at, line)
    path = tmp_path / "bad.yaml"
    path.write_text("\n".join(lines) + "\n")
    node = NodeProcess(dds_domain, path)
    code, out = node.wait(timeout=60.0), node.output
    assert code == 1, out
    assert parameter in out and "invalid configuration" in out
    assert "Traceback" not in out


def test_module_entry_point_serves(dds_domain):
    """`python -m ros2_residual_ik.ros.node --ros-args --params-file ...` answers solve_ik
    and stops cleanly on SIGINT. It runs in a DDS domain of its own, beside the
    in-process node."""
    domain = (dds_domain + 1) % 230
    proc = NodeProcess(domain, CONFIG)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("entry_client", context=ctx)
    try:
        cli = node.create_client(SolveIK, "solve_ik")
        assert cli.wait_for_service(timeout_sec=60.0)
        robot = load_robot(CONFIG)
        T = goal(robot)
        future = cli.call_async(request_for(T, seed=Q_HOME))
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        executor.spin_until_future_complete(future, timeout_sec=30.0)
        executor.shutdown()
        assert_good_solution(robot, future.result(), T)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        code = proc.stop(signal.SIGINT, timeout=20.0)
    assert code == 0, proc.output
    assert "Traceback" not in proc.output


# -- the closed loop with the mock controller ----------------------------------------------

def test_mock_controller_closes_the_loop(context):
    """The node and the mock controller on one graph: joint_states come from the
    controller's command, a stream of targets is executed within the limits at 500 Hz, and
    the arm ends on the last target (checked by FK)."""
    from rclpy.parameter import Parameter as P

    from ros2_residual_ik.ros.mock_controller import MockJointTrajectoryController
    # A lead far above any delivery delay of a loaded CI machine, where this process's
    # three executors share one GIL (a message delayed past its own end is rejected, as
    # the controller does): this test is about the loop; the teleop benchmark measures
    # what the default lead tolerates.
    params = dict(read_parameter_file(CONFIG), **{"trajectory.replan_lead": 0.5})
    h = Harness(context, namespace="/loop",
                parameter_overrides=[P(k, value=v) for k, v in params.items()])
    ctl = MockJointTrajectoryController(
        context=context, namespace="/loop",
        parameter_overrides=[P("robot_file", value=CONFIG),
                             P("initial_positions", value=Q_HOME.tolist()),
                             P("history_length", value=20000)])
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(ctl)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        robot = h.robot
        assert wait_for(lambda: h.node.joint_states.snapshot()[2] == [], 10.0)
        targets = [near_home(robot, 0.01 * k) for k in range(1, 11)]
        for T in targets:
            send_target(h, T)
            time.sleep(0.05)
        assert wait_for(lambda: ctl.received >= 3, 10.0)
        commander = h.node.commander
        assert wait_for(lambda: not commander.timeline.running(commander.now()), 20.0)
        time.sleep(0.1)
        history = list(ctl.history)
        A = np.array([x[3] for x in history])
        t = np.array([x[0] for x in history]) * 1e-9
        assert np.all(np.abs([x[2] for x in history]) <= robot.max_velocity * 1.01)
        assert np.all(np.abs(A) <= robot.max_acceleration * 1.01)
        assert ctl.rejected == 0
        dp, dr = pose_errors(robot, history[-1][1], targets[-1])
        assert dp < 1e-4 and dr < 1e-4
        # joint_states carry the command: the node's state is where the controller is
        q, _, _ = h.node.joint_states.snapshot()
        np.testing.assert_allclose(q, history[-1][1], atol=1e-6)
        assert len(t) > 100
    finally:
        executor.shutdown()
        ctl.destroy_node()
        h.close()
