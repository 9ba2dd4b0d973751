"""How a stream of teleop targets moves, in joint space, without ROS, and the motion that
follows it.

The stream is the IK solutions of the latest targets with their times. Its curve is the
quintic through them, each with the velocity and acceleration of the parabola through it
and its neighbours (the last one: through it and the two before): local, so a segment
is fixed once the target after its end has come, and a newer target changes only the
last one. The command follows that curve delayed by a lag, so what it runs is what was
already received, and stops on the latest target at the curve's stop point, the last
instant from which a jerk-limited stop does not pass it. A newer target that takes over
before that instant finds the command still on the curve, and continues it.
"""
from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .trajectory import (
    KNOT_MERGE,
    MotionLimits,
    MotionState,
    Trajectory,
    TrajectoryError,
    follow_motion,
    joint_motion,
    keeps_limits,
    on_nanoseconds,
    quintic,
    reach_state,
    stop_displacement,
)

# a motion along the curve keeps this share of each limit, checked on a sampling of its
# quintics
ALONG_MARGIN = 0.98
# [s] a gap between targets longer than this ends the stream: the next target starts
# a new one (a device that paused, a far target, a refused one)
MAX_GAP = 0.25
# the stream's regular clock: the share of a stamp's difference from it that moves a
# target's time
CLOCK_GAIN = 0.03
# [s] the first knot the command joins lies at least this far into the message; the
# segment to it absorbs what the previous message's last segment differed by
MIN_JOIN = 0.004


def _parabola(t, P, at):
    """(velocity, acceleration) at ``at`` of the parabola through the three points
    (t, P) (three times, (3, n) positions)."""
    t0, t1, t2 = t
    d01 = (P[1] - P[0]) / (t1 - t0)
    d12 = (P[2] - P[1]) / (t2 - t1)
    acc = 2.0 * (d12 - d01) / (t2 - t0)
    # the parabola's slope at the middle of [t0, t1] is d01; it changes at rate acc
    return d01 + acc * (at - 0.5 * (t0 + t1)), acc


class StreamCurve:
    """The quintic through the stream's solutions ``positions`` (K, n) at ``times`` (K,),
    K >= 3 (see the module's description)."""

    def __init__(self, times, positions) -> None:
        self.times = np.asarray(times, dtype=float)
        self.positions = np.asarray(positions, dtype=float)
        K = len(self.times)
        if K < 3 or self.positions.shape[0] != K or np.any(np.diff(self.times) <= 0):
            raise ValueError("a stream curve needs three or more targets at increasing "
                             "times")
        self.velocities = np.empty_like(self.positions)
        self.accelerations = np.empty_like(self.positions)
        for k in range(K):
            i = min(max(k - 1, 0), K - 3)
            self.velocities[k], self.accelerations[k] = _parabola(
                self.times[i:i + 3], self.positions[i:i + 3], self.times[k])

    def knot(self, k: int) -> MotionState:
        return MotionState(self.positions[k].copy(), self.velocities[k].copy(),
                           self.accelerations[k].copy())

    def state(self, s: float) -> MotionState:
        """The curve's state at stream time ``s`` (clamped to its span)."""
        t = self.times
        k = int(np.clip(np.searchsorted(t, s, side="right") - 1, 0, len(t) - 2))
        tau = float(np.clip(s - t[k], 0.0, t[k + 1] - t[k]))
        return MotionState(*quintic(t[k + 1] - t[k], self.positions[k], self.velocities[k],
                                    self.accelerations[k], self.positions[k + 1],
                                    self.velocities[k + 1], self.accelerations[k + 1], tau))

    def stop_point(self, limits: MotionLimits, resolution: float = 5e-4) -> float | None:
        """The latest stream time from which the shortest stop (within ``limits``) does
        not pass the last position along the motion there, to ``resolution`` [s]; None
        if no point of the curve is early enough."""
        goal = self.positions[-1]

        def passing(s):
            """How far the stop from ``s`` lands past the goal, along the motion (> 0:
            it passes), scaled by the speed."""
            st = self.state(s)
            landing = st.position + stop_displacement(st.velocity, st.acceleration, limits)
            return float((landing - goal) @ st.velocity)
        hi = float(self.times[-1])
        f_hi = passing(hi)
        if f_hi <= 0.0:
            return hi
        lo = None
        for k in range(len(self.times) - 2, -1, -1):
            f = passing(float(self.times[k]))
            if f <= 0.0:
                lo, f_lo = float(self.times[k]), f
                break
            hi, f_hi = float(self.times[k]), f
        if lo is None:
            return None
        # the secant's root, bracketed by two points half the resolution either side of it:
        # on a smooth curve one round closes the bracket; bisection after a few
        for round_ in range(40):
            if hi - lo <= resolution:
                break
            if round_ < 4:
                mid = lo + (hi - lo) * (-f_lo) / (f_hi - f_lo)
                points = (max(lo, mid - 0.5 * resolution), min(hi, mid + 0.5 * resolution))
            else:
                points = (0.5 * (lo + hi),)
            for x in points:
                if not lo < x < hi:
                    continue
                f = passing(x)
                if f > 0.0:
                    hi, f_hi = x, f
                    break
                lo, f_lo = x, f
        return lo


class TargetStream:
    """The last ``window`` targets' joint solutions with their times [s] and how late they
    were received.

    Times are the targets' stamps when they have them, else their receipt, on the
    stream's own regular clock: each target's time is the last one's plus the period
    (or a whole number of periods, for targets that never came), moved 3 % of the way
    toward its stamp; the period is the mean interval since the stream began. A
    publisher that stamps late under load, or two targets stamped together after a
    stall, would otherwise bend the curve (its velocity is a difference of positions over a
    difference of times). Times are kept from ``origin`` (the first target's whole
    second: clock seconds near 1.8e9 resolve only 0.2 us). Solutions are filed as
    given: the caller takes each on the turn nearest the last."""

    def __init__(self, window: int = 6, max_gap: float = MAX_GAP) -> None:
        if window < 3:
            raise ValueError("window must be >= 3")
        self.max_gap = max_gap
        self._times: deque = deque(maxlen=window)
        self._positions: deque = deque(maxlen=window)
        self._offsets: deque = deque(maxlen=window)    # receipt clock - time [s]
        self.lag: float | None = None                  # [s] of the command behind it
        self.along: int | None = None    # [ns] since when the command runs along it
        self.lag_since: int | None = None  # [ns] when the lag last changed
        self.origin = 0.0
        self._stamp = None     # the last target's own time [s from origin]
        self._period = None    # [s] of the regular clock
        self._first, self._steps = 0.0, 0   # the stream's first stamp, periods since

    def __len__(self) -> int:
        return len(self._times)

    @property
    def latest(self) -> np.ndarray | None:
        return self._positions[-1] if self._positions else None

    def reset(self) -> None:
        for d in (self._times, self._positions, self._offsets):
            d.clear()
        self.lag = self.along = self.lag_since = self._stamp = self._period = None

    def add(self, time: float, q, received: float) -> None:
        """File the solution ``q`` of a target at ``time`` [s] (its stamp, or its
        receipt), received at ``received`` [s, the node's clock]. A target not newer
        than the last, or after a gap longer than ``max_gap``, starts the stream anew."""
        q = np.array(q, dtype=float).reshape(-1)
        if self._times and (time - self.origin <= self._stamp
                            or time - self.origin - self._stamp > self.max_gap
                            or q.shape != self._positions[-1].shape):
            self.reset()
        if not self._times:
            self.origin = float(np.floor(time))
        stamp = float(time) - self.origin
        if not self._times:
            regular = stamp
            self._first, self._steps = stamp, 0
        elif self._period is None:
            self._period = stamp - self._stamp
            self._steps = 1
            regular = self._times[-1] + self._period
        else:
            steps = max(1, round((stamp - self._times[-1]) / self._period))
            self._steps += steps
            # the mean interval since the stream began: its stamps' jitter averages out
            self._period = (stamp - self._first) / self._steps
            error = stamp - (self._times[-1] + steps * self._period)
            regular = self._times[-1] + max(steps * self._period + CLOCK_GAIN * error,
                                            0.25 * self._period)
        self._stamp = stamp
        self._times.append(regular)
        self._positions.append(q)
        self._offsets.append(float(received) - self.origin - regular)

    def curve(self) -> StreamCurve | None:
        """The curve through the window, or None with fewer than three targets."""
        if len(self._times) < 3:
            return None
        return StreamCurve(np.array(self._times), np.array(self._positions))

    def period(self) -> float | None:
        """The period of the stream's regular clock [s], or None with fewer than two
        targets."""
        return self._period

    def receipt_offset(self) -> float:
        """The window's largest receipt - time [s]: a target of time s is received by
        s plus this (its jitter, a stall, the link from the device)."""
        return max(self._offsets)


def stream_motion(start: MotionState, curve: StreamCurve, begin: float, stop: float,
                  limits: MotionLimits, min_join: float = MIN_JOIN) -> tuple | None:
    """The motion from ``start``, the commanded state at stream time ``begin``, onto the
    curve and along its knots to its state at ``stop`` (a stop point), then the shortest
    stop on its last position; times from 0 at ``begin``. It joins the curve at its
    first knot MIN_JOIN or more after ``begin`` where it can: by the quintic (a start on
    the curve: the curve's own segment), else Ruckig's profile arriving on time, else
    at a later knot; a lag that comes down joins no sooner than ``min_join`` [s], so the
    catch-up is spread. The segments between knots are the curve's own quintics. (motion,
    when it is on the curve [s from ``begin``]), or None where the curve cannot be
    followed within the limits (or ``stop`` comes too soon)."""
    if stop - begin < min_join:
        return None
    knots = [k for k, t in enumerate(curve.times) if begin + min_join <= t < stop - KNOT_MERGE]
    at_stop = curve.state(stop)
    try:
        rest = joint_motion(at_stop, curve.positions[-1], limits)
    except TrajectoryError:
        return None
    for first in range(len(knots) + 1):      # a later knot: a longer, gentler join
        inside = knots[first:]
        t_join = curve.times[inside[0]] if inside else stop
        states = [curve.knot(k) for k in inside] + [at_stop]
        times = on_nanoseconds(np.array([curve.times[k] for k in inside] + [stop]) - t_join)
        along = Trajectory(times, np.array([s.position for s in states]),
                           np.array([s.velocity for s in states]),
                           np.array([s.acceleration for s in states]))
        if not keeps_limits(along, limits, ALONG_MARGIN):
            continue
        join = reach_state(start, states[0], t_join - begin, limits)
        if join is None or not keeps_limits(join, limits, ALONG_MARGIN + 0.01):
            continue
        motion = join.then(along) if len(along) > 1 else join
        return motion.then(rest), float(join.duration)
    return None


# [s] the next target's motion takes over this long before the running one would stop
PREDICTION_MARGIN = 0.005
# [s] the lag a stream starts with lies this far above what its first motion needs, so
# that the jitter of the next ones does not make it grow (a growing lag is a time warp)
LAG_HEADROOM = 0.01
# [s] a lag above what the stream needs plus twice the headroom comes down by this step, at
# most once per LAG_SHRINK_EVERY, each step a join that catches up along the curve: a
# stall, or a slow link that has recovered, raises the lag for a while, not for the
# rest of the stream
LAG_SHRINK_STEP = 0.002
LAG_SHRINK_EVERY = 100_000_000     # [ns]
# [s] the joins that bring the lag down, longest first: the catch-up spread over them
SHRINK_JOINS = (0.06, 0.04)
# [s] a motion along the curve takes over one controller tick (500 Hz) after it is
# planned: it repeats the running one there, so a late delivery changes nothing
CURVE_TAKEOVER = 0.002


@dataclass
class StreamPlan:
    """A motion for the latest target of a stream: its ``trajectory`` from ``takeover``
    [ns] on, the ``start`` it takes over from, the stream's ``lag`` [s], and whether it
    runs ``along`` the curve (else it catches up with it)."""

    trajectory: Trajectory
    takeover: int
    start: MotionState
    lag: float
    along: bool


def plan_on_stream(stream: TargetStream, state_at: Callable[[int], MotionState],
                   now: int, delivery: float, lead: float,
                   limits: MotionLimits) -> StreamPlan | None:
    """The motion for the stream's latest target, planned at ``now`` [ns], or None
    before the stream has a curve or where it cannot be followed (the caller stops on
    the target instead).

    The command stops at the curve's stop point unless the next target takes over
    first: that one is due a stream period after the latest, as late as the window's
    latest receipt, and reaches the controller ``delivery`` [s] after its receipt (the
    node's stamp-to-publish time and the link). The lag is what puts the stop point
    ``PREDICTION_MARGIN`` after that (the stream's first motion adds ``LAG_HEADROOM``);
    it grows at once, and comes down by LAG_SHRINK_STEP at most once per
    LAG_SHRINK_EVERY while it lies above what is needed. ``state_at(t)`` is the commanded
    state at clock time t [ns]. A motion along the curve after one along it (same lag)
    takes over a controller tick after ``now``, or where that one began to run along it:
    the two are the same from there, so a late delivery changes nothing. One that joins
    the curve takes over once delivered. One
    that cannot join it takes over after ``lead`` [s] and catches up with it, reaching
    the stop point's state moving (``follow_motion``).
    """
    curve = stream.curve()
    if curve is None or np.any(np.abs(curve.velocities) > limits.velocity) \
            or np.any(np.abs(curve.accelerations) > limits.acceleration):
        return None
    stop = curve.stop_point(limits)
    if stop is None:
        return None
    origin = int(stream.origin) * 1_000_000_000
    due = curve.times[-1] + stream.receipt_offset() + stream.period()
    need = due + delivery + PREDICTION_MARGIN - stop
    lag = need + LAG_HEADROOM if stream.lag is None else max(stream.lag, need)
    tick = now + int(round(CURVE_TAKEOVER * 1e9))
    joined = now + int(round(max(CURVE_TAKEOVER, delivery) * 1e9))

    def along_curve(lag, takeover, min_join=MIN_JOIN):
        start = state_at(takeover)
        found = stream_motion(start, curve, (takeover - origin) * 1e-9 - lag, stop, limits,
                              min_join)
        return start, found
    found = None
    if stream.lag is not None and lag == stream.lag and stream.lag_since is not None \
            and now - stream.lag_since >= LAG_SHRINK_EVERY \
            and need + 2 * LAG_HEADROOM < lag:
        lower = max(need + LAG_HEADROOM, lag - LAG_SHRINK_STEP)
        for min_join in SHRINK_JOINS:
            start, found = along_curve(lower, joined, min_join)
            if found is not None:
                lag, takeover = lower, joined
                break
    repeats = stream.along is not None and lag == stream.lag   # lag is settled here
    if found is None:
        # right after the running motion, when that one ran along the same curve; else
        # late enough to reach the controller before it diverges from the running motion
        takeover = max(tick, stream.along) if repeats else joined
        start, found = along_curve(lag, takeover)
    along = found is not None
    if along:
        motion, on_curve = found
    else:
        takeover = now + int(round(lead * 1e9))
        start = state_at(takeover)
        at_stop = curve.state(stop)
        arrival = max(0.0, stop + lag - (takeover - origin) * 1e-9)
        try:
            motion = follow_motion(start, curve.positions[-1], at_stop.velocity, limits,
                                   arrival, at_stop.acceleration)
        except TrajectoryError:
            return None
    if lag != stream.lag:
        stream.lag_since = now
    stream.lag = lag
    if not along:
        stream.along = None
    elif not repeats:        # the next motion repeats this one from where it joins
        stream.along = takeover + int(round(on_curve * 1e9))
    return StreamPlan(motion, takeover, start, lag, along)
