"""The JointTrajectory the node publishes as serialized bytes (conversions.
joint_trajectory_bytes) reads back, with rclpy's own deserializer, as the message
conversions.joint_trajectory builds: every name, stamp, knot and time_from_start."""
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import ros_import

ros_import("rclpy")

from rclpy.serialization import deserialize_message  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from ros2_residual_ik.motion.trajectory import Trajectory  # noqa: E402
from ros2_residual_ik.ros.conversions import (  # noqa: E402
    joint_trajectory,
    joint_trajectory_bytes,
)

NAMES = st.text(st.characters(min_codepoint=33, max_codepoint=0x24F), min_size=1,
                max_size=13)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 9), st.integers(1, 60), st.data())
def test_bytes_read_back_as_the_message(n, K, data):
    names = data.draw(st.lists(NAMES, min_size=n, max_size=n))
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(1e-4, 0.5, K - 1))])
    traj = Trajectory(times, rng.normal(size=(K, n)), rng.normal(size=(K, n)),
                      rng.normal(size=(K, n)) * 1e3)
    stamp = data.draw(st.integers(0, 2**31 * 10**9 - 1))
    back = deserialize_message(joint_trajectory_bytes(names, traj, stamp), JointTrajectory)
    assert back == joint_trajectory(names, traj, stamp)
    assert list(back.joint_names) == names
    assert back.header.stamp.sec * 10**9 + back.header.stamp.nanosec == stamp
    assert np.array_equal(np.array([p.positions for p in back.points]), traj.positions)
    assert np.array_equal(np.array([p.accelerations for p in back.points]),
                          traj.accelerations)


def test_a_sent_trajectory_is_the_same_on_the_wire():
    """One the teleop path sends (7 joints, tiny and long segments) compares equal field
    by field, and its time_from_start rounds as joint_trajectory's does."""
    times = np.array([0.0, 0.002, 0.0021, 0.04, 0.0400004, 1.23456789149])
    rng = np.random.default_rng(3)
    traj = Trajectory(times, *(rng.normal(size=(6, 7)) for _ in range(3)))
    names = [f"panda_joint{i + 1}" for i in range(7)]
    back = deserialize_message(joint_trajectory_bytes(names, traj, 1_797_000_000_123_456_789),
                               JointTrajectory)
    expected = joint_trajectory(names, traj, 1_797_000_000_123_456_789)
    assert back == expected
    assert [(p.time_from_start.sec, p.time_from_start.nanosec) for p in back.points][-1] \
        == (1, 234567891)
