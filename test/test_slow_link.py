"""ACCEPTANCE TEST of the delay rule (issue: teleop that a real arm survives, jerk-limited at
any delivery delay up to 100 ms): the node and the mock controller, each in its own
process as they run, over DDS on loopback; every JointTrajectory reaches the controller
late (``delivery_delay``, order kept), in either bridge mode, and a teleop stream is
executed under JTC's rules (jtc_model, 500 Hz). Its checks are behaviour, not speed: the
largest commanded velocity, acceleration and jerk within the limits, no message rejected,
the arm on the last target without passing it, a held target publishing nothing, and a
far target reached.

The link delays both ways (joint_states come back through it too), and the node runs with
its defaults (teleop.prediction)."""
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np
import pytest

from support.node import CONFIG, Q_HOME, SolveIK, pose_errors, pose_msg, rclpy, wait_for

from conftest import ROOT

# support.node skips (or fails) the module before the ROS imports below
# isort: split
import yaml
from geometry_msgs.msg import PoseStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from bench.common import circle
from bench.harness import NodeProcess
from ros2_residual_ik import load_robot
from ros2_residual_ik.model.config import read_parameter_file

RATE, SECONDS = 50.0, 2.0  # teleop targets per second, stream length


class Mock:
    """The mock controller as its own process in ``namespace``, with the delay."""

    def __init__(self, namespace, both_ways, delay, from_desired):
        args = [sys.executable, "-m", "ros2_residual_ik.ros.mock_controller", "--ros-args",
                "-r", f"__ns:={namespace}", "-p", f"robot_file:={CONFIG}",
                "-p", f"initial_positions:={Q_HOME.tolist()}",
                "-p", f"delivery_delay:={delay[0]}", "-p", f"delivery_delay_max:={delay[1]}",
                "-p", f"interpolate_from_desired_state:={str(from_desired).lower()}",
                "-p", "delivery_seed:=1", "-p", "delivery_delay_from:=stamp",
                "-p", f"delivery_both_ways:={str(both_ways).lower()}"]
        self.proc = subprocess.Popen(args, cwd=ROOT, env=dict(os.environ),
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True)

    def stop(self):
        self.proc.send_signal(signal.SIGINT)
        try:
            return self.proc.communicate(timeout=20)[0]
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.proc.communicate()[0]


def start(context, namespace, both_ways, node_parameters, delay, from_desired):
    """The node and the mock controller, each in its own process as they run, in
    ``namespace``, and a client node here: it publishes target_pose and keeps the
    controller's report and joint_states."""
    node = NodeProcess(os.environ["ROS_DOMAIN_ID"], tmp_params(namespace, node_parameters),
                       extra=["-r", f"__ns:={namespace}"])
    mock = Mock(namespace, both_ways, delay, from_desired)
    client = rclpy.create_node(f"slow_link_client{namespace.replace('/', '_')}",
                               context=context)
    client.target_pub = client.create_publisher(PoseStamped, f"{namespace}/target_pose", 10)
    client.reports, client.states = [], []
    client.create_subscription(
        String, f"{namespace}/mock_joint_trajectory_controller/report",
        lambda m: client.reports.append(json.loads(m.data)),
        QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                   reliability=ReliabilityPolicy.RELIABLE))
    client.create_subscription(JointState, f"{namespace}/joint_states",
                               lambda m: client.states.append(np.array(m.position)), 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(client)
    threading.Thread(target=executor.spin, daemon=True).start()
    solve = client.create_client(SolveIK, f"{namespace}/solve_ik")
    if not solve.wait_for_service(timeout_sec=120.0) or not wait_for(
            lambda: len(client.states) > 0, 30.0):
        node.stop()
        raise RuntimeError(f"the node or the controller did not come up: {mock.stop()}")
    return node, mock, client, executor


def tmp_params(namespace, node_parameters):
    """A parameter file of the seed robot plus ``node_parameters``, for the node in
    ``namespace``."""
    values = dict(read_parameter_file(CONFIG), **node_parameters)
    path = os.path.join(tempfile.mkdtemp(), "params.yaml")
    with open(path, "w") as f:
        yaml.safe_dump({f"{namespace}/residual_ik": {"ros__parameters": nest(values)}}, f)
    return path


def nest(values):
    tree = {}
    for key, value in values.items():
        node = tree
        *parents, leaf = key.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return tree


def publish(client, T):
    msg = pose_msg(T)
    msg.header.stamp = client.get_clock().now().to_msg()
    client.target_pub.publish(msg)


def stream(client, T0):
    """The circle's first half turn at RATE, then the stream stops. (the last two
    targets' tips, the last target)"""
    for k in range(int(RATE * SECONDS)):
        T = circle(T0, k / RATE)
        publish(client, T)
        time.sleep(1.0 / RATE)
    return circle(T0, (k - 1) / RATE)[:3, 3], T[:3, 3], T


@pytest.mark.parametrize("delay, from_desired", [((0.03, 0.07), False), ((0.0, 0.1), True)],
                         ids=["30-70ms-measured", "0-100ms-desired"])
def test_acceptance_delay_rule_a_teleop_stream_through_a_slow_link_keeps_the_limits(
        context, delay, from_desired):
    namespace = f"/slow_link_{int(from_desired)}"
    node, mock, client, executor = start(context, namespace, True, {}, delay, from_desired)
    output = ""
    try:
        robot = load_robot(CONFIG)
        time.sleep(1.0)                      # joint_states flow before the stream
        p_prev, p_last, T_last = stream(client, robot.fk(Q_HOME))
        stopped = len(client.states)

        def settled():
            r = client.reports[-1] if client.reports else None
            return r is not None and r["received"] > 10 and not r["moving"] \
                and r["waiting"] == 0
        def settles_on(T):
            """The controller at rest, every message taken, the limits kept throughout
            and the arm on ``T``; its report."""
            assert wait_for(settled, 30.0), client.reports[-1:]
            time.sleep(0.5)                  # the last joint_states come through the link
            report = client.reports[-1]
            v, a, jerk = report["peaks_overall"]
            assert report["rejected"] == 0, report
            assert v <= 1.0 and a <= 1.0 and jerk <= 1.01, report
            dp, dr = pose_errors(robot, client.states[-1], T)
            assert dp < 1e-4 and dr < 1e-4, (dp, dr, report)
            return report
        report = settles_on(T_last)
        # the stream stopped: the arm came to rest on its last target without passing it
        u = (p_last - p_prev) / np.linalg.norm(p_last - p_prev)
        past = [float((robot.fk(q)[:3, 3] - p_last) @ u) for q in client.states[stopped:]]
        assert max(past) <= 1e-4, max(past)
        # a device that keeps republishing the reached target: nothing is published
        received = report["received"]
        for _ in range(10):
            publish(client, T_last)
            time.sleep(1.0 / 30.0)
        time.sleep(2 * delay[1] + 0.3)
        assert client.reports[-1]["received"] == received, client.reports[-1]
        # a far target, published once: reached along the straight tip line, in the limits
        q_far = client.states[-1] + np.array([1.5, 0, 0, 0, 0, 0, 0])
        T_far = robot.fk(q_far)
        motions = client.reports[-1]["motions"]
        publish(client, T_far)
        assert wait_for(lambda: client.reports[-1]["motions"] > motions, 10.0)
        settles_on(T_far)
    finally:
        executor.shutdown()
        client.destroy_node()
        output = mock.stop()
        node.stop()
        print(output[-2000:], node.output[-2000:])
