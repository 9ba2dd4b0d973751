"""plan_motion without ROS: joint and Cartesian motions to an IK goal, checked by FK and
against the limits, and PlanningError where no motion exists."""
import numpy as np
import pytest

from ros2_residual_ik import InvalidOptionError, Solver
from ros2_residual_ik.errors import IKError
from ros2_residual_ik.motion.planning import PlanningError, PlanningSettings, plan_motion
from ros2_residual_ik.oracle import pose_errors

from conftest import assert_solution, assert_within_limits


@pytest.fixture(scope="module")
def panda(robots):
    solver = Solver(robots["panda"], timeout=0.1)   # the test is about motion, not speed
    solver.warmup()
    return solver


def assert_timed_within_limits(robot, traj, settings):
    vel = robot.max_velocity * settings.velocity_scaling
    assert np.all(np.diff(traj.times) > 0)
    assert np.all(np.abs(traj.velocities) <= vel * (1 + 1e-9))
    for q in traj.positions:
        assert_within_limits(robot, robot.wrap(q))
    assert np.allclose(traj.velocities[-1], 0.0)


def test_joint_motion_ends_on_an_ik_solution_of_the_target(panda):
    robot = panda.robot
    rng = np.random.default_rng(3)
    start = robot.random_q(rng)
    T = robot.fk(robot.random_q(rng))
    settings = PlanningSettings(velocity_scaling=0.5)
    plan = plan_motion(panda, start, T, settings)
    assert np.allclose(plan.trajectory.positions[0], start)
    assert_solution(robot, plan.goal, T)
    assert np.allclose(plan.trajectory.positions[-1], plan.goal)
    assert_timed_within_limits(robot, plan.trajectory, settings)


def test_cartesian_motion_keeps_the_tip_on_the_straight_line(panda):
    robot = panda.robot
    start = robot.mid.copy()
    T0 = robot.fk(start)
    T = T0.copy()
    T[:3, 3] += [0.05, -0.03, 0.02]
    settings = PlanningSettings(cartesian=True)
    plan = plan_motion(panda, start, T, settings)
    assert_solution(robot, plan.goal, T)
    a, b = T0[:3, 3], T[:3, 3]
    for q in plan.trajectory.positions[::5]:
        p = robot.fk(q)[:3, 3]
        u = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0, 1)
        assert np.linalg.norm(p - (a + u * (b - a))) < 2e-4   # between waypoints: chords
        assert pose_errors(T0, robot.fk(q))[1] < 1e-3       # orientation held
    assert_timed_within_limits(robot, plan.trajectory, settings)


def test_too_many_waypoints_is_a_planning_error(panda):
    robot = panda.robot
    T = robot.fk(robot.mid)
    T[:3, 3] += [0.3, 0.0, 0.0]
    with pytest.raises(PlanningError, match="waypoints"):
        plan_motion(panda, robot.mid, T, PlanningSettings(cartesian=True,
                                                          cartesian_max_waypoints=10))


def test_branch_jump_is_a_planning_error(panda):
    robot = panda.robot
    T = robot.fk(robot.mid)
    T[:3, 3] += [0.05, 0.0, 0.0]
    with pytest.raises(PlanningError, match="branch jump"):
        plan_motion(panda, robot.mid, T, PlanningSettings(cartesian=True,
                                                          max_joint_jump=1e-4))


def test_unreachable_goal_is_a_planning_error(panda):
    robot = panda.robot
    T = np.eye(4)
    T[:3, 3] = [5.0, 0.0, 0.0]
    with pytest.raises(PlanningError, match="no IK solution"):
        plan_motion(panda, robot.mid, T, PlanningSettings(), timeout=0.002)
    assert issubclass(PlanningError, IKError)


def test_solver_validates_once_and_overrides_per_call(robots):
    robot = robots["ur5"]
    solver = Solver(robot, timeout=0.01)
    assert solver.settings.timeout == 0.01
    assert solver.with_options(timeout=0.02) is solver.with_options(timeout=0.02)
    assert solver.with_options(timeout=None) is solver
    T = robot.fk(robot.random_q(np.random.default_rng(5)))
    result = solver.solve(T, position_only=True)
    assert result.success
    assert_solution(robot, result.q, T, position_only=True)
    with pytest.raises(InvalidOptionError):
        Solver(robot, step_rule="sideways")
    with pytest.raises(InvalidOptionError):
        solver.solve(T, beta=2.0)
