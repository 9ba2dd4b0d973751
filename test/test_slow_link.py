"""ACCEPTANCE TEST of the delay rule (issue: teleop that a real arm survives, jerk-limited at
any delivery delay up to 100 ms): the node and the mock controller on one graph over DDS
on loopback, every JointTrajectory reaching the controller 30-70 ms after it was sent
(``delivery_delay``, order kept), a teleop stream executed under JTC's rules (jtc_model,
500 Hz). Its checks are behaviour, not speed: every commanded tick within the velocity,
acceleration and jerk limits, no message rejected, the arm on the last target.

Expected to fail against the node that plans from a 20 ms lead (the message is spliced
mid-motion, or ends in the past); remove the xfail once the node side lands."""
import threading
import time

import numpy as np
import pytest
from support.node import CONFIG, Q_HOME, Harness, pose_errors, pose_msg, wait_for
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from bench.common import circle
from ros2_residual_ik.config import read_parameter_file

DELAY = (0.03, 0.07)       # [s] uniform, on top of the in-process transport
RATE, SECONDS = 50.0, 2.0  # teleop targets per second, stream length


def start(context):
    """The node (its defaults) and the mock controller with the delay, in /slow_link."""
    from ros2_residual_ik.ros.mock_controller import MockJointTrajectoryController
    params = read_parameter_file(CONFIG)
    h = Harness(context, namespace="/slow_link",
                parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    ctl = MockJointTrajectoryController(
        context=context, namespace="/slow_link",
        parameter_overrides=[Parameter("robot_file", value=CONFIG),
                             Parameter("initial_positions", value=Q_HOME.tolist()),
                             Parameter("history_length", value=20000),
                             Parameter("delivery_delay", value=DELAY[0]),
                             Parameter("delivery_delay_max", value=DELAY[1]),
                             Parameter("delivery_seed", value=1)])
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(ctl)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    return h, ctl, executor


def stream(h, T0):
    """The circle's first half turn at RATE, then the last target three times more (a
    held device; target_pose is best effort). The last target."""
    for k in range(int(RATE * SECONDS)):
        T = circle(T0, k / RATE)
        msg = pose_msg(T)
        msg.header.stamp = h.client_node.get_clock().now().to_msg()
        h.target_pub.publish(msg)
        time.sleep(1.0 / RATE)
    for _ in range(3):
        msg.header.stamp = h.client_node.get_clock().now().to_msg()
        h.target_pub.publish(msg)
        time.sleep(1.0 / RATE)
    return T


def problems(robot, history, rejected):
    """What breaks the controller's rules in the executed ticks, as text (empty: none)."""
    t = np.array([x[0] for x in history], dtype=np.int64)
    P, V, A = (np.array([x[k] for x in history]) for k in (1, 2, 3))
    jerk = np.abs(np.diff(A, axis=0)) / (np.diff(t) * 1e-9)[:, None]
    out = []
    for name, values, limit in (("velocity", np.abs(V), robot.max_velocity),
                                ("acceleration", np.abs(A), robot.max_acceleration),
                                ("jerk", jerk, robot.max_jerk)):
        ratio = np.max(values / limit, axis=1)
        bad = ratio > 1.01
        if bad.any():
            out.append(f"{name} {ratio.max():.2f} x the limit ({bad.sum()} ticks)")
    if not all(robot.within_limits(q, tol=1e-9) for q in P):
        out.append("a position outside the joint limits")
    if rejected:
        out.append(f"{rejected} trajectories rejected")
    return out


@pytest.mark.xfail(strict=True, raises=AssertionError,
                   reason="acceptance test of the delay rule: today's node plans from a 20 ms "
                          "lead, so a message delivered 30-70 ms late is spliced mid-motion "
                          "(jerk spikes) or ends in the past (rejected); remove this xfail "
                          "when the node side lands")
def test_acceptance_delay_rule_a_teleop_stream_through_a_slow_link_keeps_the_limits(context):
    try:
        h, ctl, executor = start(context)
    except AssertionError as exc:        # a harness failure is not the expected failure
        raise RuntimeError(f"the node did not come up: {exc}") from exc
    try:
        robot = h.robot
        if not wait_for(lambda: h.node.joint_states.snapshot()[2] == [], 10.0):
            raise RuntimeError("no joint_states from the mock controller")
        T_last = stream(h, robot.fk(Q_HOME))
        commander = h.node.commander
        wait_for(lambda: not commander.timeline.running(commander.now()), 20.0)
        wait_for(lambda: ctl.report().waiting == 0 and not ctl.report().moving, 10.0)
        history = list(ctl.history)
        if ctl.received < 10 or len(history) < 500:
            raise RuntimeError(f"the loop did not run: {ctl.received} trajectories, "
                               f"{len(history)} ticks")
        found = problems(robot, history, ctl.rejected)
        assert not found, "; ".join(found)
        dp, dr = pose_errors(robot, history[-1][1], T_last)
        assert dp < 1e-4 and dr < 1e-4, (dp, dr)
    finally:
        executor.shutdown()
        ctl.destroy_node()
        h.close()
