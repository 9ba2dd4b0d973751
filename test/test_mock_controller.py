"""The mock joint_trajectory_controller's log (ros/mock_controller.py): a line when its
report changes (a motion starts or ends, a trajectory arrives or is rejected, a new
largest |v|, |a|, |jerk|), never the same line again."""
import os
import threading
import time

import numpy as np
import pytest

from conftest import config_path, ros_import

CONFIG = config_path("seed_7dof")
MS = 1_000_000
REPORT = "trajectories received"


@pytest.fixture(scope="module")
def context():
    rclpy = ros_import("rclpy")
    ctx = rclpy.Context()
    rclpy.init(args=[], context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def controller(context, **params):
    from rclpy.parameter import Parameter

    from ros2_residual_ik.ros.mock_controller import MockJointTrajectoryController
    params = dict({"robot_file": CONFIG}, **params)
    return MockJointTrajectoryController(
        context=context, namespace=f"/mock_log_{os.getpid()}",
        parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def test_an_idle_controller_logs_its_report_once(context, capfd):
    """Spun with its own timers for seven report periods and sent nothing: one line."""
    from rclpy.executors import SingleThreadedExecutor

    ctl = controller(context, report_period=0.2)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(ctl)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        time.sleep(1.5)
    finally:
        executor.shutdown()
        spinner.join(timeout=5)
        ctl.destroy_node()
    lines = [x for x in capfd.readouterr().err.splitlines() if REPORT in x]
    assert len(lines) == 1, lines
    assert "0 trajectories received, 0 rejected" in lines[0]


def one_joint_move(robot, start, delta, seconds, names=None):
    """A two-point JointTrajectory, stamp 0: from ``start`` at rest to ``start`` +
    ``delta`` on the first joint at rest, ``seconds`` later (a cubic: peak |v| is
    1.5 delta / seconds, at half time)."""
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    msg = JointTrajectory()
    msg.joint_names = list(names or robot.joint_names)
    end = np.array(start, dtype=float)
    end[0] += delta
    for t, q in ((0.0, start), (seconds, end)):
        p = JointTrajectoryPoint()
        p.positions = [float(x) for x in q]
        p.velocities = [0.0] * robot.n
        p.time_from_start.sec = int(t)
        p.time_from_start.nanosec = int(round((t - int(t)) * 1e9))
        msg.points.append(p)
    return msg


def drive(ctl, t0, seconds, tick=2 * MS, check_every=50):
    """The controller's update at 500 Hz and its report check every 0.1 s, by hand from
    t0 [ns]: the lines it logs, with their times."""
    lines = []
    for k in range(int(seconds * 1e9) // tick):
        t = t0 + k * tick
        ctl._update(t)
        if k % check_every == 0 and (line := ctl._check_report(t)) is not None:
            lines.append((t, line))
    return lines


def test_a_motion_is_logged_when_it_starts_and_when_it_ends(context):
    ctl = controller(context, report_period=0.3)
    try:
        robot, t0 = ctl.robot, 1000 * 10**9
        assert [x for _, x in drive(ctl, t0, 1.0)] == ["at rest: 0 trajectories received, "
                                                        "0 rejected"]
        ctl._on_trajectory(one_joint_move(robot, robot.mid, 0.1, 1.0))
        lines = drive(ctl, t0 + 10**9, 4.0)
        texts = [x for _, x in lines]
        assert texts[0].startswith("moving (motion 1): 1 trajectories received, 0 rejected")
        assert all(a != b for a, b in zip(texts, texts[1:], strict=False))
        # while it moves, one line per report period at most; at rest at once, then silence
        moving = [t for t, x in lines if x.startswith("moving")]
        assert all(b - a >= 0.3e9 for a, b in zip(moving, moving[1:], strict=False))
        assert 1 <= len(moving) <= 4
        (end_time, end), = [(t, x) for t, x in lines if x.startswith("at rest")]
        assert end == texts[-1] and end_time <= t0 + 2.1e9
        assert end.startswith("at rest after motion 1: 1 trajectories received, 0 rejected; "
                              "largest commanded |v| ")
        v = float(end.split("|v| ")[1].split(",")[0])
        assert v == pytest.approx(0.15 / robot.max_velocity[0], abs=1.5e-3)
        assert end.endswith("x the limits in that motion")
    finally:
        ctl.destroy_node()


def test_a_new_motion_starts_a_new_peak_and_a_rejection_is_logged_once(context):
    ctl = controller(context, report_period=0.3)
    try:
        robot, t0 = ctl.robot, 1000 * 10**9
        drive(ctl, t0, 0.2)
        ctl._on_trajectory(one_joint_move(robot, robot.mid, 0.2, 1.0))
        first = drive(ctl, t0 + 10**9, 2.0)[-1][1]
        q = ctl.model.command.position
        ctl._on_trajectory(one_joint_move(robot, q, -0.05, 1.0))
        second = drive(ctl, t0 + 3 * 10**9, 2.0)[-1][1]
        v1, v2 = (float(x.split("|v| ")[1].split(",")[0]) for x in (first, second))
        assert first.startswith("at rest after motion 1") and second.startswith(
            "at rest after motion 2: 2 trajectories received")
        assert v2 == pytest.approx(v1 / 4, abs=2e-3)   # this motion's peak, not the first's
        ctl._on_trajectory(one_joint_move(robot, q, 0.1, 1.0, names=["a"] * robot.n))
        assert ctl.rejected == 1
        lines = [x for _, x in drive(ctl, t0 + 5 * 10**9, 3.0)]
        assert lines == [second.replace("2 trajectories received, 0 rejected",
                                        "3 trajectories received, 1 rejected")]
    finally:
        ctl.destroy_node()
