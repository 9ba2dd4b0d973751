"""The mock joint_trajectory_controller (ros/mock_controller.py): its log, a line when its
report changes (a motion starts or ends, a trajectory arrives or is rejected, a new
largest |v|, |a|, |jerk|), never the same line again; its ~/report topic; and its
delivery delay (a slow link: order kept, nothing executed before its delay, a message
delayed past its own end rejected as JTC rejects it)."""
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
        assert all(a != b for a, b in zip(texts, texts[1:]))
        # while it moves, one line per report period at most; at rest at once, then silence
        moving = [t for t, x in lines if x.startswith("moving")]
        assert all(b - a >= 0.3e9 for a, b in zip(moving, moving[1:]))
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


# -- a slow link: delivery_delay ------------------------------------------------------------

def stamped_move(robot, start, delta, seconds, stamp_ns):
    """``one_joint_move`` with an absolute header stamp [ns]."""
    msg = one_joint_move(robot, start, delta, seconds)
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 10**9)
    return msg


def test_a_delayed_message_is_not_executed_before_its_delay(context):
    """Fixed 50 ms: the arm stays at rest until the hand-over tick, then moves; without
    a delay the same message moves it at the first tick."""
    t0 = 1000 * 10**9
    starts = {}
    for delay in (0.0, 0.05):
        ctl = controller(context, delivery_delay=delay, history_length=1000)
        try:
            robot = ctl.robot
            ctl._on_trajectory(one_joint_move(robot, robot.mid, 0.1, 0.5), now=t0)
            drive(ctl, t0 + 2 * MS, 0.2)
            moving = [t for t, _, v, a in ctl.history if np.any(v) or np.any(a)]
            starts[delay] = moving[0] - t0
            still = [(p, v) for t, p, v, _ in ctl.history if t < moving[0]]
            assert all(np.array_equal(p, robot.mid) and not np.any(v) for p, v in still)
            (stamp, receipt, handed), = ctl.deliveries
            assert (stamp, receipt, handed) == (0, t0, t0 + int(delay * 1e9))
        finally:
            ctl.destroy_node()
    assert starts[0.0] == 2 * MS
    assert starts[0.05] == 50 * MS


def test_delivery_keeps_the_order_under_a_uniform_delay(context):
    """Uniform in [0, 100 ms], 20 messages 5 ms apart, then 20 messages 150 ms apart: each
    is handed over in the order it came, at receipt + a draw or with the one before it,
    never earlier; the draws of the spaced ones span the range; the arm ends on the last
    message's goal."""
    t0 = 1000 * 10**9
    ctl = controller(context, delivery_delay=0.0, delivery_delay_max=0.1, delivery_seed=7,
                     history_length=2000)
    try:
        robot = ctl.robot
        receipts = [t0 + k * 5 * MS for k in range(20)] + \
            [t0 + 200 * MS + k * 150 * MS for k in range(20)]
        t = t0
        for k, r in enumerate(receipts):
            while t < r:
                ctl._update(t)
                t += 2 * MS
            ctl._on_trajectory(one_joint_move(robot, robot.mid, 0.001 * (k + 1), 0.05),
                               now=r)
        drive(ctl, t, 1.0)
        assert [r for _, r, _ in ctl.deliveries] == receipts   # in order, none lost
        handed = np.array([h for _, _, h in ctl.deliveries])
        delay = handed - np.array(receipts)
        assert np.all(np.diff(handed) >= 0) and np.all(delay >= 0)
        held = np.r_[False, handed[1:] == handed[:-1]]
        assert np.all(delay[~held] <= 100 * MS)
        assert held[:20].any()                # a draw would have overtaken: order kept
        spaced = delay[20:]
        assert not held[20:].any()
        assert spaced.min() < 25 * MS and spaced.max() > 75 * MS
        end = robot.mid.copy()
        end[0] += 0.04
        np.testing.assert_allclose(ctl.model.command.position, end, atol=1e-12)
        assert ctl.received == 40 and ctl.rejected == 0
    finally:
        ctl.destroy_node()


def test_a_message_delayed_past_its_own_end_is_rejected(context):
    """Stamped, 30 ms long: handed over 20 ms late it is executed (sampled 20 ms in);
    50 ms late it ends in the past and the controller rejects it, as JTC does, and keeps
    the arm where it was."""
    t0 = 1000 * 10**9
    for delay, rejected in ((0.02, 0), (0.05, 1)):
        ctl = controller(context, delivery_delay=delay, report_period=0.3)
        try:
            robot = ctl.robot
            ctl._on_trajectory(stamped_move(robot, robot.mid, 0.001, 0.03, t0), now=t0)
            lines = [x for _, x in drive(ctl, t0, 0.5)]
            assert ctl.rejected == rejected and ctl.received == 1
            moved = ctl.model.command.position[0] - robot.mid[0]
            assert moved == (pytest.approx(0.001, abs=1e-12) if rejected == 0 else 0.0)
            assert f"1 trajectories received, {rejected} rejected" in lines[-1]
        finally:
            ctl.destroy_node()


def test_a_negative_delay_is_refused(context):
    from ros2_residual_ik.errors import ConfigError
    with pytest.raises(ConfigError, match="delivery_delay"):
        controller(context, delivery_delay=-0.01)


def test_the_report_is_published_with_the_peaks_since_the_start(context):
    """~/report carries the counts, the last motion's peaks and the largest since the
    start: after a fast move and a slow one, the slow one's peaks and the fast one's."""
    import json

    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    ctl = controller(context)
    listener = __import__("rclpy").create_node("report_listener", context=context,
                                               namespace=ctl.get_namespace())
    got = []
    listener.create_subscription(String, "mock_joint_trajectory_controller/report",
                                 lambda m: got.append(json.loads(m.data)), 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(listener)
    try:
        robot, t0 = ctl.robot, 1000 * 10**9
        ctl._on_trajectory(one_joint_move(robot, robot.mid, 0.2, 1.0), now=t0)
        drive(ctl, t0, 2.0)
        q = ctl.model.command.position
        ctl._on_trajectory(one_joint_move(robot, q, 0.05, 1.0), now=t0 + 2 * 10**9)
        drive(ctl, t0 + 2 * 10**9, 2.0)
        ctl._check_report(t0 + 4 * 10**9)
        end = time.monotonic() + 5.0
        while not (got and got[-1]["received"] == 2 and not got[-1]["moving"]) \
                and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
        report = got[-1]
        assert (report["received"], report["rejected"], report["motions"]) == (2, 0, 2)
        v_fast, v_slow = 0.3 / robot.max_velocity[0], 0.075 / robot.max_velocity[0]
        assert report["peaks"][0] == pytest.approx(v_slow, abs=1.5e-3)
        assert report["peaks_overall"][0] == pytest.approx(v_fast, abs=1.5e-3)
        assert report["delivery_delay"] == [0.0, 0.0]
    finally:
        executor.shutdown()
        listener.destroy_node()
        ctl.destroy_node()


def test_a_late_timer_runs_the_cycles_it_missed(context):
    """The cycles lie on a 2 ms grid whenever the timer fires: a callback 7 ms late runs
    the three cycles it missed; after a stall of over MAX_CATCH_UP cycles the grid
    restarts."""
    from ros2_residual_ik.ros.mock_controller import MAX_CATCH_UP
    ctl = controller(context, history_length=100)
    try:
        t0 = 1000 * 10**9
        for t in (t0, t0 + 7 * MS, t0 + 7 * MS, t0 + 9 * MS):
            ctl._update(t)
        stall = t0 + 8 * MS + (MAX_CATCH_UP + 1) * 2 * MS
        ctl._update(stall)
        ctl._update(stall + 3 * MS)
        times = [h[0] - t0 for h in ctl.history]
        assert times == [0, 2 * MS, 4 * MS, 6 * MS, 8 * MS, stall - t0, stall - t0 + 2 * MS]
    finally:
        ctl.destroy_node()


def test_a_delay_from_the_stamp_counts_the_transport_in(context):
    """delivery_delay_from: stamp, 50 ms: a message 30 ms in transit is handed over 20 ms
    after receipt, one 80 ms in transit at receipt (never before), one without a stamp
    50 ms after receipt."""
    t0 = 1000 * 10**9
    ctl = controller(context, delivery_delay=0.05, delivery_delay_from="stamp",
                     history_length=100)
    try:
        robot = ctl.robot
        for k, transit in enumerate((30 * MS, 80 * MS)):
            r = t0 + k * 200 * MS
            ctl._on_trajectory(stamped_move(robot, robot.mid, 0.001, 1.0, r - transit), now=r)
            drive(ctl, r, 0.2)
        ctl._on_trajectory(one_joint_move(robot, robot.mid, 0.001, 1.0), now=t0 + 400 * MS)
        drive(ctl, t0 + 400 * MS, 0.2)
        handed = [h - r for _, r, h in ctl.deliveries]
        assert handed == [20 * MS, 0, 50 * MS]
    finally:
        ctl.destroy_node()
