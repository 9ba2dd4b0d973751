"""Tests of the command line's text parsing, the quaternion conversions and the ROS
commands of ``residual-ik`` (call, send-target), against stand-in services. No node is
needed."""
import math
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from ros2_residual_ik import cli
from ros2_residual_ik.errors import InvalidTargetError
from ros2_residual_ik.ik import paper
from ros2_residual_ik.model.parsing import ParseError, parse_joint_names, parse_numbers, parse_pose
from ros2_residual_ik.model.transforms import (
    matrix_to_quaternion,
    normalize_quaternion,
    quaternion_to_matrix,
)
from ros2_residual_ik.ros import client
from ros2_residual_ik.ros.client import ClientError, build_call_request, send_plan

from conftest import ros_import


def rotation_to_quaternion(m):
    return matrix_to_quaternion(m)


def quaternion_to_rotation(q):
    return quaternion_to_matrix(normalize_quaternion(q)[0])

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(REPO, "config", "seed_7dof.yaml")


def same_rotation(q1, q2, tol=1e-9):
    """Quaternions q and -q are the same rotation."""
    q1, q2 = np.asarray(q1), np.asarray(q2)
    return min(np.max(np.abs(q1 - q2)), np.max(np.abs(q1 + q2))) < tol


# ---------------------------------------------------------------- parsing

@pytest.mark.parametrize("text", ["1 2 3", "1,2,3", "[1, 2, 3]", " 1 ,  2;3 ", "(1 2 3)"])
def test_parse_numbers_separators(text):
    assert parse_numbers(text) == [1.0, 2.0, 3.0]


def test_parse_numbers_scientific_and_negative():
    assert parse_numbers("-1e-3 +2.5 -0") == [-0.001, 2.5, 0.0]


@pytest.mark.parametrize("text", ["", "  ", "[]", "1 two 3", "1 nan", "inf 1", None])
def test_parse_numbers_rejects(text):
    with pytest.raises(ParseError):
        parse_numbers(text, "--seed")


def test_parse_numbers_message_names_option_and_word():
    with pytest.raises(ParseError, match=r"--seed: 'abc' is not a number"):
        parse_numbers("1 abc", "--seed")


def test_parse_pose_seven_numbers_normalizes_quaternion():
    pos, quat = parse_pose("1 2 3 0 0 0 2")
    assert pos == (1.0, 2.0, 3.0)
    assert quat == (0.0, 0.0, 0.0, 1.0)


def test_parse_pose_three_numbers_only_with_position_only():
    assert parse_pose("1 2 3", position_only=True) == ((1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0))
    with pytest.raises(ParseError, match="7 numbers"):
        parse_pose("1 2 3")


@pytest.mark.parametrize("text", ["1 2 3 4", "1 2 3 0 0 0 1 5", "1 2 3 0 0 0 0"])
def test_parse_pose_rejects_bad_counts_and_zero_quaternion(text):
    with pytest.raises(ParseError):
        parse_pose(text)


def test_parse_joint_names():
    assert parse_joint_names(["a", "b,c", "d e"]) == ["a", "b", "c", "d", "e"]
    assert parse_joint_names(None) == []
    with pytest.raises(ParseError, match="repeat"):
        parse_joint_names(["a", "a"])


# ---------------------------------------------------------------- quaternions

def test_identity_and_half_turns():
    assert same_rotation(rotation_to_quaternion(np.eye(3)), (0, 0, 0, 1))
    assert same_rotation(rotation_to_quaternion(np.diag([1.0, -1.0, -1.0])), (1, 0, 0, 0))
    assert same_rotation(rotation_to_quaternion(np.diag([-1.0, 1.0, -1.0])), (0, 1, 0, 0))
    assert same_rotation(rotation_to_quaternion(np.diag([-1.0, -1.0, 1.0])), (0, 0, 1, 0))


def test_quarter_turn_about_z_ros_order():
    r = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    s = math.sqrt(0.5)
    assert np.allclose(rotation_to_quaternion(r), (0.0, 0.0, s, s))


def test_accepts_4x4_transform():
    t = np.eye(4)
    t[:3, :3] = Rotation.from_euler("xyz", [0.1, -0.2, 0.3]).as_matrix()
    t[:3, 3] = (5, 6, 7)
    assert same_rotation(rotation_to_quaternion(t), Rotation.from_matrix(t[:3, :3]).as_quat())


@pytest.mark.parametrize("bad", [np.eye(2), np.zeros((3, 4)), np.full((3, 3), np.nan)])
def test_rejects_bad_matrices(bad):
    with pytest.raises(ValueError):
        rotation_to_quaternion(bad)


unit_quaternions = st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4).filter(
    lambda v: np.linalg.norm(v) > 1e-3)


@settings(max_examples=300, deadline=None)
@given(unit_quaternions)
def test_round_trip_and_agrees_with_scipy(v):
    q = np.asarray(v) / np.linalg.norm(v)
    r = quaternion_to_rotation(q)
    assert np.allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(r), 1.0)
    assert np.allclose(r, Rotation.from_quat(q).as_matrix(), atol=1e-12)  # scipy: x y z w
    back = rotation_to_quaternion(r)
    assert back[3] >= 0
    assert np.isclose(np.linalg.norm(back), 1.0)
    assert same_rotation(back, q, tol=1e-9)


@settings(max_examples=100, deadline=None)
@given(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1))
def test_near_half_turns(x, y, z):
    axis = np.array([x, y, z])
    if np.linalg.norm(axis) < 1e-3:
        axis = np.array([0.0, 0.0, 1.0])
    axis /= np.linalg.norm(axis)
    for angle in (math.pi, math.pi - 1e-7, -math.pi + 1e-9):
        r = Rotation.from_rotvec(axis * angle).as_matrix()
        assert np.allclose(quaternion_to_rotation(rotation_to_quaternion(r)), r, atol=1e-9)


@pytest.mark.parametrize("scale", [1e-300, 1e-160, 1e154, 1e300, 1e307])
def test_normalize_quaternion_neither_overflows_nor_underflows(scale):
    q = np.array([1.19, 3.46, -8.97, 2.48])
    unit, norm = normalize_quaternion(q * scale)
    assert np.allclose(unit, q / np.linalg.norm(q), rtol=1e-12, atol=0)
    assert norm > 0


@pytest.mark.parametrize("bad", [[0, 0, 0, 0], [np.nan, 0, 0, 1], [np.inf, 0, 0, 1],
                                 [1.0, 2.0, 3.0]])
def test_normalize_quaternion_refuses_zero_and_non_finite(bad):
    with pytest.raises(InvalidTargetError):
        normalize_quaternion(bad)


# ---------------------------------------------------------------- the paper's example

def test_paper_example_target_is_fk_of_theta1():
    from ros2_residual_ik import load_robot

    ex = client.paper_example(CONFIG)
    t = load_robot(CONFIG).fk(np.array(paper.THETA_1))
    assert np.allclose(ex["position"], t[:3, 3])
    assert np.allclose(quaternion_to_rotation(ex["quaternion"]), t[:3, :3], atol=1e-9)
    # FK(theta(1)) of the fitted model (docs/paper-notes.md): p = (2.031, 0.749, 1.623)
    assert np.allclose(ex["position"], (2.031, 0.749, 1.623), atol=1e-3)
    assert ex["seed"] == paper.THETA_0.tolist()
    assert ex["joint_names"] == [f"joint{i}" for i in range(1, 8)]
    assert ex["frame"] == "base_link"


def test_paper_example_missing_config_is_a_client_error():
    with pytest.raises(ClientError, match="no such file"):
        client.paper_example("/nonexistent/robot.yaml")


# ---------------------------------------------------------------- argument handling

def parse(*argv):
    return cli.build_parser().parse_args(list(argv))


def test_call_request_defaults():
    fields = build_call_request(parse("call", "--target", "1 2 3 0 0 0 1"))
    assert fields == {
        "frame": "base_link", "position": [1.0, 2.0, 3.0], "quaternion": [0.0, 0.0, 0.0, 1.0],
        "seed_names": [], "seed": [], "timeout": 0.0, "mode": "", "position_only": False,
        "publish_trajectory": True,
    }


def test_call_request_options():
    fields = build_call_request(parse(
        "call", "--target", "1 2 3", "--position-only", "--frame", "world", "--seed", "0.1 0.2",
        "--joint-names", "a", "b", "--timeout", "0.5", "--mode", "distance", "--no-publish"))
    assert fields["frame"] == "world"
    assert fields["position_only"] and not fields["publish_trajectory"]
    assert fields["seed_names"] == ["a", "b"] and fields["seed"] == [0.1, 0.2]
    assert fields["timeout"] == 0.5 and fields["mode"] == "distance"


def test_negative_timeout_is_passed_on_for_the_node_to_answer():
    assert build_call_request(parse("call", "--target", "1 2 3 0 0 0 1",
                                    "--timeout", "-1"))["timeout"] == -1.0


def test_call_request_paper_example():
    fields = build_call_request(parse("call", "--paper-example", "--config", CONFIG))
    ex = client.paper_example(CONFIG)
    assert fields["position"] == list(ex["position"])
    assert fields["seed"] == paper.THETA_0.tolist()
    assert fields["seed_names"] == ex["joint_names"]


@pytest.mark.parametrize("argv, match", [
    (["call"], "--paper-example"),
    (["call", "--paper-example", "--target", "1 2 3 0 0 0 1"], "exclude"),
    (["call", "--target", "1 2 3 0 0 0 1", "--seed", "1 2", "--joint-names", "a"], "names"),
    (["call", "--target", "1 2 3 0 0 0 1", "--wait", "-1"], "--wait"),
    (["call", "--target", "1 2 3 0 0 0 1", "--timeout", "nan"], "--timeout"),
])
def test_call_request_errors(argv, match):
    with pytest.raises(ClientError, match=match):
        build_call_request(parse(*argv))


def test_bad_mode_is_an_argparse_error(capsys):
    with pytest.raises(SystemExit) as exc:
        parse("call", "--target", "1 2 3 0 0 0 1", "--mode", "fast")
    assert exc.value.code == 2


@pytest.mark.parametrize("argv, plan", [
    ([], (1, 10.0)),
    (["--count", "5"], (5, 10.0)),
    (["--count", "5", "--rate", "50"], (5, 50.0)),
    (["--rate", "20", "--duration", "1.5"], (30, 20.0)),
    (["--rate", "20"], (None, 20.0)),
])
def test_send_plan(argv, plan):
    assert send_plan(parse("send-target", "--target", "1 2 3 0 0 0 1", *argv)) == plan


@pytest.mark.parametrize("argv", [["--count", "0"], ["--rate", "0"], ["--rate", "-1"],
                                  ["--duration", "1"], ["--count", "2", "--duration", "1"],
                                  ["--rate", "5", "--duration", "0"]])
def test_send_plan_errors(argv):
    with pytest.raises(ClientError):
        send_plan(parse("send-target", "--target", "1 2 3 0 0 0 1", *argv))


@pytest.mark.parametrize("argv", [["call", "--target", "1 2 nope"],
                                  ["send-target", "--target", "1 2"],
                                  ["send-target"]])
def test_user_errors_give_one_line_and_exit_2(argv, capsys):
    assert cli.main(argv) == client.EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "error:" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_service_not_available_exit_code(capsys):
    ros_import("rclpy")
    ros_import("ros2_residual_ik_interfaces.srv")
    code = cli.main(["call", "--target", "1 2 3 0 0 0 1", "--wait", "0.3",
                        "--service", f"/no_such_solve_ik_{os.getpid()}"])
    assert code == client.EXIT_UNAVAILABLE
    err = capsys.readouterr().err
    assert "not available after 0.3 s" in err and "Traceback" not in err


# ---------------------------------------------------------------- output

def test_format_response():
    d = {
        "success": True, "error_code": 1, "error_name": "SUCCESS", "message": "converged",
        "solution": {"name": ["j1", "joint2"], "position": [0.5, -0.25]},
        "position_error": 1e-9, "orientation_error": 2e-9, "iterations": 13,
        "solve_time": 0.0021,
        "trajectory": {"joint_names": ["j1", "joint2"], "points": [
            {"time_from_start": 0.1 * i, "positions": [0.05 * i, -0.025 * i], "velocities": []}
            for i in range(30)]},
    }
    text = client.format_response(d, max_points=6)
    assert "SUCCESS (1)" in text and "converged" in text
    assert "j1" in text and "-0.250000" in text
    assert "iterations:        13" in text and "2.100 ms" in text
    assert "30 points over 2.900 s" in text and "..." in text
    assert text.count("t=") == 6
    d["trajectory"]["points"] = []
    assert "trajectory:        none" in client.format_response(d)


def test_error_code_names_match_the_srv_constants():
    """The client names an answer's code by the constant SolveIK.srv declares for it (read
    through ros/codes.py), and a code it does not declare as UNKNOWN."""
    srv = ros_import("ros2_residual_ik_interfaces.srv")
    Response = srv.SolveIK.Response
    names = [n for n in dir(Response) if n.isupper() and isinstance(getattr(Response, n), int)]
    assert {"SUCCESS", "NO_IK_SOLUTION", "TIMED_OUT", "FRAME_TRANSFORM_FAILURE"} <= set(names)
    for name in names:
        resp = Response(error_code=getattr(Response, name))
        assert client.response_to_dict(resp)["error_name"] == name
    assert client.response_to_dict(Response(error_code=12345))["error_name"] == "UNKNOWN"


# ---------------------------------------------------------------- against a stand-in server

@pytest.fixture
def ros_stub():
    """A throw-away rclpy node in its own context, spun in a background thread."""
    rclpy = ros_import("rclpy")
    import threading

    from rclpy.executors import SingleThreadedExecutor

    ctx = rclpy.context.Context()
    rclpy.init(args=[], context=ctx)
    node = rclpy.create_node(f"client_test_stub_{os.getpid()}", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    def spin():
        try:
            executor.spin()
        except Exception:  # the context went away under a running callback at teardown
            pass

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    yield node
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=ctx)
    thread.join(timeout=2)


def test_call_round_trip_with_a_stub_service(ros_stub, capsys):
    srv = ros_import("ros2_residual_ik_interfaces.srv")
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    seen = []
    traj_topic = f"/stub_joint_trajectory_{os.getpid()}"
    traj_pub = ros_stub.create_publisher(JointTrajectory, traj_topic, 10)

    def answer(request, response):
        seen.append(request)
        response.success = True
        response.error_code = response.SUCCESS
        response.message = "stub"
        response.solution.name = list(request.seed.name)
        response.solution.position = [v + 1.0 for v in request.seed.position]
        response.trajectory.joint_names = list(request.seed.name)
        for i in range(3):
            p = JointTrajectoryPoint()
            p.positions = [float(i)] * len(request.seed.position)
            p.time_from_start.nanosec = 250_000_000 * i
            response.trajectory.points.append(p)
        response.iterations = 13
        response.solve_time = 0.002
        traj_pub.publish(response.trajectory)
        return response

    name = f"/stub_solve_ik_{os.getpid()}"
    ros_stub.create_service(srv.SolveIK, name, answer)
    code = cli.main(["call", "--paper-example", "--config", CONFIG, "--service", name,
                        "--wait", "10", "--mode", "speed", "--timeout", "0.5",
                        "--echo-trajectory", traj_topic])
    out = capsys.readouterr().out
    assert code == client.EXIT_OK, out
    (req,) = seen
    ex = client.paper_example(CONFIG)
    assert req.target.header.frame_id == "base_link"
    assert np.allclose([req.target.pose.position.x, req.target.pose.position.y,
                        req.target.pose.position.z], ex["position"])
    q = req.target.pose.orientation
    assert np.allclose([q.x, q.y, q.z, q.w], ex["quaternion"])
    assert list(req.seed.position) == paper.THETA_0.tolist()
    assert req.mode == "speed" and req.timeout == 0.5 and req.publish_trajectory
    assert "SUCCESS (1)" in out and "joint7" in out and "3 points over 0.500 s" in out
    assert f"published on {traj_topic}:" in out and out.count("3 points over 0.500 s") == 2

    code = cli.main(["call", "--target", "1 2 3 0 0 0 1", "--seed", "0 0",
                        "--joint-names", "a b", "--service", name, "--json"])
    import json
    d = json.loads(capsys.readouterr().out)
    assert code == 0 and d["solution"] == {"name": ["a", "b"], "position": [1.0, 1.0]}


def test_send_target_publishes_count_messages(ros_stub, capsys):
    import threading

    from geometry_msgs.msg import PoseStamped

    got, lock = [], threading.Lock()

    def on_msg(msg):
        with lock:
            got.append(msg)

    topic = f"/stub_target_pose_{os.getpid()}"
    ros_stub.create_subscription(PoseStamped, topic, on_msg, 10)
    code = cli.main(["send-target", "--target", "0.5 0 1 0 0 0 1", "--frame", "world",
                        "--count", "4", "--rate", "40", "--topic", topic, "--wait", "10"])
    assert code == 0
    out = capsys.readouterr().out
    assert f"4/4 to {topic}" in out
    import time
    end = time.monotonic() + 5
    while len(got) < 4 and time.monotonic() < end:
        time.sleep(0.05)
    assert len(got) == 4
    assert got[0].header.frame_id == "world" and got[0].pose.position.z == 1.0


def test_no_response_is_exit_5_without_noise(ros_stub, capfd):
    srv = ros_import("ros2_residual_ik_interfaces.srv")
    import time

    def slow(request, response):
        time.sleep(2.5)
        return response

    name = f"/stub_slow_solve_ik_{os.getpid()}"
    ros_stub.create_service(srv.SolveIK, name, slow)
    code = cli.main(["call", "--target", "1 2 3 0 0 0 1", "--service", name, "--wait", "10",
                        "--response-timeout", "0.5"])
    err = capfd.readouterr().err
    assert code == client.EXIT_NO_RESPONSE
    assert "no response from" in err and "never retrieved" not in err and "Traceback" not in err


def test_waiting_for_the_service_says_so_while_it_waits(monkeypatch, capsys):
    """A node on a machine's first run compiles for about a minute before it serves: the
    client's wait prints progress instead of sitting silent, and still gives up at the
    end of --wait."""
    import time as _time

    class Service:
        def __init__(self, ready_after):
            self.t0, self.ready_after = _time.monotonic(), ready_after

        def service_is_ready(self):
            return _time.monotonic() - self.t0 >= self.ready_after

        def wait_for_service(self, timeout_sec):
            end = _time.monotonic() + timeout_sec
            while _time.monotonic() < end:
                if self.service_is_ready():
                    return True
                _time.sleep(0.005)
            return self.service_is_ready()

    monkeypatch.setattr(client, "PROGRESS_PERIOD", 0.05)
    assert client.wait_for_service(Service(0.18), "/solve_ik", 5.0)
    lines = [x for x in capsys.readouterr().err.splitlines() if "waiting for /solve_ik" in x]
    assert 2 <= len(lines) <= 4, lines
    assert not client.wait_for_service(Service(10.0), "/solve_ik", 0.12)
    assert "of 0.12 s" in capsys.readouterr().err
