"""The defaults are the best measured configuration: ``solve()`` without options, and a
robot file or URDF without a ``solver:`` map, use the rotation-vector residual; the paper's
eq. 7 is one option away, and the paper's example keeps it."""
import os

import numpy as np

from ros2_residual_ik import Settings, Solver, load_robot, solve
from ros2_residual_ik.ik.paper import PAPER_SETTINGS

from conftest import CONFIG, assert_solution


def test_the_default_residual_is_the_rotation_vector():
    assert Settings().residual == "rotvec"
    urdf_robot = load_robot(os.path.join(CONFIG, "urdf", "ur5.urdf"), base_link="base_link",
                            tip_link="tool0")
    assert urdf_robot.solver_settings == {}
    assert Solver(urdf_robot).settings.residual == "rotvec"
    assert Solver(urdf_robot, residual="xyz").settings.residual == "xyz"
    assert PAPER_SETTINGS["residual"] == "xyz"


def test_a_default_solve_converges_where_eq7_saturates():
    """Seeded ~180 deg away in orientation, without restarts: the default converges; eq. 7's
    residual (sin of the angle) nearly vanishes there."""
    robot = load_robot(os.path.join(CONFIG, "urdf", "ur5.urdf"), base_link="base_link",
                       tip_link="tool0")
    q_goal = np.array([0.3, -1.2, 0.8, -0.4, 1.1, 0.2])
    target = robot.fk(q_goal)
    seed = q_goal.copy()
    seed[5] -= np.pi - 0.02
    result = solve(robot, target, seed=seed, restarts=False)
    assert result.success, result.message
    assert_solution(robot, result.q, target)
    eq7 = solve(robot, target, seed=seed, restarts=False, residual="xyz")
    assert not eq7.success or eq7.iterations > result.iterations
