"""A model of how joint_trajectory_controller (ROS 2 Jazzy, ros2_controllers
``trajectory.cpp``) executes a stream of JointTrajectory messages, without ROS: for the
mock controller node, the tests and the teleop benchmark.

The rules it follows:
- a new message replaces the running trajectory as a whole (no splicing);
- on its first sample the controller inserts its current state as the point before the
  trajectory: the measured state by default, the last commanded one with
  ``interpolate_from_desired_state`` (formerly ``open_loop_control``); without a velocity
  state interface the measured start velocity is zero;
- header stamp 0 starts at that first sample; a nonzero stamp is absolute, and a sample
  time past the first point's time samples inside the trajectory, with no bridge;
- between points: quintic with positions, velocities and accelerations, cubic with
  positions and velocities, linear with positions only (the bridge has no acceleration
  in measured mode, so it is cubic);
- refused: joints that do not match, time_from_start not strictly increasing, a nonzero
  final velocity, and a stamped trajectory that ends in the past;
- after the end it holds the last point.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .trajectory import MotionState, quintic


class TrajectoryRejected(ValueError):
    """A message the controller refuses (it keeps the running trajectory)."""


def _cubic(h, p0, v0, p1, v1, tau):
    c2 = (3 * (p1 - p0) - (2 * v0 + v1) * h) / h ** 2
    c3 = (2 * (p0 - p1) + (v0 + v1) * h) / h ** 3
    return (p0 + tau * (v0 + tau * (c2 + tau * c3)), v0 + tau * (2 * c2 + 3 * c3 * tau),
            2 * c2 + 6 * c3 * tau)


def interpolate(t0, s0: MotionState, has_acc0: bool, t1, s1: MotionState, has_acc1: bool,
                t) -> MotionState:
    """The controller's spline between two points (quintic if both carry accelerations,
    else cubic)."""
    h, tau = t1 - t0, t - t0
    if h <= 0:
        return s1
    if has_acc0 and has_acc1:
        p, v, a = quintic(h, s0.position, s0.velocity, s0.acceleration, s1.position,
                          s1.velocity, s1.acceleration, tau)
    else:
        p, v, a = _cubic(h, s0.position, s0.velocity, s1.position, s1.velocity, tau)
    return MotionState(p, v, a)


@dataclass
class Message:
    """The parts of a JointTrajectory the controller reads. Times are integer
    nanoseconds, as rclcpp::Time keeps them: differences of clock times near 1.7e9 s
    lose 0.2 us in a double, enough to spoil a spline over a 1 ms segment."""

    joint_names: Sequence[str]
    stamp: int                         # header.stamp [ns]; 0: start at the first sample
    times: np.ndarray                  # time_from_start (K,) [ns], integers
    positions: np.ndarray              # (K, n)
    velocities: np.ndarray | None   # (K, n) or None
    accelerations: np.ndarray | None


class JointTrajectoryControllerModel:
    """Executes messages tick by tick: ``receive(msg, now)``, then ``update(now)`` every
    control period gives the commanded state; ``now`` in integer nanoseconds."""

    def __init__(self, joint_names, initial_position, interpolate_from_desired_state=False,
                 has_velocity_state=True, allow_nonzero_velocity_at_trajectory_end=False):
        self.joint_names = list(joint_names)
        self.from_desired = interpolate_from_desired_state
        self.has_velocity_state = has_velocity_state
        self.allow_nonzero_end_velocity = allow_nonzero_velocity_at_trajectory_end
        self.command = MotionState.at_rest(initial_position)
        self.measured = self.command          # mock hardware: the last command
        self._pending: Message | None = None
        self._active: Message | None = None
        self._start = 0
        self._before: tuple | None = None  # (time, state, has acceleration)
        self.rejected = 0

    def receive(self, msg: Message, now: float) -> None:
        """Validate and queue ``msg``; it replaces the running one at the next update."""
        if list(msg.joint_names) != self.joint_names:
            self.rejected += 1
            raise TrajectoryRejected(f"joints {list(msg.joint_names)} are not "
                                     f"{self.joint_names}")
        times = np.asarray(msg.times, dtype=np.int64)
        if len(times) == 0 or np.any(np.diff(times) <= 0) or times[0] < 0:
            self.rejected += 1
            raise TrajectoryRejected("time_from_start must be >= 0 and strictly increasing")
        if (msg.velocities is not None and not self.allow_nonzero_end_velocity
                and np.any(np.asarray(msg.velocities)[-1] != 0.0)):
            self.rejected += 1
            raise TrajectoryRejected("nonzero velocity at the trajectory's end")
        if msg.stamp != 0 and msg.stamp + int(times[-1]) < now:
            self.rejected += 1
            raise TrajectoryRejected("the trajectory ends in the past")
        self._pending = msg

    def update(self, now: float) -> MotionState:
        """One control cycle at ``now``: the commanded state (also the next measured one)."""
        if self._pending is not None:
            self._active, self._pending = self._pending, None
            self._start = self._active.stamp if self._active.stamp != 0 else now
            if self.from_desired:
                self._before = (now, self.command, True)
            else:
                m = self.measured
                v = m.velocity if self.has_velocity_state else np.zeros_like(m.velocity)
                self._before = (now, MotionState(m.position, v, np.zeros_like(v)), False)
        self.measured = self.command
        if self._active is not None:
            self.command = self._sample(now)
        else:
            self.command = MotionState.at_rest(self.command.position)
        return self.command

    def _point(self, k) -> tuple[MotionState, bool]:
        m = self._active
        n = len(self.joint_names)
        v = np.asarray(m.velocities[k]) if m.velocities is not None else np.zeros(n)
        has_acc = m.accelerations is not None
        a = np.asarray(m.accelerations[k]) if has_acc else np.zeros(n)
        return MotionState(np.asarray(m.positions[k], dtype=float), v, a), has_acc

    def _sample(self, now) -> MotionState:
        m = self._active
        times = self._start + np.asarray(m.times, dtype=np.int64)
        t_before, s_before, acc_before = self._before
        if now < t_before:
            return self.command
        if now < times[0]:
            first, acc_first = self._point(0)
            return interpolate(0.0, s_before, acc_before, (times[0] - t_before) * 1e-9,
                               first, acc_first, (now - t_before) * 1e-9)
        if now >= times[-1]:
            last, _ = self._point(len(times) - 1)
            return last
        k = int(np.searchsorted(times, now, side="right")) - 1
        s0, a0 = self._point(k)
        s1, a1 = self._point(k + 1)
        return interpolate(0.0, s0, a0, (times[k + 1] - times[k]) * 1e-9, s1, a1,
                           (now - times[k]) * 1e-9)
