"""plan_motion paths that test_planning does not reach, without ROS: continuous joints
taking the shorter way, velocity, acceleration and jerk scaling against hand-computed
jerk-limited timing,
and a Cartesian line through a region the arm cannot reach."""
import math

import numpy as np
import pytest

from ros2_residual_ik import Joint, Robot, Solver
from ros2_residual_ik.model.config import read_parameter_file, robot_from_parameters
from ros2_residual_ik.motion.planning import PlanningError, PlanningSettings, plan_motion

from conftest import assert_solution, config_path, rest_to_rest_time


def turntable():
    """A continuous base joint and a revolute elbow (n = 2)."""
    link = np.eye(4)
    link[0, 3] = 0.5
    tip = np.eye(4)
    tip[0, 3] = 0.4
    return Robot([Joint("turn", "continuous", axis=[0, 0, 1], max_velocity=1.0,
                        max_acceleration=2.0),
                  Joint("elbow", "revolute", origin=link, axis=[0, 0, 1], lower=-2.0,
                        upper=2.0, max_velocity=1.0, max_acceleration=2.0)], tip=tip)


def test_a_continuous_joint_takes_the_shorter_way_round():
    """From 3.0 to -3.0 rad the short way is +0.283 rad through pi, not -6 rad: the
    trajectory rises monotonically by 2 pi - 6, lasts the hand-computed time for that
    distance, and its last point is the goal's pose; the plan's goal is wrapped."""
    robot = turntable()
    solver = Solver(robot)
    start = np.array([3.0, 0.5])
    goal = np.array([-3.0, 0.5])
    T = robot.fk(goal)
    plan = plan_motion(solver, start, T, PlanningSettings(), goal=goal)
    turn = plan.trajectory.positions[:, 0]
    short = 2 * math.pi - 6.0
    assert np.all(np.diff(turn) >= -1e-12)
    assert turn[-1] == pytest.approx(3.0 + short, abs=1e-8)
    expected = rest_to_rest_time(short, 1.0, 2.0, robot.max_jerk[0])
    assert plan.trajectory.duration == pytest.approx(expected, abs=1e-8)
    assert plan.goal[0] == pytest.approx(-3.0, abs=1e-12)
    assert_solution(robot, robot.wrap(plan.trajectory.positions[-1]), T, position_only=True)


def test_a_continuous_joint_goal_solved_by_the_planner_is_reached_the_short_way():
    robot = turntable()
    solver = Solver(robot, position_only=True)
    start = np.array([3.0, 0.5])
    T = robot.fk(np.array([-3.0, 0.5]))
    plan = plan_motion(solver, start, T, PlanningSettings(), position_only=True)
    moved = np.abs(plan.trajectory.positions[-1] - start)
    assert moved[0] < math.pi
    assert_solution(robot, plan.goal, T, position_only=True)


@pytest.mark.parametrize("velocity_scaling, acceleration_scaling, jerk_scaling",
                         [(1.0, 1.0, 1.0), (0.5, 1.0, 1.0), (0.25, 0.5, 1.0), (1.0, 0.3, 0.2)])
def test_scaling_sets_the_duration_and_bounds_the_motion(robots, velocity_scaling,
                                                          acceleration_scaling, jerk_scaling):
    """The duration is the slowest joint's hand-computed rest-to-rest time at the scaled
    limits; no knot exceeds them; the slowest joint cruises at its scaled speed."""
    robot = robots["panda"]
    solver = Solver(robot)
    start = robot.mid.copy()
    goal = robot.mid + np.array([1.2, -0.6, 0.9, 0.5, -1.0, 0.8, 1.5])
    settings = PlanningSettings(velocity_scaling=velocity_scaling,
                                acceleration_scaling=acceleration_scaling,
                                jerk_scaling=jerk_scaling)
    plan = plan_motion(solver, start, robot.fk(goal), settings, goal=goal)
    v = robot.max_velocity * velocity_scaling
    a = robot.max_acceleration * acceleration_scaling
    j = robot.max_jerk * jerk_scaling
    times = [rest_to_rest_time(*x) for x in zip(goal - start, v, a, j, strict=False)]
    traj = plan.trajectory
    assert traj.duration == pytest.approx(max(times), abs=1e-8)
    assert np.all(np.abs(traj.velocities) <= v * (1 + 1e-9))
    assert np.all(np.abs(traj.accelerations) <= a * (1 + 1e-9))
    slowest = int(np.argmax(times))
    reaches_v = abs(goal - start)[slowest] >= v[slowest] * (v[slowest] / a[slowest]
                                                           + a[slowest] / j[slowest])
    if reaches_v:
        assert np.max(np.abs(traj.velocities[:, slowest])) == pytest.approx(v[slowest],
                                                                            rel=1e-6)
    np.testing.assert_allclose(traj.positions[-1], goal, atol=1e-8)


def test_a_cartesian_line_through_an_unreachable_region_is_a_planning_error():
    """The paper's robot with its elbows (joints 3 and 4) limited to +-0.3 rad reaches
    only 2.9 to 3.0 from its shoulder. Both ends of a line across the base are reachable,
    the waypoints near the base are not."""
    params = read_parameter_file(config_path("seed_7dof"))
    params["lower_limits"] = [-math.pi, -math.pi, -0.3, -0.3, -math.pi, -math.pi, -math.pi]
    params["upper_limits"] = [math.pi, math.pi, 0.3, 0.3, math.pi, math.pi, math.pi]
    robot = robot_from_parameters(params)
    solver = Solver(robot, residual="rotvec")
    start = np.array([0.0, 0.3, 0.1, 0.1, 0.2, 0.1, 0.0])
    goal = start.copy()
    goal[0] = 3.0                       # swung round the base: a line through it
    T = robot.fk(goal)
    assert solver.solve(T, goal).success
    settings = PlanningSettings(cartesian=True, cartesian_step=0.05, cartesian_angle_step=0.2)
    with pytest.raises(PlanningError, match=r"no IK solution at waypoint \d+/\d+"):
        plan_motion(solver, start, T, settings, timeout=0.05)
