"""Issue 9 over real DDS: the last guard (a planted conversion bug is caught), the input
bounds, busy answers under load, and faults (joint_states dying, robot_description
re-published in flight, parameter updates racing solves, simulated time, SIGTERM during
a solve). Waits are on conditions; no count is read after a fixed sleep.
"""
import os
import signal
import threading
import time

import numpy as np
import pytest

from support.node import (
    CONFIG,
    Q_HOME,
    TABLE,
    C,
    Harness,
    SolveIK,
    assert_good_solution,
    goal,
    pose_errors,
    pose_msg,
    rclpy,
    request_for,
    wait_for,
)

from conftest import ROOT

# support.node skips (or fails) the module before the ROS imports below
# isort: split
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

import ros2_residual_ik.ros.node as node_module
from bench.harness import NodeProcess
from ros2_residual_ik import load_robot
from ros2_residual_ik.model.config import read_parameter_file, robot_from_parameters
from ros2_residual_ik.oracle import pose_matrix
from ros2_residual_ik.ros import answer_contract as rules
from ros2_residual_ik.ros import target_frames

FILE_PARAMETERS = read_parameter_file(CONFIG)


def overrides(**extra):
    """The seed robot's parameters plus ``extra`` (dots as __), for a namespaced node."""
    values = dict(FILE_PARAMETERS)
    values.update({k.replace("__", "."): v for k, v in extra.items()})
    return [Parameter(k, value=v) for k, v in values.items()]


@pytest.fixture(scope="module")
def ik(context):
    h = Harness(context, namespace="/rob", parameter_overrides=overrides(
        fixed_frames__names=["table"], fixed_frames__poses=TABLE))
    yield h
    h.close()


def unreachable(robot):
    T = goal(robot)
    T[:3, 3] = [5.0, 0.0, 0.0]        # the links add up to 3
    return T


class Calls:
    """Requests sent without waiting; their answers in arrival order."""

    def __init__(self, harness):
        self.h = harness
        self.lock = threading.Lock()
        self.order = []
        self.futures = {}

    def send(self, key, request):
        future = self.h.cli.call_async(request)
        self.futures[key] = future

        def done(_):
            with self.lock:
                self.order.append(key)
        future.add_done_callback(done)
        return future

    def wait(self, keys=None, timeout=30.0):
        keys = list(self.futures) if keys is None else keys
        return wait_for(lambda: all(self.futures[k].done() for k in keys), timeout)

    def result(self, key):
        return self.futures[key].result()


# -- the last guard ------------------------------------------------------------------------

def turned_rotation(real, angle=0.02):
    """A subtle conversion bug: the target's rotation turned by ``angle`` about its z axis
    (small enough that teleop's branch-jump check lets the motion through to the guard)."""
    c, s_ = np.cos(angle), np.sin(angle)
    Rz = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])

    def convert(pose):
        T, note = real(pose)
        T = T.copy()
        T[:3, :3] = T[:3, :3] @ Rz
        return T, note
    return convert


def test_guard_withholds_the_success_a_conversion_bug_would_give(ik, monkeypatch):
    robot = ik.robot
    T = goal(robot)
    assert_good_solution(robot, ik.call(request_for(T, seed=Q_HOME)), T)
    monkeypatch.setattr(target_frames, "matrix_from_pose",
                        turned_rotation(target_frames.matrix_from_pose))
    before, traj = ik.stats(), ik.traj_count()
    for publish in (False, True):
        res = ik.call(request_for(T, seed=Q_HOME, publish_trajectory=publish))
        assert not res.success and res.error_code == C.FAILURE, res.message
        assert "internal error" in res.message and "request's own pose" in res.message
        assert len(res.solution.position) == 0 and len(res.trajectory.points) == 0
    after = ik.stats()
    assert after["guard_rejections"] == before["guard_rejections"] + 2
    monkeypatch.undo()
    # nothing was published for them, and the node answers right again
    res = ik.call(request_for(T, seed=Q_HOME, publish_trajectory=True))
    assert_good_solution(robot, res, T)
    assert wait_for(lambda: ik.traj_count() == traj + 1)


def test_guard_withholds_the_teleop_trajectory_a_conversion_bug_would_give(ik, monkeypatch):
    robot = ik.robot
    # the last test's motion (to the same goal) ends first: while it runs the command
    # already ends on the target, which is then held (nothing published)
    ik.wait_idle()
    assert wait_for(lambda: ik.target_pub.get_subscription_count() > 0)
    monkeypatch.setattr(target_frames, "matrix_from_pose",
                        turned_rotation(target_frames.matrix_from_pose))
    before, traj = ik.stats(), ik.traj_count()
    msg = pose_msg(goal(robot))
    msg.header.stamp = ik.client_node.get_clock().now().to_msg()
    ik.target_pub.publish(msg)
    assert wait_for(lambda: ik.stats()["guard_rejections"]
                    == before["guard_rejections"] + 1)
    assert wait_for(lambda: ik.stats()["targets_failed"] == before["targets_failed"] + 1)
    monkeypatch.undo()
    # the next target is followed: exactly one new trajectory, none for the caught one
    msg.header.stamp = ik.client_node.get_clock().now().to_msg()
    ik.target_pub.publish(msg)
    assert wait_for(lambda: ik.stats()["targets_solved"] == before["targets_solved"] + 1)
    assert wait_for(lambda: ik.traj_count() == traj + 1)
    assert ik.stats()["trajectories_published"] == before["trajectories_published"] + 1


def test_guard_checks_the_frame_with_its_own_table(ik, monkeypatch):
    robot = ik.robot
    T = goal(robot)
    T_table = T.copy()
    T_table[0, 3] -= 0.5
    assert_good_solution(robot, ik.call(request_for(T_table, frame="table", seed=Q_HOME)), T)
    wrong = ik.node.frames.fixed["table"].copy()
    wrong[1, 3] += 0.01                               # a frame-table bug: 1 cm off
    monkeypatch.setitem(ik.node.frames.fixed, "table", wrong)
    res = ik.call(request_for(T_table, frame="table", seed=Q_HOME))
    assert res.error_code == C.FAILURE and "internal error" in res.message


@pytest.mark.parametrize("scale", [1e154, 3e-300, 1e-320, -7.0])
def test_any_finite_quaternion_length_is_solved_right(ik, scale):
    """The issue's false success: components near 1e154 overflowed the norm to inf.
    Denormal components (1e-320) carry only about 11 bits: the answer must reach the pose
    the message itself holds, built here by the oracle from the raw numbers."""
    robot = ik.robot
    T = goal(robot)
    req = request_for(T, seed=Q_HOME)
    o = req.target.pose.orientation
    o.x, o.y, o.z, o.w = (scale * v for v in (o.x, o.y, o.z, o.w))
    res = ik.call(req)
    p = req.target.pose.position
    own = pose_matrix([p.x, p.y, p.z], [o.x, o.y, o.z, o.w])
    assert_good_solution(robot, res, own, pos_tol=1.0001e-5, rot_tol=1.0001e-5)
    if abs(scale) > 1e-300:
        assert np.allclose(own, T, atol=1e-12)
    assert "normalised" in res.message


# -- input bounds --------------------------------------------------------------------------

def test_input_bounds_give_their_codes_and_short_messages(ik):
    robot = ik.robot
    T = goal(robot)
    long_frame = "f" * 257
    cases = [
        (dict(frame=long_frame), C.FRAME_TRANSFORM_FAILURE, "limits.max_frame_id_length"),
        (dict(frame="q" * 100_000), C.FRAME_TRANSFORM_FAILURE, "100000 characters"),
        (dict(mode="m" * 100_000), C.INVALID_GOAL_CONSTRAINTS, "mode"),
    ]
    for fields, code, text in cases:
        frame = fields.pop("frame", "base_link")
        res = ik.call(request_for(T, frame=frame, seed=Q_HOME, **fields))
        assert res.error_code == code and text in res.message, res.message[:300]
        assert len(res.message) < 500
    # 256 characters is still an (unknown) frame name, not a bound violation
    res = ik.call(request_for(T, frame="f" * 256, seed=Q_HOME))
    assert res.error_code == C.FRAME_TRANSFORM_FAILURE
    assert "max_frame_id_length" not in res.message and len(res.message) < 1500
    for field, value in (("name", ["j"] * 257), ("position", [0.0] * 257),
                         ("velocity", [0.0] * 10_000), ("effort", [0.0] * 300)):
        req = request_for(T, seed=Q_HOME)
        setattr(req.seed, field, value)
        res = ik.call(req)
        assert res.error_code == C.INVALID_ROBOT_STATE and "too long" in res.message
        assert len(res.message) < 500
    # unknown names are echoed shortened, not in full
    req = request_for(T, seed=Q_HOME, names=["x" * 50_000] + robot.joint_names[1:])
    res = ik.call(req)
    assert res.error_code == C.INVALID_ROBOT_STATE and len(res.message) < 800
    assert_good_solution(robot, ik.call(request_for(T, seed=Q_HOME)), T)


def test_an_oversized_joint_states_message_is_refused(ik):
    ik.hold_state(Q_HOME)
    before = ik.stats()["joint_states_refused"]
    msg = JointState()
    msg.name = ik.robot.joint_names + [f"extra{k}" for k in range(300)]
    msg.position = [9.0] * len(msg.name)
    ik.js_pub.publish(msg)
    assert wait_for(lambda: ik.stats()["joint_states_refused"] >= before + 1)
    q, _, _ = ik.node.joint_states.snapshot()
    assert np.allclose(q, Q_HOME)


# -- load ----------------------------------------------------------------------------------

def test_beyond_capacity_requests_are_answered_busy_not_dropped(context):
    h = Harness(context, namespace="/busy", parameter_overrides=overrides(
        service__workers=1, service__queue_size=2, service__max_queue_wait=1.0,
        service__qos_depth=50))
    try:
        robot = h.robot
        calls = Calls(h)
        calls.send("long", request_for(unreachable(robot), seed=Q_HOME, timeout=4.0))
        # the worker is solving it (it runs for the whole 4 s: the target is unreachable)
        assert wait_for(lambda: h.node.service.queue.pending() == (0, 1))
        for k in range(6):
            calls.send(k, request_for(goal(robot), seed=Q_HOME))
        assert calls.wait()
        codes = [calls.result(k).error_code for k in range(6)]
        assert codes == [C.TIMED_OUT] * 6, [calls.result(k).message for k in range(6)]
        messages = [calls.result(k).message for k in range(6)]
        assert sum("service.queue_size" in m for m in messages) >= 4   # refused at once
        assert all("busy" in m for m in messages)
        # every busy answer came before the long solve's own answer
        assert calls.order[-1] == "long"
        assert calls.result("long").error_code == C.NO_IK_SOLUTION
        stats = h.stats()
        assert stats["service_busy"] == 6
        assert stats["service_calls"] == stats["service_answered"] == 7
        assert_good_solution(robot, h.call(request_for(goal(robot), seed=Q_HOME)), goal(robot))
    finally:
        h.close()


def test_two_workers_answer_a_short_request_during_a_long_one(context):
    h = Harness(context, namespace="/two", parameter_overrides=overrides(service__workers=2))
    try:
        robot = h.robot
        calls = Calls(h)
        calls.send("long", request_for(unreachable(robot), seed=Q_HOME, timeout=2.0))
        assert wait_for(lambda: h.node.service.queue.pending() == (0, 1))
        calls.send("short", request_for(goal(robot), seed=Q_HOME))
        assert calls.wait()
        assert calls.order == ["short", "long"]
        assert_good_solution(robot, calls.result("short"), goal(robot))
        assert calls.result("long").error_code == C.NO_IK_SOLUTION
    finally:
        h.close()


def test_deactivating_a_managed_node_answers_what_it_took(context):
    """deactivate while a 3 s solve runs and one request waits: the waiting one is answered
    busy at once, the running one when its solve ends, and only then does solve_ik go."""
    from ros2_residual_ik.ros.node import ManagedResidualIKNode
    node = ManagedResidualIKNode(context=context, namespace="/deact",
                                 parameter_overrides=overrides(service__max_queue_wait=30.0))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    client = rclpy.create_node("deact_client", namespace="/deact", context=context)
    client_executor = SingleThreadedExecutor(context=context)
    client_executor.add_node(client)
    threads = [threading.Thread(target=e.spin, daemon=True)
               for e in (executor, client_executor)]
    for t in threads:
        t.start()
    try:
        node.trigger_configure()
        node.trigger_activate()
        cli = client.create_client(SolveIK, "solve_ik")
        assert cli.wait_for_service(timeout_sec=10.0)
        robot = node.robot
        long_call = cli.call_async(request_for(unreachable(robot), seed=Q_HOME, timeout=3.0))
        assert wait_for(lambda: node.service.queue.pending() == (0, 1))
        queued = cli.call_async(request_for(goal(robot), seed=Q_HOME))
        assert wait_for(lambda: node.service.queue.pending() == (1, 1))
        deactivating = threading.Thread(target=node.trigger_deactivate, daemon=True)
        deactivating.start()
        assert wait_for(lambda: queued.done())
        assert queued.result().error_code == C.TIMED_OUT
        assert "deactivated" in queued.result().message
        assert not long_call.done()          # still solving; the service is still there
        assert wait_for(lambda: long_call.done(), 20.0)
        assert long_call.result().error_code == C.NO_IK_SOLUTION
        deactivating.join(10.0)
        assert not deactivating.is_alive()
        stats = node.health.stats()
        assert stats["service_calls"] == stats["service_answered"] == 2
    finally:
        for e in (executor, client_executor):
            e.shutdown()
        client.destroy_node()
        node.destroy_node()


# -- faults --------------------------------------------------------------------------------

class StatePublisher:
    """joint_states at about 50 Hz from a thread, until paused or stopped."""

    def __init__(self, harness, q):
        self.h, self.q = harness, q
        self.run = threading.Event()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.thread.start()

    def _loop(self):
        while not self.stop.is_set():
            if self.run.is_set():
                self.h.publish_state(self.q)
            time.sleep(0.02)

    def close(self):
        self.stop.set()
        self.thread.join(2.0)


def read_log(capfd, seen):
    out = capfd.readouterr()
    seen.append(out.out + out.err)
    return "".join(seen)


def test_teleop_stops_at_the_stale_timeout_and_resumes(ik, capfd):
    robot = ik.robot
    assert all(r.successful for r in ik.set_params(joint_state_timeout=0.3,
                                                   target_max_age=30.0))
    states = StatePublisher(ik, Q_HOME)
    log = []
    try:
        states.run.set()
        ik.hold_state(Q_HOME)
        T0 = robot.fk(Q_HOME)
        targets = []
        for k in range(3):
            T = T0.copy()
            T[:3, 3] += [0.02 * (k + 1), 0.0, 0.01]
            targets.append(T)

        def send(T):
            msg = pose_msg(T)
            msg.header.stamp = ik.client_node.get_clock().now().to_msg()
            ik.target_pub.publish(msg)
        stats = ik.stats()
        send(targets[0])
        assert wait_for(lambda: ik.stats()["targets_solved"] == stats["targets_solved"] + 1)
        # the joint_states publisher dies; the motion just published is still running,
        # but teleop must not go on from its end without fresh states
        states.run.clear()
        assert wait_for(lambda: "joint_states stale" in read_log(capfd, log), 10.0)
        log.clear()      # an earlier "back" (states from a previous test) must not count
        published = ik.stats()["trajectories_published"]
        send(targets[1])
        assert wait_for(lambda: ik.stats()["targets_failed"] == stats["targets_failed"] + 1)
        assert ik.stats()["trajectories_published"] == published
        # states return: the warning clears and teleop follows again
        states.run.set()
        assert wait_for(lambda: "joint_states are back" in read_log(capfd, log), 10.0)
        send(targets[2])
        assert wait_for(lambda: ik.stats()["targets_solved"] == stats["targets_solved"] + 2)
        last = ik.trajectories[-1][1]
        dp, dr = pose_errors(robot, np.array(last.points[-1].positions), targets[2])
        assert dp < 1e-4 and dr < 1e-4
    finally:
        states.close()
        ik.set_params(joint_state_timeout=1.0, target_max_age=0.5)


def renamed_urdf(prefix, forearm):
    text = open(os.path.join(ROOT, "config", "urdf", "ur5.urdf"), encoding="utf-8").read()
    for j in ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
              "wrist_2_joint", "wrist_3_joint"):
        text = text.replace(f'name="{j}"', f'name="{prefix}{j}"')
    return text.replace('xyz="-0.39225 0 0.10915"', f'xyz="-{forearm} 0 0.10915"')


def test_robot_description_republished_while_requests_are_in_flight(context):
    common = dict(kinematics="urdf", base_frame="base_link", tip_frame="tool0",
                  max_acceleration=[10.0] * 6)
    solver = {"solver.residual": "rotvec", "solver.tolerance": 1e-5}
    # a URDF robot that waits for robot_description (Harness needs a robot at start)
    node = node_module.ResidualIKNode(context=context, namespace="/swap",
                                      parameter_overrides=[Parameter(k, value=v) for k, v in
                                                           {**common, **solver}.items()])
    client = rclpy.create_node("swap_client", namespace="/swap", context=context)
    executors = [SingleThreadedExecutor(context=context) for _ in range(2)]
    executors[0].add_node(node)
    executors[1].add_node(client)
    threads = [threading.Thread(target=e.spin, daemon=True) for e in executors]
    for t in threads:
        t.start()
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         reliability=ReliabilityPolicy.RELIABLE)
    description = client.create_publisher(String, "robot_description", latched)
    cli = client.create_client(SolveIK, "solve_ik")
    robots = {}
    for prefix, forearm in (("", "0.39225"), ("b_", "0.45")):
        robots[prefix] = robot_from_parameters({**common, **solver,
                                                "robot_description": renamed_urdf(prefix,
                                                                                  forearm)})
    try:
        assert cli.wait_for_service(timeout_sec=10.0)
        description.publish(String(data=renamed_urdf("", "0.39225")))
        assert wait_for(lambda: node.robot is not None
                        and node.robot.joint_names == robots[""].joint_names, 60.0)
        a = robots[""]
        rng = np.random.default_rng(5)
        answers, stop = [], threading.Event()

        def stream():
            while not stop.is_set():
                q = a.random_q(rng)
                req = request_for(a.fk(q), frame="base_link",
                                  seed=np.clip(q + 0.1, a.lower, a.upper), names=a.joint_names,
                                  publish_trajectory=True)
                done = threading.Event()
                future = cli.call_async(req)
                future.add_done_callback(lambda _, done=done: done.set())
                assert done.wait(30.0), "a request was not answered"
                answers.append((req, future.result()))
        streamer = threading.Thread(target=stream, daemon=True)
        streamer.start()
        assert wait_for(lambda: len(answers) >= 20, 30.0)
        n_before = len(answers)
        description.publish(String(data=renamed_urdf("b_", "0.45")))
        assert wait_for(lambda: node.robot.joint_names == robots["b_"].joint_names, 60.0)
        assert wait_for(lambda: len(answers) >= n_before + 20, 30.0)
        stop.set()
        streamer.join(30.0)
        codes = {res.error_code for _, res in answers}
        assert codes <= {C.SUCCESS, C.NO_IK_SOLUTION, C.INVALID_ROBOT_STATE}, codes
        for req, res in answers:
            if res.success:   # an answer for the robot its joint names say
                robot = a if list(res.solution.name) == a.joint_names else robots["b_"]
                ctx = rules.Context(robot, {})
                assert not rules.answer_problems(ctx, req, res)[0]
        # after the swap, requests for the old robot are refused by their seed names
        assert answers[-1][1].error_code == C.INVALID_ROBOT_STATE
        stats = node.health.stats()
        assert stats["service_calls"] == stats["service_answered"]
        b = robots["b_"]
        q = b.random_q(rng)
        req = request_for(b.fk(q), seed=np.clip(q + 0.1, b.lower, b.upper))
        done = threading.Event()
        future = cli.call_async(req)
        future.add_done_callback(lambda _: done.set())
        assert done.wait(30.0)
        assert not rules.answer_problems(rules.Context(b, {}), req, future.result())[0]
        assert future.result().success
    finally:
        for e in executors:
            e.shutdown()
        client.destroy_node()
        node.destroy_node()


def test_parameter_updates_racing_solves(ik):
    robot = ik.robot
    rng = np.random.default_rng(11)
    stop = threading.Event()
    changes = [0]

    def churn():
        k = 0
        while not stop.is_set():
            k += 1
            results = ik.set_params(solver__tolerance=1e-6 if k % 2 else 1e-5,
                                    trajectory__velocity_scaling=0.5 if k % 3 else 1.0,
                                    solver__mode="distance" if k % 2 else "speed")
            assert all(r.successful for r in results)
            changes[0] = k
    before = ik.stats()
    traj_before = ik.traj_count()
    churner = threading.Thread(target=churn, daemon=True)
    churner.start()
    ctx = rules.Context(robot, {}, tolerance=1e-5)
    answered = 0
    try:
        while answered < 60 or changes[0] < 20:
            q = robot.random_q(rng)
            req = request_for(robot.fk(q), seed=np.clip(q + 0.2, robot.lower, robot.upper),
                              publish_trajectory=bool(answered % 2))
            res = ik.call(req)
            problems, _ = rules.answer_problems(ctx, req, res)
            assert not problems, problems
            answered += 1
    finally:
        stop.set()
        churner.join(10.0)
        ik.set_params(solver__tolerance=1e-5, trajectory__velocity_scaling=1.0,
                      solver__mode="speed")
    after = ik.stats()
    assert after["guard_rejections"] == before["guard_rejections"]
    assert after["service_calls"] - before["service_calls"] == answered
    assert after["service_answered"] - before["service_answered"] == answered
    published = after["trajectories_published"] - before["trajectories_published"]
    assert wait_for(lambda: ik.traj_count() - traj_before == published)
    for _, msg in ik.trajectories[traj_before:]:
        assert not rules.trajectory_problems(robot, msg)


def stamp(seconds):
    return Time(sec=int(seconds), nanosec=int(round((seconds % 1) * 1e9)))


def test_simulated_time_drives_stamps_staleness_and_target_age(context):
    h = Harness(context, namespace="/sim", parameter_overrides=overrides(
        use_sim_time=True, joint_state_timeout=1.0, target_max_age=0.5))
    clock_pub = h.client_node.create_publisher(Clock, "/clock", 10)
    sim = [100.0]

    def tick(seconds):
        sim[0] = seconds
        clock_pub.publish(Clock(clock=stamp(seconds)))
        return wait_for(lambda: abs(h.node.get_clock().now().nanoseconds * 1e-9
                                    - seconds) < 1e-6, 10.0)
    try:
        robot = h.robot
        T = goal(robot)
        assert tick(100.0)

        def state_arrived():
            h.publish_state(Q_HOME)
            time.sleep(0.02)
            q, age, missing = h.node.joint_states.snapshot()
            return not missing and np.allclose(q, Q_HOME)
        assert wait_for(state_arrived)
        res = h.call(request_for(T))
        assert_good_solution(robot, res, T)
        stamped = res.solution.header.stamp.sec + res.solution.header.stamp.nanosec * 1e-9
        assert stamped == pytest.approx(100.0, abs=1e-6)            # sim time, not wall time
        # 2 s of sim time pass in a moment of wall time: the state is stale in sim time
        assert tick(102.0)
        res = h.call(request_for(T))
        assert res.error_code == C.INVALID_ROBOT_STATE and "stale" in res.message
        assert wait_for(state_arrived)
        assert_good_solution(robot, h.call(request_for(T)), T)
        # target age by sim time: 0.1 s old is followed, 2 s old is dropped as stale
        assert wait_for(lambda: h.target_pub.get_subscription_count() > 0)
        stats = h.stats()
        old = pose_msg(T)
        old.header.stamp = stamp(100.0)
        h.target_pub.publish(old)
        assert wait_for(lambda: h.stats()["targets_stale"] == stats["targets_stale"] + 1)
        fresh = pose_msg(T)
        fresh.header.stamp = stamp(101.9)
        h.target_pub.publish(fresh)
        assert wait_for(lambda: h.stats()["targets_solved"] == stats["targets_solved"] + 1)
    finally:
        h.close()


def test_diagnostics_age_the_joint_state_on_the_simulated_clock(context):
    """Under use_sim_time the joint states are stamped in simulated time, so their age on
    /diagnostics must be read in it too (it was read against the monotonic clock, far
    from a simulation's /clock)."""
    h = Harness(context, namespace="/simdiag", parameter_overrides=overrides(
        use_sim_time=True, joint_state_timeout=1.0))
    clock_pub = h.client_node.create_publisher(Clock, "/clock", 10)
    reports = []
    h.client_node.create_subscription(DiagnosticArray, "/diagnostics",
                                      lambda m: reports.append(m), 50)
    name = "simdiag/residual_ik: joint states"
    start = time.monotonic() + 1e5          # a simulation clock far from monotonic time

    def joint_state_status(after):
        for msg in reversed(reports[after:]):
            for status in msg.status:
                if status.name == name:
                    return status, {kv.key: kv.value for kv in status.values}
        return None

    def run_sim(seconds, with_state):
        """Let ``seconds`` of simulated time pass in real time, in 20 ms ticks."""
        t0 = sim[0]
        while sim[0] < t0 + seconds:
            sim[0] += 0.02
            clock_pub.publish(Clock(clock=stamp(sim[0])))
            if with_state:
                h.publish_state(Q_HOME)
            time.sleep(0.02)
    sim = [start]
    try:
        clock_pub.publish(Clock(clock=stamp(start)))
        assert wait_for(lambda: abs(h.node.get_clock().now().nanoseconds * 1e-9 - start)
                        < 1.0, 10.0)
        seen = len(reports)
        run_sim(2.5, with_state=True)       # the diagnostics timer runs on sim time too
        got = joint_state_status(seen)
        assert got is not None, "no joint-state status on /diagnostics"
        status, kv = got
        assert 0.0 <= float(kv["age [s]"]) < 0.5, kv
        assert status.level == DiagnosticStatus.OK, (status.level, status.message)
        seen = len(reports)
        run_sim(3.0, with_state=False)      # 3 s of sim time without joint_states
        status, kv = joint_state_status(seen)
        assert 1.5 < float(kv["age [s]"]) < 4.0, kv
        assert status.level != DiagnosticStatus.OK, (status.level, status.message)
    finally:
        h.close()


def test_sigterm_during_a_solve_answers_it_and_exits_cleanly(dds_domain):
    """SIGTERM while a 6 s solve runs: that request is answered, one queued behind it is
    answered busy, and the node exits with code 0 and no traceback."""
    domain = (dds_domain + 2) % 230
    proc = NodeProcess(domain, CONFIG)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    client = rclpy.create_node("sigterm_client", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(client)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    stats = {}

    def on_stats(msg):
        import json
        stats.update(json.loads(msg.data))
    client.create_subscription(String, "residual_ik/stats", on_stats, 10)
    try:
        cli = client.create_client(SolveIK, "solve_ik")
        assert cli.wait_for_service(timeout_sec=60.0)
        robot = load_robot(CONFIG)
        long_call = cli.call_async(request_for(unreachable(robot), seed=Q_HOME, timeout=6.0))
        assert wait_for(lambda: stats.get("service_calls", 0) >= 1, 30.0)
        queued = cli.call_async(request_for(goal(robot), seed=Q_HOME))
        assert wait_for(lambda: stats.get("service_calls", 0) >= 2, 30.0)
        assert not long_call.done()
        proc.send_signal(signal.SIGTERM)
        assert wait_for(lambda: long_call.done() and queued.done(), 30.0)
        assert long_call.result().error_code == C.NO_IK_SOLUTION
        assert queued.result().error_code in (C.TIMED_OUT, C.SUCCESS)
        code = proc.wait(timeout=30.0)
    finally:
        executor.shutdown()
        client.destroy_node()
        rclpy.try_shutdown(context=ctx)
        if proc.alive():
            proc.stop(signal.SIGKILL)
    out = proc.output
    assert code == 0, out
    assert "Traceback" not in out and "stopping" in out
