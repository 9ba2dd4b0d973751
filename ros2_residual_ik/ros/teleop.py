"""Teleop: follow PoseStamped targets on target_pose. The subscription only files the
latest target and wakes the follower's own thread, which solves it from the commanded
state and blends the motion into the running one; a slow solve never holds up callbacks
and older targets are superseded (latest wins)."""
from __future__ import annotations

import threading
import time

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.qos import QoSProfile, ReliabilityPolicy

from ..errors import IKError
from ..ik.solver import Status
from .codes import (
    FAILURE,
    GOAL_IN_COLLISION,
    NO_IK_SOLUTION,
    PLANNING_FAILED,
    SUCCESS,
    RequestError,
    request_error,
)
from .component import Component
from .conversions import stamp_seconds


class TeleopFollower(Component):
    """Owns target_pose (activate to deactivate) and the follower thread (``start`` /
    ``stop``)."""

    def __init__(self, node, clock, settings, slot, frames, commander, health):
        super().__init__(node)
        self._clock = clock
        self._settings = settings
        self._slot = slot
        self._frames = frames
        self._commander = commander
        self._health = health
        self._counters = health.counters
        self._pending = None        # (PoseStamped, monotonic, clock seconds) of the latest
        self._wake = threading.Condition()
        self._stopping = False
        self._thread = threading.Thread(target=self._work, name="residual_ik_teleop",
                                        daemon=True)

    def activate(self) -> None:
        self.start()
        self._keep(self._node.create_subscription(
            PoseStamped, "target_pose", self._on_target,
            QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT),
            callback_group=MutuallyExclusiveCallbackGroup()), active=True)

    def deactivate(self) -> None:
        super().deactivate()
        with self._wake:
            self._pending = None

    def start(self) -> None:
        if self._thread.ident is None:
            self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        with self._wake:
            self._stopping = True
            self._wake.notify_all()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=timeout)

    def _on_target(self, msg: PoseStamped) -> None:
        with self._wake:
            superseded = self._pending is not None
            self._pending = (msg, time.monotonic(), self._clock.seconds())
            self._wake.notify()
        self._counters.count("targets_received")
        if superseded:
            self._counters.count("targets_superseded")
            self.logger.warning(
                "target_pose superseded by a newer one before it was solved (latest wins; "
                f"{self._counters.snapshot()['targets_superseded']} so far)",
                throttle_duration_sec=5.0)

    def _take(self):
        """The latest target, waiting for one; None when stopping."""
        with self._wake:
            while self._pending is None and not self._stopping:
                self._wake.wait(0.5)
            pending, self._pending = self._pending, None
        return None if self._stopping else pending

    def _work(self) -> None:
        """Solve the latest target (older ones were superseded) until stopped."""
        while (pending := self._take()) is not None:
            msg, received, received_clock = pending
            limit = self._settings().target_max_age
            age = self._clock.seconds() - received_clock
            stamp = stamp_seconds(msg.header.stamp)
            if stamp is not None:
                age = max(age, self._clock.now_ns() * 1e-9 - stamp)
            if age > limit:
                self._counters.count("targets_stale")
                self.logger.warning(f"target_pose dropped: {age:.3f} s old "
                                    f"(target_max_age {limit:g} s)", throttle_duration_sec=1.0)
                continue
            try:
                try:
                    q, code = self.follow(msg, received)
                except IKError as exc:
                    raise request_error(exc) from None
                self._health.followed(msg, q, code)
            except RequestError as exc:
                self._health.followed(msg, None, exc.code)
                self._counters.count("targets_failed")
                self.logger.warning(f"target_pose not followed: {exc}",
                                    throttle_duration_sec=1.0)
            except Exception as exc:
                self._counters.count("targets_failed")
                self.logger.error(f"target_pose failed unexpectedly: {exc!r}",
                                  throttle_duration_sec=1.0)

    def follow(self, msg: PoseStamped, received: float) -> tuple:
        """Move to a teleop target from the commanded state, blending into the running
        motion. A target without a solution keeps the last reachable goal; a solution on
        another branch (a jump above trajectory.max_joint_jump) is refused.
        (joints reached or tried, SolveIK code of the outcome)"""
        solver = self._slot.solver
        if solver is None:
            raise RequestError(FAILURE, "no robot model yet")
        robot = solver.robot
        settings = self._settings()
        T, _, frame_pose = self._frames.target_in_base(robot, msg)
        commander = self._commander
        with self._slot.lock:
            now = commander.now()
            commander.measured_state()   # stale joint_states stop teleop, even mid-motion
            takeover = commander.takeover(now)
            reference = commander.reference_state(now, takeover)
            result = solver.solve(T, robot.wrap(reference.position))
            if result.status is Status.IN_COLLISION:
                self._counters.count("targets_in_collision")
                self.logger.warning(f"target_pose in collision ({result.contact}); keeping "
                                    "the last safe goal", throttle_duration_sec=1.0)
                return result.q.tolist(), GOAL_IN_COLLISION
            if not result.success and not self._approximate(result):
                self._counters.count("targets_unreachable")
                self.logger.warning(f"target_pose unreachable ({result.message}); keeping "
                                    "the last reachable goal", throttle_duration_sec=1.0)
                return result.q.tolist(), NO_IK_SOLUTION
            jump = np.abs(robot.joint_distance(reference.position, result.q))
            j = int(np.argmax(jump))
            max_jump = settings.trajectory.max_joint_jump
            if jump[j] > max_jump:
                self._counters.count("targets_branch_jump")
                self.logger.warning(
                    f"target_pose refused: its solution moves {robot.joint_names[j]} by "
                    f"{jump[j]:.3g} (trajectory.max_joint_jump {max_jump:g}); another "
                    "branch", throttle_duration_sec=1.0)
                return result.q.tolist(), PLANNING_FAILED
            bound = None if result.success else settings.teleop.approximate_max_error
            plan, _ = commander.move(solver, T, result.q, now, takeover, reference, msg,
                                     frame_pose, bound)
        self._health.last_target_lag = time.monotonic() - received
        self._counters.count("targets_solved")
        return plan.goal.tolist(), SUCCESS

    def _approximate(self, result) -> bool:
        s = self._settings().teleop
        ok = (s.approximate and result.position_error <= s.approximate_max_error
              and result.orientation_error <= s.approximate_max_error)
        if ok:
            self._counters.count("targets_approximate")
        return ok
