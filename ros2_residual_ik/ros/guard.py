"""The last guard before every SUCCESS, on the service and the teleop topic alike.

An answer is checked against the request's own message, not against the matrix the solver
was given: the raw position and quaternion of the PoseStamped are turned into a pose by
``oracle.pose_matrix_fast`` (shares no code with ``conversions`` or ``transforms``, and is
held to scipy's ``Rotation`` by ``test_guard``), placed by the guard's own
table of frames, and compared with forward kinematics of the joints that are about to be
reported or published; the angle is ``oracle.rotation_angle``'s (numpy, held to scipy's).
Every trajectory point must also be finite and lie within the joint limits. A conversion or
frame bug upstream therefore turns into an internal error (FAILURE, logged), never into a
wrong SUCCESS.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..errors import IKError
from ..ik.solver import Settings
from ..model.robot import Robot
from ..oracle import limit_excess, pose_matrix_fast, rotation_angle
from .codes import FAILURE, INVALID_ROBOT_STATE, RequestError
from .conversions import shorten

# Rounding allowance on top of the tolerance: the guard's pose (scipy) and the solver's
# (transforms) differ by a few ulps, which must not turn an answer at the edge of the
# tolerance into a failure. 1e-12 is 1e-7 of the default tolerance.
ROUNDING = 1e-12
# Trajectory points may lie this far outside a limit (the limit tests in the node tests
# use the same bound; the samples are exact to far better than this).
LIMIT_SLACK = 1e-9
# The last trajectory point may differ from the answer's joints by this much [rad or m]:
# a jerk-limited motion from a moving state ends on its goal to about 1e-8 (seen: 5e-9).
END_SLACK = 1e-6
# Knot velocities and accelerations may exceed the robot's limits by this fraction. Ruckig
# meets its limits to its own numeric precision (seen: 3e-8), but a motion planned from
# inside a running one starts from the quintic's state there, and where two joints' phase
# boundaries lie closer than trajectory.KNOT_MERGE (1 us) one quintic spans both, bending
# by up to ~jerk x 1 us: 7.5e-6 of the limit in 60,000 replans on panda, 5.2e-5 in
# test_fuzz. Both are far inside what a controller notices.
RATE_SLACK = 1e-4


class AnswerRejected(IKError):
    """The guard found an answer that does not reach the request's own pose, or leaves
    the limits: a bug upstream, reported as an internal error."""


def guard_frames(names: Sequence[str], poses: Sequence[float]) -> dict[str, np.ndarray]:
    """{frame: 4x4 in the base frame} from the raw ``fixed_frames.*`` parameter values,
    built by the oracle (not by ``conversions.fixed_frames_from_parameters``). Frames whose
    numbers cannot be a pose are left out (the node refuses such a file at start-up)."""
    values = np.asarray(poses, dtype=float).reshape(-1)
    frames = {}
    for k, name in enumerate(names):
        pose = values[7 * k:7 * k + 7]
        if pose.size == 7:
            try:
                frames[name] = pose_matrix_fast(pose[:3], pose[3:])
            except ValueError:
                pass
    return frames


def request_target(pose, frame_pose: np.ndarray) -> np.ndarray:
    """The base-frame 4x4 of a geometry_msgs/Pose given in a frame whose pose in the base
    frame is ``frame_pose``. Raises AnswerRejected when the message is not a pose (the
    answer to it cannot be a SUCCESS)."""
    p, o = pose.position, pose.orientation
    try:
        T = pose_matrix_fast((p.x, p.y, p.z), (o.x, o.y, o.z, o.w))
    except ValueError as exc:
        raise AnswerRejected(f"the request's pose is not a pose ({exc})") from None
    return frame_pose @ T


def tolerances(settings: Settings) -> tuple[float, float | None]:
    """(position [m], orientation [rad] or None for position-only) bounds that a converged
    answer meets with these solver settings. With per-axis ``tolerances`` the bound is the
    norm of the axes' bounds (an axis with zero weight or an infinite bound is free)."""
    if settings.tolerances is None:
        rotation = None if settings.position_only else settings.tolerance
        return settings.tolerance, rotation
    bounds = np.asarray(settings.tolerances, dtype=float).copy()
    if settings.weights is not None:
        bounds[np.asarray(settings.weights, dtype=float) <= 0] = math.inf
    if settings.position_only:
        bounds[3:] = math.inf
    position = float(np.linalg.norm(bounds[:3]))
    rotation = float(np.linalg.norm(bounds[3:]))
    # the solver also requires the angle below 90 degrees in this mode
    return position, (None if not math.isfinite(rotation) else min(rotation, 0.5 * math.pi))


def check_answer(robot: Robot, settings: Settings, pose, frame_pose: np.ndarray,
                 goal: Sequence[float],
                 trajectory_positions: np.ndarray | None = None,
                 bound: float | None = None, trajectory_velocities=None,
                 trajectory_accelerations=None, link_offset: np.ndarray | None = None,
                 within: Robot | None = None) -> None:
    """Raise AnswerRejected unless FK of ``goal`` reaches the request's own ``pose`` (a
    geometry_msgs/Pose in the frame whose base-frame pose is ``frame_pose``) within the
    solver's tolerance (or within ``bound`` [m and rad] for a goal known to be
    approximate), ``goal`` lies within the limits, and, when given, every trajectory point
    is finite and within the limits and the last one is ``goal`` (wrapped); given, the
    points' velocities and accelerations must keep the robot's limits. With
    ``link_offset`` (the 4x4 from the tip to a link rigidly on it) the pose is that
    link's; ``within`` is a robot with narrower limits (a request's joint constraints)
    that ``goal`` must keep instead of ``robot``'s."""
    T = request_target(pose, frame_pose)
    position_tol, rotation_tol = tolerances(settings)
    if bound is not None:
        position_tol = bound
        rotation_tol = None if rotation_tol is None else bound
    q = np.asarray(goal, dtype=float).reshape(-1)
    if q.shape != (robot.n,) or not np.all(np.isfinite(q)):
        raise AnswerRejected(f"the answer has {q.size} values or is not finite")
    actual = robot.fk(q)
    if link_offset is not None:
        actual = actual @ link_offset
    position_error = float(np.linalg.norm(actual[:3, 3] - T[:3, 3]))
    orientation_error = rotation_angle(T, actual)
    if not (position_error <= position_tol + ROUNDING and (
            rotation_tol is None or orientation_error <= rotation_tol + ROUNDING)):
        raise AnswerRejected(
            f"the answer misses the request's own pose: position error "
            f"{position_error:.3g} m, orientation error {orientation_error:.3g} rad "
            f"(tolerance {position_tol:g} m, "
            f"{rotation_tol if rotation_tol is not None else math.inf:g} rad)")
    excess = max(limit_excess(robot, q), 0.0 if within is None else limit_excess(within, q))
    if excess > 0.0:
        raise AnswerRejected(f"the answer lies {excess:.3g} outside a joint limit")
    if trajectory_positions is None:
        return
    points = np.asarray(trajectory_positions, dtype=float)
    if points.ndim != 2 or points.shape[0] == 0 or points.shape[1] != robot.n:
        raise AnswerRejected(f"the trajectory has shape {points.shape}; expected "
                             f"(points, {robot.n})")
    if not np.all(np.isfinite(points)):
        raise AnswerRejected("the trajectory holds NaN or inf")
    lim = robot.limited
    worst = float(max(0.0, np.max(robot.lower[lim] - points[:, lim], initial=0.0),
                      np.max(points[:, lim] - robot.upper[lim], initial=0.0)))
    if worst > LIMIT_SLACK:
        raise AnswerRejected(f"a trajectory point lies {worst:.3g} outside a joint limit")
    off = float(np.max(np.abs(robot.wrap(points[-1]) - robot.wrap(q))))
    if off > END_SLACK:
        raise AnswerRejected(f"the trajectory does not end on the answer's joints "
                             f"({off:.3g} off)")
    for name, values, limit in (("velocity", trajectory_velocities, robot.max_velocity),
                                ("acceleration", trajectory_accelerations,
                                 robot.max_acceleration)):
        if values is None:
            continue
        values = np.asarray(values, dtype=float)
        if values.shape != points.shape or not np.all(np.isfinite(values)):
            raise AnswerRejected(f"the trajectory's {name}s are missing or not finite")
        ratio = float(np.max(np.abs(values) / limit))
        if ratio > 1.0 + RATE_SLACK:
            raise AnswerRejected(f"a trajectory point's {name} is {ratio:.9g} times the "
                                 "limit")


class AnswerGuard:
    """The last check before every SUCCESS, answered or published: the robot model is
    still the one solved for, and ``check_answer`` holds for the request's own
    PoseStamped. A miss is counted, logged and raised as RequestError FAILURE."""

    def __init__(self, settings, slot, frames, counters, logger):
        self._settings = settings
        self._slot = slot
        self._frames = frames           # TargetFrames: which frames are fixed
        self._counters = counters
        self._logger = logger
        self.frames: dict = {}          # the guard's own table, built by the oracle

    def configure(self) -> None:
        s = self._settings()
        self.frames = guard_frames(s.fixed_frame_names, s.fixed_frame_poses)

    def cleanup(self) -> None:
        self.frames = {}

    def frame_pose(self, robot: Robot, msg, looked_up: np.ndarray | None) -> np.ndarray:
        """The pose in the base frame of the request's frame: the guard's own table for
        the base and the fixed frames; for a tf frame, the transform the request was
        solved with (tf is the source for those)."""
        frame = msg.header.frame_id.lstrip("/")
        if frame in ("", robot.base_frame):
            return np.eye(4)
        if frame in self.frames:
            return self.frames[frame]
        if looked_up is not None and frame not in self._frames.fixed:
            return looked_up
        raise AnswerRejected(f"frame {shorten(frame)} is unknown to the guard")

    def verify(self, settings: Settings, robot: Robot, msg, goal,
               frame_pose: np.ndarray | None, trajectory=None,
               bound: float | None = None, link_offset: np.ndarray | None = None,
               within: Robot | None = None) -> None:
        """Raise RequestError unless the answer ``goal`` (and ``trajectory``) to the
        PoseStamped ``msg`` passes; ``bound`` replaces the solver's tolerance for an
        approximate teleop goal."""
        if self._slot.robot is not robot:
            raise RequestError(INVALID_ROBOT_STATE,
                               "the robot model was replaced while this request was being "
                               "solved (robot_description re-published); nothing was "
                               "published; send the request again")
        try:
            check_answer(robot, settings, msg.pose, self.frame_pose(robot, msg, frame_pose),
                         goal, None if trajectory is None else trajectory.positions, bound,
                         None if trajectory is None else trajectory.velocities,
                         None if trajectory is None else trajectory.accelerations,
                         link_offset, within)
        except AnswerRejected as exc:
            self._counters.count("guard_rejections")
            self._logger.error(f"internal error caught by the last guard, answer "
                               f"withheld: {exc}")
            raise RequestError(FAILURE, f"internal error: {exc}") from None
