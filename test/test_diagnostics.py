"""The diagnostics levels and the markers' content, as plain functions (message classes,
no DDS): every documented threshold on both sides."""
import math

import numpy as np
import pytest

pytest.importorskip("diagnostic_msgs.msg")
pytest.importorskip("visualization_msgs.msg")

from builtin_interfaces.msg import Time  # noqa: E402
from visualization_msgs.msg import Marker  # noqa: E402

from ros2_residual_ik import load_robot  # noqa: E402
from ros2_residual_ik.ros import diagnostics as d  # noqa: E402
from ros2_residual_ik.ros.codes import FAILURE, FRAME_TRANSFORM_FAILURE, NO_IK_SOLUTION, SUCCESS  # noqa: E402
from ros2_residual_ik.ros.markers import answer_markers  # noqa: E402

from conftest import config_path  # noqa: E402

T = d.Thresholds(failure_ratio_warn=0.5, teleop_lag_warn=0.05, teleop_lag_error=0.25,
                 joint_state_timeout=1.0)


def window(*codes):
    return d.Window(1.0, [(c, 1e-4) for c in codes])


def test_solver_levels():
    assert d.solver_level(False, window(), T)[0] == d.ERROR
    assert d.solver_level(True, window(), T) == (d.OK, "ready")
    assert d.solver_level(True, window(SUCCESS, SUCCESS, NO_IK_SOLUTION), T)[0] == d.OK  # 1 of 3
    assert d.solver_level(True, window(SUCCESS, NO_IK_SOLUTION), T)[0] == d.WARN  # half failed
    level, message = d.solver_level(True, window(SUCCESS, SUCCESS, SUCCESS, FAILURE), T)
    assert level == d.ERROR and "internal" in message


def test_joint_state_levels():
    assert d.joint_state_level(0.2, [], T)[0] == d.OK
    level, message = d.joint_state_level(1.5, [], T)
    assert level == d.WARN and "stale" in message
    assert d.joint_state_level(math.inf, ["j1"], T)[0] == d.WARN
    off = d.Thresholds(joint_state_timeout=0.0)     # 0: never stale
    assert d.joint_state_level(100.0, [], off)[0] == d.OK


def teleop(**counts):
    return {f"targets_{k}": v for k, v in counts.items()}


def test_teleop_levels():
    assert d.teleop_level({}, None, T) == (d.OK, "idle")
    assert d.teleop_level(teleop(received=10, solved=10), 0.004, T)[0] == d.OK
    assert d.teleop_level(teleop(received=10, solved=10), 0.06, T)[0] == d.WARN
    assert d.teleop_level(teleop(received=10, solved=10), 0.3, T)[0] == d.ERROR
    assert d.teleop_level(teleop(received=10, solved=9, stale=1), 0.004, T)[0] == d.WARN
    assert d.teleop_level(teleop(received=10, solved=9, failed=1), 0.004, T)[0] == d.WARN
    assert d.teleop_level(teleop(received=10, solved=4, superseded=6), 0.004, T)[0] == \
        d.WARN
    assert d.teleop_level(teleop(received=10, solved=6, superseded=4), 0.004, T)[0] == d.OK
    level, message = d.teleop_level(teleop(received=5, stale=5), None, T)
    assert level == d.ERROR and "none of 5" in message


def test_frames_level():
    assert d.frames_level(window(SUCCESS, SUCCESS))[0] == d.OK
    assert d.frames_level(window(SUCCESS, FRAME_TRANSFORM_FAILURE))[0] == d.WARN


def test_collision_level_says_what_is_checked_and_what_was_refused():
    from bench.real_urdfs import installed, load_with_srdf
    if not installed("example-robot-data"):
        pytest.skip("example-robot-data not installed")
    robot = load_with_srdf("ur5")
    level, message = d.collision_level(robot, {})
    assert level == d.OK and "17 pairs and 0 obstacles" in message
    level, message = d.collision_level(robot, {"targets_in_collision": 2,
                                               "motions_in_collision": 1})
    assert level == d.WARN and "2 teleop targets in collision, 1 motions" in message
    plain = load_robot(config_path("seed_7dof"))
    assert d.collision_level(plain, {})[1].startswith("no collision geometry")
    assert d.collision_summary(robot)["collision model"] == "8 geometries, 17 pairs"


def test_reporter_counts_per_period_and_names_each_status():
    robot = load_robot(config_path("seed_7dof"))
    reporter = d.Reporter("/left/residual_ik")
    stats = {"targets_received": 10, "targets_solved": 10, "service_calls": 2}
    kw = dict(hardware_id="arm_1", robot=robot, joint_state=(0.1, []),
              lag=0.01, thresholds=T, frames={"tf": "tf_topics"})
    kw["stamp"] = Time(sec=5)
    first = reporter.report(window=window(SUCCESS, SUCCESS), stats=stats, **kw)
    names = [s.name for s in first.status]
    assert names == ["left/residual_ik: IK solver", "left/residual_ik: joint states",
                     "left/residual_ik: teleop", "left/residual_ik: frames",
                     "left/residual_ik: collisions"]
    assert {s.hardware_id for s in first.status} == {"arm_1"}
    teleop_values = {kv.key: kv.value for kv in first.status[2].values}
    assert teleop_values["targets in period"] == "10"
    second = reporter.report(window=window(), stats=dict(stats, targets_received=13,
                                                         targets_solved=13), **kw)
    teleop_values = {kv.key: kv.value for kv in second.status[2].values}
    assert teleop_values["targets in period"] == "3"         # the delta, not the total
    assert teleop_values["targets_received (total)"] == "13"
    assert first.header.stamp.sec == 5


def test_markers_of_an_answer():
    robot = load_robot(config_path("seed_7dof"))
    target = robot.fk(np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]))
    reached = robot.fk(np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.71]))
    msg = answer_markers("base_link", Time(), SUCCESS, "SUCCESS", target, reached, scale=0.2)
    kinds = [(m.id, m.type, m.action) for m in msg.markers]
    assert kinds == [(0, Marker.ARROW, Marker.ADD), (1, Marker.ARROW, Marker.ADD),
                     (2, Marker.LINE_LIST, Marker.ADD), (3, Marker.TEXT_VIEW_FACING,
                                                         Marker.ADD)]
    line = msg.markers[2]
    assert np.allclose([[p.x, p.y, p.z] for p in line.points],
                       [reached[:3, 3], target[:3, 3]])
    assert msg.markers[0].scale.x == pytest.approx(0.2)
    assert msg.markers[1].color.a == 0.5 and msg.markers[0].color.g > 0.5
    failed = answer_markers("base_link", Time(), FRAME_TRANSFORM_FAILURE, "FRAME", None, reached)
    assert [m.action for m in failed.markers] == [Marker.DELETE, Marker.ADD, Marker.DELETE,
                                                  Marker.ADD]
    assert failed.markers[3].color.r > 0.8 and failed.markers[3].color.g < 0.2


def test_shipped_rviz_config_shows_the_nodes_markers():
    import yaml

    from conftest import CONFIG
    doc = yaml.safe_load(open(f"{CONFIG}/residual_ik.rviz"))
    displays = {d["Class"]: d for d in doc["Visualization Manager"]["Displays"]}
    markers = displays["rviz_default_plugins/MarkerArray"]
    assert markers["Topic"]["Value"] == "/residual_ik/markers"      # ~/markers of the node
    assert markers["Namespaces"] == {"residual_ik": True}
    assert "rviz_default_plugins/TF" in displays
    assert doc["Visualization Manager"]["Global Options"]["Fixed Frame"] == "base_link"
