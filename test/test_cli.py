"""`residual-ik`, the one command-line program: `solve` and `paper-example` run in-process,
every command's bad input, and the ROS commands without ROS. (The ROS commands against
stand-in services are in test_client.py.)"""
import json
import os
import re
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from ros2_residual_ik import cli, load_robot
from ros2_residual_ik.model.transforms import matrix_to_pose, pose_to_matrix
from ros2_residual_ik.ros import client

from conftest import ROOT, assert_solution, config_path


def run(capsys, *argv):
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def target_text(T):
    p, q = matrix_to_pose(T)
    return " ".join(f"{v:.12f}" for v in list(p) + list(q))


def test_solve_json_has_every_field_and_a_correct_solution(capsys):
    robot = load_robot(config_path("ur5"))
    T = robot.fk([0.3, -1.2, 1.0, -0.8, 1.1, 0.2])
    code, out, _ = run(capsys, "solve", "--robot", config_path("ur5"), "--target",
                       target_text(T), "--json")
    assert code == 0
    d = json.loads(out)
    for key in ("success", "status", "joint_names", "positions", "iterations", "restarts",
                "position_error", "orientation_error", "solve_time_ms"):
        assert key in d
    assert d["success"] and d["status"] == "converged"
    assert d["joint_names"] == robot.joint_names
    assert_solution(robot, np.array(d["positions"]), pose_to_matrix(*matrix_to_pose(T)),
                    tol=2e-5)


def test_solve_with_seed_and_text_output(capsys):
    robot = load_robot(config_path("panda"))
    q = np.array([0.1, -0.5, 0.2, -2.0, 0.1, 1.6, 0.3])
    code, out, _ = run(capsys, "solve", "--robot", config_path("panda"), "--target",
                       target_text(robot.fk(q)), "--seed", " ".join(map(str, q + 0.05)))
    assert code == 0
    assert "solved" in out and "panda_joint7" in out


@pytest.mark.parametrize("target, message", [
    ("1 2 3", "7 numbers"),
    ("0 0 0 0 0 0 0", "zero length"),
    ("0 0 nan 0 0 0 1", "not a finite number"),
    ("a b c d e f g", "not a number"),
])
def test_bad_target_is_a_clear_error_not_a_traceback(capsys, target, message):
    code, _, err = run(capsys, "solve", "--robot", config_path("ur5"), "--target", target)
    assert code == cli.EXIT_BAD_INPUT
    assert message in err and "Traceback" not in err


def test_bad_seed_and_unknown_option(capsys):
    code, _, err = run(capsys, "solve", "--robot", config_path("ur5"), "--target",
                       "0.4 0 0.3 0 0 0 1", "--seed", "0 0 0")
    assert code == cli.EXIT_BAD_INPUT and "6 joints" in err
    code, _, err = run(capsys, "solve", "--robot", config_path("ur5"), "--target",
                       "0.4 0 0.3 0 0 0 1", "--option", "bogus=1")
    assert code == cli.EXIT_BAD_INPUT and "unknown solver option" in err


def test_missing_robot_file(capsys):
    code, _, err = run(capsys, "solve", "--robot", "/nonexistent.yaml", "--target",
                       "0 0 0 0 0 0 1")
    assert code == cli.EXIT_BAD_INPUT and "cannot read" in err


def test_unreachable_target_exits_1(capsys):
    code, out, _ = run(capsys, "solve", "--robot", config_path("ur5"), "--target",
                       "5 0 0 0 0 0 1", "--json", "--timeout", "0.01")
    assert code == cli.EXIT_NO_SOLUTION
    d = json.loads(out)
    assert not d["success"] and d["status"] == "timeout"


def test_paper_example(capsys):
    code, out, _ = run(capsys, "paper-example", "--json")
    assert code == 0
    d = json.loads(out)
    assert d["G_final"] < 1e-10 and d["within_limits"]
    assert d["paper_iterations"] == 13
    assert d["objective"] <= d["objective_pseudoinverse"]
    code, out, _ = run(capsys, "paper-example")
    assert "iterations (paper: 13)" in out


def test_position_only_takes_three_numbers(capsys):
    robot = load_robot(config_path("ur5"))
    p = robot.fk([0.3, -1.2, 1.0, -0.8, 1.1, 0.2])[:3, 3]
    code, out, _ = run(capsys, "solve", "--robot", config_path("ur5"), "--target",
                       " ".join(map(str, p)), "--position-only", "--json")
    assert code == 0
    d = json.loads(out)
    T = np.eye(4)
    T[:3, 3] = p
    assert_solution(robot, np.array(d["positions"]), T, position_only=True)


# ---------------------------------------------------------------- one program

COMMANDS = {"solve", "paper-example", "call", "send-target", "teleop-circle", "compute-ik",
            "compute-fk"}


def parser_commands(parser):
    (sub,) = [a for a in parser._actions if a.dest == "command"]
    return set(sub.choices)


def test_one_parser_has_every_command_and_its_docstring_lists_them():
    assert parser_commands(cli.build_parser()) == COMMANDS
    listed = set(re.findall(r"^  ([a-z][a-z-]+)  ", cli.__doc__, re.M))
    assert listed == COMMANDS
    # the ROS commands' module lists its three, and has no parser or main of its own
    assert set(re.findall(r"^``([a-z-]+)``$", client.__doc__, re.M)) == \
        {"call", "send-target", "teleop-circle"}
    assert not hasattr(client, "main") and not hasattr(client, "build_parser")
    setup = open(os.path.join(ROOT, "setup.py"), encoding="utf-8").read()
    assert "ros.client" not in setup and "residual-ik = ros2_residual_ik.cli:main" in setup


@pytest.mark.parametrize("argv, message", [
    (["solve", "--robot", "ur5", "--target", "1 2 3"], "7 numbers"),
    (["solve", "--robot", "/nonexistent.yaml", "--target", "0 0 0 0 0 0 1"], "cannot read"),
    (["paper-example", "--robot", "/nonexistent.yaml"], "no robot file"),
    (["call"], "--paper-example"),
    (["call", "--target", "1 2 nope"], "not a number"),
    (["call", "--paper-example", "--config", "/nonexistent.yaml"], "no such file"),
    (["call", "--paper-example", "--config", config_path("ur5")], "7-joint"),
    (["send-target"], "give --target"),
    (["send-target", "--target", "1 2 3 0 0 0 1", "--count", "0"], "--count"),
    (["teleop-circle", "--radius", "-1"], "--radius must be a positive"),
    (["compute-ik", "--group", "g"], "give --target"),
    (["compute-ik", "--group", "g", "--target", "0 0 0 0 0 0 1", "--timeout", "-0.5"],
     "--timeout must be"),
    (["compute-ik", "--group", "g", "--target", "0 0 0 0 0 0 1", "--joint-constraint", "j 1"],
     "NAME POSITION ABOVE BELOW"),
    (["compute-fk"], "give --links"),
    (["teleop-circle", "--config", "/nonexistent.yaml"], "no such file"),
])
def test_bad_input_of_every_command_is_one_line_and_exit_2(capsys, argv, message):
    code, out, err = run(capsys, *argv)
    assert code == cli.EXIT_BAD_INPUT, err
    assert err.count("\n") == 1 and err.startswith(f"residual-ik {argv[0]}: error: ")
    assert message in err and "Traceback" not in err and out == ""


def test_argparse_errors_exit_2_without_a_traceback(capsys):
    for argv in (["bogus"], ["solve", "--target", "0 0 0 0 0 0 1"], ["call", "--mode", "x"]):
        with pytest.raises(SystemExit) as exc:
            cli.main(argv)
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert "error:" in err.splitlines()[-1] and "Traceback" not in err


BLOCK_ROS = """
    import sys

    class _Missing:
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in ("rclpy", "geometry_msgs", "ros2_residual_ik_interfaces"):
                raise ModuleNotFoundError(f"No module named {name!r} (blocked by the test)")
            return None

    sys.meta_path.insert(0, _Missing())
"""


@pytest.fixture
def no_ros_env(tmp_path):
    (tmp_path / "sitecustomize.py").write_text(textwrap.dedent(BLOCK_ROS))
    return dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), ROOT]))


@pytest.mark.parametrize("argv", [
    ["call", "--target", "1 2 3 0 0 0 1", "--wait", "0"],
    ["send-target", "--target", "1 2 3 0 0 0 1"],
    ["teleop-circle", "--duration", "1"],
])
def test_ros_commands_without_ros_are_exit_3_in_one_line(no_ros_env, argv):
    """The program itself (python -m ros2_residual_ik.cli) with rclpy unimportable: the
    ROS commands end with one line and exit 3."""
    proc = subprocess.run([sys.executable, "-m", "ros2_residual_ik.cli", *argv], cwd=ROOT,
                          env=no_ros_env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == client.EXIT_ROS_MISSING, proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith(f"residual-ik {argv[0]}: error: rclpy or the ROS message")


def test_offline_commands_run_without_ros(no_ros_env):
    proc = subprocess.run([sys.executable, "-m", "ros2_residual_ik.cli", "paper-example",
                           "--json"], cwd=ROOT, env=no_ros_env, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    assert d["G_final"] < 1e-10 and d["paper_iterations"] == 13
