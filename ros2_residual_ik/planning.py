"""Motion planning for the node, without ROS: from a start state to an IK goal, in joint
space or along a straight Cartesian line, timed within the robot's limits."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .errors import IKError
from .solver import IKResult, Solver
from .trajectory import Trajectory, cartesian_waypoints, path_profile, synchronized_profile


class PlanningError(IKError):
    """No motion to the goal: a waypoint without an IK solution, a branch jump, or a path
    needing too many waypoints."""


@dataclass(frozen=True)
class PlanningSettings:
    """How a motion is planned and timed (the node's ``trajectory.*`` parameters)."""

    sample_period: float = 0.01          # [s] between trajectory points
    velocity_scaling: float = 1.0        # fraction of max_velocity
    acceleration_scaling: float = 1.0    # fraction of max_acceleration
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


def plan_motion(solver: Solver, start: np.ndarray, target: np.ndarray,
                settings: PlanningSettings, goal: Optional[np.ndarray] = None,
                **solve_options) -> Plan:
    """A motion from the joint vector ``start`` to the 4x4 ``target`` pose.

    Joint space: to ``goal`` (an IK solution of ``target``, solved from ``start`` when not
    given), continuous joints by the shorter turn. Cartesian: through waypoints on the
    straight line from FK(start), each solved warm-started from the previous one, then
    timed as one path. ``solve_options`` go to every solve. Raises PlanningError.
    """
    robot = solver.robot
    start = np.asarray(start, dtype=float)
    vel = robot.max_velocity * settings.velocity_scaling
    acc = robot.max_acceleration * settings.acceleration_scaling
    if not settings.cartesian:
        if goal is None:
            result = solver.solve(target, start, **solve_options)
            if not result.success:
                raise PlanningError(f"no IK solution for the goal ({result.message})")
            goal = result.q
        trajectory = synchronized_profile(start, robot.unwrap(start, goal), vel, acc,
                                          settings.sample_period)
        return Plan(trajectory, robot.wrap(goal))
    path = cartesian_path(solver, start, target, settings, **solve_options)
    return Plan(path_profile(path, vel, acc, settings.sample_period), robot.wrap(path[-1]))


def cartesian_path(solver: Solver, start: np.ndarray, target: np.ndarray,
                   settings: PlanningSettings, **solve_options) -> np.ndarray:
    """Joint waypoints (M, n), from ``start``, of the straight tip line to ``target``."""
    robot = solver.robot
    try:
        poses = cartesian_waypoints(robot.fk(start), target, settings.cartesian_step,
                                    settings.cartesian_angle_step,
                                    settings.cartesian_max_waypoints)
    except ValueError as exc:
        raise PlanningError(f"Cartesian path: {exc}") from None
    path = [start]
    for k, T in enumerate(poses):
        prev = path[-1]
        result = _waypoint_solution(solver, T, prev, solve_options)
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
