"""A setting nobody reads is refused, naming the nearest known one: load_robot's keyword
overrides, the keys of a robot file, and Solver's options. The node's own parameters and
ROS's may sit in the same file and load as before."""
import glob
import os

import numpy as np
import pytest

from ros2_residual_ik import ConfigError, InvalidOptionError, Solver, load_robot
from ros2_residual_ik.model import config

from conftest import CONFIG, ros_import

PANDA = os.path.join(CONFIG, "panda.yaml")
UR5_URDF = os.path.join(CONFIG, "urdf", "ur5.urdf")


def test_a_misspelled_override_of_a_urdf_load_names_the_known_key():
    with pytest.raises(ConfigError) as info:
        load_robot(UR5_URDF, base_link="base_link", tip_link="tool0",
                   joint_limits_pth="limits.yaml")
    assert str(info.value) == ("unknown setting 'joint_limits_pth'; did you mean "
                               "'joint_limits_path'?")
    assert info.value.parameter == "joint_limits_pth"


def test_a_misspelled_override_of_a_robot_file_names_the_known_key():
    with pytest.raises(ConfigError) as info:
        load_robot(PANDA, max_velocty=[1.0] * 7)
    assert str(info.value) == "unknown setting 'max_velocty'; did you mean 'max_velocity'?"
    # a solver setting, in the keyword spelling of a dotted name
    with pytest.raises(ConfigError, match=r"'solver__tolerence'; did you mean "
                                          r"'solver__tolerance'\?"):
        load_robot(PANDA, solver__tolerence=1e-6)
    # nothing near: the robot model's keys are listed
    with pytest.raises(ConfigError, match="unknown setting 'frobnicate'; known: base_frame"):
        load_robot(PANDA, frobnicate=1)
    # the right spellings still apply
    robot = load_robot(PANDA, max_velocity=[1.0] * 7, solver__tolerance=1e-6)
    np.testing.assert_array_equal(robot.max_velocity, 1.0)
    assert robot.solver_settings["tolerance"] == 1e-6


def _panda_file(tmp_path, replace=None, extra=""):
    text = open(PANDA, encoding="utf-8").read()
    if replace:
        assert replace[0] in text
        text = text.replace(replace[0], replace[1])
    path = tmp_path / "robot.yaml"
    path.write_text(text + extra)
    return str(path)


@pytest.mark.parametrize("replace, key, known", [
    (("    max_velocity:", "    max_velocty:"), "max_velocty", "max_velocity"),
    (("    tool_xyz:", "    tool_xzy:"), "tool_xzy", "tool_xyz"),
    (("      tolerance:", "      tolerence:"), "solver.tolerence", "solver.tolerance"),
    (("    solver:", "    solvr:"), "solvr.tolerance", "solver.tolerance"),
])
def test_a_misspelled_key_in_a_robot_file_is_refused_with_the_file(tmp_path, replace, key,
                                                                    known):
    path = _panda_file(tmp_path, replace)
    with pytest.raises(ConfigError) as info:
        load_robot(path)
    assert str(info.value) == f"{path}: unknown setting {key!r}; did you mean {known!r}?"
    assert info.value.parameter == key


def test_a_misspelled_node_parameter_in_a_robot_file_is_refused(tmp_path):
    path = _panda_file(tmp_path, extra="    trajectory:\n      replan_led: 0.05\n")
    with pytest.raises(ConfigError, match=r"'trajectory.replan_led'; did you mean "
                                          r"'trajectory.replan_lead'\?"):
        load_robot(path)


def test_the_node_s_and_ros_s_parameters_in_a_robot_file_load(tmp_path):
    """Every parameter of the node (NODE_KEYS) and of ROS in the robot file: load_robot
    leaves them to the node, and the robot is the same."""
    tree = {}
    for key in sorted(config.NODE_KEYS | config.ROS_KEYS):
        *groups, last = key.split(".")
        node = tree
        for g in groups:
            node = node.setdefault(g, {})
        node[last] = 1
    tree["qos_overrides"] = {"/joint_states": {"subscription": {"depth": 5}}}

    def lines(node, indent):
        for k, v in node.items():
            if isinstance(v, dict):
                yield f"{' ' * indent}{k}:"
                yield from lines(v, indent + 2)
            else:
                yield f"{' ' * indent}{k}: {v}"
    path = _panda_file(tmp_path, extra="\n".join(lines(tree, 4)) + "\n")
    robot, plain = load_robot(path), load_robot(PANDA)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = plain.random_q(rng)
        np.testing.assert_allclose(robot.fk(q), plain.fk(q), atol=0)
    assert robot.solver_settings == plain.solver_settings


def test_every_shipped_robot_file_loads():
    files = sorted(glob.glob(os.path.join(CONFIG, "*.yaml")))
    assert len(files) >= 6
    for path in files:
        robot = load_robot(path)
        assert robot.n >= 6 and robot.solver_settings["tolerance"] == 1e-5, path


def test_node_keys_are_the_node_s_parameter_table():
    """config.NODE_KEYS (the model layer cannot import ros/) is ros/parameters.py's table
    without the solver's and the robot model's parameters, plus the fixed frames."""
    ros_import("rcl_interfaces.msg")
    from ros2_residual_ik.ros import parameters
    table = {name for name in parameters.SPECS if not name.startswith("solver.")}
    expected = (table - config.ROBOT_KEYS) | {"fixed_frames.names", "fixed_frames.poses"}
    assert config.NODE_KEYS == expected, (
        f"add to config.NODE_KEYS: {sorted(expected - config.NODE_KEYS)}; "
        f"remove: {sorted(config.NODE_KEYS - expected)}")
    solver = {name[len("solver."):] for name in parameters.SPECS if name.startswith("solver.")}
    assert solver <= config.SETTING_NAMES


def test_a_misspelled_solver_option_names_the_nearest_one(robots):
    with pytest.raises(InvalidOptionError) as info:
        Solver(robots["ur5"], tolerence=1e-6)
    assert str(info.value) == "unknown solver option 'tolerence'; did you mean 'tolerance'?"
    with pytest.raises(InvalidOptionError, match=r"'max_restart'; did you mean "
                                                 r"'max_restarts'\? \(also unknown: 'zz'\)"):
        Solver(robots["ur5"], max_restart=3, zz=1)
