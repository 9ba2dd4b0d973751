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
    max_replan_lead: float = 0.0         # [s] > replan_lead: the lead grows to cover the
                                         # delays measured, up to this (0: fixed lead)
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


# Motions are checked by conservative advancement: at a checked state each pair of bodies
# has its clearance d_p, and the next state checked is where one pair may have closed its
# clearance: its two bodies approach at most by sum |dq_i| x reach_i over the joints that
# move one and not the other (CollisionChecker.pair_rates), and every step moves at least
# the collision model's motion_step. The path is taken joint-linear between states 5 ms
# apart; over 5 ms it leaves that line by at most a_max x (5 ms)^2 / 8, 0.05 mrad at
# 15 rad/s^2.
COLLISION_CHECK_PERIOD = 0.005


def _reach_point(cumulative, k, u, limit):
    """The first path point (segment, fraction) at or after (k, u) where a column of
    ``cumulative`` (states x columns, non-decreasing) reaches its ``limit``; None if none
    does."""
    j = None
    width = 16
    while j is None and k + 1 < len(cumulative):
        over = np.any(cumulative[k + 1:k + 1 + width] >= limit, axis=1)
        if np.any(over):
            j = k + int(np.argmax(over))      # on segment (j, j + 1)
        elif k + 1 + width >= len(cumulative):
            return None
        else:
            k, u, width = k + width, 0.0, 4 * width
    if j is None:
        return None
    lo = cumulative[j] + (u * (cumulative[j + 1] - cumulative[j]) if j == k else 0.0)
    span = cumulative[j + 1] - cumulative[j]
    start = u if j == k else 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where((span > 0) & (cumulative[j + 1] >= limit), (limit - lo) / span, np.inf)
    return j, min(start + max(float(np.min(f)), 0.0), 1.0)


def first_collision(trajectory: Trajectory, checker, start: float = 0.0,
                    period: float = COLLISION_CHECK_PERIOD):
    """(time [s], collision.Contact) of the first state of ``trajectory`` from ``start``
    that collides, checked with ``checker`` (a CollisionChecker), or None."""
    times = np.unique(np.concatenate([
        np.arange(start, trajectory.duration, period), [trajectory.duration],
        trajectory.times[trajectory.times > start]]))
    model = checker.model
    states = trajectory.positions_at(times)
    rates = checker.pair_rates                  # (pairs, joints), the world's up to date
    moves = np.abs(np.diff(states, axis=0))     # (segments, joints)
    # per pair, how much it may have approached from the start to each state
    closing = np.vstack([np.zeros((1, len(rates))), np.cumsum(moves @ rates.T, axis=0)])
    # the path in a bound of any point's motion, for the smallest step
    length = np.concatenate([[0.0], np.cumsum(moves @ model._factor)])[:, None]
    last = len(states) - 1
    k, u = 0, 0.0          # the state checked: on segment k, fraction u of it
    while True:
        if u > 0.0:
            q = states[k] + u * (states[k + 1] - states[k])
            t = float(times[k] + u * (times[k + 1] - times[k]))
        else:
            q, t = states[k], float(times[k])
        d, contact = checker.clearances(q)
        if np.any(d <= 0.0):
            return t, contact
        if k >= last:
            return None
        here = closing[k] + u * (closing[k + 1] - closing[k])
        # safe up to where a pair may have closed its clearance; at least motion_step on
        by_pairs = _reach_point(closing, k, u, here + d)
        by_step = _reach_point(length, k, u,
                               length[k] + u * (length[k + 1] - length[k])
                               + model.motion_step)
        nxt = [p for p in (by_pairs, by_step) if p is not None]
        if len(nxt) < 2:
            k, u = last, 0.0      # one of them never reaches: the end is the next state
            continue
        j, f = max(nxt)
        k, u = (j + 1, 0.0) if f >= 1.0 else (j, f)
