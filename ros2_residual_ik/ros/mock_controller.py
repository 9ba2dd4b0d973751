"""A mock joint_trajectory_controller: executes JointTrajectory messages with Jazzy's rules
(``jtc_model``) and publishes the commanded state on ``joint_states``, as ros2_control's
mock components do, so the IK node can be tried with teleop and no hardware.

    residual_ik_mock_controller --ros-args -p robot_file:=config/panda.yaml
    python -m ros2_residual_ik.ros.mock_controller --ros-args -p robot_file:=panda \\
        -p interpolate_from_desired_state:=true

It reads the robot's joint names (and, for the start, the middle of its limits) from the
IK node's robot file: a path, or the name of a shipped one.

Interfaces: subscribes ``joint_trajectory`` (trajectory_msgs/JointTrajectory); publishes
``joint_states`` (sensor_msgs/JointState) at ``state_publish_rate`` and ``~/report``
(std_msgs/String, JSON, transient local) when the report changes, checked every 0.1 s.

A slow link: with ``delivery_delay`` [s] each message reaches the controller model that long
after it was received, or a uniform draw in [``delivery_delay``, ``delivery_delay_max``]
when the max is larger (``delivery_seed`` seeds it); order is kept, each message handed
over at max(the previous hand-over, receipt + delay). With ``delivery_delay_from: stamp``
the delay counts from the header stamp instead (stamp 0: from receipt), never before
receipt: the link's whole delay is then the draw, or the transport where that is longer.
The controller's checks (a stamped trajectory that ends in the past is rejected) see the
hand-over time, as JTC sees its callback's. With ``delivery_both_ways`` (the default, a
wireless link or a loaded network) joint_states take a delay drawn the same way to leave,
in order; false delays the trajectories only (a loaded controller host). joint_states
are stamped with the control cycle whose command they report, as joint_state_broadcaster
stamps them.

With ``report_period`` > 0 it logs its report (``Report``) when the report changes: at once
when the arm starts or comes to rest, at most once per ``report_period`` while trajectories
arrive or the largest |v|, |a|, |jerk| grow; an unchanged report is not logged again.
"""
from __future__ import annotations

import json
import sys
import threading
from collections import deque
from dataclasses import dataclass

import numpy as np
import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from ..errors import ConfigError
from ..model.config import find_robot_config, load_robot
from ..motion.jtc_model import JointTrajectoryControllerModel, Message, TrajectoryRejected
from . import parameters

NODE_NAME = "mock_joint_trajectory_controller"
MAX_CATCH_UP = 250     # control cycles a late timer callback runs at most (0.5 s at 500 Hz)


def _seed(v) -> str | None:
    return None if isinstance(v, int) and not isinstance(v, bool) and v >= 0 \
        else f"must be an integer >= 0, got {v!r}"


def message_from_joint_trajectory(msg: JointTrajectory) -> Message:
    """The parts of a JointTrajectory the controller model reads, in integer ns."""
    points = msg.points
    n = len(msg.joint_names)

    def column(field):
        values = [getattr(p, field) for p in points]
        if all(len(v) == n for v in values):
            return np.array(values, dtype=float).reshape(len(points), n)
        return None
    times = np.array([p.time_from_start.sec * 10**9 + p.time_from_start.nanosec
                      for p in points], dtype=np.int64)
    return Message(list(msg.joint_names), msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec,
                   times, column("positions"), column("velocities"), column("accelerations"))


@dataclass(frozen=True)
class Report:
    """The controller's state as logged: trajectories received and rejected, whether the
    commanded state moves, the motions so far (rest to rest), and the largest commanded
    |v|, |a|, |jerk| against the limits over the current motion (moving) or the last one
    (at rest), at the printed precision."""

    received: int
    rejected: int
    moving: bool
    motions: int
    peaks: tuple
    peaks_overall: tuple = (0.0, 0.0, 0.0)   # over every motion since the start
    waiting: int = 0                         # received, not yet handed over (delay)

    def line(self) -> str:
        counts = f"{self.received} trajectories received, {self.rejected} rejected"
        if self.motions == 0:
            return f"at rest: {counts}"
        v, a, j = self.peaks
        where = (f"moving (motion {self.motions})" if self.moving
                 else f"at rest after motion {self.motions}")
        return (f"{where}: {counts}; largest commanded |v| {v:.3f}, |a| {a:.3f}, "
                f"|jerk| {j:.3f} x the limits {'so far' if self.moving else 'in that motion'}")

    def as_dict(self) -> dict:
        return {"received": self.received, "rejected": self.rejected, "moving": self.moving,
                "motions": self.motions, "peaks": list(self.peaks),
                "peaks_overall": list(self.peaks_overall), "waiting": self.waiting}


class MockJointTrajectoryController(Node):
    """The controller model at ``update_rate`` (a timer, its cycles on a fixed grid), fed
    by ``joint_trajectory``.
    ``history`` keeps the last ``history_length`` commanded states (time [ns], position,
    velocity, acceleration) for benchmarks and tests."""

    def __init__(self, **node_kwargs):
        node_kwargs.setdefault("automatically_declare_parameters_from_overrides", True)
        super().__init__(NODE_NAME, **node_kwargs)
        own = {"robot_file": ("seed_7dof", "the IK node's robot file (path or shipped name)"),
               "update_rate": (500.0, "control cycles per second"),
               "state_publish_rate": (100.0, "joint_states messages per second"),
               "interpolate_from_desired_state": (
                   False, "bridge from the last command (true) or the measured state"),
               "history_length": (0, "commanded states kept in memory (0: none)"),
               "delivery_delay": (0.0, "each trajectory reaches the controller this long "
                                       "after receipt [s] (order kept)"),
               "delivery_delay_max": (0.0, "if above delivery_delay: the delay is uniform "
                                           "in [delivery_delay, this] [s]"),
               "delivery_seed": (0, "seed of the uniform delays"),
               "delivery_delay_from": ("receipt", "the delay counts from the message's "
                                                  "receipt or its header stamp (stamp)"),
               "delivery_both_ways": (True, "joint_states take the same kind of delay "
                                            "(a link that delays both ways)"),
               "report_period": (0.0, "log the report (trajectories, motion, largest "
                                      "commanded |v|, |a|, |jerk| against the limits) when "
                                      "it changes, at most this often while it keeps "
                                      "changing [s] (0: never)")}
        for name, (default, text) in own.items():
            if not self.has_parameter(name):
                self.declare_parameter(name, default, ParameterDescriptor(description=text))
        values = {p.name: parameters.plain(p.value)
                  for p in self.get_parameters(self.list_parameters([], 0).names)
                  if p.value is not None}
        for name, check in (("update_rate", parameters.positive),
                            ("state_publish_rate", parameters.positive),
                            ("delivery_delay", parameters.non_negative),
                            ("delivery_delay_max", parameters.non_negative),
                            ("delivery_seed", _seed),
                            ("delivery_delay_from", parameters.one_of("receipt", "stamp")),
                            ("delivery_both_ways", parameters.boolean)):
            error = check(values[name])
            if error:
                raise ConfigError(error, name)
        robot = load_robot(find_robot_config(values["robot_file"]))
        start = values.get("initial_positions", robot.mid.tolist())
        self.robot = robot
        self.model = JointTrajectoryControllerModel(
            robot.joint_names, np.array(start, dtype=float),
            interpolate_from_desired_state=bool(values["interpolate_from_desired_state"]))
        self.history = deque(maxlen=int(values["history_length"]) or 1)
        self._record = int(values["history_length"]) > 0
        self._lock = threading.Lock()
        self.rejected = 0
        self.delays: list[int] = []   # hand-over - header stamp [ns] of stamped messages
        # (stamp, receipt, hand-over) [ns] of every message, with history_length > 0
        self.deliveries: list[tuple[int, int, int]] = []
        lo = float(values["delivery_delay"])
        hi = max(lo, float(values["delivery_delay_max"]))
        self.delivery_delay = (int(round(lo * 1e9)), int(round(hi * 1e9)))
        self._rng = np.random.default_rng(int(values["delivery_seed"]))
        self._waiting: deque = deque()    # (hand-over, receipt, Message), in order
        self._last_delivery = 0
        self._from_stamp = values["delivery_delay_from"] == "stamp"
        self._both_ways = bool(values["delivery_both_ways"])
        self._outbox: list = []            # (publish at [ns], JointState), in order
        if hi > 0:
            self.get_logger().info(
                "each trajectory reaches the controller "
                + (f"{lo:g} s" if hi == lo else f"uniform {lo:g}-{hi:g} s")
                + (" after its stamp" if self._from_stamp else " after receipt")
                + " (order kept)")
        self._trajectory_sub = self.create_subscription(
            JointTrajectory, "joint_trajectory", self._on_trajectory, 10)
        self._state_pub = self.create_publisher(JointState, "joint_states", 10)
        self._report_pub = self.create_publisher(String, "~/report", QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self._published: Report | None = None
        self._period = int(round(1e9 / values["update_rate"]))   # [ns]
        self._tick: int | None = None   # the last control cycle's time [ns]
        self.create_timer(1.0 / values["update_rate"], self._update)
        self.create_timer(1.0 / values["state_publish_rate"], self._publish_state)
        self._peak = np.zeros(3)           # largest |v|, |a|, |jerk| / limit of the motion
        self._peak_overall = np.zeros(3)   # ... of every motion
        self._previous = None              # (time [ns], acceleration) of the last tick
        self._moving = False
        self._motions = 0
        self.received = 0
        self._logged: Report | None = None   # the last report logged, and when [ns]
        self._logged_at = 0
        self._report_period = int(float(values["report_period"]) * 1e9)
        self.create_timer(min(0.1, float(values["report_period"]) or 0.1), self._check_report)

    def connected(self) -> bool:
        """Something subscribes to joint_states and publishes joint_trajectory (an IK node
        has discovered this controller)."""
        return (self._state_pub.get_subscription_count() > 0
                and self._trajectory_sub.get_publisher_count() > 0)

    def _now(self) -> int:
        return self.get_clock().now().nanoseconds

    def _on_trajectory(self, msg: JointTrajectory, now: int | None = None) -> None:
        """A message received at ``now`` [ns]: handed to the model at once, or queued
        until its delay has passed (``_update`` hands it over)."""
        message = message_from_joint_trajectory(msg)
        now = self._now() if now is None else now
        lo, hi = self.delivery_delay
        delay = lo if hi == lo else int(self._rng.integers(lo, hi + 1))
        with self._lock:
            self.received += 1
            start = message.stamp if self._from_stamp and message.stamp else now
            at = max(self._last_delivery, now, start + delay)
            self._last_delivery = at
            if at > now or self._waiting:
                self._waiting.append((at, now, message))
                return
        self._deliver(at, now, message)

    def _deliver(self, at: int, receipt: int, message: Message) -> None:
        """Hand ``message`` to the model as received by JTC at ``at``."""
        if self._record:
            self.deliveries.append((message.stamp, receipt, at))
            if message.stamp:
                self.delays.append(at - message.stamp)
        try:
            with self._lock:
                self.model.receive(message, at)
        except TrajectoryRejected as exc:
            self.rejected += 1
            late = (at - message.stamp - int(message.times[-1])) * 1e-9 if message.stamp \
                else 0.0
            self.get_logger().warning(
                f"trajectory rejected: {exc}" + (f" ({late:.3f} s after its end)" if late > 0
                                                 else "") + f"; {self.rejected} so far",
                throttle_duration_sec=1.0)

    def _update(self, now: int | None = None) -> None:
        """The control cycles due by ``now`` [ns], on a fixed grid of the update period:
        a timer callback that comes late (a busy process) runs the cycles it missed, so
        the commanded state is sampled as a real-time loop samples it. After a gap of
        more than ``MAX_CATCH_UP`` cycles (a stall, a clock jump) the grid restarts at
        ``now``."""
        now = self._now() if now is None else now
        last = self._tick
        if last is not None and 0 <= now - last <= MAX_CATCH_UP * self._period:
            ticks = range(last + self._period, now + 1, self._period)
        else:
            ticks = (now,)
        for t in ticks:
            self._cycle(t)
            self._tick = t
        self._send_states(now)

    def _cycle(self, now: int) -> None:
        while True:
            with self._lock:
                if not self._waiting or self._waiting[0][0] > now:
                    break
                at, receipt, message = self._waiting.popleft()
            self._deliver(at, receipt, message)
        with self._lock:
            c = self.model.update(now)
        r = self.robot
        moving = bool(np.any(c.velocity) or np.any(c.acceleration))
        if moving and not self._moving:
            self._motions += 1
            self._peak = np.zeros(3)
        self._moving = moving
        peak = [np.max(np.abs(c.velocity) / r.max_velocity),
                np.max(np.abs(c.acceleration) / r.max_acceleration), 0.0]
        if self._previous is not None and now > self._previous[0]:
            jerk = np.abs(c.acceleration - self._previous[1]) / ((now - self._previous[0]) * 1e-9)
            peak[2] = np.max(jerk / r.max_jerk)
        self._previous = (now, c.acceleration)
        self._peak = np.maximum(self._peak, peak)
        self._peak_overall = np.maximum(self._peak_overall, peak)
        if self._record:
            self.history.append((now, c.position, c.velocity, c.acceleration))

    def report(self) -> Report:
        with self._lock:
            waiting = len(self._waiting)
        return Report(self.received, self.rejected, self._moving, self._motions,
                      tuple(round(float(x), 3) for x in self._peak),
                      tuple(round(float(x), 3) for x in self._peak_overall), waiting)

    def _check_report(self, now: int | None = None) -> str | None:
        """Publish the report on ~/report if it changed. Log it if it is not the last one
        logged (with ``report_period`` > 0): at once when a motion started or ended, else
        once ``report_period`` has passed since the last line. Returns the line logged, or
        None."""
        now = self._now() if now is None else now
        report, last = self.report(), self._logged
        if report != self._published:
            self._published = report
            self._report_pub.publish(String(data=json.dumps(dict(
                report.as_dict(), delivery_delay=[x * 1e-9 for x in self.delivery_delay],
                delivery_delay_from="stamp" if self._from_stamp else "receipt"))))
        if self._report_period <= 0 or report.line() == (last.line() if last else None):
            return None
        if (last is not None and (report.moving, report.motions) == (last.moving, last.motions)
                and now - self._logged_at < self._report_period):
            return None
        self._logged, self._logged_at = report, now
        line = report.line()
        self.get_logger().info(line)
        return line

    def _publish_state(self) -> None:
        with self._lock:
            c = self.model.command
            tick = self._tick
        now = self._now()
        msg = JointState()
        stamp = tick if tick is not None else now
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp), 1_000_000_000)
        msg.name = self.robot.joint_names
        msg.position = c.position.tolist()
        msg.velocity = c.velocity.tolist()
        lo, hi = self.delivery_delay
        if not self._both_ways or hi == 0:
            self._state_pub.publish(msg)
            return
        delay = lo if hi == lo else int(self._rng.integers(lo, hi + 1))
        at = max(self._outbox[-1][0] if self._outbox else 0, now + delay)
        self._outbox.append((at, msg))

    def _send_states(self, now: int) -> None:
        """Publish the delayed joint_states that are due."""
        while self._outbox and self._outbox[0][0] <= now:
            self._state_pub.publish(self._outbox.pop(0)[1])


def main(args=None) -> int:
    rclpy.init(args=args)
    logger = rclpy.logging.get_logger(NODE_NAME)
    try:
        node = MockJointTrajectoryController()
    except ConfigError as exc:
        logger.error(f"invalid configuration, not starting: {exc}")
        rclpy.try_shutdown()
        return 1
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
