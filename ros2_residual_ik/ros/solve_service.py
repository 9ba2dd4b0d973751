"""The solve_ik service: admission (a bounded queue in front of the workers, busy answers
beyond it), the workers that solve and answer, and the request's own rules.

Who takes the requests: by default the executor. Every rclpy executor answers a request
by calling the service's ``send_response(response, header)`` once the callback has
returned, and ``DeferredService`` takes that call over, so it gets the header and hands
the request to the queue (with the others already waiting in DDS, up to TAKE_BURST).
With ``service.take_thread`` a thread of their own (``take_loop.TakeLoop``) takes every
request as soon as DDS has it, also while the executor is busy; under floods on a loaded
machine it lost more than the executor's bursts (docs/benchmarks.md), so it is an
option. Either way the worker sends the answer itself when its solve is done, and the
executor never waits on a solve. ``test_solve_service`` pins the rclpy behaviour both
rest on.
"""
from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from ..errors import IKError
from ..ik.solver import MODES, Solver, Status
from ..model.links import narrowed
from ..model.robot import Robot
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
from .take_loop import TakeLoop

# Requests the executor takes off the DDS queue in one go (the others wait for the next).
TAKE_BURST = 64


@dataclass
class SolveCall:
    """One IK request on the shared solve path, whichever service it came by."""
    target: PoseStamped                # the pose of the tip, or of ``link_offset``'s link
    seed: Callable                     # robot -> seed array, or None: the measured state
    timeout: float = 0.0               # 0: the solver's default
    mode: str = ""
    position_only: bool = False
    publish_trajectory: bool = False
    link_offset: np.ndarray | None = None   # 4x4 tip -> the link the target is for
    limits: tuple | None = None        # (lower, upper) narrowing the robot's limits
    check: Callable | None = None      # (robot, q) -> None or raises RequestError
    avoid_collisions: bool | None = None   # None: the node's default (solver option)


@dataclass
class SolveOutcome:
    robot: Robot
    solver: Solver
    result: object                     # the IKResult
    q: np.ndarray                      # the answer's joints (a motion's goal when published)
    seed: np.ndarray
    failure: RequestError | None = None
    message: str = ""
    trajectory: JointTrajectory | None = None


class DeferredService:
    """A service whose requests are answered later, from any thread. ``on_request(request,
    header, response=None)`` gets every request taken (with the response object the
    executor made for it, when there is one, to fill); ``send(response, header)`` answers
    one."""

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
        self._on_request(request, header, response)   # the executor's response, reused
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
        self._service = None            # DeferredService or TakenService, while active
        # the thread that takes solve_ik's and compute_ik's requests (service.take_thread),
        # started with the first service: a node whose configuration fails has none
        self._take_thread = s.take_thread
        self._take_loop: TakeLoop | None = None
        self._in_service = 0            # requests taken and not yet answered
        self._in_service_lock = threading.Lock()
        self._narrowed: dict = {}       # (solver, limits) -> Solver on narrowed limits
        self._narrowed_lock = threading.Lock()

    def service_qos(self) -> QoSProfile:
        """The QoS of the services sharing this queue (solve_ik, compute_ik)."""
        return QoSProfile(depth=self._settings().service.qos_depth,
                          history=HistoryPolicy.KEEP_LAST,
                          reliability=ReliabilityPolicy.RELIABLE)

    def take_service(self, srv_type, name: str, on_request: Callable, callback_group):
        """A service on this queue's QoS whose requests go to ``on_request(request,
        header, response=None)``: taken by the take thread, or by the executor in
        ``callback_group``; it has ``service`` and ``send(response, header)``, and its
        owner destroys ``service`` after ``release``."""
        if self._take_thread:
            if self._take_loop is None:
                self._take_loop = TakeLoop(self._node, "residual_ik_take")
            return self._take_loop.create_service(srv_type, name, self.service_qos(),
                                                   on_request)
        return DeferredService(self._node, srv_type, name, self.service_qos(),
                               callback_group, on_request)

    @staticmethod
    def release(taken) -> None:
        """Stop taking the requests of a service of ``take_service``."""
        close = getattr(taken, "close", None)
        if close is not None:
            close()

    def activate(self) -> None:
        self._service = self.take_service(SolveIK, "solve_ik", self._take, self._group)
        self._keep(self._service.service, active=True)

    def deactivate(self) -> None:
        """Answer the requests taken, then close the service."""
        self.queue.shed_waiting("inactive")
        self.queue.wait_idle(self._settings().max_request_timeout + 0.5)
        with self._slot.lock:           # a solve in flight publishes first
            if self._service is not None:
                self.release(self._service)
            super().deactivate()
            self._service = None

    def update(self, settings) -> None:
        """The queue's runtime settings changed."""
        self.queue.capacity = settings.service.queue_size
        self.queue.max_wait = settings.service.max_queue_wait

    def stop(self) -> None:
        self.queue.close(timeout=0.0)
        if self._take_loop is not None:
            self._take_loop.close()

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
    def _take(self, request, header, response=None) -> None:
        self.admit(self, request, header, response)

    def admit(self, endpoint, request, header, response=None) -> None:
        """File a request of ``endpoint`` (this service, or another one sharing its queue
        and workers, such as compute_ik) in the queue, or answer it busy at once; its
        answer is filled into ``response`` (a new one when None). An endpoint has
        ``response()``, ``serve(request, response)``, ``busy(response, message)``,
        ``budget(request)``, ``send(response, header)`` and ``answered(request,
        response)``."""
        self._counters.count("service_calls")
        with self._in_service_lock:
            self._in_service += 1
        job = Job((endpoint, request, endpoint.response() if response is None else response,
                   header))
        refused = self.queue.submit(job)
        if refused is not None:
            self._reply(endpoint, self._busy(endpoint, job.payload[2], refused), header,
                        job.arrival)

    # -- solve_ik as an endpoint of the queue ---------------------------------------------
    def response(self):
        return SolveIK.Response()

    def send(self, response, header) -> None:
        self._service.send(response, header)

    def budget(self, request) -> float:
        timeout = request.timeout if math.isfinite(request.timeout) else 0.0
        solver = self._slot.solver
        return timeout if timeout > 0 else \
            (solver.settings.timeout if solver is not None else 0.0)

    def answered(self, request, response) -> None:
        self._health.answered(request.target, response)

    def busy(self, response, message: str):
        response.success = False
        response.error_code = TIMED_OUT
        response.message = message
        return response

    def _reply(self, endpoint, response, header, taken_at: float,
               budget: float = 0.0) -> None:
        """Send one answer and count it in the node's own latency figures
        (``service_late``: more than its ``budget`` + 50 ms from being taken off the DDS
        queue to being answered)."""
        try:
            endpoint.send(response, header)
        except Exception as exc:  # the node is being destroyed: nobody to answer
            self.logger.warning(f"answer not sent: {exc!r}")
        finally:
            elapsed = time.monotonic() - taken_at
            with self._in_service_lock:
                self._in_service -= 1
            self._counters.maximum("service_in_node_max_ms", round(elapsed * 1e3, 3))
            if elapsed > budget + 0.05:
                self._counters.count("service_late")

    def _serve_job(self, job: Job) -> None:
        endpoint, request, response, header = job.payload
        response = endpoint.serve(request, response)
        self._reply(endpoint, response, header, job.arrival,
                    min(endpoint.budget(request), 1e3))
        endpoint.answered(request, response)   # after the answer is out

    def _shed_job(self, job: Job, reason: str) -> None:
        endpoint, request, response, header = job.payload
        self._reply(endpoint, self._busy(endpoint, response, reason), header, job.arrival)

    def _busy(self, endpoint, response, reason: str):
        """A TIMED_OUT answer: the request was not solved."""
        queue = self.queue
        if reason == "queue full":      # the flood's answer: only its own text is made
            why = f"{queue.capacity} requests already waiting (service.queue_size)"
        elif reason == "waited":
            why = f"no free worker within {queue.max_wait * 1e3:g} ms (service.max_queue_wait)"
        else:
            why = {"shutdown": "the node is shutting down",
                   "inactive": "the node is being deactivated"}[reason]
        response = endpoint.busy(response, f"busy, not solved: {why}; send it again later")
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
        avoid = collision_option(solver.robot, request.collisions)

        def seed(robot):
            too_long = joint_state_size_error(request.seed,
                                              settings.limits.max_joint_state_length)
            if too_long:
                raise RequestError(INVALID_ROBOT_STATE, f"seed too long: {too_long}")
            if len(request.seed.position) == 0 and len(request.seed.name) == 0:
                return None
            return seed_from_joint_state(robot, request.seed)

        out = self.solve(solver, SolveCall(request.target, seed, timeout, request.mode,
                                           request.position_only, request.publish_trajectory,
                                           avoid_collisions=avoid))
        robot, result = out.robot, out.result
        response.solution.header.stamp = self._clock.stamp()
        response.solution.name = robot.joint_names
        response.solution.position = out.q.tolist()
        response.position_error = result.position_error
        response.orientation_error = result.orientation_error
        response.iterations = int(result.iterations)
        response.solve_time = result.elapsed
        if out.failure is not None:
            raise out.failure
        if out.trajectory is not None:
            response.trajectory = out.trajectory
        response.success = True
        response.error_code = SUCCESS
        response.message = out.message

    def solve(self, solver: Solver, call: SolveCall) -> SolveOutcome:
        """The shared solve path of every service (solve_ik, compute_ik): the target in
        the base frame, the seed, the solve, and on a SUCCESS the motion (with
        ``publish_trajectory``) and the last guard. Raises RequestError for a request it
        refuses; a solve that finds no solution is returned with ``failure`` set."""
        robot = solver.robot
        options = {"mode": call.mode or None, "timeout": call.timeout or None,
                   "position_only": True if call.position_only else None,
                   "avoid_collisions": call.avoid_collisions}
        T, note, frame_pose = self._frames.target_in_base(robot, call.target)
        if call.link_offset is not None:      # the pose is a link's rigidly on the tip
            T = T @ np.linalg.inv(call.link_offset)
        commander = self._commander
        seed = call.seed(robot)
        if seed is None:
            seed = commander.measured_state().position
        solver = solver.with_options(**options)
        seed = start_state(robot, seed, solver.settings.seed_limit_tolerance)
        within = robot
        if call.limits is not None:           # narrowed limits: a solver of their own
            within = narrowed(robot, *call.limits)
            solver = self._narrowed_solver(solver, within, call.limits)
            seed = np.where(within.limited, np.clip(seed, within.lower, within.upper), seed)
        result = solver.solve(T, seed)
        out = SolveOutcome(robot, solver, result, result.q, seed)
        if result.status is Status.IN_COLLISION:
            out.failure = RequestError(GOAL_IN_COLLISION,
                                       f"no collision-free IK solution: {result.message}; "
                                       "the colliding solution is in solution")
            return out
        if not result.success:
            out.failure = RequestError(NO_IK_SOLUTION,
                                       f"no IK solution ({result.status.value}): "
                                       f"{result.message}; the best effort is in solution")
            return out
        if call.check is not None:
            call.check(robot, result.q)       # raises RequestError
        out.message = result.message + (f"; {note}" if note else "")
        if call.publish_trajectory:
            with self._slot.lock:
                now = commander.now()
                # a message that reaches the controller after its takeover would be
                # sampled inside a motion that has already begun
                takeover = commander.takeover(now, cover_delivery=True)
                plan, out.trajectory = commander.move(
                    solver, T, result.q, now, takeover,
                    commander.reference_state(now, takeover, seed), call.target,
                    frame_pose, message=True, **options)
            out.q = plan.goal
            out.message += f"; motion of {plan.trajectory.duration:.3f} s published"
        else:
            self._guard.verify(solver.settings, robot, call.target, result.q, frame_pose,
                               link_offset=call.link_offset, within=within)
        return out

    def _narrowed_solver(self, solver: Solver, within, limits) -> Solver:
        """A Solver like ``solver`` on the robot with narrowed limits, kept for the next
        request with the same limits (a new one costs a few milliseconds: its seed
        table)."""
        key = (id(solver), limits[0].tobytes(), limits[1].tobytes())
        with self._narrowed_lock:
            hit = self._narrowed.get(key)
            if hit is not None and hit[0] is solver:
                return hit[1]
        narrow = Solver(within, **solver.options)
        with self._narrowed_lock:
            if len(self._narrowed) >= 64:
                self._narrowed.clear()
            self._narrowed[key] = (solver, narrow)
        return narrow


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
