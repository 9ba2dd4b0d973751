"""Frames of the tf tree for the node: tf2_ros where it is installed, else the core's
FrameBuffer fed from /tf and /tf_static.

With a full ROS 2 install, ``tf2_ros.Buffer`` and ``TransformListener`` do the work. On a
pip install (no tf2_ros wheel exists) the node subscribes to the same topics with the
same QoS as tf2's listener (/tf: reliable, volatile, depth 100; /tf_static: reliable,
transient local, depth 100) and keeps them in ``frames.FrameBuffer``. tf2_msgs is built
from Jazzy's own definition (vendor/tf2_msgs), so its type hash is the one real tf
broadcasters use. Either way a lookup returns a 4x4 or raises the core's
FrameTransformError subclasses.
"""
from __future__ import annotations

import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..model.frames import (
    DisconnectedFramesError,
    ExtrapolationError,
    FrameBuffer,
    FrameTransformError,
    UnknownFrameError,
)
from ..model.transforms import pose_to_matrix

# tf2_ros's listener profiles (tf2_ros/qos.py)
TF_QOS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
TF_STATIC_QOS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


class TopicTransforms:
    """/tf and /tf_static into a FrameBuffer (the pip-install path)."""

    backend = "tf_topics"

    def __init__(self, node: Node, cache_time: float, callback_group=None):
        from tf2_msgs.msg import TFMessage
        self._node = node
        self.buffer = FrameBuffer(cache_time=cache_time)
        self.messages = 0
        self._subs = [
            node.create_subscription(TFMessage, "/tf", lambda m: self._on_tf(m, False),
                                     TF_QOS, callback_group=callback_group),
            node.create_subscription(TFMessage, "/tf_static", lambda m: self._on_tf(m, True),
                                     TF_STATIC_QOS, callback_group=callback_group)]

    def _on_tf(self, msg, static: bool) -> None:
        self.messages += 1
        for ts in msg.transforms:
            t, r = ts.transform.translation, ts.transform.rotation
            try:
                self.buffer.set_transform(ts.header.frame_id, ts.child_frame_id,
                                          (t.x, t.y, t.z), (r.x, r.y, r.z, r.w),
                                          _seconds(ts.header.stamp), static=static)
            except ValueError as exc:
                self._node.get_logger().warning(
                    f"{'/tf_static' if static else '/tf'}: transform ignored: {exc}",
                    throttle_duration_sec=5.0)

    def lookup(self, target: str, source: str, time: float | None,
               tolerance: float) -> np.ndarray:
        return self.buffer.lookup(target, source, time, tolerance)

    def close(self) -> None:
        for sub in self._subs:
            self._node.destroy_subscription(sub)
        self._subs = []
        self.buffer.clear()

    def frames(self) -> list[str]:
        return self.buffer.frames()


class Tf2RosTransforms:
    """tf2_ros.Buffer and TransformListener (a full ROS 2 install)."""

    backend = "tf2_ros"

    def __init__(self, node: Node, cache_time: float, callback_group=None):
        import tf2_ros
        from rclpy.duration import Duration
        self._tf2 = tf2_ros
        self._node = node
        self.buffer = tf2_ros.Buffer(cache_time=Duration(seconds=cache_time), node=node)
        self.listener = tf2_ros.TransformListener(self.buffer, node, spin_thread=False)
        self.messages = 0

    def _time(self, seconds: float | None):
        from rclpy.time import Time
        if seconds is None:
            return Time(clock_type=self._node.get_clock().clock_type)
        return Time(nanoseconds=int(round(seconds * 1e9)),
                    clock_type=self._node.get_clock().clock_type)

    def lookup(self, target: str, source: str, time: float | None,
               tolerance: float) -> np.ndarray:
        tf2 = self._tf2
        try:
            try:
                ts = self.buffer.lookup_transform(target, source, self._time(time))
            except tf2.ExtrapolationException as exc:
                if time is None or tolerance <= 0:
                    raise
                # within the tolerance, the latest transform stands in (as FrameBuffer)
                ts = self.buffer.lookup_transform(target, source, self._time(None))
                if abs(time - _seconds(ts.header.stamp)) > tolerance:
                    raise exc
        except tf2.LookupException as exc:
            raise UnknownFrameError(target, source, str(exc)) from None
        except tf2.ConnectivityException as exc:
            raise DisconnectedFramesError(target, source, str(exc)) from None
        except tf2.ExtrapolationException as exc:
            raise ExtrapolationError(target, source, str(exc)) from None
        except tf2.TransformException as exc:
            raise FrameTransformError(target, source, str(exc)) from None
        t, r = ts.transform.translation, ts.transform.rotation
        return pose_to_matrix([t.x, t.y, t.z], [r.x, r.y, r.z, r.w])

    def close(self) -> None:
        self.listener.unregister()
        self.buffer.clear()

    def frames(self) -> list[str]:
        import yaml
        try:
            return sorted(yaml.safe_load(self.buffer.all_frames_as_yaml()) or {})
        except Exception:  # the frame listing is for diagnostics only
            return []


def tf2_ros_available() -> bool:
    try:
        import tf2_ros  # noqa: F401
    except ImportError:
        return False
    return True


def create_transforms(node: Node, cache_time: float, callback_group=None):
    """tf2_ros's buffer and listener when tf2_ros imports, else the topic buffer. Each
    lookup takes the tolerance, so that a parameter change applies at once."""
    kind = Tf2RosTransforms if tf2_ros_available() else TopicTransforms
    return kind(node, cache_time, callback_group)
