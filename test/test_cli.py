"""`residual-ik solve` and `residual-ik paper-example`, run in-process."""
import json

import numpy as np
import pytest

from conftest import assert_solution, config_path
from ros2_residual_ik import cli, load_robot
from ros2_residual_ik.model.transforms import matrix_to_pose, pose_to_matrix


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
