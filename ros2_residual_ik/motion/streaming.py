"""Following a stream of targets (teleop), without ROS: the stream's joint-space motion,
the latency allowance that keeps every splice inside what the controller already runs,
and the smooth motion that tracks a moving target and ends at rest on it.

A message's content after its takeover instant differs from the running one's; a message
delivered later than the takeover therefore splices the controller's command. The lead
covers the delay that is measured (the node's own stamp-to-publish time and the link's
delay seen on joint_states), between a minimum and a maximum. Prediction makes the larger
lead cost no lag: the motion aims where the stream will be once the lead beyond the
minimum has passed, arriving with the stream's velocity, so successive messages agree
and the acceleration stays small (instead of accelerating and braking within every
target period). Every message still ends at rest on the newest target, which is where a
stream that stops leaves the arm.
"""
from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass

import numpy as np

from .trajectory import (
    MotionLimits,
    MotionState,
    Trajectory,
    joint_motion,
    motion_to_state,
    quintic,
)

# Samples per segment when a tracking quintic is checked against the limits.
CHECK_SAMPLES = 64
# The share of each limit a tracking quintic may use; the rest is the margin for the
# controller's sampling of it.
LIMIT_SHARE = 0.98


class TargetStream:
    """The joint solutions of the latest targets, and their least-squares velocity over
    the last ``window`` samples (none older than ``max_age`` seconds). A stream that
    holds still has velocity zero exactly."""

    def __init__(self, window: int = 5, max_age: float = 0.25):
        self.window = max(2, int(window))
        self.max_age = max_age
        self._samples: deque = deque(maxlen=self.window)

    def clear(self) -> None:
        self._samples.clear()

    @property
    def last(self) -> np.ndarray | None:
        return self._samples[-1][1] if self._samples else None

    @property
    def newest_time(self) -> float:
        return self._samples[-1][0] if self._samples else -np.inf

    def add(self, t: float, q: np.ndarray) -> None:
        if self._samples and t <= self._samples[-1][0]:
            self._samples.pop()          # the same instant twice: the newer value wins
        self._samples.append((float(t), np.array(q, dtype=float)))

    def estimate(self) -> tuple[np.ndarray, np.ndarray]:
        """(position fitted at the newest sample, velocity): a line through the recent
        samples; velocity zero with fewer than two, or when they are all equal."""
        newest = self._samples[-1][0]
        recent = [(t, q) for t, q in self._samples if newest - t <= self.max_age]
        q_last = recent[-1][1]
        if len(recent) < 2:
            return q_last.copy(), np.zeros_like(q_last)
        t = np.array([s[0] for s in recent])
        q = np.array([s[1] for s in recent])
        if np.all(q == q_last):
            return q_last.copy(), np.zeros_like(q_last)
        tc = t - t.mean()
        velocity = (tc[:, None] * (q - q.mean(axis=0))).sum(axis=0) / np.sum(tc * tc)
        return q.mean(axis=0) + velocity * (t[-1] - t.mean()), velocity


@dataclass
class DelayWindow:
    """The largest of the delays [s] seen in the last ``span`` seconds."""

    span: float = 5.0

    def __post_init__(self):
        self._delays: deque = deque()
        self._lock = threading.Lock()      # joint_states, teleop and service threads

    def add(self, now: float, delay: float) -> None:
        with self._lock:
            if np.isfinite(delay) and delay >= 0.0:
                self._delays.append((now, float(delay)))
            self._forget(now)

    def largest(self, now: float) -> float:
        with self._lock:
            self._forget(now)
            return max((d for _, d in self._delays), default=0.0)

    def _forget(self, now: float) -> None:
        while self._delays and now - self._delays[0][0] > self.span:
            self._delays.popleft()


class LatencyAllowance:
    """The replan lead, within [``minimum``, ``maximum``]: the largest own (stamp to
    publish) and link (joint_states stamp to arrival) delays of the last ``span`` seconds,
    or the largest lateness found in the controller's execution (``late``, kept
    ``late_span`` seconds), plus ``margin``. The link's delay on joint_states stands for
    the way to the controller (a link that delays both ways alike); a delay on the way
    in only is found from the execution, after a message has arrived late."""

    def __init__(self, minimum: float, maximum: float, margin: float = 0.005,
                 span: float = 5.0, late_span: float = 60.0):
        self.minimum, self.maximum, self.margin = minimum, max(minimum, maximum), margin
        self.own = DelayWindow(span)
        self.link = DelayWindow(span)
        self.late = DelayWindow(late_span)

    def lead(self, now: float) -> float:
        measured = max(self.own.largest(now) + self.link.largest(now),
                       self.late.largest(now)) + self.margin
        return float(min(self.maximum, max(self.minimum, measured)))

    def describe(self, now: float) -> dict:
        return {"lead [ms]": self.lead(now) * 1e3,
                "own delay max [ms]": self.own.largest(now) * 1e3,
                "link delay max [ms]": self.link.largest(now) * 1e3,
                "late delivery max [ms]": self.late.largest(now) * 1e3,
                "lead range [ms]": f"{self.minimum * 1e3:g} to {self.maximum * 1e3:g}"}


# Messages a late-delivery finding looks back over (at 100 Hz targets, 80 ms).
RECENT = 8


class LateDelivery:
    """Finds messages the controller got after their takeover instant, from the states
    it reports: a state at time t that lies on the previous message's motion, where that
    and the newest message's motion differ, says the newest had not arrived by t."""

    def __init__(self, keep: int = 32):
        self._sent: deque = deque(maxlen=keep)   # (stamp [ns], takeover [ns], trajectory)
        self._lock = threading.Lock()      # sent on the solve threads, read on joint_states'

    def clear(self) -> None:
        with self._lock:
            self._sent.clear()

    def sent(self, stamp: int, takeover: int, trajectory: Trajectory) -> None:
        with self._lock:
            self._sent.append((int(stamp), int(takeover), trajectory))

    def lateness(self, t: int, q: np.ndarray) -> float | None:
        """How late [s] a message was at least, judged by the commanded position ``q``
        at ``t`` [ns]: messages arrive in order, so the controller runs the newest one
        ``q`` lies on, and every newer one past its takeover whose motion ``q`` is not on
        had not arrived. None when none was late or this state cannot tell."""
        with self._lock:
            sent = [m for m in self._sent if m[0] <= t]
        if len(sent) < 2 or sent[-1][1] >= t:
            return None      # the newest message has not reached its takeover yet
        sent = sent[-RECENT:]
        q = np.asarray(q, dtype=float)
        at = [traj.at((t - stamp) * 1e-9).position for stamp, _, traj in sent]
        off = [float(np.max(np.abs(q - p))) for p in at]
        best = min(off)
        r = max(i for i, e in enumerate(off) if e <= best + 1e-12)   # the one running
        late = None
        for n in range(r + 1, len(sent)):
            stamp, takeover, _ = sent[n]
            if takeover >= t:
                continue
            apart = float(np.max(np.abs(at[n] - at[r])))
            if apart >= 1e-7 and off[r] < 0.25 * apart and off[n] > 0.75 * apart:
                late = max(late or 0.0, (t - stamp) * 1e-9)
        return late


def quintic_within(traj: Trajectory, limits: MotionLimits, share: float = LIMIT_SHARE) -> bool:
    """Whether every joint of the one-segment ``traj`` keeps ``share`` of its velocity,
    acceleration and jerk limits throughout (sampled densely)."""
    t = np.linspace(0.0, traj.duration, CHECK_SAMPLES + 1)[:, None]
    _, v, a = quintic(traj.duration, traj.positions[0], traj.velocities[0],
                      traj.accelerations[0], traj.positions[1], traj.velocities[1],
                      traj.accelerations[1], t)
    jerk = np.diff(a, axis=0) / (t[1, 0] - t[0, 0])
    return bool(np.all(np.abs(v) <= share * limits.velocity)
                and np.all(np.abs(a) <= share * limits.acceleration)
                and np.all(np.abs(jerk) <= share * limits.jerk))


def tracking_motion(start: MotionState, aim: np.ndarray, velocity: np.ndarray,
                    rest: np.ndarray, duration: float, limits: MotionLimits,
                    lower: np.ndarray | None = None,
                    upper: np.ndarray | None = None) -> Trajectory:
    """From ``start`` to ``aim`` moving at ``velocity`` in ``duration`` seconds, then to
    rest on ``rest``. The first part is the minimum-jerk quintic between the two states
    when it keeps the limits, else Ruckig's time-optimal motion to that state; the stop
    is Ruckig's. A ``velocity`` of zero, or a motion that would leave the position
    limits [``lower``, ``upper``] (a stream heading into a joint limit), is the plain
    motion to rest on ``rest``."""
    motion = _tracking(start, aim, velocity, rest, duration, limits)
    if lower is not None and not _within(motion, lower, upper):
        return joint_motion(start, rest, limits)
    return motion


def _within(traj: Trajectory, lower: np.ndarray, upper: np.ndarray) -> bool:
    t = np.linspace(0.0, traj.duration, 4 * len(traj.times) + 1)
    p = np.array([traj.at(float(x)).position for x in t])
    return bool(np.all(p >= lower - 1e-12) and np.all(p <= upper + 1e-12))


def _tracking(start: MotionState, aim: np.ndarray, velocity: np.ndarray,
              rest: np.ndarray, duration: float, limits: MotionLimits) -> Trajectory:
    aim = np.asarray(aim, dtype=float)
    velocity = np.clip(np.asarray(velocity, dtype=float), -0.9 * limits.velocity,
                       0.9 * limits.velocity)
    if not np.any(velocity):
        return joint_motion(start, rest, limits)
    zero = np.zeros_like(aim)
    part = Trajectory(np.array([0.0, duration]), np.vstack([start.position, aim]),
                      np.vstack([start.velocity, velocity]),
                      np.vstack([start.acceleration, zero]))
    if not quintic_within(part, limits):
        part = motion_to_state(start, MotionState(aim, velocity, zero), limits, duration)
    end = part.at(part.duration)
    return part.then(joint_motion(end, rest, limits))
