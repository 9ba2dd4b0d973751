"""Teleop: follow PoseStamped targets on target_pose. The subscription only files the
latest target and wakes the follower's own thread, which solves it from the commanded
state and blends the motion into the running one; a slow solve never holds up callbacks
and older targets are superseded (latest wins)."""
from __future__ import annotations

import threading
import time
from dataclasses import replace

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.qos import QoSProfile, ReliabilityPolicy

from ..errors import IKError
from ..ik.solver import Status
from ..motion.planning import PlanningError, motion_limits
from ..motion.prediction import TargetStream, plan_on_stream
from ..motion.trajectory import pose_distance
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
        self._pending = None        # (PoseStamped, monotonic, clock seconds, ROS time [ns])
        self.stream = TargetStream()  # the solved targets' joint motion (prediction)
        self._stream_robot = None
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
        self.stream.reset()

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
            self._pending = (msg, time.monotonic(), self._clock.seconds(),
                             self._clock.now_ns())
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
            msg, received, received_clock, received_ns = pending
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
                    q, code = self.follow(msg, received, received_ns)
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

    def follow(self, msg: PoseStamped, received: float,
               received_ns: int | None = None) -> tuple:
        """Move to a teleop target from the commanded state, blending into the running
        motion. A target the command already ends on (held) publishes nothing. A target
        without a solution keeps the last reachable goal. A solution that moves a joint
        more than trajectory.max_joint_jump: for a nearby target (within one Cartesian
        step) the nearest solution is tried and, if it jumps too, the target is refused
        as another branch; a far target is reached along the straight tip line, refused
        only where that line fails (said where and why). With teleop.prediction the
        command follows the stream of targets behind it (``_on_stream``).
        (joints reached or tried, SolveIK code of the outcome)"""
        solver = self._slot.solver
        if solver is None:
            raise RequestError(FAILURE, "no robot model yet")
        robot = solver.robot
        settings = self._settings()
        if self._stream_robot is not robot:
            self.stream.reset()
            self._stream_robot = robot
        T, _, frame_pose = self._frames.target_in_base(robot, msg)
        commander = self._commander
        with self._slot.lock:
            now = commander.now()
            commander.measured_state()   # stale joint_states stop teleop, even mid-motion
            if commander.ends_on(robot, T, solver.settings.tolerance, now):
                self._counters.count("targets_held")
                return commander.timeline.trajectory.positions[-1].tolist(), SUCCESS
            takeover = commander.takeover(now, cover_delivery=settings.teleop.prediction)
            reference = commander.reference_state(now, takeover)
            # a stream's targets are solved warm from the last one: its solutions stay
            # on one smooth path (for n > 6 too), which the command follows behind
            seed = self.stream.latest if len(self.stream) else reference.position
            result = solver.solve(T, robot.wrap(seed))
            if not result.success:
                self.stream.reset()     # what follows is not one steady stream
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
            planning = settings.trajectory
            if self._jump(robot, reference.position, result.q)[1] > planning.max_joint_jump:
                dp, dr = pose_distance(robot.fk(reference.position), T)
                self.stream.reset()
                if dp > planning.cartesian_step or dr > planning.cartesian_angle_step:
                    return self._reach_far(solver, T, now, takeover, reference, msg,
                                           frame_pose, received)
                nearest = solver.solve(T, robot.wrap(reference.position), restarts=False,
                                       mode="distance")
                if nearest.success:
                    result = nearest
                j, jump = self._jump(robot, reference.position, result.q)
                if jump > planning.max_joint_jump:
                    self._counters.count("targets_branch_jump")
                    self.logger.warning(
                        f"target_pose refused: its solution moves {robot.joint_names[j]} by "
                        f"{jump:.3g} (trajectory.max_joint_jump {planning.max_joint_jump:g}) "
                        "for a target this close; another branch", throttle_duration_sec=1.0)
                    return result.q.tolist(), PLANNING_FAILED
            bound = None if result.success else settings.teleop.approximate_max_error
            goal = robot.unwrap(seed, result.q)
            stream = self._on_stream(robot, goal, msg, received_ns, now, takeover)
            if stream is not None:
                takeover, reference = stream.takeover, stream.start
            plan, _ = commander.move(solver, T, goal, now, takeover, reference, msg,
                                     frame_pose, bound,
                                     motion=None if stream is None else stream.trajectory)
        self._health.last_target_lag = time.monotonic() - received
        self._counters.count("targets_solved")
        return plan.goal.tolist(), SUCCESS

    def _on_stream(self, robot, goal, msg, received_ns, now, takeover):
        """With teleop.prediction: the target filed in the stream, and the motion along
        it (motion.prediction.plan_on_stream), or None to stop on the target (the
        stream's first two targets, a curve that cannot be followed)."""
        settings = self._settings()
        if not settings.teleop.prediction:
            return None
        stamp = stamp_seconds(msg.header.stamp)
        received = (now if received_ns is None else received_ns) * 1e-9   # ROS time [s]
        self.stream.add(stamp if stamp else received, goal, received)
        commander = self._commander
        plan = plan_on_stream(self.stream, lambda t: commander.reference_state(now, t),
                              now, commander.delivery_estimate(), (takeover - now) * 1e-9,
                              motion_limits(robot, settings.trajectory))
        if plan is None:
            return None
        self._counters.count("targets_along_stream" if plan.along
                             else "targets_joining_stream")
        self._health.teleop_notes["prediction lag [ms]"] = round(plan.lag * 1e3, 1)
        return plan

    @staticmethod
    def _jump(robot, start, q) -> tuple:
        """(joint, its distance) of the joint that ``q`` moves farthest from ``start``."""
        jump = np.abs(robot.joint_distance(start, q))
        j = int(np.argmax(jump))
        return j, float(jump[j])

    def _reach_far(self, solver, T, now, takeover, reference, msg, frame_pose,
                   received) -> tuple:
        """A far target along the straight tip line (a jerk-limited stop if the command
        moves, then the line, warm-started waypoint to waypoint, at the teleop limits;
        the collision check and the guard as every motion). Where the line fails (no
        solution, a branch jump, a limit) it is refused, said where and why in the log
        and on /diagnostics. Call under the solve lock."""
        self.stream.reset()
        planning = replace(self._settings().trajectory, cartesian=True)
        try:
            plan, _ = self._commander.move(solver, T, None, now, takeover, reference, msg,
                                           frame_pose, planning=planning)
        except (PlanningError, RequestError) as exc:
            self._counters.count("targets_far_refused")
            why = f"far target_pose refused: {exc}"
            self._health.teleop_notes["last far target refused"] = why
            self.logger.warning(why, throttle_duration_sec=1.0)
            code = exc.code if isinstance(exc, RequestError) else PLANNING_FAILED
            raise RequestError(code, why) from None
        self._counters.count("targets_far")
        self._counters.count("targets_solved")
        self._health.last_target_lag = time.monotonic() - received
        self._health.teleop_notes["last far target"] = (
            f"along a straight line, {plan.trajectory.duration:.3f} s")
        return plan.goal.tolist(), SUCCESS

    def _approximate(self, result) -> bool:
        s = self._settings().teleop
        ok = (s.approximate and result.position_error <= s.approximate_max_error
              and result.orientation_error <= s.approximate_max_error)
        if ok:
            self._counters.count("targets_approximate")
        return ok
