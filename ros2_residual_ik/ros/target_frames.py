"""Target frames: a PoseStamped's pose in the robot's base frame, from the base frame
itself, the fixed frames of the parameters (``fixed_frames.*``) or tf (``tf.enabled``)."""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import PoseStamped

from ..model.frames import FrameTransformError
from ..model.robot import Robot
from .codes import FRAME_TRANSFORM_FAILURE, RequestError
from .component import Component
from .conversions import fixed_frames_from_parameters, matrix_from_pose, shorten, stamp_seconds
from .tf import create_transforms


class TargetFrames(Component):
    """Resolves target frames; owns the tf input (configure to cleanup)."""

    def __init__(self, node, settings, callback_group=None):
        super().__init__(node)
        self._settings = settings
        self._group = callback_group
        self.fixed: dict = {}
        self.transforms = None          # tf lookups while configured with tf.enabled

    def configure(self) -> None:
        s = self._settings()
        self.fixed = fixed_frames_from_parameters(s.fixed_frame_names, s.fixed_frame_poses)
        if s.tf.enabled:
            self.transforms = create_transforms(self._node, s.tf.cache_time, self._group)

    def cleanup(self) -> None:
        super().cleanup()
        if self.transforms is not None:
            self.transforms.close()
            self.transforms = None

    def describe(self) -> dict:
        """What /diagnostics reports of the frames."""
        tf = self.transforms
        return {"tf": tf.backend if tf is not None else "off (tf.enabled false)",
                "fixed frames": ", ".join(sorted(self.fixed)),
                "tf frames": len(tf.frames()) if tf is not None else 0,
                "transform_tolerance [s]": self._settings().tf.transform_tolerance}

    def target_in_base(self, robot: Robot,
                       msg: PoseStamped) -> tuple[np.ndarray, str, np.ndarray]:
        """(the target as a 4x4 in the base frame, a note about its normalisation, the
        pose of its frame in the base frame)."""
        self._check_frame_id(msg.header.frame_id)
        T, note = matrix_from_pose(msg.pose)
        base_from_frame = self.frame_pose(robot, msg)
        return base_from_frame @ T, note, base_from_frame

    def frame_pose(self, robot: Robot, msg: PoseStamped) -> np.ndarray:
        """The pose in the base frame of the frame ``msg`` is given in."""
        frame = msg.header.frame_id.lstrip("/")
        if frame in ("", robot.base_frame):
            return np.eye(4)
        if frame in self.fixed:
            return self.fixed[frame]
        if self.transforms is None:
            known = [robot.base_frame] + sorted(self.fixed)
            raise RequestError(FRAME_TRANSFORM_FAILURE,
                               f"target frame {shorten(frame)} is not the base frame or a "
                               f"fixed frame ({known}), and tf lookups are off (tf.enabled)")
        # The header stamp selects the time of the transform; 0 means the latest.
        try:
            return self.transforms.lookup(
                robot.base_frame, frame, stamp_seconds(msg.header.stamp),
                self._settings().tf.transform_tolerance)
        except FrameTransformError as exc:
            raise RequestError(FRAME_TRANSFORM_FAILURE, f"target frame "
                               f"{shorten(frame)}: {exc}") from None

    def _check_frame_id(self, frame_id: str) -> None:
        limit = self._settings().limits.max_frame_id_length
        if len(frame_id) > limit:
            raise RequestError(FRAME_TRANSFORM_FAILURE,
                               f"target frame_id of {len(frame_id)} characters; at most "
                               f"{limit} (limits.max_frame_id_length)")
