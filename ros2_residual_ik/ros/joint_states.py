"""joint_states: the latest measured position (and velocity) of every robot joint, how
old it is on the node's clock, and a warning when the stream goes stale."""
from __future__ import annotations

import math
import threading

import numpy as np
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState

from ..errors import InvalidSeedError
from ..ik.solver import check_seed
from ..model.robot import Robot
from ..motion.trajectory import MotionState
from .codes import INVALID_ROBOT_STATE, RequestError
from .component import Component
from .conversions import joint_state_size_error
from .diagnostics import DelayWindow


def start_state(robot: Robot, q: np.ndarray, tolerance: float) -> np.ndarray:
    """The start of a solve and of its motion: the seed or joint state with each limited
    joint clipped into its limits when it is at most ``tolerance`` outside (encoder noise,
    as the solver treats a seed); further out raises InvalidSeedError. Continuous joints
    are left as they are, so that the motion starts where the joint is."""
    check_seed(robot, q, tolerance)
    return np.where(robot.limited, np.clip(q, robot.lower, robot.upper), q)


class JointStateCache:
    """The latest position (and velocity, when given) of every configured joint, merged
    from (possibly partial) JointState messages, with the time each joint was last heard
    of."""

    def __init__(self, joint_names):
        self.names = list(joint_names)
        self.index = {name: i for i, name in enumerate(self.names)}
        self.q = np.full(len(self.names), np.nan)
        self.dq = np.zeros(len(self.names))
        self.stamp = np.full(len(self.names), -np.inf)
        self.header_ns = None          # header stamp [ns] of the last message (None: 0)
        self.lock = threading.Lock()

    def reset(self) -> None:
        """Forget every joint's time (the clock changed): nothing is fresh until heard."""
        with self.lock:
            self.stamp[:] = -np.inf

    def update(self, names, positions, now, velocities=(), header_ns=None) -> int:
        """Merge one message (``header_ns``: its header stamp [ns], None for 0); the
        number of configured joints it carried, -1 if bad."""
        if len(names) != len(positions):
            return -1
        with_velocity = len(velocities) == len(names)
        hit = 0
        with self.lock:
            for k, (name, value) in enumerate(zip(names, positions, strict=False)):
                i = self.index.get(name)
                if i is not None and math.isfinite(value):
                    self.q[i] = value
                    v = velocities[k] if with_velocity else 0.0
                    self.dq[i] = v if math.isfinite(v) else 0.0
                    self.stamp[i] = now
                    hit += 1
            if hit:
                self.header_ns = header_ns
        return hit

    def snapshot(self, now):
        """(q, age of the oldest joint [s], names never received)."""
        q, _, age, missing = self.snapshot_with_velocity(now)
        return q, age, missing

    def snapshot_with_velocity(self, now):
        """(q, dq, age of the oldest joint [s], names never received)."""
        q, dq, age, missing, _ = self.snapshot_with_stamp(now)
        return q, dq, age, missing

    def snapshot_with_stamp(self, now):
        """(q, dq, age of the oldest joint [s], names never received, header stamp [ns]
        of the last message or None), read together."""
        with self.lock:
            q, dq = self.q.copy(), self.dq.copy()
            oldest = float(np.min(self.stamp))
            missing = [self.names[i] for i in np.flatnonzero(~np.isfinite(self.stamp))]
            header = self.header_ns
        return q, dq, (now - oldest if not missing else math.inf), missing, header


class JointStateMonitor(Component):
    """Subscribes to joint_states (configure to cleanup) and keeps a JointStateCache for
    the robot's joints, stamped on ``clock.seconds()``; every age it reports is read on
    the same clock."""

    def __init__(self, node, clock, settings, counters, callback_group=None):
        super().__init__(node)
        self._clock = clock
        self._settings = settings          # () -> NodeSettings
        self._counters = counters
        self._group = callback_group
        self.cache: JointStateCache | None = None
        self._last_message = None          # clock seconds of the last message
        self._stale = False
        # header stamp -> receipt of joint_states [s], the last 2 s at 100 Hz
        self.link_delay = DelayWindow(200)

    def configure(self) -> None:
        self._keep(self._node.create_subscription(
            JointState, "joint_states", self._on_joint_state, qos_profile_sensor_data,
            callback_group=self._group))

    def set_joints(self, names) -> None:
        """Track ``names`` (a new robot); a robot with the same joints keeps the cache."""
        if self.cache is None or self.cache.names != list(names):
            self.cache = JointStateCache(names)

    def forget(self) -> None:
        self.cache = None

    def clock_changed(self) -> None:
        """use_sim_time changed: joint times were taken on the other clock, so none is
        fresh until heard again."""
        if self.cache is not None:
            self.cache.reset()
        self._last_message = None

    def snapshot(self):
        """(q, age of the oldest joint [s], names never received), aged on the node's
        clock; (None, inf, []) without a robot."""
        cache = self.cache
        if cache is None:
            return None, math.inf, []
        return cache.snapshot(self._clock.seconds())

    def _on_joint_state(self, msg: JointState) -> None:
        cache = self.cache
        if cache is None:
            return
        too_long = joint_state_size_error(msg, self._settings().limits.max_joint_state_length)
        if too_long:
            self._counters.count("joint_states_refused")
            self.logger.warning(f"joint_states message ignored: {too_long}",
                                throttle_duration_sec=5.0)
            return
        now = self._clock.seconds()
        stamp = msg.header.stamp
        header_ns = stamp.sec * 10**9 + stamp.nanosec if (stamp.sec or stamp.nanosec) \
            else None
        if header_ns is not None:
            self.link_delay.add((self._clock.now_ns() - header_ns) * 1e-9)
        if cache.update(msg.name, msg.position, now, msg.velocity, header_ns) < 0:
            self._counters.count("joint_states_refused")
            self.logger.warning(
                f"joint_states message with {len(msg.name)} names and {len(msg.position)} "
                "positions ignored", throttle_duration_sec=5.0)
            return
        if self._stale:
            self._stale = False
            gap = "" if self._last_message is None else \
                f" after {now - self._last_message:.3f} s without"
            self.logger.info(f"joint_states are back{gap}; teleop resumes")
        self._last_message = now

    def watch(self) -> None:
        """Warn once when joint_states stop arriving for longer than joint_state_timeout
        (teleop then stops following targets until they are back)."""
        limit = self._settings().joint_state_timeout
        last = self._last_message
        if self._stale or limit <= 0 or last is None:
            return
        silent = self._clock.seconds() - last
        if silent > limit:
            self._stale = True
            self.logger.warning(
                f"joint_states stale: no message for {silent:.3f} s (joint_state_timeout "
                f"{limit:g} s); teleop targets are not followed, and solve_ik needs a seed, "
                "until joint_states are back")

    def measured_state(self, robot: Robot | None, seed_limit_tolerance: float) -> MotionState:
        """The measured state, fresh and within the limits (encoder noise just outside a
        limit clipped, as for a seed); RequestError INVALID_ROBOT_STATE otherwise."""
        return self.measured_state_and_stamp(robot, seed_limit_tolerance)[0]

    def measured_state_and_stamp(self, robot: Robot | None,
                                 seed_limit_tolerance: float) -> tuple:
        """(measured_state, the header stamp [ns] of the last joint_states, None for 0)."""
        if self.cache is None:
            raise RequestError(INVALID_ROBOT_STATE, "no robot model yet")
        q, dq, age, missing, header = self.cache.snapshot_with_stamp(self._clock.seconds())
        if missing:
            raise RequestError(INVALID_ROBOT_STATE,
                               f"no joint state yet for {missing} on joint_states; "
                               "publish joint_states or send a seed")
        limit = self._settings().joint_state_timeout
        if limit > 0 and age > limit:
            raise RequestError(INVALID_ROBOT_STATE,
                               f"joint state is stale: {age:.3f} s old (joint_state_timeout "
                               f"{limit:g} s); publish joint_states or send a seed")
        if robot is not None and robot.n == q.size:
            try:
                q = start_state(robot, q, seed_limit_tolerance)
            except InvalidSeedError as exc:
                raise RequestError(INVALID_ROBOT_STATE,
                                   "joint_states: " + str(exc).replace("seed ", "joint state ",
                                                                       1)) from None
        return MotionState(q, dq, np.zeros_like(q)), header
