"""The node's one clock. Two readings of it:

- ``now_ns()``: ROS time in ns (simulated time from /clock under use_sim_time), which
  stamps what the controller reads (JointTrajectory, answers, /diagnostics);
- ``seconds()``: the time ages are measured in (joint_states staleness, target ages):
  simulated time under use_sim_time, else monotonic time, immune to wall-clock steps.

Every age is a difference of two ``seconds()`` readings, never of two kinds of time.
"""
from __future__ import annotations

import time

from rclpy.clock import Clock


class NodeClock:
    def __init__(self, clock: Clock):
        self._clock = clock

    @property
    def simulated(self) -> bool:
        return self._clock.ros_time_is_active

    def now_ns(self) -> int:
        return self._clock.now().nanoseconds

    def seconds(self) -> float:
        if self._clock.ros_time_is_active:
            return self._clock.now().nanoseconds * 1e-9
        return time.monotonic()

    def stamp(self):
        """builtin_interfaces/Time of now (ROS time)."""
        return self._clock.now().to_msg()
