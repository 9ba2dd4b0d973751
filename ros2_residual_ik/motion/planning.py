"""Motion planning for the node, without ROS: from the commanded state to an IK goal, in
joint space or along a straight Cartesian line, jerk-limited (Ruckig), and the timeline
of what was last sent to the controller."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import IKError
from ..ik.solver import IKResult, Solver
from .trajectory import (
    MotionLimits,
    MotionState,
    Trajectory,
    TrajectoryError,
    brake_motion,
    cartesian_waypoints,
    joint_motion,
    path_motion,
)

POINTS = ("boundaries", "sampled")


class PlanningError(IKError):
    """No motion to the goal: a waypoint without an IK solution, a branch jump, a path
    needing too many waypoints, or limits no motion can keep."""


@dataclass(frozen=True)
class PlanningSettings:
    """How a motion is planned and timed (the node's ``trajectory.*`` parameters)."""

    sample_period: float = 0.01          # [s] between points when sampled
    velocity_scaling: float = 1.0        # fraction of max_velocity
    acceleration_scaling: float = 1.0    # fraction of max_acceleration
    jerk_scaling: float = 1.0            # fraction of max_jerk
    points: str = "boundaries"           # joint motions: Ruckig's phase boundaries | sampled
    replan_lead: float = 0.02            # [s] a new motion takes over this long after "now"
    state_tolerance: float = 1e-3        # [rad or m] commanded vs measured to plan from the
                                         # commanded end of the last motion
    cartesian: bool = False              # straight tip line (position lerp, rotation slerp)
    cartesian_step: float = 0.005        # [m] largest translation between waypoints
    cartesian_angle_step: float = 0.05   # [rad] largest rotation between waypoints
    cartesian_max_waypoints: int = 1000
    max_joint_jump: float = 0.5          # [rad or m] a larger change is a branch jump


@dataclass
class Plan:
    """A timed motion and the joint goal it ends on (continuous joints wrapped)."""

    trajectory: Trajectory
    goal: np.ndarray


def motion_limits(robot, settings: PlanningSettings) -> MotionLimits:
    return MotionLimits.of(robot.n, robot.max_velocity * settings.velocity_scaling,
                           robot.max_acceleration * settings.acceleration_scaling,
                           robot.max_jerk * settings.jerk_scaling)


def plan_motion(solver: Solver, start: MotionState | np.ndarray, target: np.ndarray,
                settings: PlanningSettings, goal: np.ndarray | None = None,
                **solve_options) -> Plan:
    """A motion from ``start`` (a joint vector at rest, or any MotionState) to the 4x4
    ``target`` pose, within the robot's velocity, acceleration and jerk limits.

    Joint space: Ruckig's time-optimal motion to ``goal`` (an IK solution of ``target``,
    solved from the start when not given), continuous joints by the shorter turn.
    Cartesian: a jerk-limited stop if ``start`` moves, then the straight tip line from
    there, each waypoint solved warm-started from the previous one and the whole path
    timed as one. ``solve_options`` go to every solve. Raises PlanningError.
    """
    robot = solver.robot
    if not isinstance(start, MotionState):
        start = MotionState.at_rest(start)
    limits = motion_limits(robot, settings)
    try:
        if not settings.cartesian:
            if goal is None:
                result = solver.solve(target, robot.wrap(start.position), **solve_options)
                if not result.success:
                    raise PlanningError(f"no IK solution for the goal ({result.message})")
                goal = result.q
            trajectory = joint_motion(start, robot.unwrap(start.position, goal), limits)
            if settings.points == "sampled":
                trajectory = trajectory.sampled(settings.sample_period)
            return Plan(trajectory, robot.wrap(goal))
        stop = brake_motion(start, limits)
        path = cartesian_path(solver, stop.positions[-1], target, settings, **solve_options)
        trajectory = stop.then(path_motion(path, limits, settings.sample_period))
    except TrajectoryError as exc:
        raise PlanningError(str(exc)) from None
    return Plan(trajectory, robot.wrap(path[-1]))


def cartesian_path(solver: Solver, start: np.ndarray, target: np.ndarray,
                   settings: PlanningSettings, **solve_options) -> np.ndarray:
    """Joint waypoints (M, n), from ``start``, of the straight tip line to ``target``."""
    robot = solver.robot
    start = np.asarray(start, dtype=float)
    try:
        poses = cartesian_waypoints(robot.fk(start), target, settings.cartesian_step,
                                    settings.cartesian_angle_step,
                                    settings.cartesian_max_waypoints)
    except ValueError as exc:
        raise PlanningError(f"Cartesian path: {exc}") from None
    path = [start]
    for k, T in enumerate(poses):
        prev = path[-1]
        result = _waypoint_solution(solver, T, robot.wrap(prev), solve_options)
        if not result.success:
            raise PlanningError(f"Cartesian path: no IK solution at waypoint {k + 1}/"
                                f"{len(poses)} ({result.message})")
        q = robot.unwrap(prev, result.q)
        step = np.abs(q - prev)
        j = int(np.argmax(step))
        if step[j] > settings.max_joint_jump:
            raise PlanningError(f"Cartesian path: branch jump of {step[j]:.3g} at "
                                f"{robot.joint_names[j]} at waypoint {k + 1}/{len(poses)} "
                                f"(max_joint_jump {settings.max_joint_jump:g})")
        path.append(q)
    return np.array(path)


def _waypoint_solution(solver: Solver, T, prev, solve_options) -> IKResult:
    """The solution nearest ``prev``: first without restarts, then with them."""
    options = dict(solve_options, mode="distance")
    result = solver.solve(T, prev, restarts=False, **options)
    if not result.success:
        result = solver.solve(T, prev, **options)
    return result


class CommandTimeline:
    """What the controller was last sent: a trajectory and the clock time it starts at,
    in integer nanoseconds as ROS keeps time (a float of seconds since 1970 resolves only
    0.2 us). A new motion is planned from the commanded state at the instant it takes
    over, and sent as the rest of the running trajectory up to that instant followed by
    the new motion, stamped with the time it was planned. The controller then samples
    inside it (a stamp in the past has no bridge), in either of its bridge modes, and
    the commanded position, velocity and acceleration stay continuous across the
    replacement."""

    def __init__(self) -> None:
        self.start: int | None = None
        self.trajectory: Trajectory | None = None

    def clear(self) -> None:
        self.start = self.trajectory = None

    def _offset(self, t: int) -> float:
        return (t - self.start) * 1e-9

    def running(self, t: int) -> bool:
        return self.trajectory is not None and self._offset(t) < self.trajectory.duration

    def state_at(self, t: int) -> MotionState | None:
        """The commanded state at clock time ``t`` [ns] (at rest on the goal after the
        end); None before anything was sent."""
        if self.trajectory is None:
            return None
        return self.trajectory.at(self._offset(t))

    def prefix(self, now: int, takeover: int, fallback: MotionState) -> Trajectory:
        """The commanded motion from ``now`` to ``takeover`` [ns]: the running
        trajectory's, or holding ``fallback`` when nothing runs."""
        if self.running(now):
            return self.trajectory.window(self._offset(now), self._offset(takeover))
        q = fallback.position[None, :]
        z = np.zeros_like(q)
        return Trajectory(np.array([0.0, (takeover - now) * 1e-9]), np.vstack([q, q]),
                          np.vstack([z, z]), np.vstack([z, z]))

    def sent(self, start: int, trajectory: Trajectory) -> None:
        self.start, self.trajectory = int(start), trajectory


# Motions are checked at states this far apart in time, and between two of them at
# joint-linear states no farther apart than the collision model's motion_step (a point of
# the arm moves at most that far); over 5 ms a path leaves the straight joint line by at
# most a_max x (5 ms)^2 / 8, 0.05 mrad at 15 rad/s^2.
COLLISION_CHECK_PERIOD = 0.005


def first_collision(trajectory: Trajectory, checker, start: float = 0.0,
                    period: float = COLLISION_CHECK_PERIOD):
    """(time [s], collision.Contact) of the first state of ``trajectory`` from ``start``
    that collides, checked with ``checker`` (a CollisionChecker), or None."""
    times = np.unique(np.concatenate([
        np.arange(start, trajectory.duration, period), [trajectory.duration],
        trajectory.times[trajectory.times > start]]))
    model = checker.model
    prev_t, prev_q = None, None
    for t in times:
        q = trajectory.at(float(t)).position
        if prev_q is None:
            contact = checker.contact(q)
            if contact is not None:
                return float(t), contact
        else:
            steps = model.motion_samples(prev_q, q)
            for k in range(1, steps + 1):
                s = k / steps
                contact = checker.contact(prev_q + s * (q - prev_q))
                if contact is not None:
                    return float(prev_t + s * (t - prev_t)), contact
        prev_t, prev_q = float(t), q
    return None
