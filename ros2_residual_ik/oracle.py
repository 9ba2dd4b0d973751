"""The independent check of an IK answer, for the benchmark, the tests and the node's last
guard before a SUCCESS. It shares no code with the solver: the orientation error comes
from scipy's ``Rotation`` (a quaternion, then its angle), not from the solver's residuals."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation


def pose_errors(T_target, T_actual) -> tuple[float, float]:
    """(position error [m], orientation error [rad]) from ``T_target`` to ``T_actual``:
    the norm of the position difference and the angle of R_target^T R_actual."""
    T_target = np.asarray(T_target, dtype=float)
    T_actual = np.asarray(T_actual, dtype=float)
    position = float(np.linalg.norm(T_actual[:3, 3] - T_target[:3, 3]))
    relative = T_target[:3, :3].T @ T_actual[:3, :3]
    return position, float(Rotation.from_matrix(relative).magnitude())


def limit_excess(robot, q) -> float:
    """How far ``q`` lies outside the limits of the limited joints (0 when within)."""
    q = np.asarray(q, dtype=float).reshape(-1)
    lim = robot.limited
    if not np.any(lim):
        return 0.0
    return float(max(0.0, np.max(robot.lower[lim] - q[lim]),
                     np.max(q[lim] - robot.upper[lim])))


def limit_violation(robot, q, tol: float = 0.0) -> bool:
    """True when ``q`` lies outside [lower - tol, upper + tol] for some limited joint."""
    return limit_excess(robot, q) > tol


@dataclass(frozen=True)
class Check:
    """The independent verdict on one joint vector for one target."""

    position_error: float
    orientation_error: float
    accurate: bool
    limit_violation: bool
    limit_excess: float

    @property
    def ok(self) -> bool:
        return self.accurate and not self.limit_violation


def check_solution(robot, T_target, q, position_tolerance: float = 1e-5,
                   orientation_tolerance: float | None = 1e-5) -> Check:
    """FK of ``q`` (the robot's own chain) against ``T_target``; ``q`` None, of the wrong
    length or not finite is never accurate. ``orientation_tolerance`` None ignores the
    orientation (position-only IK)."""
    if q is None:
        return Check(math.nan, math.nan, False, False, 0.0)
    q = np.asarray(q, dtype=float).reshape(-1)
    if q.shape[0] != robot.n or not np.all(np.isfinite(q)):
        return Check(math.nan, math.nan, False, False, 0.0)
    position, orientation = pose_errors(T_target, robot.fk(q))
    accurate = position <= position_tolerance and (
        orientation_tolerance is None or orientation <= orientation_tolerance)
    excess = limit_excess(robot, q)
    return Check(position, orientation, bool(accurate), excess > 0.0, excess)
