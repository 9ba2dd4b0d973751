"""The solve_ik service: admission (a bounded queue in front of the workers, busy answers
beyond it), the workers that solve and answer, and the request's own rules.

How a worker answers, not the executor: every rclpy executor answers a request by calling
the service's ``send_response(response, header)`` once the callback has returned.
``DeferredService`` takes that call over, so it gets the header and hands the request to
the queue; the worker sends the answer itself when its solve is done, and the executor
never waits on a solve. ``test_solve_service`` pins this rclpy behaviour.
"""
from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable

from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from ..errors import IKError
from ..ik.solver import MODES, Status
from .codes import (
    COLLISION_CHECKING_UNAVAILABLE,
    FAILURE,
    GOAL_IN_COLLISION,
    INVALID_GOAL_CONSTRAINTS,
    INVALID_ROBOT_STATE,
    NO_IK_SOLUTION,
    SUCCESS,
    TIMED_OUT,
    RequestError,
    SolveIK,
    request_error,
)
from .component import Component
from .conversions import joint_state_size_error, seed_from_joint_state, shorten
from .joint_states import start_state
from .service_queue import Job, ServiceQueue

# Requests the executor takes off the DDS queue in one go (the others wait for the next).
TAKE_BURST = 64


class DeferredService:
    """A service whose requests are answered later, from any thread. ``on_request(request,
    header)`` gets every request taken; ``send(response, header)`` answers one."""

    def __init__(self, node, srv_type, name: str, qos: QoSProfile, callback_group,
                 on_request: Callable, burst: int = TAKE_BURST):
        self._srv_type = srv_type
        self._on_request = on_request
        self._burst = burst
        self._deferred: dict = {}       # id(response) -> request, until its header is known
        self._send_lock = threading.Lock()
        self.service = node.create_service(srv_type, name, self._on_call,
                                           callback_group=callback_group, qos_profile=qos)
        self._send = self.service.send_response
        self.service.send_response = self._on_send_response

    def _on_call(self, request, response):
        self._deferred[id(response)] = request
        return response

    def _on_send_response(self, response, header) -> None:
        """The executor's call to answer: file the request, then take the ones already
        waiting in DDS too (up to ``burst``), so that a burst costs the executor one
        wake-up, not one each."""
        request = self._deferred.pop(id(response), None)
        if request is None:          # not one of ours to defer
            self.send(response, header)
            return
        self._on_request(request, header)
        for _ in range(self._burst):
            try:
                with self.service.handle:
                    request, header = self.service.handle.service_take_request(
                        self._srv_type.Request)
            except Exception:        # the service is being destroyed
                return
            if header is None:
                return
            self._on_request(request, header)

    def send(self, response, header) -> None:
        with self._send_lock:
            self._send(response, header)


class SolveService(Component):
    """solve_ik (activate to deactivate) and its workers (``stop`` ends them)."""

    def __init__(self, node, clock, settings, slot, frames, commander, guard, health,
                 callback_group):
        super().__init__(node)
        self._clock = clock
        self._settings = settings
        self._slot = slot
        self._frames = frames
        self._commander = commander
        self._guard = guard
        self._health = health
        self._counters = health.counters
        self._group = callback_group
        s = settings().service
        self.queue = ServiceQueue(s.workers, s.queue_size, s.max_queue_wait, self._serve_job,
                                  self._shed_job, name="residual_ik_service")
        self._service: DeferredService | None = None
        self._in_service = 0            # requests taken and not yet answered
        self._in_service_lock = threading.Lock()

    def activate(self) -> None:
        self._service = DeferredService(
            self._node, SolveIK, "solve_ik",
            QoSProfile(depth=self._settings().service.qos_depth,
                       history=HistoryPolicy.KEEP_LAST,
                       reliability=ReliabilityPolicy.RELIABLE),
            self._group, self._take)
        self._keep(self._service.service, active=True)

    def deactivate(self) -> None:
        """Answer the requests taken, then close the service."""
        self.queue.shed_waiting("inactive")
        self.queue.wait_idle(self._settings().max_request_timeout + 0.5)
        with self._slot.lock:           # a solve in flight publishes first
            super().deactivate()
            self._service = None

    def update(self, settings) -> None:
        """The queue's runtime settings changed."""
        self.queue.capacity = settings.service.queue_size
        self.queue.max_wait = settings.service.max_queue_wait

    def stop(self) -> None:
        self.queue.close(timeout=0.0)

    def drain(self, executor, timeout: float) -> bool:
        """Stop taking new work and answer what was taken: queued requests are answered
        busy (shutting down), the ones being solved finish (up to ``timeout`` s), and the
        executor is spun until every answer has been sent. True when none was left."""
        closer = threading.Thread(target=self.queue.close, args=(timeout,), daemon=True)
        closer.start()
        end = time.monotonic() + timeout + 1.0
        while (closer.is_alive() or self._in_service > 0) and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.02)   # new requests are answered busy
        for _ in range(5):
            executor.spin_once(timeout_sec=0.01)
        time.sleep(0.1)       # let DDS hand the last answers over before the node goes
        return self._in_service == 0

    # -- admission ------------------------------------------------------------------------
    def _take(self, request, header) -> None:
        self._counters.count("service_calls")
        with self._in_service_lock:
            self._in_service += 1
        job = Job((request, SolveIK.Response(), header))
        refused = self.queue.submit(job)
        if refused is not None:
            self._reply(self._busy(job.payload[1], refused), header, job.arrival)

    def _reply(self, response, header, taken_at: float, budget: float = 0.0) -> None:
        """Send one answer and count it in the node's own latency figures
        (``service_late``: more than its ``budget`` + 50 ms from being taken off the DDS
        queue to being answered)."""
        try:
            self._service.send(response, header)
        except Exception as exc:  # the node is being destroyed: nobody to answer
            self.logger.warning(f"solve_ik answer not sent: {exc!r}")
        finally:
            elapsed = time.monotonic() - taken_at
            with self._in_service_lock:
                self._in_service -= 1
            self._counters.maximum("service_in_node_max_ms", round(elapsed * 1e3, 3))
            if elapsed > budget + 0.05:
                self._counters.count("service_late")

    def _serve_job(self, job: Job) -> None:
        request, response, header = job.payload
        response = self.serve(request, response)
        timeout = request.timeout if math.isfinite(request.timeout) else 0.0
        solver = self._slot.solver
        budget = timeout if timeout > 0 else \
            (solver.settings.timeout if solver is not None else 0.0)
        self._reply(response, header, job.arrival, min(budget, 1e3))
        self._health.answered(request.target, response)   # after the answer is out

    def _shed_job(self, job: Job, reason: str) -> None:
        request, response, header = job.payload
        self._reply(self._busy(response, reason), header, job.arrival)

    def _busy(self, response, reason: str):
        """A TIMED_OUT answer: the request was not solved."""
        queue = self.queue
        why = {"queue full": f"{queue.capacity} requests already waiting "
                             "(service.queue_size)",
               "waited": f"no free worker within {queue.max_wait * 1e3:g} ms "
                         "(service.max_queue_wait)",
               "shutdown": "the node is shutting down",
               "inactive": "the node is being deactivated"}[reason]
        response.success = False
        response.error_code = TIMED_OUT
        response.message = f"busy, not solved: {why}; send it again later"
        self._counters.count("service_busy")
        self._counters.count("service_answered")
        return response

    # -- one request ----------------------------------------------------------------------
    def serve(self, request, response):
        """Fill ``response`` for ``request``; never raises."""
        t0 = time.perf_counter()
        try:
            try:
                self._answer(request, response)
            except IKError as exc:
                raise request_error(exc) from None
        except RequestError as exc:
            response.success = False
            response.error_code = exc.code
            response.message = str(exc)
        except Exception as exc:  # never take the node down over one request
            self.logger.error(f"solve_ik failed unexpectedly: {exc!r}")
            response.success = False
            response.error_code = FAILURE
            response.message = f"internal error: {exc!r}"
        if not response.success:
            response.trajectory = JointTrajectory()   # only a SUCCESS carries a motion
        if response.error_code == FAILURE:
            response.solution = JointState()          # nothing to use in an internal error
        response.solve_time = response.solve_time or (time.perf_counter() - t0)
        self._counters.count("service_answered")
        if response.success:
            self._counters.count("service_succeeded")
        return response

    def _answer(self, request, response) -> None:
        solver = self._slot.worker_solver()
        if solver is None:
            raise RequestError(FAILURE, "no robot model yet (waiting for robot_description)")
        robot = solver.robot
        settings = self._settings()
        limit = settings.max_request_timeout
        timeout = request.timeout
        if not math.isfinite(timeout) or timeout < 0 or timeout > limit:
            raise RequestError(INVALID_GOAL_CONSTRAINTS,
                               f"timeout {timeout!r} s is not in [0, {limit:g}] (0: default)")
        if request.mode and request.mode not in MODES:
            raise RequestError(INVALID_GOAL_CONSTRAINTS,
                               f"mode {shorten(request.mode)}; expected '' or one of "
                               f"{', '.join(MODES)}")
        options = {"mode": request.mode or None, "timeout": timeout or None,
                   "position_only": True if request.position_only else None,
                   "avoid_collisions": collision_option(robot, request.collisions)}
        T, note, frame_pose = self._frames.target_in_base(robot, request.target)
        too_long = joint_state_size_error(request.seed,
                                          settings.limits.max_joint_state_length)
        if too_long:
            raise RequestError(INVALID_ROBOT_STATE, f"seed too long: {too_long}")
        commander = self._commander
        if len(request.seed.position) == 0 and len(request.seed.name) == 0:
            seed = commander.measured_state().position
        else:
            seed = seed_from_joint_state(robot, request.seed)
        solver = solver.with_options(**options)
        seed = start_state(robot, seed, solver.settings.seed_limit_tolerance)
        result = solver.solve(T, seed)
        response.solution.header.stamp = self._clock.stamp()
        response.solution.name = robot.joint_names
        response.solution.position = result.q.tolist()
        response.position_error = result.position_error
        response.orientation_error = result.orientation_error
        response.iterations = int(result.iterations)
        response.solve_time = result.elapsed
        if result.status is Status.IN_COLLISION:
            raise RequestError(GOAL_IN_COLLISION,
                               f"no collision-free IK solution: {result.message}; the "
                               "colliding solution is in solution")
        if not result.success:
            raise RequestError(NO_IK_SOLUTION,
                               f"no IK solution ({result.status.value}): {result.message}; "
                               "the best effort is in solution")
        message = result.message + (f"; {note}" if note else "")
        if request.publish_trajectory:
            with self._slot.lock:
                now = commander.now()
                takeover = commander.takeover(now)
                plan, response.trajectory = commander.move(
                    solver, T, result.q, now, takeover,
                    commander.reference_state(now, takeover, seed), request.target,
                    frame_pose, **options)
            response.solution.position = plan.goal.tolist()
            message += f"; motion of {plan.trajectory.duration:.3f} s published"
        else:
            self._guard.verify(solver.settings, robot, request.target, result.q, frame_pose)
        response.success = True
        response.error_code = SUCCESS
        response.message = message


def collision_option(robot, collisions: int) -> bool | None:
    """The avoid_collisions option of a request's ``collisions`` field (None: the node's
    default). Raises RequestError for an unknown value, or AVOID without geometry."""
    if collisions == SolveIK.Request.COLLISIONS_DEFAULT:
        return None
    if collisions == SolveIK.Request.COLLISIONS_IGNORE:
        return False
    if collisions == SolveIK.Request.COLLISIONS_AVOID:
        if robot.collision is None:
            raise RequestError(COLLISION_CHECKING_UNAVAILABLE,
                               f"collisions AVOID: {robot.name} has no collision geometry "
                               "(a URDF's <collision> elements, or collision.capsules in "
                               "the robot file)")
        return True
    raise RequestError(INVALID_GOAL_CONSTRAINTS,
                       f"collisions {collisions}; expected 0 (DEFAULT), 1 (AVOID) or 2 "
                       "(IGNORE)")
