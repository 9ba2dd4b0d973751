"""Conversions between ROS messages and the core's arrays: Pose -> 4x4, JointState ->
seed, Trajectory -> JointTrajectory, 4x4 -> PoseStamped, and durations."""
from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Pose, PoseStamped
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ..errors import ConfigError, InvalidSeedError, InvalidTargetError
from ..model.robot import Robot
from ..model.transforms import matrix_to_pose, normalize_quaternion, pose_to_matrix
from ..motion.trajectory import Trajectory


def matrix_from_pose(pose: Pose) -> tuple[np.ndarray, str]:
    """(4x4, note) of a geometry_msgs/Pose. NaN/inf and a zero quaternion raise
    InvalidTargetError; a non-unit quaternion is normalised and the note says so."""
    p, o = pose.position, pose.orientation
    xyz = np.array([p.x, p.y, p.z])
    if not np.all(np.isfinite(xyz)):
        raise InvalidTargetError("target position contains NaN or inf")
    quat, norm = normalize_quaternion([o.x, o.y, o.z, o.w])
    note = ""
    if abs(norm - 1.0) > 1e-6:
        note = f"orientation quaternion normalised (norm was {norm:.6g})"
    return pose_to_matrix(xyz, quat), note


def pose_stamped(frame: str, position: Sequence[float], quaternion: Sequence[float],
                 stamp=None) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = frame
    if stamp is not None:
        msg.header.stamp = stamp
    p, q = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = (float(v) for v in position)
    q.x, q.y, q.z, q.w = (float(v) for v in quaternion)
    return msg


def pose_stamped_from_matrix(T: np.ndarray, frame: str = "", stamp=None) -> PoseStamped:
    position, quaternion = matrix_to_pose(T)
    return pose_stamped(frame, position, quaternion, stamp)


def duration_from_seconds(t: float) -> Duration:
    ns = int(round(t * 1e9))
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def seconds_from_duration(d: Duration) -> float:
    return d.sec + d.nanosec * 1e-9


def shorten(text: str, limit: int = 64) -> str:
    """``text`` as it may be echoed in an answer or a log line: at most ``limit``
    characters, quoted, with the length of what was cut."""
    text = str(text)
    if len(text) <= limit:
        return repr(text)
    return f"{text[:limit]!r}... ({len(text)} characters)"


def name_list(names: Sequence[str], most: int = 5) -> str:
    """A list of (untrusted) names for a message: the first ``most``, each shortened."""
    shown = ", ".join(shorten(n) for n in list(names)[:most])
    return f"[{shown}{', ...' if len(names) > most else ''}] ({len(names)})" \
        if len(names) > most else f"[{shown}]"


def joint_state_size_error(js: JointState, limit: int) -> str | None:
    """Why a JointState carries more than ``limit`` entries in one of its arrays, or None."""
    sizes = {"name": len(js.name), "position": len(js.position),
             "velocity": len(js.velocity), "effort": len(js.effort)}
    over = {k: v for k, v in sizes.items() if v > limit}
    if not over:
        return None
    return (", ".join(f"{k} has {v} entries" for k, v in over.items())
            + f" (limits.max_joint_state_length {limit})")


def seed_from_joint_state(robot: Robot, js: JointState,
                          max_length: int | None = None) -> np.ndarray:
    """The seed of a request: positions by name (any order) or, without names, in the
    robot's joint order. Raises InvalidSeedError naming what is wrong; a seed with more
    than ``max_length`` entries in any array is refused before it is looked at."""
    if max_length is not None:
        error = joint_state_size_error(js, max_length)
        if error:
            raise InvalidSeedError(f"seed too long: {error}")
    positions = list(js.position)
    if not js.name:
        if len(positions) != robot.n:
            raise InvalidSeedError(f"seed has {len(positions)} unnamed positions; expected "
                                   f"{robot.n} in the order {robot.joint_names}")
        q = np.array(positions, dtype=float)
    else:
        names = list(js.name)
        if len(names) != len(positions):
            raise InvalidSeedError(f"seed has {len(names)} names but {len(positions)} "
                                   "positions")
        index = {name: i for i, name in enumerate(robot.joint_names)}
        unknown = [n for n in names if n not in index]
        if unknown:
            raise InvalidSeedError(f"seed names unknown joints {name_list(unknown)}; the "
                                   f"robot has {robot.joint_names}")
        if len(set(names)) != len(names):
            raise InvalidSeedError("seed names a joint twice")
        missing = [n for n in robot.joint_names if n not in names]
        if missing:
            raise InvalidSeedError(f"seed lacks joints {missing}")
        q = np.empty(robot.n)
        for n, v in zip(names, positions, strict=False):
            q[index[n]] = v
    if not np.all(np.isfinite(q)):
        raise InvalidSeedError("seed contains NaN or inf")
    return q


def time_from_nanoseconds(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def joint_trajectory(joint_names: Sequence[str], traj: Trajectory,
                     stamp: int) -> JointTrajectory:
    """A JointTrajectory of every knot (positions, velocities, accelerations), stamped
    with the absolute clock time ``stamp`` [ns] that its first point, at time_from_start
    0, belongs to. It ends at rest on the goal."""
    msg = JointTrajectory()
    msg.header.stamp = time_from_nanoseconds(int(stamp))
    msg.joint_names = list(joint_names)
    pos, vel, acc = traj.positions.tolist(), traj.velocities.tolist(), \
        traj.accelerations.tolist()
    msg.points = [JointTrajectoryPoint(positions=pos[k], velocities=vel[k],
                                       accelerations=acc[k],
                                       time_from_start=duration_from_seconds(traj.times[k]))
                  for k in range(len(traj.times))]
    return msg


# The serialized form a publisher sends (rclpy's Publisher.publish takes bytes as they
# are): XCDR1, little endian, each primitive aligned to its size from the payload's
# start. Built here because rclpy's conversion of a JointTrajectory goes field by field
# in Python (1.4 ms for 48 points of 7 joints, against 0.2 ms here); the test reads it
# back with rclpy's deserializer.
_CDR_LITTLE_ENDIAN = b"\x00\x01\x00\x00"
_U32 = struct.Struct("<I")
_TIME = struct.Struct("<iI")


def _cdr_pad(buf: bytearray, size: int) -> None:
    buf += bytes(-(len(buf) - len(_CDR_LITTLE_ENDIAN)) % size)


def _cdr_string(buf: bytearray, text: str) -> None:
    data = text.encode()
    _cdr_pad(buf, 4)
    buf += _U32.pack(len(data) + 1)
    buf += data
    buf += b"\x00"


def joint_trajectory_bytes(joint_names: Sequence[str], traj: Trajectory,
                           stamp: int) -> bytes:
    """``joint_trajectory(joint_names, traj, stamp)`` serialized, for
    ``Publisher.publish``."""
    buf = bytearray(_CDR_LITTLE_ENDIAN)
    buf += _TIME.pack(*divmod(int(stamp), 1_000_000_000))
    _cdr_string(buf, "")                       # header.frame_id
    _cdr_pad(buf, 4)
    buf += _U32.pack(len(joint_names))
    for name in joint_names:
        _cdr_string(buf, name)
    n = traj.positions.shape[1]
    count = _U32.pack(n)
    ns = np.round(np.asarray(traj.times, dtype=float) * 1e9).astype(np.int64)
    columns = [np.ascontiguousarray(a, dtype="<f8")
               for a in (traj.positions, traj.velocities, traj.accelerations)]
    _cdr_pad(buf, 4)
    buf += _U32.pack(len(ns))
    for k, t in enumerate(ns.tolist()):
        for column in columns:
            _cdr_pad(buf, 4)
            buf += count
            _cdr_pad(buf, 8)
            buf += column[k].tobytes()
        _cdr_pad(buf, 4)
        buf += _U32.pack(0)                    # effort
        buf += _TIME.pack(*divmod(t, 1_000_000_000))
    return bytes(buf)


def fixed_frames_from_parameters(names, poses) -> dict[str, np.ndarray]:
    """{frame: 4x4 pose in the base frame} from ``fixed_frames.names`` and
    ``fixed_frames.poses`` (x y z qx qy qz qw per name). Raises ConfigError naming the
    parameter."""
    if not isinstance(names, list) or not all(isinstance(n, str) and n for n in names):
        raise ConfigError("must be a list of frame names", "fixed_frames.names")
    try:
        values = np.array(poses, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigError("must be numbers (x y z qx qy qz qw per frame)",
                          "fixed_frames.poses") from None
    if values.size != 7 * len(names):
        raise ConfigError(f"has {values.size} numbers; {len(names)} frames in "
                          "fixed_frames.names need 7 each (x y z qx qy qz qw)",
                          "fixed_frames.poses")
    frames = {}
    for k, name in enumerate(names):
        pose = values[7 * k:7 * k + 7]
        try:
            if not np.all(np.isfinite(pose[:3])):
                raise InvalidTargetError("position is not finite")
            quat, _ = normalize_quaternion(pose[3:])
        except InvalidTargetError as exc:
            raise ConfigError(f"frame {name!r}: {exc}", "fixed_frames.poses") from None
        frames[name] = pose_to_matrix(pose[:3], quat)
    return frames


def seconds_from_time(stamp: Time) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def stamp_seconds(stamp) -> float | None:
    """A header stamp in seconds, or None for a zero stamp ("now")."""
    if not (stamp.sec or stamp.nanosec):
        return None
    return stamp.sec + stamp.nanosec * 1e-9

