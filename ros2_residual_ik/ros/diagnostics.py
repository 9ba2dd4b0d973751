"""The node's health as diagnostic_msgs/DiagnosticArray, the way diagnostic_updater
publishes it: one DiagnosticStatus per task, named "<node>: <task>", with the hardware id
and key/value pairs, once a period on /diagnostics.

Tasks and levels (thresholds are ``diagnostics.*`` parameters, docs/node.md "Diagnostics"):

  IK solver    ERROR no robot model, or an internal error (FAILURE) in the period;
               WARN  at least ``failure_ratio_warn`` of the period's requests failed;
               OK    otherwise.
  joint states WARN  a joint never received, or the state older than joint_state_timeout
                     (requests then need a seed); OK otherwise.
  teleop       ERROR targets arrived in the period but none was followed, or the last
                     lag (receipt -> trajectory published) above ``teleop_lag_error``;
               WARN  a target dropped as stale or not followed in the period, more than
                     half superseded, or the last lag above ``teleop_lag_warn``;
               OK    otherwise (idle included).
  frames       WARN  a request in the period answered FRAME_TRANSFORM_FAILURE; OK
                     otherwise.

The level logic is plain functions of numbers (``*_level``), tested without DDS.
"""
from __future__ import annotations

import math
import threading
import warnings
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from .codes import (
    FAILURE,
    FRAME_TRANSFORM_FAILURE,
    GOAL_IN_COLLISION,
    INVALID_MOTION_PLAN,
    SUCCESS,
)


class DelayWindow:
    """The last ``size`` delays [s] of one kind (thread-safe: the callbacks add while the
    diagnostics timer reads)."""

    def __init__(self, size: int = 500):
        self._values = deque(maxlen=size)
        self._lock = threading.Lock()

    def add(self, seconds: float) -> None:
        if math.isfinite(seconds) and seconds >= 0.0:
            with self._lock:
                self._values.append(float(seconds))

    def largest(self) -> float | None:
        """The largest [s], None before the first (the delivery estimate reads it per
        motion: max() over the deque, not numpy's percentile of a copy)."""
        with self._lock:
            return max(self._values) if self._values else None

    def percentile(self, q: float) -> float | None:
        """The ``q`` percentile [s], None before the first."""
        with self._lock:
            values = np.array(self._values)
        return float(np.percentile(values, q)) if values.size else None

    def summary(self) -> str:
        """'median / p95 / max ms (n)', or 'n/a' before the first."""
        with self._lock:
            values = np.array(self._values)
        if values.size == 0:
            return "n/a"
        p50, p95 = np.percentile(values, [50, 95]) * 1e3
        return f"{p50:.1f} / {p95:.1f} / {values.max() * 1e3:.1f} ms ({values.size})"


OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR", DiagnosticStatus.STALE: "STALE"}


@dataclass
class Thresholds:
    failure_ratio_warn: float = 0.5
    teleop_lag_warn: float = 0.05
    teleop_lag_error: float = 0.25
    joint_state_timeout: float = 1.0


@dataclass
class Window:
    """What happened during one diagnostics period."""

    seconds: float
    answers: list = field(default_factory=list)   # (error_code, solve_time) per request
    targets: dict = field(default_factory=dict)   # teleop counter deltas

    def codes(self) -> dict:
        counts: dict = {}
        for code, _ in self.answers:
            counts[code] = counts.get(code, 0) + 1
        return counts


def solver_level(has_robot: bool, window: Window, t: Thresholds) -> tuple[bytes, str]:
    if not has_robot:
        return ERROR, "no robot model (waiting for robot_description)"
    codes = window.codes()
    n = len(window.answers)
    if codes.get(FAILURE):
        return ERROR, f"{codes[FAILURE]} internal error(s) in the last {window.seconds:.1f} s"
    failed = n - codes.get(SUCCESS, 0)
    if n and failed / n >= t.failure_ratio_warn:
        return WARN, f"{failed} of {n} requests failed in the last {window.seconds:.1f} s"
    if n:
        return OK, f"{n} requests, {failed} failed"
    return OK, "ready"


def joint_state_level(age: float, missing: list, t: Thresholds) -> tuple[bytes, str]:
    if missing:
        return WARN, f"no joint state yet for {missing}; requests need a seed"
    if t.joint_state_timeout > 0 and age > t.joint_state_timeout:
        return WARN, (f"joint state is stale: {age:.3f} s old (joint_state_timeout "
                      f"{t.joint_state_timeout:g} s); requests need a seed")
    return OK, f"{age:.3f} s old"


def teleop_level(delta: dict, lag: float | None, t: Thresholds) -> tuple[bytes, str]:
    received = delta.get("targets_received", 0)
    held = delta.get("targets_held", 0)          # followed: the command already ends there
    solved = delta.get("targets_solved", 0) + held
    stale = delta.get("targets_stale", 0)
    failed = delta.get("targets_failed", 0)
    superseded = delta.get("targets_superseded", 0)
    if received == 0 and solved == 0:
        return OK, "idle"
    if solved == 0:
        return ERROR, (f"none of {received} targets followed ({stale} stale, {failed} "
                       f"failed, {superseded} superseded)")
    lag_ms = f"{lag * 1e3:.1f} ms" if lag is not None else "n/a"
    if lag is not None and lag > t.teleop_lag_error:
        return ERROR, f"teleop lag {lag_ms} > {t.teleop_lag_error * 1e3:g} ms"
    if stale or failed:
        return WARN, f"{stale} targets dropped as stale, {failed} not followed"
    if superseded > received / 2:
        return WARN, f"{superseded} of {received} targets superseded (solver falls behind)"
    if lag is not None and lag > t.teleop_lag_warn:
        return WARN, f"teleop lag {lag_ms} > {t.teleop_lag_warn * 1e3:g} ms"
    return OK, f"following: {solved} targets ({held} held), lag {lag_ms}"


def collision_model(robot):
    """The robot's collision model (built here if nothing has yet; its warning is the
    solver slot's to log)."""
    if robot is None:
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return robot.collision


def collision_summary(robot) -> dict:
    model = collision_model(robot)
    if model is None:
        return {"collision model": "none"}
    return {"collision model": f"{model.geometry.ngeoms} geometries, "
                               f"{len(model.geometry.collisionPairs)} pairs",
            "padding [m]": model.padding, "obstacles": len(model.world),
            "motion check step [m]": model.motion_step}


def collision_level(robot, delta: dict) -> tuple[bytes, str]:
    if collision_model(robot) is None:
        return OK, "no collision geometry: answers and motions are not checked"
    in_collision = delta.get("targets_in_collision", 0)
    refused = delta.get("motions_in_collision", 0)
    if in_collision or refused:
        return WARN, (f"{in_collision} teleop targets in collision, {refused} motions "
                      "refused as colliding (the last safe goal is kept)")
    return OK, f"checking {len(robot.collision.geometry.collisionPairs)} pairs and " \
               f"{len(robot.collision.world)} obstacles"


def frames_level(window: Window) -> tuple[bytes, str]:
    failures = window.codes().get(FRAME_TRANSFORM_FAILURE, 0)
    if failures:
        return WARN, f"{failures} request(s) with a target frame that could not be resolved"
    return OK, "ok"


def _kv(values: dict) -> list:
    out = []
    for key, value in values.items():
        if isinstance(value, float):
            text = f"{value:.6g}" if math.isfinite(value) else str(value)
        else:
            text = str(value)
        out.append(KeyValue(key=key, value=text))
    return out


def _status(name: str, hardware_id: str, level_message: tuple, values: dict):
    level, message = level_message
    return DiagnosticStatus(level=level, name=name, message=message,
                            hardware_id=hardware_id, values=_kv(values))


class Reporter:
    """Builds one DiagnosticArray per period from the node's counters; it remembers the
    previous counters to report what happened in the period."""

    TELEOP_COUNTERS = ("targets_received", "targets_solved", "targets_superseded",
                       "targets_stale", "targets_failed", "targets_in_collision",
                       "motions_in_collision", "targets_held", "targets_far",
                       "targets_far_refused", "targets_branch_jump", "targets_along_stream",
                       "targets_joining_stream")

    def __init__(self, node_name: str):
        self.prefix = node_name.lstrip("/")
        self._last_counts: dict = {}

    def report(self, *, stamp, hardware_id: str, robot, window: Window, stats: dict,
               joint_state: tuple, lag: float | None, thresholds: Thresholds,
               frames: dict, teleop_notes: dict | None = None) -> DiagnosticArray:
        delta = {k: stats.get(k, 0) - self._last_counts.get(k, 0) for k in self.TELEOP_COUNTERS}
        self._last_counts = {k: stats.get(k, 0) for k in self.TELEOP_COUNTERS}
        seconds = max(window.seconds, 1e-9)
        times = np.array([s for _, s in window.answers], dtype=float) * 1e3
        codes = window.codes()
        solver_values = {
            "robot": robot.name if robot else "",
            "joints": robot.n if robot else 0,
            "base_frame": robot.base_frame if robot else "",
            "tip_frame": robot.tip_frame if robot else "",
            "requests in period": len(window.answers),
            "request rate [Hz]": len(window.answers) / seconds,
            "requests solved in period": codes.get(SUCCESS, 0),
            "requests failed in period": len(window.answers) - codes.get(SUCCESS, 0),
            "error codes in period": ", ".join(f"{c}: {k}" for c, k in sorted(codes.items())),
            "solve time median [ms]": float(np.median(times)) if times.size else math.nan,
            "solve time max [ms]": float(np.max(times)) if times.size else math.nan,
            "service calls (total)": stats.get("service_calls", 0),
            "trajectories published (total)": stats.get("trajectories_published", 0),
        }
        q_age, missing = joint_state
        state_values = {"age [s]": q_age, "missing joints": ", ".join(missing),
                        "joint_state_timeout [s]": thresholds.joint_state_timeout}
        teleop_values = {
            "targets in period": delta["targets_received"],
            "target rate [Hz]": delta["targets_received"] / seconds,
            "followed in period": delta["targets_solved"],
            "superseded in period": delta["targets_superseded"],
            "dropped stale in period": delta["targets_stale"],
            "not followed in period": delta["targets_failed"],
            "last lag [ms]": lag * 1e3 if lag is not None else math.nan,
            "held (nothing published) in period": delta["targets_held"],
            "far, along a straight line, in period": delta["targets_far"],
            "far, refused, in period": delta["targets_far_refused"],
            "along the stream (predicted) in period": delta["targets_along_stream"],
            "joining the stream in period": delta["targets_joining_stream"],
            **{f"{k} (total)": stats.get(k, 0) for k in self.TELEOP_COUNTERS},
            **(teleop_notes or {}),
        }
        name = self.prefix
        collision_values = collision_summary(robot)
        collision_values.update({
            "targets in collision in period": delta["targets_in_collision"],
            "motions refused in period": delta["motions_in_collision"],
            "answers GOAL_IN_COLLISION in period": codes.get(GOAL_IN_COLLISION, 0),
            "answers INVALID_MOTION_PLAN in period": codes.get(INVALID_MOTION_PLAN, 0),
            "motions refused (total)": stats.get("motions_in_collision", 0),
            "obstacle updates (total)": stats.get("obstacle_updates", 0)})
        statuses = [
            _status(f"{name}: IK solver", hardware_id,
                    solver_level(robot is not None, window, thresholds), solver_values),
            _status(f"{name}: joint states", hardware_id,
                    joint_state_level(q_age, missing, thresholds), state_values),
            _status(f"{name}: teleop", hardware_id,
                    teleop_level(delta, lag, thresholds), teleop_values),
            _status(f"{name}: frames", hardware_id, frames_level(window), frames),
            _status(f"{name}: collisions", hardware_id,
                    collision_level(robot, delta), collision_values),
        ]
        msg = DiagnosticArray(status=statuses)
        msg.header.stamp = stamp
        return msg
