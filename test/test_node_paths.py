"""Node paths that test_node.py does not reach, with real rclpy and DDS on loopback: the
FAILURE code before a robot model exists, a URDF robot arriving on robot_description,
PLANNING_FAILED for too many Cartesian waypoints, and trajectory.velocity_scaling /
acceleration_scaling as the published timing. Each node runs in a namespace of its own;
waits are for conditions, never fixed sleeps."""
import os

import numpy as np
import pytest

from support.node import (
    CONFIG,
    Q_HOME,
    C,
    Harness,
    assert_good_solution,
    check_controller_rules,
    goal,
    request_for,
    wait_for,
)

from conftest import ROOT, rest_to_rest_time

# support.node skips (or fails) the module before the ROS imports below
# isort: split
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from ros2_residual_ik import load_robot
from ros2_residual_ik.model.config import read_parameter_file

URDF_CONFIG = os.path.join(ROOT, "config", "ur5_urdf.yaml")


def overrides(path, drop=(), **extra):
    """A parameter file's parameters (without ``drop``, plus ``extra``) as overrides, for a
    namespaced node (the file's top key names the root namespace's node)."""
    values = {k: v for k, v in read_parameter_file(path).items() if k not in drop}
    values.update(extra)
    return [Parameter(k, value=v) for k, v in values.items()]


@pytest.fixture(scope="module")
def ik(context):
    h = Harness(context, namespace="/paths", parameter_overrides=overrides(CONFIG))
    yield h
    h.close()


def test_failure_until_the_urdf_arrives_on_robot_description(context):
    """A URDF robot without urdf_path or robot_description: the node serves at once, but
    answers FAILURE while it has no robot model. Then robot_state_publisher's topic
    (transient local) delivers the URDF; the node builds the robot from it and solves,
    and its answers are right by FK for the same URDF loaded here."""
    h = Harness(context, namespace="/urdfbot",
                parameter_overrides=overrides(URDF_CONFIG, drop=("urdf_path",)))
    try:
        reference = load_robot(URDF_CONFIG)
        q = np.array([0.3, -1.2, 1.0, -0.8, 1.1, 0.2])
        T = reference.fk(q)
        res = h.call(request_for(T, seed=q + 0.05))
        assert not res.success
        assert res.error_code == C.FAILURE and "no robot model yet" in res.message

        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             reliability=ReliabilityPolicy.RELIABLE)
        pub = h.client_node.create_publisher(String, "/urdfbot/robot_description", latched)
        with open(os.path.join(ROOT, "config", "urdf", "ur5.urdf"), encoding="utf-8") as f:
            pub.publish(String(data=f.read()))
        assert wait_for(lambda: h.node.robot is not None, 30.0), "URDF not taken"
        assert h.node.robot.joint_names == reference.joint_names

        res = h.call(request_for(T, seed=q + 0.05, publish_trajectory=True))
        assert_good_solution(reference, res, T)
        check_controller_rules(reference, res.trajectory, T)
    finally:
        h.close()


def test_a_urdf_without_velocity_limits_is_taken_and_warned_in_the_node_log(context,
                                                                             monkeypatch):
    """velocity="0" on every joint (common in URDFs written for kinematics, e.g. rtb-data's
    puma560): the node builds the robot, says so in its own log (not on stderr), and
    solves; the answer is right by FK for the same URDF."""
    import re
    import warnings

    with open(os.path.join(ROOT, "config", "urdf", "ur5.urdf"), encoding="utf-8") as f:
        text = re.sub(r'velocity="[^"]*"', 'velocity="0"', f.read())
    h = Harness(context, namespace="/novelocity", parameter_overrides=overrides(
        URDF_CONFIG, drop=("urdf_path",), robot_description=text))
    try:
        logged = []

        class Log:
            def warning(self, msg, **kw):
                logged.append(msg)

            def info(self, msg, **kw):
                pass

        monkeypatch.setattr(h.node, "get_logger", lambda: Log())
        with warnings.catch_warnings():
            warnings.simplefilter("error")      # nothing escapes to Python's warnings
            solver = h.node.slot.build(dict(h.node._values))
        assert any("velocity" in m and "shoulder_pan_joint" in m for m in logged), logged
        assert solver.robot.max_velocity.min() > 0
        monkeypatch.undo()
        reference = load_robot(URDF_CONFIG)
        q = np.array([0.3, -1.2, 1.0, -0.8, 1.1, 0.2])
        T = reference.fk(q)
        assert_good_solution(reference, h.call(request_for(T, seed=q + 0.05)), T)
    finally:
        h.close()


def test_too_many_cartesian_waypoints_is_planning_failed(ik):
    robot = ik.robot
    T = robot.fk(Q_HOME)
    T[:3, 3] += [0.0, -0.1, -0.1]            # 14 cm: 29 waypoints at 5 mm
    assert all(r.successful for r in ik.set_params(trajectory__cartesian=True,
                                                   trajectory__cartesian_max_waypoints=5))
    try:
        res = ik.call(request_for(T, seed=Q_HOME, publish_trajectory=True))
        assert not res.success
        assert res.error_code == C.PLANNING_FAILED, res.message
        assert "waypoints" in res.message
        assert len(res.trajectory.points) == 0
        assert all(r.successful for r in ik.set_params(trajectory__cartesian_max_waypoints=100))
        res = ik.call(request_for(T, seed=Q_HOME, publish_trajectory=True))
        assert_good_solution(robot, res, T)
    finally:
        ik.set_params(trajectory__cartesian=False, trajectory__cartesian_max_waypoints=1000)


def held_for(ik, traj):
    """How long ``traj`` holds still at its start [s]: trajectory.replan_lead, or longer
    where the delivery estimate is (a message must reach the controller before it
    moves)."""
    t = point_times(traj)
    held = t[1] if np.array_equal(traj.points[0].positions, traj.points[1].positions) \
        else 0.0
    assert held >= replan_lead(ik) - 1e-9
    return held


def replan_lead(ik):
    """[s] a new motion starts this long after the message's stamp (held still till then)."""
    return ik.node.get_parameter("trajectory.replan_lead").value


def point_times(traj):
    return np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec
                     for p in traj.points])


@pytest.mark.parametrize("velocity_scaling, acceleration_scaling",
                         [(1.0, 1.0), (0.5, 1.0), (0.3, 0.4)])
def test_velocity_and_acceleration_scaling_time_the_published_trajectory(
        ik, velocity_scaling, acceleration_scaling):
    """From rest at Q_HOME, the trajectory the node publishes holds still for
    trajectory.replan_lead (or the delivery estimate, if longer), then lasts the slowest
    joint's hand-computed jerk-limited rest-to-rest time at the scaled limits; no knot
    exceeds them."""
    robot = ik.robot
    T = goal(robot)
    assert all(r.successful for r in ik.set_params(
        trajectory__velocity_scaling=velocity_scaling,
        trajectory__acceleration_scaling=acceleration_scaling))
    try:
        ik.wait_idle(Q_HOME)         # no motion running: the new one starts at rest here
        before = ik.traj_count()
        res = ik.call(request_for(T, seed=Q_HOME, publish_trajectory=True))
        assert_good_solution(robot, res, T)
        traj = res.trajectory
        q_goal = np.array(traj.points[-1].positions)
        v = robot.max_velocity * velocity_scaling
        a = robot.max_acceleration * acceleration_scaling
        expected = held_for(ik, traj) + max(rest_to_rest_time(*x)
                                         for x in zip(q_goal - Q_HOME, v, a, robot.max_jerk,
                                                      strict=False))
        assert point_times(traj)[-1] == pytest.approx(expected, abs=1e-6)
        for p in traj.points:
            assert np.all(np.abs(p.velocities) <= v * (1 + 1e-9))
            assert np.all(np.abs(p.accelerations) <= a * (1 + 1e-9))
        assert wait_for(lambda: ik.traj_count() == before + 1, 10.0)
        published = ik.trajectories[-1][1]
        assert point_times(published)[-1] == pytest.approx(expected, abs=1e-6)
    finally:
        ik.set_params(trajectory__velocity_scaling=1.0, trajectory__acceleration_scaling=1.0)


def test_scaling_out_of_range_is_refused_and_the_old_value_kept(ik):
    for change in (dict(trajectory__velocity_scaling=0.0),
                   dict(trajectory__acceleration_scaling=1.5),
                   dict(trajectory__velocity_scaling=float("nan"))):
        (result,) = ik.set_params(**change)
        assert not result.successful and "scaling" in result.reason
    robot = ik.robot
    T = goal(robot)
    ik.wait_idle(Q_HOME)
    res = ik.call(request_for(T, seed=Q_HOME, publish_trajectory=True))
    assert_good_solution(robot, res, T)
    q_goal = np.array(res.trajectory.points[-1].positions)
    full = held_for(ik, res.trajectory) + max(rest_to_rest_time(*x) for x in zip(
        q_goal - Q_HOME, robot.max_velocity, robot.max_acceleration, robot.max_jerk, strict=False))
    assert point_times(res.trajectory)[-1] == pytest.approx(full, abs=1e-6)

