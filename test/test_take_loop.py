"""The take thread of solve_ik (``ros/take_loop.py``, issue 20): requests are taken off
DDS by a thread of their own, with no executor spinning the server, every request of a
flood over DDS gets its own answer, a closed service is no longer taken, the thread ends
with its context, and the node's solve_ik is answered while its executor does not spin
at all."""
import os
import threading
import time

import numpy as np
import pytest

from conftest import ROOT, ros_import

rclpy = ros_import("rclpy")
SolveIK = ros_import("ros2_residual_ik_interfaces.srv").SolveIK

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402

from ros2_residual_ik.ros.take_loop import TakeLoop  # noqa: E402


class Server:
    """A node whose service ``/<name>/solve_ik`` a TakeLoop takes; nothing spins it. Each
    request is answered at once, from the loop's thread, with its ``mode`` echoed."""

    def __init__(self, context, name, depth=100):
        self.node = rclpy.create_node(f"take_server_{name}", context=context)
        self.loop = TakeLoop(self.node, f"take_{name}")
        self.threads = set()
        self.service = self.add(f"/{name}/solve_ik", depth)

    def add(self, name, depth=100):
        def on_request(request, header, response=None):
            self.threads.add(threading.current_thread().name)
            taken.send(SolveIK.Response(success=True, message=request.mode), header)
        taken = self.loop.create_service(SolveIK, name, QoSProfile(depth=depth), on_request)
        return taken

    def close(self):
        self.loop.close()
        self.node.destroy_node()


@pytest.fixture
def client(context):
    node = rclpy.create_node(f"take_client_{os.getpid()}_{time.monotonic_ns()}",
                             context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    yield node
    executor.shutdown()
    node.destroy_node()


def call(node, name, request, timeout=10.0):
    cli = node.create_client(SolveIK, name)
    try:
        assert cli.wait_for_service(timeout_sec=10.0)
        done = threading.Event()
        future = cli.call_async(request)
        future.add_done_callback(lambda _: done.set())
        return future.result() if done.wait(timeout) else None
    finally:
        node.destroy_client(cli)


def test_a_request_is_taken_and_answered_on_the_loop_thread_with_no_executor(context,
                                                                           client):
    server = Server(context, "plain")
    try:
        result = call(client, "/plain/solve_ik", SolveIK.Request(mode="speed"))
        assert result is not None and result.success and result.message == "speed"
        assert server.threads == {"take_plain"}
        assert server.service.taken == 1
    finally:
        server.close()


def test_every_request_of_a_flood_over_dds_gets_its_own_answer(context):
    """2,000 requests at about 2,000 per second, sent through the client handle without
    waiting for answers (as bench/flood_bench.py's clients do): each is taken by the loop
    and answered, by its own sequence number, with its own request's text. The DDS queue
    holds the whole flood, so that a stall of this machine (one of about 80 ms lost 63 of
    them at depth 100 during a full test run) tests the machine, not the loop."""
    server = Server(context, "flood", depth=2000)
    node = rclpy.create_node("take_flood_client", context=context)
    cli = node.create_client(SolveIK, "/flood/solve_ik", qos_profile=QoSProfile(
        depth=10_000, reliability=ReliabilityPolicy.RELIABLE))
    count, rate = 2000, 2000.0
    answers, lock, stop = {}, threading.Lock(), threading.Event()

    def receive():
        while not stop.is_set():
            with lock:
                header, response = cli.handle.take_response(SolveIK.Response)
            if header is None:
                time.sleep(0.0005)
                continue
            answers[header.request_id.sequence_number] = response.message
    try:
        assert cli.wait_for_service(timeout_sec=10.0)
        receiver = threading.Thread(target=receive, daemon=True)
        receiver.start()
        sent = {}
        t0 = time.monotonic()
        for k in range(count):
            wait = t0 + k / rate - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            with lock:
                sent[cli.handle.send_request(SolveIK.Request(mode=f"r{k}"))] = f"r{k}"
        end = time.monotonic() + 20.0
        while len(answers) < count and time.monotonic() < end:
            time.sleep(0.05)
        stop.set()
        receiver.join(2.0)
        missing = count - len(answers)
        assert missing == 0, f"{missing} of {count} requests never answered"
        assert answers == sent
        assert server.service.taken == count
    finally:
        stop.set()
        node.destroy_node()
        server.close()


def test_a_closed_service_is_no_longer_taken_and_close_ends_the_thread(context, client):
    server = Server(context, "first")
    try:
        second = server.add("/second/solve_ik")
        server.service.close()
        server.node.destroy_service(server.service.service)
        result = call(client, "/second/solve_ik", SolveIK.Request(mode="still"))
        assert result is not None and result.message == "still"
        assert second.taken == 1 and server.service.taken == 0
        assert server.loop.alive
        server.loop.close()
        assert not server.loop.alive
    finally:
        server.close()


def test_the_thread_ends_when_its_context_shuts_down():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("take_shutdown", context=ctx)
    loop = TakeLoop(node, "take_shutdown")
    loop.create_service(SolveIK, "/shutdown/solve_ik", QoSProfile(depth=10),
                        lambda request, header, response=None: None)
    try:
        t0 = time.monotonic()
        rclpy.try_shutdown(context=ctx)
        while loop.alive and time.monotonic() - t0 < 5.0:
            time.sleep(0.01)
        assert not loop.alive
        assert time.monotonic() - t0 < 1.0      # its wait's idle timeout is 0.5 s
    finally:
        loop.close()
        node.destroy_node()


@pytest.mark.parametrize("take_thread", [True, False])
def test_the_node_answers_solve_ik_without_its_executor_only_with_the_take_thread(
        context, client, take_thread):
    """The node's executor does not spin: with service.take_thread the request is taken
    and solved all the same (take thread and worker); without, the executor would take it,
    and nothing answers."""
    from ros2_residual_ik.ros.conversions import pose_stamped_from_matrix
    from ros2_residual_ik.ros.node import ResidualIKNode
    ns = f"/node_take_{int(take_thread)}"
    node = ResidualIKNode(context=context, namespace=ns,
                          cli_args=["--ros-args", "--params-file",
                                    os.path.join(ROOT, "config", "seed_7dof.yaml")],
                          parameter_overrides=[Parameter("service.take_thread",
                                                         value=take_thread)])
    try:
        robot = node.robot
        q = np.clip(robot.mid + 0.2, robot.lower, robot.upper)
        request = SolveIK.Request(target=pose_stamped_from_matrix(robot.fk(q), "base_link"))
        request.seed.position = [float(v) for v in robot.mid]
        result = call(client, f"{ns}/solve_ik", request, timeout=10.0 if take_thread else 2.0)
        if take_thread:
            assert result is not None and result.success, result
        else:
            assert result is None
    finally:
        node.destroy_node()
