"""What the controller is commanded: the CommandTimeline of what was last sent, the
JointTrajectory publisher, and the latency allowance (the lead) that keeps every splice
inside what the controller already runs. Every motion is planned from where the command
will be when it takes over, checked by the answer guard, then published."""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import PoseStamped
from trajectory_msgs.msg import JointTrajectory

from ..ik.solver import Solver
from ..motion.planning import CommandTimeline, plan_motion
from ..motion.streaming import LateDelivery, LatencyAllowance
from ..motion.trajectory import MotionState, Trajectory
from .codes import RequestError
from .component import Component
from .conversions import joint_trajectory

# [s] beyond the largest lead, the least a message lasts (holding its end)
HOLD_MARGIN = 0.05
# [s] added to a late delivery found from joint_states: their period at 100 Hz
LATE_RESOLUTION = 0.01


class MotionCommander(Component):
    """Owns joint_trajectory (configure to cleanup) and the command timeline."""

    def __init__(self, node, clock, settings, slot, joint_states, guard, counters):
        super().__init__(node)
        self._clock = clock
        self._settings = settings
        self._slot = slot
        self._joint_states = joint_states
        self._guard = guard
        self._counters = counters
        self.timeline = CommandTimeline()
        s = settings().trajectory
        self.allowance = LatencyAllowance(s.replan_lead, s.max_replan_lead)
        self.late = LateDelivery()

    def configure(self) -> None:
        self._publisher = self._keep(
            self._node.create_publisher(JointTrajectory, "joint_trajectory", 10))

    def clear(self, *_) -> None:
        """Forget what was sent (a new robot, or the node deactivated)."""
        self.timeline.clear()
        self.late.clear()

    def now(self) -> int:
        return self._clock.now_ns()

    def update(self, settings) -> None:
        """The lead's range changed (trajectory.replan_lead / max_replan_lead)."""
        s = settings.trajectory
        self.allowance.minimum = s.replan_lead
        self.allowance.maximum = max(s.replan_lead, s.max_replan_lead)

    def lead(self) -> float:
        """The lead in use [s]."""
        return self.allowance.lead(self._clock.seconds())

    def takeover(self, now: int) -> int:
        """When a motion planned ``now`` takes over from the running one [ns]."""
        return now + int(round(self.lead() * 1e9))

    def link_delay(self, delay: float) -> None:
        """A joint_states message took ``delay`` seconds from its stamp to the node."""
        self.allowance.link.add(self._clock.seconds(), delay)

    def commanded(self, stamp: int, q: np.ndarray) -> None:
        """The controller reported commanded position ``q`` at ``stamp`` [ns]: a message
        found to have reached it after its takeover raises the lead above that delay (one
        joint_states period more, for the resolution of the finding)."""
        late = self.late.lateness(stamp, q)
        if late is None:
            return
        self._counters.count("late_deliveries")
        self.allowance.late.add(self._clock.seconds(), late + LATE_RESOLUTION)
        self.logger.warning(f"a trajectory reached the controller at least {late * 1e3:.0f} "
                            f"ms after it was stamped, past its takeover; the lead is now "
                            f"{self.lead() * 1e3:.0f} ms", throttle_duration_sec=5.0)

    def describe(self) -> dict:
        """What /diagnostics reports of the commanded motion."""
        return self.allowance.describe(self._clock.seconds())

    def in_command(self, now: int) -> bool:
        """Whether the controller runs what was sent last: it is still running, or
        joint_states agree with its end."""
        end = self.timeline.final_state()
        if end is None:
            return False
        if self.timeline.running(now):
            return True
        try:
            measured = self.measured_state()
        except RequestError:
            return False
        return bool(np.max(np.abs(end.position - measured.position))
                    <= self._settings().trajectory.state_tolerance)

    def ends_on(self, goal: np.ndarray, tolerance: float = 1e-6) -> bool:
        """Whether the last trajectory sent ends at rest on ``goal``."""
        end = self.timeline.final_state()
        return end is not None and end.is_at_rest and \
            bool(np.max(np.abs(end.position - goal)) <= tolerance)

    def rests_on(self, goal: np.ndarray, now: int) -> bool:
        """Whether the command already ends at rest on ``goal`` and the controller runs
        it."""
        return self.ends_on(goal) and self.in_command(now)

    def measured_state(self) -> MotionState:
        solver = self._slot.solver
        return self._joint_states.measured_state(
            solver.robot if solver is not None else None,
            solver.settings.seed_limit_tolerance if solver is not None else 0.0)

    def reference_state(self, now: int, takeover: int,
                        seed: np.ndarray | None = None) -> MotionState:
        """Where the controller's command will be at ``takeover``: on the running
        trajectory, else at the end of the last one while joint_states agree with it,
        else the measured state (with its velocities when joint_states carry them), else
        a request's ``seed`` at rest."""
        timeline = self.timeline
        if timeline.running(now):
            return timeline.state_at(takeover)
        try:
            measured = self.measured_state()
        except RequestError:
            if seed is None:
                raise
            return MotionState.at_rest(seed)
        end = timeline.state_at(takeover)
        if end is not None and np.max(np.abs(end.position - measured.position)) \
                <= self._settings().trajectory.state_tolerance:
            return end
        return measured

    def move(self, solver: Solver, target: np.ndarray, goal: np.ndarray, now: int,
             takeover: int, reference: MotionState, request_pose: PoseStamped,
             frame_pose: np.ndarray, bound: float | None = None, **options) -> tuple:
        """Plan from ``reference`` to ``goal`` and send it: the running trajectory until
        ``takeover``, then the new motion, stamped ``now``, once the guard has passed it
        against ``request_pose`` (within ``bound`` for an approximate teleop goal, else
        the solver's tolerance). Call under the solve lock. (plan, message)"""
        plan = plan_motion(solver, reference, target, self._settings().trajectory,
                           goal=goal, **options)
        msg = self.send(solver, plan.trajectory, plan.goal, now, takeover, reference,
                        request_pose, frame_pose, bound, **options)
        return plan, msg

    def send(self, solver: Solver, motion: Trajectory, goal: np.ndarray, now: int,
             takeover: int, reference: MotionState, request_pose: PoseStamped,
             frame_pose: np.ndarray, bound: float | None = None, **options):
        """Send ``motion`` (from ``reference``, ending at rest on ``goal``) after the
        running trajectory's part up to ``takeover``, stamped ``now``, once the guard has
        passed it. Call under the solve lock. The message"""
        # no message ends before it can arrive: it lasts the largest lead at least
        traj = self.timeline.prefix(now, takeover, reference).then(motion).lasting(
            self.allowance.maximum + HOLD_MARGIN)
        self._guard.verify(solver.with_options(**options).settings, solver.robot,
                           request_pose, goal, frame_pose, traj, bound)
        msg = joint_trajectory(solver.robot.joint_names, traj, now)
        self._publisher.publish(msg)
        self.allowance.own.add(self._clock.seconds(), (self._clock.now_ns() - now) * 1e-9)
        self.timeline.sent(now, traj)
        self.late.sent(now, takeover, traj)
        self._counters.count("trajectories_published")
        return msg
