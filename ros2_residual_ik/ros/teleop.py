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
from ..motion.planning import PlanningError, motion_limits, plan_motion
from ..motion.streaming import TargetStream, tracking_motion
from .codes import FAILURE, NO_IK_SOLUTION, PLANNING_FAILED, SUCCESS, RequestError, request_error
from .component import Component
from .conversions import stamp_seconds
from .guard import LIMIT_SLACK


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
        self._stream = TargetStream(settings().trajectory.prediction_window)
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
        self._stream.clear()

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
                    q, code = self.follow(msg, received, received_clock)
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
               received_clock: float | None = None) -> tuple:
        """Move toward a teleop target from the commanded state, blending into the running
        motion: toward where the stream is heading, arriving with its velocity, and at
        rest on the target if no newer one comes. A held target the command already rests
        on publishes nothing. A far target (its solution moves a joint more than
        trajectory.max_joint_jump) is reached along a straight tip line; a nearby one
        whose solution jumps is another branch and is refused. A target without a
        solution keeps the last reachable goal.
        (joints reached or tried, SolveIK code of the outcome)"""
        solver = self._slot.solver
        if solver is None:
            raise RequestError(FAILURE, "no robot model yet")
        robot = solver.robot
        settings = self._settings()
        planning = settings.trajectory
        t = self._clock.seconds() if received_clock is None else received_clock
        T, _, frame_pose = self._frames.target_in_base(robot, msg)
        commander, stream = self._commander, self._stream
        with self._slot.lock:
            now = commander.now()
            commander.measured_state()   # stale joint_states stop teleop, even mid-motion
            lead = commander.lead()
            takeover = now + int(round(lead * 1e9))
            reference = commander.reference_state(now, takeover)
            if stream.last is not None and (
                    t - stream.newest_time > stream.max_age
                    or not commander.ends_on(stream.last, planning.state_tolerance)
                    or not commander.in_command(now)):
                stream.clear()           # a new stream starts from the command
            seed = stream.last if stream.last is not None else reference.position
            result = solver.solve(T, robot.wrap(seed))
            if not result.success and not self._approximate(result):
                self._counters.count("targets_unreachable")
                self.logger.warning(f"target_pose unreachable ({result.message}); keeping "
                                    "the last reachable goal", throttle_duration_sec=1.0)
                return result.q.tolist(), NO_IK_SOLUTION
            q = robot.unwrap(seed, result.q)
            jump = np.abs(q - seed)
            j = int(np.argmax(jump))
            if jump[j] > planning.max_joint_jump:
                near = np.linalg.norm(robot.fk(seed)[:3, 3] - T[:3, 3]) \
                    <= planning.cartesian_step
                if near:
                    self._counters.count("targets_branch_jump")
                    self.logger.warning(
                        f"target_pose refused: its solution moves {robot.joint_names[j]} by "
                        f"{jump[j]:.3g} (trajectory.max_joint_jump {planning.max_joint_jump:g})"
                        " for a target this close; another branch", throttle_duration_sec=1.0)
                    return result.q.tolist(), PLANNING_FAILED
                goal = self._reach_far(solver, T, t, now, takeover, reference, msg,
                                       frame_pose)
            else:
                goal = self._track(solver, q, t, lead, now, takeover, reference, msg,
                                   frame_pose, None if result.success else
                                   settings.teleop.approximate_max_error)
        if goal is not None:
            self._health.last_target_lag = time.monotonic() - received
            self._counters.count("targets_solved")
        return robot.wrap(q if goal is None else goal).tolist(), SUCCESS

    def _track(self, solver, q, t, lead, now, takeover, reference, msg, frame_pose,
               bound):
        """Follow the stream toward ``q``; None when the command already rests on it."""
        robot, planning = solver.robot, self._settings().trajectory
        stream = self._stream
        stream.add(t, q)
        q_fit, velocity = stream.estimate()
        if not np.any(velocity) and self._commander.rests_on(q, now):
            self._counters.count("targets_held")
            return None
        # prediction covers the lead beyond the least one, so a larger lead adds no lag
        aim = q_fit + velocity * (lead - planning.replan_lead)
        limits = motion_limits(robot, planning)
        lower = np.where(robot.limited, robot.lower, -np.inf)
        upper = np.where(robot.limited, robot.upper, np.inf)
        # a joint whose stop from the aim would cross a limit is brought to rest on q
        stop = aim + velocity * (np.abs(velocity) / limits.acceleration
                                 + limits.acceleration / limits.jerk)
        near = (stop > upper) | (stop < lower) | (aim > upper) | (aim < lower)
        velocity = np.where(near, 0.0, velocity)
        aim = np.where(near, q, aim)
        motion = tracking_motion(reference, aim, velocity, q, planning.tracking_time,
                                 limits, lower, upper)
        self._within_limits(robot, motion, "the motion toward it")
        self._commander.send(solver, motion, robot.wrap(q), now, takeover, reference, msg,
                             frame_pose, bound)
        return q

    @staticmethod
    def _within_limits(robot, motion, what: str) -> None:
        """PlanningError naming the joint and the time where ``motion`` passes a position
        limit (a stream or a line heading into one faster than the arm can stop)."""
        p = motion.positions[:, robot.limited]
        over = np.maximum(p - robot.upper[robot.limited], robot.lower[robot.limited] - p)
        k, j = np.unravel_index(int(np.argmax(over)), over.shape)
        if over[k, j] > LIMIT_SLACK:
            name = np.array(robot.joint_names)[robot.limited][j]
            raise PlanningError(f"{what} would pass {name}'s limit by {over[k, j]:.3g} at "
                                f"{motion.times[k]:.3f} s; nothing published")

    def _reach_far(self, solver, T, t, now, takeover, reference, msg, frame_pose):
        """A far target: along the straight tip line (warm-started waypoint to waypoint,
        at the teleop limits). PlanningError says where the line fails and why."""
        planning = replace(self._settings().trajectory, cartesian=True)
        plan = plan_motion(solver, reference, T, planning)
        self._within_limits(solver.robot, plan.trajectory, "the straight tip line")
        self._commander.send(solver, plan.trajectory, plan.goal, now, takeover, reference,
                             msg, frame_pose)
        self._counters.count("targets_far")
        self._stream.clear()
        goal = solver.robot.unwrap(reference.position, plan.goal)
        self._stream.add(t, goal)
        return goal

    def _approximate(self, result) -> bool:
        s = self._settings().teleop
        ok = (s.approximate and result.position_error <= s.approximate_max_error
              and result.orientation_error <= s.approximate_max_error)
        if ok:
            self._counters.count("targets_approximate")
        return ok
