"""solve_ik's answer path and the rclpy behaviour it rests on, pinned on their own: the
executor answers a request by calling the service's ``send_response(response, header)``
after the callback returns, and ``handle.service_take_request`` takes a waiting request
(header None when none waits). ``DeferredService`` relies on both to let a worker thread
answer later; a change in rclpy that breaks either fails here first."""
import threading
import time

from conftest import ros_import

rclpy = ros_import("rclpy")
SolveIK = ros_import("ros2_residual_ik_interfaces.srv").SolveIK

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402

from ros2_residual_ik.ros.solve_service import DeferredService  # noqa: E402


class Pair:
    """A server node with a DeferredService and a client node, each spun in a thread."""

    def __init__(self, context, name, answer):
        self.server = rclpy.create_node(f"deferred_server_{name}", context=context)
        self.client_node = rclpy.create_node(f"deferred_client_{name}", context=context)
        self.taken = []
        self.lock = threading.Lock()

        def on_request(request, header, response=None):
            with self.lock:
                self.taken.append((request, header))
            answer(self, request, header)
        self.deferred = DeferredService(self.server, SolveIK, f"/{name}/solve_ik",
                                        QoSProfile(depth=10), None, on_request)
        self.client = self.client_node.create_client(SolveIK, f"/{name}/solve_ik")
        self.executors = []
        for node in (self.server, self.client_node):
            ex = SingleThreadedExecutor(context=context)
            ex.add_node(node)
            self.executors.append(ex)

    def spin(self):
        for ex in self.executors:
            threading.Thread(target=ex.spin, daemon=True).start()

    def close(self):
        for ex in self.executors:
            ex.shutdown()
        self.server.destroy_node()
        self.client_node.destroy_node()


def answered(future, timeout=10.0):
    done = threading.Event()
    future.add_done_callback(lambda _: done.set())
    assert done.wait(timeout), "no answer"
    return future.result()


def test_a_worker_thread_answers_after_the_callback_has_returned(context):
    """The executor hands over the header through send_response; the answer is sent
    from another thread, later, and reaches the client."""
    def answer_later(pair, request, header):
        assert header is not None and header.request_id.sequence_number > 0

        def work():
            time.sleep(0.2)                 # the executor has long returned
            response = SolveIK.Response(message=f"answered {request.mode}", success=True)
            pair.deferred.send(response, header)
        threading.Thread(target=work, daemon=True).start()
    pair = Pair(context, "later", answer_later)
    try:
        pair.spin()
        assert pair.client.wait_for_service(timeout_sec=10.0)
        result = answered(pair.client.call_async(SolveIK.Request(mode="speed")))
        assert result.success and result.message == "answered speed"
        assert len(pair.taken) == 1
    finally:
        pair.close()


def test_requests_waiting_in_dds_are_taken_in_one_go_and_each_answered(context):
    """Requests sent before the server spins are taken through service_take_request
    after the first one (every request is taken once, in order), each answered by its
    own header; with none left, service_take_request returns no header."""
    def answer_now(pair, request, header):
        pair.deferred.send(SolveIK.Response(message=request.mode, success=True), header)
    pair = Pair(context, "burst", answer_now)
    try:
        client_executor = pair.executors[1]
        threading.Thread(target=client_executor.spin, daemon=True).start()
        assert pair.client.wait_for_service(timeout_sec=10.0)
        futures = [pair.client.call_async(SolveIK.Request(mode=f"r{k}")) for k in range(5)]
        time.sleep(0.5)                     # all five wait in the server's DDS queue
        server_executor = pair.executors[0]
        threading.Thread(target=server_executor.spin, daemon=True).start()
        results = [answered(f) for f in futures]
        assert [r.message for r in results] == [f"r{k}" for k in range(5)]
        assert [request.mode for request, _ in pair.taken] == [f"r{k}" for k in range(5)]
        sequence = [header.request_id.sequence_number for _, header in pair.taken]
        assert sequence == sorted(sequence) and len(set(sequence)) == 5
        service = pair.deferred.service
        with service.handle:
            request, header = service.handle.service_take_request(SolveIK.Request)
        assert request is None and header is None
    finally:
        pair.close()
