"""The node's health: counters, ~/stats (JSON once a second), /diagnostics (as
diagnostic_updater publishes it) and RViz markers of the latest answer on ~/markers."""
from __future__ import annotations

import json
import math
import threading
import time
from collections import deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from ..errors import IKError
from ..oracle import pose_errors
from . import diagnostics
from .codes import CODE_NAMES, GOAL_IN_COLLISION, RequestError
from .component import Component
from .markers import answer_markers, contact_markers, world_markers

COUNTERS = ("service_calls", "service_answered", "service_succeeded", "service_busy",
            "service_late", "service_in_node_max_ms", "guard_rejections",
            "targets_received", "targets_solved", "targets_superseded", "targets_stale",
            "targets_failed", "targets_unreachable", "targets_branch_jump",
            "targets_held", "targets_far", "targets_far_refused", "targets_approximate",
            "targets_along_stream", "targets_joining_stream",
            "targets_in_collision", "motions_in_collision",
            "obstacle_updates", "trajectories_published", "joint_states_refused")


class Counters:
    """The node's event counters (thread-safe), published on ~/stats."""

    def __init__(self):
        self._values = dict.fromkeys(COUNTERS, 0)
        self._lock = threading.Lock()

    def count(self, key: str, k: int = 1) -> None:
        with self._lock:
            self._values[key] += k

    def maximum(self, key: str, value: float) -> None:
        with self._lock:
            self._values[key] = max(self._values[key], value)

    def snapshot(self) -> dict:
        with self._lock:
            return dict(self._values)


class Health(Component):
    """Publishes ~/stats, /diagnostics and ~/markers (publishers from configure, timers
    from activate) from the counters and the other components' state."""

    def __init__(self, node, clock, settings, counters: Counters, slot, joint_states,
                 frames, callback_group=None):
        super().__init__(node)
        self._clock = clock
        self._settings = settings
        self.counters = counters
        self._slot = slot
        self._joint_states = joint_states
        self._frames = frames
        self._group = callback_group
        self._answers = deque(maxlen=100_000)   # (error code, solve time) of a period
        self._answers_lock = threading.Lock()
        self._reporter = diagnostics.Reporter(node.get_fully_qualified_name())
        self._window_start = time.monotonic()
        self._outcome = None        # (target PoseStamped, q or None, code), not drawn yet
        self._checker = None        # the markers' CollisionChecker (the markers' thread)
        self.last_target_lag = None     # receive -> publish of the last teleop target [s]
        self.teleop_notes = {}          # what teleop reports on /diagnostics besides counts
        self.publish_delay = None       # the commander's DelayWindow (stamp -> publish)
        self.lead_source = None               # () -> the commander's lead [s]

    def configure(self) -> None:
        node = self._node
        self._stats_pub = self._keep(node.create_publisher(String, "~/stats", 10))
        self._diagnostics_pub = self._keep(
            node.create_publisher(DiagnosticArray, "/diagnostics", 10))
        self._markers_pub = self._keep(node.create_publisher(MarkerArray, "~/markers", 10))

    def activate(self) -> None:
        node, group = self._node, self._group
        self._keep(node.create_timer(1.0, self.publish_stats, callback_group=group), True)
        self._keep(node.create_timer(self._settings().diagnostics.period,
                                     self.publish_diagnostics, callback_group=group), True)
        # markers of the latest answer, drawn at most 20 times a second
        self._keep(node.create_timer(0.05, self.publish_markers, callback_group=group), True)

    # -- what the other components report --------------------------------------------------
    def answered(self, target, response) -> None:
        """A solve_ik answer was sent."""
        self.record(target, int(response.error_code), float(response.solve_time),
                    list(response.solution.position) or None)

    def record(self, target, code: int, solve_time: float, q) -> None:
        """An IK answer was sent (solve_ik or compute_ik): counted on /diagnostics and
        drawn on ~/markers. ``q``: the robot's joints in its order, or None."""
        with self._answers_lock:
            self._answers.append((int(code), float(solve_time)))
        self._outcome = (target, q, int(code))

    def followed(self, target, q, code: int) -> None:
        """A teleop target was followed (or not, with ``code``)."""
        self._outcome = (target, q, code)

    def stats(self) -> dict:
        data = self.counters.snapshot()
        if self.last_target_lag is not None:
            data["last_target_lag"] = self.last_target_lag
        return data

    # -- the periodic outputs ---------------------------------------------------------------
    def publish_stats(self) -> None:
        self._joint_states.watch()
        self._stats_pub.publish(String(data=json.dumps(self.stats())))

    def diagnostics_message(self) -> DiagnosticArray:
        """This period's statuses; the joint-state age is read on the node's clock, as
        the joint states were stamped."""
        now = time.monotonic()
        with self._answers_lock:
            answers = list(self._answers)
            self._answers.clear()
        window = diagnostics.Window(now - self._window_start, answers)
        self._window_start = now
        robot = self._slot.robot
        _, age, missing = self._joint_states.snapshot()
        s = self._settings()
        thresholds = diagnostics.Thresholds(
            failure_ratio_warn=s.diagnostics.failure_ratio_warn,
            teleop_lag_warn=s.diagnostics.teleop_lag_warn,
            teleop_lag_error=s.diagnostics.teleop_lag_error,
            joint_state_timeout=s.joint_state_timeout)
        return self._reporter.report(
            stamp=self._clock.stamp(),
            hardware_id=s.diagnostics.hardware_id or (robot.name if robot else ""),
            robot=robot, window=window, stats=self.stats(), joint_state=(age, missing),
            lag=self.last_target_lag, thresholds=thresholds, frames=self._frames.describe(),
            teleop_notes=self._teleop_notes(s))

    def _teleop_notes(self, s) -> dict:
        """The lead in use, the measured delays and teleop's notes."""
        lead = self.lead_source() if self.lead_source is not None else None
        notes = {"replan lead in use [ms]": lead * 1e3 if lead is not None else math.nan,
                 "replan lead min / max [ms]":
                     f"{s.trajectory.replan_lead * 1e3:g} / "
                     f"{max(s.trajectory.max_replan_lead, s.trajectory.replan_lead) * 1e3:g}",
                 "stamp to publish median / p95 / max":
                     self.publish_delay.summary() if self.publish_delay is not None else "n/a",
                 "joint_states stamp to receipt median / p95 / max":
                     self._joint_states.link_delay.summary()}
        notes.update(self.teleop_notes)
        return notes

    def publish_diagnostics(self) -> None:
        self._diagnostics_pub.publish(self.diagnostics_message())

    def publish_markers(self) -> None:
        outcome, self._outcome = self._outcome, None
        robot = self._slot.robot
        s = self._settings().markers
        if outcome is None or robot is None or not s.enabled:
            return
        target_msg, q, code = outcome
        try:
            target, _, _ = self._frames.target_in_base(robot, target_msg)
        except (RequestError, IKError):
            target = None
        reached = robot.fk(np.asarray(q, dtype=float)) \
            if q is not None and len(q) == robot.n else None
        label = CODE_NAMES.get(code, str(code))
        if target is not None and reached is not None:
            dp, dr = pose_errors(target, reached)
            label += f": {dp:.2g} m, {dr:.2g} rad"
        stamp = self._clock.stamp()
        self._markers_pub.publish(answer_markers(
            robot.base_frame, stamp, code, label, target, reached, s.scale))
        self._publish_collision_markers(robot, q, code, stamp)

    def _publish_collision_markers(self, robot, q, code, stamp) -> None:
        """The world's obstacles, and the pair in collision of a GOAL_IN_COLLISION
        answer (its colliding solution) in red."""
        model = diagnostics.collision_model(robot)
        if model is None:
            return
        contact = None
        if code == GOAL_IN_COLLISION and q is not None and len(q) == robot.n:
            if self._checker is None or self._checker.model is not model:
                self._checker = model.checker()
            contact = self._checker.contact(np.asarray(q, dtype=float))
        self._markers_pub.publish(world_markers(robot.base_frame, stamp,
                                                model.world.obstacles(), contact))
        self._markers_pub.publish(contact_markers(robot.base_frame, stamp, model, q,
                                                  contact))
