"""Pose conversions and quaternion interpolation shared by the CLI, the client, the node,
the frame buffer, the planner and the benchmark."""
import math

import numpy as np

from ..errors import InvalidTargetError


def normalize_quaternion(q) -> tuple[np.ndarray, float]:
    """(unit quaternion, norm) of ``q`` (x, y, z, w). The components are scaled by the
    largest one first, so that no norm overflows or underflows; a quaternion that is not
    finite or has zero length raises InvalidTargetError."""
    q = np.asarray(q, dtype=float).reshape(-1)
    if q.shape != (4,):
        raise InvalidTargetError(f"a quaternion (x y z w) has 4 numbers, got {q.size}")
    if not np.all(np.isfinite(q)):
        raise InvalidTargetError(f"target orientation contains NaN or inf: {q.tolist()}")
    scale = float(np.max(np.abs(q)))
    if scale == 0.0:
        raise InvalidTargetError("target orientation is a zero quaternion (zero length)")
    unit = q / scale
    n = float(np.linalg.norm(unit))
    return unit / n, scale * n if math.isfinite(scale * n) else math.inf


def quaternion_to_matrix(q):
    """3x3 rotation of a unit quaternion (x, y, z, w), ROS's order."""
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quaternion(R):
    """Unit quaternion (x, y, z, w), w >= 0, of a 3x3 rotation or the rotation of a 4x4
    transform (Shepperd's method). ValueError for another shape, NaN/inf or a singular
    matrix."""
    R = np.asarray(R, dtype=float)
    if R.shape not in ((3, 3), (4, 4)):
        raise ValueError(f"expected a 3x3 rotation or 4x4 transform, got shape {R.shape}")
    R = R[:3, :3]
    if not np.all(np.isfinite(R)):
        raise ValueError("the rotation matrix is not finite")
    if abs(np.linalg.det(R)) < 1e-6:
        raise ValueError("the matrix is not a rotation")
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    i = int(np.argmax([tr, R[0, 0], R[1, 1], R[2, 2]]))
    if i == 0:
        r = np.sqrt(1.0 + tr) * 2.0
        q = np.array([(R[2, 1] - R[1, 2]) / r, (R[0, 2] - R[2, 0]) / r,
                      (R[1, 0] - R[0, 1]) / r, 0.25 * r])
    elif i == 1:
        r = np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2.0
        q = np.array([0.25 * r, (R[0, 1] + R[1, 0]) / r, (R[0, 2] + R[2, 0]) / r,
                      (R[2, 1] - R[1, 2]) / r])
    elif i == 2:
        r = np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2.0
        q = np.array([(R[0, 1] + R[1, 0]) / r, 0.25 * r, (R[1, 2] + R[2, 1]) / r,
                      (R[0, 2] - R[2, 0]) / r])
    else:
        r = np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2.0
        q = np.array([(R[0, 2] + R[2, 0]) / r, (R[1, 2] + R[2, 1]) / r, 0.25 * r,
                      (R[1, 0] - R[0, 1]) / r])
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def pose_to_matrix(position, quaternion):
    """4x4 transform from a position and a unit quaternion (x, y, z, w)."""
    T = np.eye(4)
    T[:3, :3] = quaternion_to_matrix(quaternion)
    T[:3, 3] = position
    return T


def matrix_to_pose(T):
    """(position, quaternion (x, y, z, w)) of a 4x4 transform."""
    T = np.asarray(T, dtype=float)
    return T[:3, 3].copy(), matrix_to_quaternion(T[:3, :3])


def slerp(q0, q1, u):
    """Spherical linear interpolation between unit quaternions (x, y, z, w), along the
    shorter arc."""
    q0 = np.asarray(q0, dtype=float)
    q1 = np.asarray(q1, dtype=float)
    dot = float(np.dot(q0, q1))
    if dot < 0.0:
        q1, dot = -q1, -dot
    if dot > 1.0 - 1e-12:
        q = q0 + u * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = np.arccos(min(dot, 1.0))
    s = np.sin(theta)
    return (np.sin((1.0 - u) * theta) * q0 + np.sin(u * theta) * q1) / s
