"""What the controller is commanded: the CommandTimeline of what was last sent, and the
JointTrajectory publisher. Every motion is planned from where the command will be when
it takes over, checked by the answer guard, then published."""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import PoseStamped
from trajectory_msgs.msg import JointTrajectory

from ..ik.solver import Solver
from ..motion.planning import CommandTimeline, first_collision, plan_motion
from ..motion.trajectory import MotionState
from .codes import INVALID_MOTION_PLAN, RequestError
from .component import Component
from .conversions import joint_trajectory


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
        self._checker = None      # the motion check's CollisionChecker (under the lock)

    def configure(self) -> None:
        self._publisher = self._keep(
            self._node.create_publisher(JointTrajectory, "joint_trajectory", 10))

    def clear(self, *_) -> None:
        """Forget what was sent (a new robot, or the node deactivated)."""
        self.timeline.clear()

    def now(self) -> int:
        return self._clock.now_ns()

    def takeover(self, now: int) -> int:
        """When a motion planned ``now`` takes over from the running one [ns]."""
        return now + int(round(self._settings().trajectory.replan_lead * 1e9))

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
        if solver.with_options(**options).settings.avoid_collisions:
            self._check_collisions(solver.robot, plan.trajectory)
        traj = self.timeline.prefix(now, takeover, reference).then(plan.trajectory)
        self._guard.verify(solver.with_options(**options).settings, solver.robot,
                           request_pose, plan.goal, frame_pose, traj, bound)
        msg = joint_trajectory(solver.robot.joint_names, traj, now)
        self._publisher.publish(msg)
        self.timeline.sent(now, traj)
        self._counters.count("trajectories_published")
        return plan, msg

    def _check_collisions(self, robot, trajectory) -> None:
        """RequestError INVALID_MOTION_PLAN when the new motion passes through a
        collision (the part already sent was checked when it was)."""
        model = robot.collision
        if self._checker is None or self._checker.model is not model:
            self._checker = model.checker()
        hit = first_collision(trajectory, self._checker)
        if hit is not None:
            t, contact = hit
            self._counters.count("motions_in_collision")
            raise RequestError(INVALID_MOTION_PLAN,
                               f"the motion to the solution collides {t:.3f} s after it "
                               f"takes over: {contact}; nothing was published")
