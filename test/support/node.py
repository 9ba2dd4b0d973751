"""The in-process node harness of the node tests and what they check answers with.

``Harness`` runs the node under test on a SingleThreadedExecutor in a background thread,
as main() runs it, and a client node on its own executor thread, talking to it through
DDS. The checks hold an answer to independent FK (``oracle.pose_errors``) and the limits,
and a trajectory to joint_trajectory_controller's rules (``jtc_model``)."""
import os
import threading
import time

import numpy as np

from conftest import ROOT, ros_import

rclpy = ros_import("rclpy")
srv = ros_import("ros2_residual_ik_interfaces.srv",
                 reason="interface package not built (scripts/setup_env.sh)")

from geometry_msgs.msg import PoseStamped  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from bench.common import wait_for  # noqa: E402,F401  (the tests take it from here)
from ros2_residual_ik.motion.jtc_model import JointTrajectoryControllerModel, Message  # noqa: E402
from ros2_residual_ik.oracle import pose_errors as oracle_pose_errors  # noqa: E402
from ros2_residual_ik.ros import codes as C  # noqa: E402  (SolveIK's error codes)
from ros2_residual_ik.ros.conversions import pose_stamped_from_matrix  # noqa: E402
from ros2_residual_ik.ros.node import ResidualIKNode  # noqa: E402

SolveIK = srv.SolveIK
CONFIG = os.path.join(ROOT, "config", "seed_7dof.yaml")
Q_HOME = np.array([0.1, 0.3, -0.4, 0.5, 0.2, -0.3, 0.1])
TABLE = [0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]       # fixed frame `table`: x y z qx qy qz qw


class Harness:
    """The node under test plus a client node, each spinning in its own thread."""

    def __init__(self, context, **node_kwargs):
        self.context = context
        self.node = ResidualIKNode(context=context, **node_kwargs)
        self.robot = self.node.robot
        # the executor main() uses: one thread, the solves on the node's worker threads
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        ns = node_kwargs.get("namespace") or ""
        self.client_node = rclpy.create_node(f"ik_test_client{ns.replace('/', '_')}",
                                             context=context)
        self.client_executor = SingleThreadedExecutor(context=context)
        self.client_executor.add_node(self.client_node)
        c = self.client_node
        self.cli = c.create_client(SolveIK, f"{ns}/solve_ik")
        self.param_cli = c.create_client(SetParameters, f"{ns}/residual_ik/set_parameters")
        self.js_pub = c.create_publisher(JointState, f"{ns}/joint_states", 10)
        self.target_pub = c.create_publisher(PoseStamped, f"{ns}/target_pose", 10)
        self.trajectories = []
        self.traj_lock = threading.Lock()
        c.create_subscription(JointTrajectory, f"{ns}/joint_trajectory", self._on_traj, 100)
        self.threads = [threading.Thread(target=e.spin, daemon=True)
                        for e in (self.executor, self.client_executor)]
        for t in self.threads:
            t.start()
        assert self.cli.wait_for_service(timeout_sec=10.0)

    def _on_traj(self, msg):
        with self.traj_lock:
            self.trajectories.append((time.monotonic(), msg))

    def stats(self):
        return self.node.health.stats()

    def traj_count(self):
        with self.traj_lock:
            return len(self.trajectories)

    def call(self, request, timeout=30.0):
        done = threading.Event()
        future = self.cli.call_async(request)
        future.add_done_callback(lambda _: done.set())
        assert done.wait(timeout), "no answer from solve_ik"
        return future.result()

    def set_params(self, **values):
        request = SetParameters.Request()
        request.parameters = [Parameter(k.replace("__", "."), value=v).to_parameter_msg()
                              for k, v in values.items()]
        assert self.param_cli.wait_for_service(timeout_sec=5.0)
        done = threading.Event()
        future = self.param_cli.call_async(request)
        future.add_done_callback(lambda _: done.set())
        assert done.wait(10.0)
        return future.result().results

    def publish_state(self, q, names=None, extra=True):
        msg = JointState()
        msg.name = list(names or self.robot.joint_names)
        msg.position = [float(v) for v in q]
        if extra:  # a gripper the node must ignore
            msg.name.append("gripper_finger_joint")
            msg.position.append(0.02)
        msg.header.stamp = self.client_node.get_clock().now().to_msg()
        self.js_pub.publish(msg)

    def hold_state(self, q):
        """Publish q until the node has it."""
        def arrived():
            self.publish_state(q)
            time.sleep(0.02)
            got, age, missing = self.node.joint_states.snapshot()
            return not missing and np.allclose(got, q) and age < 0.5
        assert wait_for(arrived, 10.0)

    def wait_idle(self, q=Q_HOME):
        """Until the last published motion has ended, then hold q on joint_states: the
        next motion starts from q."""
        commander = self.node.commander
        assert wait_for(lambda: not commander.timeline.running(commander.now()), 20.0)
        self.hold_state(q)

    def close(self):
        for e in (self.executor, self.client_executor):
            e.shutdown()
        self.client_node.destroy_node()
        self.node.destroy_node()


def pose_msg(T, frame="base_link"):
    return pose_stamped_from_matrix(T, frame)


def request_for(T, frame="base_link", seed=None, names=None, **fields):
    req = SolveIK.Request()
    req.target = pose_msg(T, frame)
    if seed is not None:
        req.seed.position = [float(v) for v in seed]
        if names is not None:
            req.seed.name = list(names)
    for k, v in fields.items():
        setattr(req, k, v)
    return req


def pose_errors(robot, q, T):
    return oracle_pose_errors(T, robot.fk(q))


def goal(robot):
    # joints 6 and 7 (which the solution from Q_HOME shares with this q) 0.45 from
    # Q_HOME's: inside trajectory.max_joint_jump (0.5) by more than the solver's tolerance,
    # so a teleop move to it is never refused by rounding
    return robot.fk(np.array([0.4, -0.2, 0.6, -0.3, 0.5, 0.15, -0.35]))


def assert_good_solution(robot, res, T, pos_tol=1e-4, rot_tol=1e-4):
    assert res.success, res.message
    assert res.error_code == C.SUCCESS
    assert list(res.solution.name) == robot.joint_names
    q = np.array(res.solution.position)
    assert robot.within_limits(q)
    dp, dr = pose_errors(robot, q, T)
    assert dp < pos_tol and dr < rot_tol
    assert res.iterations > 0 and res.solve_time > 0
    assert res.position_error <= 1e-5 + 1e-12


def check_controller_rules(robot, msg, T_goal=None, start=None):
    """What joint_trajectory_controller requires of a JointTrajectory, then the message
    executed under its rules (jtc_model, 500 Hz) in both bridge modes: the commanded
    velocity, acceleration and jerk stay within the limits and it ends on the goal."""
    assert list(msg.joint_names) == robot.joint_names
    stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
    assert stamp > 0                                   # absolute: planned at this time
    assert len(msg.points) >= 2
    times = np.array([p.time_from_start.sec * 10**9 + p.time_from_start.nanosec
                      for p in msg.points], dtype=np.int64)
    assert times[0] == 0 and np.all(np.diff(times) > 0)
    for p in msg.points:
        assert len(p.positions) == len(p.velocities) == len(p.accelerations) == robot.n
    assert np.all(np.array(msg.points[-1].velocities) == 0.0)
    P = np.array([p.positions for p in msg.points])
    V = np.array([p.velocities for p in msg.points])
    A = np.array([p.accelerations for p in msg.points])
    if start is not None:
        np.testing.assert_allclose(P[0], start, atol=1e-9)
    for from_desired in (False, True):
        ctl = JointTrajectoryControllerModel(robot.joint_names, P[0],
                                             interpolate_from_desired_state=from_desired)
        ctl.receive(Message(robot.joint_names, stamp, times, P, V, A), stamp)
        acc = []
        for t in range(stamp, stamp + int(times[-1]) + 10_000_000, 2_000_000):  # 500 Hz
            c = ctl.update(t)
            assert np.all(np.abs(c.velocity) <= robot.max_velocity * 1.01), (t, c)
            assert np.all(np.abs(c.acceleration) <= robot.max_acceleration * 1.01), (t, c)
            assert robot.within_limits(c.position, tol=1e-9), (t, c)
            acc.append(c.acceleration)
        jerk = np.abs(np.diff(acc, axis=0)) / 0.002
        assert np.all(jerk[1:] <= robot.max_jerk * 1.01)
        np.testing.assert_allclose(c.position, P[-1], atol=1e-12)
    if T_goal is not None:
        dp, dr = pose_errors(robot, P[-1], T_goal)
        assert dp < 1e-4 and dr < 1e-4
    return times * 1e-9
