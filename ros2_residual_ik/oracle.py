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


def pose_matrix(position, quaternion) -> np.ndarray:
    """The 4x4 of a position and an (x, y, z, w) quaternion of any finite, non-zero length,
    by scipy's ``Rotation``, independently of ``transforms``. The quaternion is first scaled
    by a power of two (exact) that brings its largest component into [0.5, 1): scipy's own
    normalisation overflows to a zero quaternion above about 1e154 and refuses denormals.
    Raises ValueError for NaN/inf or a zero quaternion."""
    p, q = _pose_numbers(position, quaternion)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(q).as_matrix()
    T[:3, 3] = p
    return T


def pose_matrix_fast(position, quaternion) -> np.ndarray:
    """``pose_matrix`` in plain numpy (the rotation as the outer-product form
    (w^2 - v.v) I + 2 v v^T + 2 w [v]x of the unit quaternion), about 5x faster, for the
    node's per-answer guard. ``test_guard`` holds it to ``pose_matrix``."""
    p, q = _pose_numbers(position, quaternion)
    q = q / math.sqrt(float(q @ q))
    v, w = q[:3], q[3]
    T = np.zeros((4, 4))
    R = T[:3, :3]
    R[...] = 2.0 * np.outer(v, v)
    R[0, 0] += w * w - v @ v
    R[1, 1] += w * w - v @ v
    R[2, 2] += w * w - v @ v
    R[0, 1] -= 2.0 * w * v[2]
    R[1, 0] += 2.0 * w * v[2]
    R[0, 2] += 2.0 * w * v[1]
    R[2, 0] -= 2.0 * w * v[1]
    R[1, 2] -= 2.0 * w * v[0]
    R[2, 1] += 2.0 * w * v[0]
    T[:3, 3] = p
    T[3, 3] = 1.0
    return T


def _pose_numbers(position, quaternion) -> tuple[np.ndarray, np.ndarray]:
    """(position, quaternion scaled by a power of two so that its largest component is
    in [0.5, 1)); ValueError for a wrong size, NaN/inf or a zero quaternion."""
    p = np.asarray(position, dtype=float).reshape(-1)
    q = np.asarray(quaternion, dtype=float).reshape(-1)
    if p.shape != (3,) or q.shape != (4,):
        raise ValueError("a pose has 3 position and 4 quaternion numbers")
    if not all(math.isfinite(v) for v in (*p, *q)):
        raise ValueError("pose contains NaN or inf")
    largest = float(np.max(np.abs(q)))
    if largest == 0.0:
        raise ValueError("zero quaternion")
    _, exponent = math.frexp(largest)
    return p, np.ldexp(q, -exponent)


def rotation_angle(R_target, R_actual) -> float:
    """The angle [rad] of R_target^T R_actual, as ``pose_errors`` gives it but in plain
    numpy (about 10x faster than scipy's ``from_matrix``, for the node's per-answer
    guard): atan2 of the skew part's norm and of (trace - 1) / 2, accurate at 0 and at pi.
    ``test_guard`` holds it to scipy's angle."""
    E = np.asarray(R_target, dtype=float)[:3, :3].T @ np.asarray(R_actual, dtype=float)[:3, :3]
    s = 0.5 * math.sqrt((E[2, 1] - E[1, 2]) ** 2 + (E[0, 2] - E[2, 0]) ** 2
                        + (E[1, 0] - E[0, 1]) ** 2)
    c = 0.5 * (E[0, 0] + E[1, 1] + E[2, 2] - 1.0)
    return math.atan2(s, c)
