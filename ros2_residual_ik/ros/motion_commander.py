"""What the controller is commanded: the CommandTimeline of what was last sent, and the
JointTrajectory publisher. Every motion is planned from where the command will be when
it takes over, checked by the answer guard, then published."""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import PoseStamped
from trajectory_msgs.msg import JointTrajectory

from ..ik.solver import Solver
from ..motion.planning import (
    CommandTimeline,
    Plan,
    PlanningSettings,
    first_collision,
    plan_motion,
)
from ..motion.trajectory import MotionState, Trajectory
from ..oracle import pose_errors
from .codes import INVALID_MOTION_PLAN, RequestError
from .component import Component
from .conversions import joint_trajectory, joint_trajectory_bytes
from .diagnostics import DelayWindow

CONTROLLER_TICK = 0.002   # [s] a controller period (500 Hz) the lead adds to the delays
# [ns] a plan that took longer than this and than its lead left after the delivery
# estimate is stamped again (a far target's line)
LATE_PLAN = 5_000_000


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
        self.publish_delay = DelayWindow(200)   # a message's stamp -> its publish [s]
        self.last_lead = None                # [s] the lead of the last takeover

    def configure(self) -> None:
        self._publisher = self._keep(
            self._node.create_publisher(JointTrajectory, "joint_trajectory", 10))

    def clear(self, *_) -> None:
        """Forget what was sent (a new robot, or the node deactivated)."""
        self.timeline.clear()

    def now(self) -> int:
        return self._clock.now_ns()

    def lead(self) -> float:
        """The replan lead [s]: trajectory.replan_lead, or with trajectory.max_replan_lead
        above it, the delivery estimate (a message must not arrive after its takeover)
        between the two."""
        s = self._settings().trajectory
        if s.max_replan_lead <= s.replan_lead:
            return s.replan_lead
        return float(np.clip(self.delivery_estimate(), s.replan_lead, s.max_replan_lead))

    def delivery_estimate(self) -> float:
        """How long after it is planned a message may reach the controller [s]: the
        largest of this node's last 200 stamp-to-publish delays plus the largest of the
        joint_states' recent stamp-to-receipt delays (the link, taken as the same both
        ways) plus a controller tick."""
        own = self.publish_delay.largest() or 0.0
        link = self._joint_states.link_delay.largest() or 0.0
        return own + link + CONTROLLER_TICK

    def takeover(self, now: int, cover_delivery: bool = False) -> int:
        """When a motion planned ``now`` takes over from the running one [ns]; with
        ``cover_delivery`` no sooner than the delivery estimate (a teleop stream's motion
        that does not repeat the running one)."""
        lead = max(self.lead(), self.delivery_estimate()) if cover_delivery else self.lead()
        self.last_lead = lead
        return now + int(round(lead * 1e9))

    def measured_state(self) -> MotionState:
        return self.measured_state_and_stamp()[0]

    def measured_state_and_stamp(self) -> tuple:
        """(measured state, header stamp [ns] of the last joint_states or None)."""
        solver = self._slot.solver
        return self._joint_states.measured_state_and_stamp(
            solver.robot if solver is not None else None,
            solver.settings.seed_limit_tolerance if solver is not None else 0.0)

    def reference_state(self, now: int, takeover: int,
                        seed: np.ndarray | None = None) -> MotionState:
        """Where the controller's command will be at ``takeover``: on the running
        trajectory; else at the end of the last one while joint_states agree with it
        (compared with the command at their header stamp, so joint_states that a slow
        link delivers late still agree with a motion that has since ended); else the
        measured position at rest, as the message holds it until ``takeover``; else a
        request's ``seed`` at rest."""
        timeline = self.timeline
        if timeline.running(now):
            return timeline.state_at(takeover)
        try:
            measured, stamp = self.measured_state_and_stamp()
        except RequestError:
            if seed is None:
                raise
            return MotionState.at_rest(seed)
        end = timeline.state_at(takeover)
        if end is not None and self._agrees(measured.position, stamp, now):
            return end
        return MotionState.at_rest(measured.position)

    def _agrees(self, measured: np.ndarray, stamp: int | None, now: int) -> bool:
        """joint_states ``measured`` (header ``stamp`` [ns]) agree with the command that
        was sent (trajectory.state_tolerance): with its end, or with its state at their
        stamp when that tells the command was followed: taken while it ran, where it had
        already left its start (a state from before, or one still at the start, tells
        nothing of where it went)."""
        timeline = self.timeline
        tolerance = self._settings().trajectory.state_tolerance

        def near(a, b):
            return bool(np.max(np.abs(a - b)) <= tolerance)
        if near(timeline.state_at(now).position, measured):
            return True
        if stamp is None or not timeline.start <= stamp <= now:
            return False
        then = timeline.state_at(stamp).position
        return near(then, measured) and not near(then, timeline.trajectory.positions[0])

    def ends_on(self, robot, target: np.ndarray, tolerance: float, now: int) -> bool:
        """The command already ends, at rest, on the 4x4 ``target`` (its tip within
        ``tolerance`` in position [m] and orientation [rad]): the last motion sent ends
        there and is still running, or has ended with joint_states agreeing with its end
        (``trajectory.state_tolerance``). Call under the solve lock."""
        timeline = self.timeline
        if timeline.trajectory is None:
            return False
        end = timeline.trajectory.positions[-1]
        dp, dr = pose_errors(target, robot.fk(end))
        if dp > tolerance or dr > tolerance:
            return False
        if timeline.running(now):
            return True
        measured, stamp = self.measured_state_and_stamp()
        return self._agrees(measured.position, stamp, now)

    def move(self, solver: Solver, target: np.ndarray, goal: np.ndarray | None, now: int,
             takeover: int, reference: MotionState, request_pose: PoseStamped,
             frame_pose: np.ndarray, bound: float | None = None,
             planning: PlanningSettings | None = None, motion: Trajectory | None = None,
             message: bool = False, **options) -> tuple:
        """Plan from ``reference`` to ``goal`` (with ``planning``, default the node's
        trajectory settings) and send it: the running trajectory until ``takeover``,
        then the new motion, stamped ``now``, once the collision check (with geometry)
        and the guard have passed it against ``request_pose`` (within ``bound`` for an
        approximate teleop goal, else the solver's tolerance). A ``motion`` planned
        already (from ``reference`` at ``takeover`` to ``goal``: a teleop stream's) is
        sent as it is. A plan that took so long (over LATE_PLAN) that its message could
        reach the controller after ``takeover`` (a far target's straight line: many
        waypoints) is stamped again when done, the takeover as far after it: unchanged
        if the command holds still where the motion starts, else planned once more from
        where the command will be then. It is published serialized
        (``joint_trajectory_bytes``); with ``message`` the JointTrajectory is built too (a
        service's answer carries it). Call under the solve lock. (plan, JointTrajectory
        or None)"""
        settings = planning or self._settings().trajectory
        if motion is None:
            plan = plan_motion(solver, reference, target, settings, goal=goal, **options)
            done = self.now()
            delivery = int(self.delivery_estimate() * 1e9)
            if done - now > max(LATE_PLAN, takeover - now - delivery):
                lead = max(takeover - now, delivery)
                still = (reference.is_at_rest and not self.timeline.running(done)
                         and np.array_equal(self.reference_state(done, done + lead).position,
                                            reference.position))
                elapsed = done - now
                now = done
                takeover = now + lead + (0 if still else elapsed)
                if not still:
                    reference = self.reference_state(now, takeover)
                    plan = plan_motion(solver, reference, target, settings, goal=goal,
                                       **options)
        else:
            plan = Plan(motion, solver.robot.wrap(goal))
        if solver.with_options(**options).settings.avoid_collisions:
            self._check_collisions(solver.robot, plan.trajectory)
        traj = self.timeline.prefix(now, takeover, reference).then(plan.trajectory)
        self._guard.verify(solver.with_options(**options).settings, solver.robot,
                           request_pose, plan.goal, frame_pose, traj, bound)
        names = solver.robot.joint_names
        self._publisher.publish(joint_trajectory_bytes(names, traj, now))
        msg = joint_trajectory(names, traj, now) if message else None
        self.publish_delay.add((self.now() - now) * 1e-9)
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
