"""Joint trajectories: jerk-limited, time-optimal motion from any state (Ruckig), timing
along a joint-space path, and straight-line Cartesian interpolation. No ROS.

A ``Trajectory`` is a list of knots, each with positions, velocities and accelerations.
Between two knots it is the quintic through their (p, v, a), the spline that
joint_trajectory_controller fits through such points. Ruckig's profiles are cubic between
their phase boundaries, and a quintic through two points of a cubic is that cubic, so a
trajectory with knots at the phase boundaries carries a Ruckig profile exactly.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ruckig import ControlInterface, InputParameter, Result, Ruckig, RuckigError
from ruckig import Trajectory as RuckigTrajectory
from scipy.interpolate import CubicSpline

from ..model.transforms import matrix_to_quaternion, quaternion_to_matrix, slerp

_EPS = 1e-12
KNOT_MERGE = 1e-6   # [s] phase boundaries closer than this are one knot
# [s] longest segment between knots: a phase boundary moved onto a whole nanosecond
# bends the quintic across its segment by ~ jerk step x 0.5 ns x length^2 / 100.
MAX_SEGMENT = 0.05
# [s] segments shorter than this (Ruckig's short phases) are read inside by constant jerk
# from the knots' accelerations, not by the quintic: over a segment of length h the
# quintic turns the positions' float error into ~60 eps |p| / h^2 of acceleration, which
# at h ~ 1 us put a commanded state 5e-5 over the acceleration limit (found by
# test_fuzz), and the next motion started there. On a constant-jerk segment both are the
# same cubic.
TINY_SEGMENT = 1e-4
# A path is timed with this share of the acceleration and jerk limits: the controller's
# quintics between its samples are not in the bound.
PATH_MARGIN = 0.9


def on_nanoseconds(t):
    """Times rounded to whole nanoseconds. A JointTrajectory carries time_from_start in
    nanoseconds, so knots are placed there exactly: a state evaluated 0.5 ns off its
    stamped time would bend a microsecond-long segment of the controller's quintic."""
    return np.round(np.asarray(t, dtype=float) * 1e9) / 1e9


class TrajectoryError(ValueError):
    """Limits or states a motion cannot be computed from."""


@dataclass(frozen=True)
class MotionLimits:
    """Per-joint bounds on |velocity|, |acceleration| and |jerk|."""

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    @classmethod
    def of(cls, n: int, velocity, acceleration, jerk) -> MotionLimits:
        arrays = []
        for name, value in (("velocity", velocity), ("acceleration", acceleration),
                            ("jerk", jerk)):
            a = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
            if not (np.all(np.isfinite(a)) and np.all(a > 0)):
                raise TrajectoryError(f"max {name} must be finite and positive, got "
                                      f"{a.tolist()}")
            arrays.append(a)
        return cls(*arrays)


@dataclass(frozen=True)
class MotionState:
    """Joint positions, velocities and accelerations at one instant."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray

    @classmethod
    def at_rest(cls, q) -> MotionState:
        q = np.array(q, dtype=float).reshape(-1)
        return cls(q, np.zeros_like(q), np.zeros_like(q))

    @property
    def is_at_rest(self) -> bool:
        return not (np.any(self.velocity) or np.any(self.acceleration))


def _quintic_terms(h, p0, v0, a0, p1, v1, a1):
    """The quintic's coefficients of tau^3, tau^4 and tau^5."""
    x = p1 - p0 - v0 * h - 0.5 * a0 * h * h     # what the quintic terms must add at h
    y = v1 - v0 - a0 * h
    z = a1 - a0
    return ((10 * x - 4 * y * h + 0.5 * z * h * h) / h ** 3,
            (-15 * x + 7 * y * h - z * h * h) / h ** 4,
            (6 * x - 3 * y * h + 0.5 * z * h * h) / h ** 5)


def quintic(h, p0, v0, a0, p1, v1, a1, tau):
    """(p, v, a) at ``tau`` in [0, h] of the quintic through (p0, v0, a0) at 0 and
    (p1, v1, a1) at h, vectorised over joints: joint_trajectory_controller's spline."""
    c3, c4, c5 = _quintic_terms(h, p0, v0, a0, p1, v1, a1)
    p = p0 + tau * (v0 + tau * (0.5 * a0 + tau * (c3 + tau * (c4 + tau * c5))))
    v = v0 + tau * (a0 + tau * (3 * c3 + tau * (4 * c4 + tau * 5 * c5)))
    a = a0 + tau * (6 * c3 + tau * (12 * c4 + tau * 20 * c5))
    return p, v, a


@dataclass
class Trajectory:
    """Knots ``times`` (K,) from 0, ``positions``, ``velocities`` and ``accelerations``
    (K, n); a quintic between consecutive knots."""

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def __len__(self) -> int:
        return len(self.times)

    def at(self, t: float) -> MotionState:
        """The state at ``t`` (the first knot before 0, the last after the end)."""
        times = self.times
        if t <= times[0] or t >= times[-1]:
            k = 0 if t <= times[0] else -1
            return MotionState(self.positions[k].copy(), self.velocities[k].copy(),
                               self.accelerations[k].copy())
        k = int(np.searchsorted(times, t, side="right")) - 1
        h = times[k + 1] - times[k]
        if h < TINY_SEGMENT:
            tau = t - times[k]
            a0, v0 = self.accelerations[k], self.velocities[k]
            jerk = (self.accelerations[k + 1] - a0) / h
            return MotionState(self.positions[k] + tau * (v0 + tau * (a0 / 2 + tau * jerk / 6)),
                               v0 + tau * (a0 + tau * jerk / 2), a0 + tau * jerk)
        p, v, a = quintic(h, self.positions[k], self.velocities[k], self.accelerations[k],
                          self.positions[k + 1], self.velocities[k + 1],
                          self.accelerations[k + 1], t - times[k])
        return MotionState(p, v, a)

    def positions_at(self, times) -> np.ndarray:
        """``at(t).position`` for every t of ``times`` (m,), in one vectorised pass: (m, n)."""
        t = np.asarray(times, dtype=float)
        T = self.times
        if len(T) == 1:
            return np.repeat(self.positions[:1], len(t), axis=0)
        k = np.clip(np.searchsorted(T, t, side="right") - 1, 0, len(T) - 2)
        h = (T[k + 1] - T[k])[:, None]
        tau = np.clip(t - T[k], 0.0, None)[:, None]
        tau = np.minimum(tau, h)
        p0, v0, a0 = self.positions[k], self.velocities[k], self.accelerations[k]
        hs = np.where(h < TINY_SEGMENT, 1.0, h)        # tiny segments: constant jerk below
        p, _, _ = quintic(hs, p0, v0, a0, self.positions[k + 1], self.velocities[k + 1],
                          self.accelerations[k + 1], tau)
        tiny = (h < TINY_SEGMENT)[:, 0]
        if np.any(tiny):
            jerk = (self.accelerations[k + 1] - a0) / np.where(h > 0, h, 1.0)
            cubic = p0 + tau * (v0 + tau * (a0 / 2 + tau * jerk / 6))
            p[tiny] = cubic[tiny]
        p[t <= T[0]] = self.positions[0]
        p[t >= T[-1]] = self.positions[-1]
        return p

    def window(self, t0: float, t1: float) -> Trajectory:
        """The part from ``t0`` to ``t1`` (the knots inside, exact states at both ends),
        with time starting at 0."""
        inside = np.flatnonzero((self.times > t0 + KNOT_MERGE)
                                & (self.times < t1 - KNOT_MERGE))
        ends = [self.at(t0)] + ([self.at(t1)] if t1 > t0 + KNOT_MERGE else [])
        times = np.concatenate([[t0], self.times[inside], [t1][:len(ends) - 1]])

        def rows(field, values):
            return np.vstack([getattr(ends[0], field)[None, :], values[inside]]
                             + [getattr(e, field)[None, :] for e in ends[1:]])
        # the knots inside are taken as they are: the state at a knot is the knot
        return Trajectory(on_nanoseconds(times - t0), rows("position", self.positions),
                          rows("velocity", self.velocities),
                          rows("acceleration", self.accelerations))

    def then(self, other: Trajectory) -> Trajectory:
        """This trajectory followed by ``other``, whose first knot is this one's last."""
        return Trajectory(on_nanoseconds(np.concatenate([self.times,
                                                         self.duration + other.times[1:]])),
                          np.vstack([self.positions, other.positions[1:]]),
                          np.vstack([self.velocities, other.velocities[1:]]),
                          np.vstack([self.accelerations, other.accelerations[1:]]))

    def sampled(self, period: float) -> Trajectory:
        """The same motion with knots every ``period`` (and at the end)."""
        t = sample_times(self.duration, period)
        return _from_states(t, [self.at(float(x)) for x in t])


def _from_states(times, states) -> Trajectory:
    return Trajectory(np.asarray(times, dtype=float),
                      np.array([s.position for s in states]),
                      np.array([s.velocity for s in states]),
                      np.array([s.acceleration for s in states]))


def _still(q) -> Trajectory:
    q = np.asarray(q, dtype=float).reshape(1, -1)
    return Trajectory(np.zeros(1), q.copy(), np.zeros_like(q), np.zeros_like(q))


def sample_times(duration: float, sample_period: float) -> np.ndarray:
    """0, dt, 2 dt, ... and ``duration`` itself, strictly increasing. A regular sample
    closer than dt/1000 to the end is left out so the last interval never degenerates;
    that interval is then at most 1.001 dt."""
    if not (np.isfinite(sample_period) and sample_period > 0):
        raise TrajectoryError(f"sample_period must be positive, got {sample_period}")
    if duration <= 0:
        return np.zeros(1)
    k = int(np.floor(duration / sample_period))
    t = on_nanoseconds(np.arange(k + 1) * sample_period)
    t = t[(t < duration - 1e-3 * sample_period) | (t == 0.0)]
    return np.append(t, duration)


def _ruckig(start: MotionState, limits: MotionLimits, goal=None,
            minimum_duration: float | None = None, goal_velocity=None,
            goal_acceleration=None) -> RuckigTrajectory:
    """Ruckig's time-optimal, jerk-limited, synchronised motion from ``start`` to ``goal``
    at rest, or moving at ``goal_velocity`` and ``goal_acceleration`` (``goal`` None: to
    rest wherever the stop ends, Ruckig's velocity interface)."""
    n = start.position.size
    inp = InputParameter(n)
    inp.current_position = start.position.tolist()
    inp.current_velocity = start.velocity.tolist()
    inp.current_acceleration = start.acceleration.tolist()
    if goal is None:
        inp.control_interface = ControlInterface.Velocity
        inp.target_position = start.position.tolist()
    else:
        inp.target_position = np.asarray(goal, dtype=float).tolist()
    inp.target_velocity = ([0.0] * n if goal_velocity is None
                           else np.asarray(goal_velocity, dtype=float).tolist())
    inp.target_acceleration = ([0.0] * n if goal_acceleration is None
                               else np.asarray(goal_acceleration, dtype=float).tolist())
    inp.max_velocity = limits.velocity.tolist()
    inp.max_acceleration = limits.acceleration.tolist()
    inp.max_jerk = limits.jerk.tolist()
    if minimum_duration:
        inp.minimum_duration = float(minimum_duration)
    out = RuckigTrajectory(n)
    try:
        result = Ruckig(n).calculate(inp, out)
    except RuckigError as exc:
        raise TrajectoryError(f"Ruckig found no motion: {str(exc).strip().splitlines()[0]}") \
            from None
    if result not in (Result.Working, Result.Finished):
        raise TrajectoryError(f"Ruckig found no motion ({result.name}) from "
                              f"{start.position.tolist()} to {goal}")
    return out


def _phase_boundaries(traj: RuckigTrajectory, n: int) -> np.ndarray:
    """Every joint's phase boundaries (brake, the seven jerk phases, accel), merged."""
    times = [0.0, traj.duration]
    for d in range(n):
        profile = traj.profiles[0][d]
        t = 0.0
        for part in (profile.brake.t if profile.brake.duration > 0 else [], profile.t,
                     profile.accel.t if profile.accel.duration > 0 else []):
            for dt in part:
                t += dt
                times.append(t)
    end = float(on_nanoseconds(traj.duration))
    times = np.clip(on_nanoseconds(np.sort(times)), 0.0, end)
    keep = np.concatenate([[True], np.diff(times) > KNOT_MERGE])
    times = times[keep]
    if end - times[-1] > KNOT_MERGE:
        times = np.append(times, end)
    times[-1] = end
    # split long segments evenly
    parts = np.maximum(1, np.ceil(np.diff(times) / MAX_SEGMENT).astype(int))
    if np.any(parts > 1):
        times = np.concatenate([np.linspace(a, b, k, endpoint=False)
                                for a, b, k in zip(times[:-1], times[1:], parts,
                                                   strict=False)] + [[end]])
        times = on_nanoseconds(times)
    return times


def _knots(traj: RuckigTrajectory, times: np.ndarray) -> Trajectory:
    states = [traj.at_time(float(t)) for t in times]
    return Trajectory(np.asarray(times, dtype=float), np.array([s[0] for s in states]),
                      np.array([s[1] for s in states]), np.array([s[2] for s in states]))


def joint_motion(start: MotionState, goal, limits: MotionLimits,
                 minimum_duration: float | None = None) -> Trajectory:
    """Time-optimal, jerk-limited motion from ``start`` (any state) to ``goal`` at rest,
    every joint synchronised to the same end, knots at the phase boundaries. It ends at
    rest where Ruckig ends, within its float error (~1e-9) of ``goal``: moving the last
    knot onto ``goal`` would bend a short last segment into a jerk spike."""
    goal = np.asarray(goal, dtype=float).reshape(-1)
    n = goal.size
    if start.position.shape != goal.shape:
        raise TrajectoryError(f"start has {start.position.size} joints, goal {n}")
    if not (np.all(np.isfinite(start.position)) and np.all(np.isfinite(start.velocity))
            and np.all(np.isfinite(start.acceleration)) and np.all(np.isfinite(goal))):
        raise TrajectoryError("start and goal must be finite")
    if start.is_at_rest and np.array_equal(start.position, goal):
        return _still(goal)
    traj = _ruckig(start, limits, goal, minimum_duration)
    out = _knots(traj, _phase_boundaries(traj, n))
    out.velocities[-1] = 0.0
    out.accelerations[-1] = 0.0
    return out


def follow_motion(start: MotionState, goal, goal_velocity, limits: MotionLimits,
                  arrival: float | None = None, goal_acceleration=None) -> Trajectory:
    """Motion from ``start`` that ends at rest on ``goal`` without stopping on the way
    while a stream of goals moves on: it passes the point where the shortest stop onto
    ``goal`` begins moving at ``goal_velocity`` and ``goal_acceleration`` (the stream's),
    at ``arrival`` [s] or as soon after as the limits allow, then stops there. A newer
    goal that takes over before ``arrival`` finds the motion still moving with the
    stream. The approach is the controller's quintic where it keeps the limits, else
    Ruckig's profile to that moving state; the stop is Ruckig's velocity interface.
    ``goal_velocity`` and ``goal_acceleration`` within the limits; zero velocity:
    ``joint_motion``."""
    goal = np.asarray(goal, dtype=float).reshape(-1)
    v = np.asarray(goal_velocity, dtype=float).reshape(-1)
    acc = (np.zeros_like(v) if goal_acceleration is None
           else np.asarray(goal_acceleration, dtype=float).reshape(-1))
    if v.shape != goal.shape or acc.shape != goal.shape or not (
            np.all(np.isfinite(v)) and np.all(np.isfinite(acc))):
        raise TrajectoryError("goal_velocity and goal_acceleration must be finite, one "
                              "per joint")
    if np.any(np.abs(v) > limits.velocity) or np.any(np.abs(acc) > limits.acceleration):
        raise TrajectoryError(f"goal_velocity {v.tolist()} or goal_acceleration "
                              f"{acc.tolist()} exceeds the limits")
    if not np.any(v):
        return joint_motion(start, goal, limits, arrival)
    if not (np.all(np.isfinite(start.position)) and np.all(np.isfinite(start.velocity))
            and np.all(np.isfinite(start.acceleration)) and np.all(np.isfinite(goal))):
        raise TrajectoryError("start and goal must be finite")
    stop = brake_motion(MotionState(np.zeros_like(v), v, acc), limits)
    brake_at = goal - stop.positions[-1]
    approach = _approach(start, MotionState(brake_at, v, acc), arrival, limits)
    stop.positions += brake_at
    return approach.then(stop)


# [s] an approach at least this long is the controller's own quintic where it keeps
# the limits; shorter ones are Ruckig's time-optimal profile
MIN_APPROACH = 0.004
# An approach keeps this share of each limit: the quintic's extremes are found on a
# sampling of it, and the controller's quintics through Ruckig's knots (on whole
# nanoseconds) exceed its profile by up to ~1.2 % per control tick.
QUINTIC_MARGIN = 0.95


def reach_state(start: MotionState, goal: MotionState, duration: float,
                limits: MotionLimits) -> Trajectory | None:
    """A motion from ``start`` that is in the state ``goal`` (moving) after exactly
    ``duration`` [s]: the quintic where it keeps QUINTIC_MARGIN of the limits, else
    Ruckig's profile of that duration within them; None where neither arrives on time."""
    if duration < MIN_APPROACH:
        return None
    try:
        out = _approach(start, goal, duration, limits)
    except TrajectoryError:
        return None
    if abs(out.duration - duration) > KNOT_MERGE:
        return None
    out.times[-1] = on_nanoseconds(duration)
    return out


def _approach(start: MotionState, goal: MotionState, duration: float | None,
              limits: MotionLimits) -> Trajectory:
    """From ``start`` to the moving state ``goal``: the quintic over ``duration`` where
    that is at least MIN_APPROACH and keeps QUINTIC_MARGIN of the limits, else Ruckig's
    profile within that share, ``duration`` long or as short after it as the limits
    allow; its last knot is ``goal`` exactly. Raises TrajectoryError."""
    if duration is not None and duration >= MIN_APPROACH:
        way = _quintic_approach(start, goal.position, goal.velocity, goal.acceleration,
                                duration, limits)
        if way is not None:
            return way
    traj = _ruckig(start, _scaled(limits, QUINTIC_MARGIN), goal.position, duration,
                   goal_velocity=goal.velocity, goal_acceleration=goal.acceleration)
    out = _knots(traj, _phase_boundaries(traj, goal.position.size))
    out.positions[-1], out.velocities[-1], out.accelerations[-1] = (
        goal.position, goal.velocity, goal.acceleration)
    return out


def _scaled(limits: MotionLimits, share: float) -> MotionLimits:
    return MotionLimits(limits.velocity * share, limits.acceleration * share,
                        limits.jerk * share)


def _quintic_approach(start: MotionState, position, velocity, acceleration,
                      duration: float, limits: MotionLimits) -> Trajectory | None:
    """The quintic from ``start`` to (``position``, ``velocity``, ``acceleration``)
    over ``duration``: the smoothest way there, with no jerk-limit pulses (Ruckig's
    time-optimal profiles correct even a tiny difference with a pulse at the full jerk
    limit). Knots at most MAX_SEGMENT apart on it, so the controller's quintics between
    them are the same curve. None where it would exceed QUINTIC_MARGIN of a limit."""
    h = float(on_nanoseconds(duration))
    p0, v0, a0 = start.position, start.velocity, start.acceleration
    times = on_nanoseconds(np.linspace(0.0, h, int(np.ceil(h / MAX_SEGMENT)) + 1))
    states = [MotionState(*quintic(h, p0, v0, a0, position, velocity, acceleration, t))
              for t in times]
    out = _from_states(times, states)
    out.positions[0], out.velocities[0], out.accelerations[0] = p0, v0, a0
    return out if keeps_limits(out, limits, QUINTIC_MARGIN) else None


def keeps_limits(trajectory: Trajectory, limits: MotionLimits, share: float = 1.0,
                 samples: int = 33) -> bool:
    """Every segment's quintic (the controller's spline) keeps ``share`` of each limit on
    |velocity|, |acceleration| and |jerk|, on ``samples`` points per segment; segments
    under TINY_SEGMENT by their constant jerk (as ``Trajectory.at`` reads them)."""
    T = trajectory.times
    if len(T) < 2:
        return True
    P, V, A = trajectory.positions, trajectory.velocities, trajectory.accelerations
    if not (np.all(np.abs(V) <= share * limits.velocity)
            and np.all(np.abs(A) <= share * limits.acceleration)):
        return False
    h = np.diff(T)
    tiny = h < TINY_SEGMENT
    if np.any(tiny):
        jerk = np.abs(A[1:][tiny] - A[:-1][tiny]) / np.maximum(h[tiny], 1e-15)[:, None]
        if np.any(jerk > share * limits.jerk):
            return False
    k = np.flatnonzero(~tiny)
    return _segments_keep(h[k][:, None, None], P[k], V[k], A[k], P[k + 1], V[k + 1],
                          A[k + 1], limits, share, samples)


def _segments_keep(h, p0, v0, a0, p1, v1, a1, limits, share, samples) -> bool:
    """keeps_limits on the quintics through (p0, v0, a0) and (p1, v1, a1) over h
    (segments, 1, 1)."""
    c3, c4, c5 = _quintic_terms(h[:, :, 0], p0, v0, a0, p1, v1, a1)
    c3, c4, c5 = c3[:, None, :], c4[:, None, :], c5[:, None, :]
    tau = np.linspace(0.0, 1.0, samples)[None, :, None] * h
    v0, a0 = v0[:, None, :], a0[:, None, :]
    v = v0 + tau * (a0 + tau * (3 * c3 + tau * (4 * c4 + tau * 5 * c5)))
    a = a0 + tau * (6 * c3 + tau * (12 * c4 + tau * 20 * c5))
    j = 6 * c3 + tau * (24 * c4 + tau * 60 * c5)
    return bool(np.all(np.abs(v) <= share * limits.velocity)
                and np.all(np.abs(a) <= share * limits.acceleration)
                and np.all(np.abs(j) <= share * limits.jerk))


def stop_displacement(velocity, acceleration, limits: MotionLimits) -> np.ndarray:
    """How far each joint moves in the shortest jerk-limited stop from ``velocity`` and
    ``acceleration`` (``brake_motion``'s end, without its knots)."""
    v = np.asarray(velocity, dtype=float)
    z = np.zeros_like(v)
    if not (np.any(v) or np.any(acceleration)):
        return z
    traj = _ruckig(MotionState(z, v, np.asarray(acceleration, dtype=float)), limits)
    return np.asarray(traj.at_time(traj.duration)[0], dtype=float)


def brake_motion(start: MotionState, limits: MotionLimits) -> Trajectory:
    """The shortest jerk-limited stop from ``start``, to rest wherever that is."""
    if start.is_at_rest:
        return _still(start.position)
    traj = _ruckig(start, limits)
    out = _knots(traj, _phase_boundaries(traj, start.position.size))
    out.velocities[-1] = 0.0
    out.accelerations[-1] = 0.0
    return out


def path_motion(waypoints, limits: MotionLimits, sample_period: float = 0.01) -> Trajectory:
    """Timing along the joint-space path through ``waypoints`` (M, n), M >= 2, from rest
    to rest without stopping at the inner waypoints.

    The path q(s) is the C2 cubic spline through the waypoints, s their cumulative
    largest joint step. The path speed, acceleration and jerk (ds/dt and its next two
    derivatives) are bounded so that every joint keeps its limits by the chain rule,
    with the spline's largest |q_s|, |q_ss| and |q_sss| over the path:
      dq/dt = q_s s1,  d2q/dt2 = q_ss s1^2 + q_s s2,  d3q/dt3 = q_sss s1^3 + 3 q_ss s1 s2 + q_s s3.
    s(t) is one Ruckig profile within those bounds. The knots are its phase boundaries,
    the instants it passes the waypoints (where q_sss steps) and samples every
    ``sample_period``; between knots the motion is smooth, so the controller's quintics
    through the knots follow it closely.
    """
    W = np.asarray(waypoints, dtype=float)
    if W.ndim != 2 or W.shape[0] < 2:
        raise TrajectoryError("waypoints must be an (M, n) array with M >= 2")
    if not np.all(np.isfinite(W)):
        raise TrajectoryError("waypoints must be finite")
    last = W[-1].copy()
    step = np.max(np.abs(np.diff(W, axis=0)), axis=1)
    keep = step > _EPS
    if not np.any(keep):
        return _still(last)
    # Drop repeated waypoints: they carry no motion and would divide by zero.
    W = np.vstack([W[:1], W[1:][keep]])
    knots = np.concatenate([[0.0], np.cumsum(step[keep])])
    spline = CubicSpline(knots, W, axis=0) if len(W) > 2 else None
    if spline is None:   # one straight segment
        qs = np.abs(W[1] - W[0]) / knots[-1]
        qss = qsss = np.zeros_like(qs)
    else:
        # q_sss is constant on each piece and q_ss linear, so their largest values are
        # exact at the pieces' ends; |q_s| from a dense sampling.
        dense = np.linspace(0.0, knots[-1], 20 * len(W) + 1)
        qs = np.max(np.abs(spline(np.concatenate([dense, knots]), 1)), axis=0)
        qss = np.max(np.abs(spline(knots, 2)), axis=0)
        qsss = np.max(np.abs(6.0 * spline.c[0]), axis=0)
    moving = qs > _EPS
    v_s = float(np.min(limits.velocity[moving] / qs[moving]))
    for _ in range(60):   # slow down until the curvature terms leave room to accelerate
        room_a = limits.acceleration - qss * v_s ** 2
        a_s = PATH_MARGIN * float(np.min(room_a[moving] / qs[moving]))
        room_j = limits.jerk - qsss * v_s ** 3 - 3 * qss * v_s * a_s
        j_s = PATH_MARGIN * float(np.min(room_j[moving] / qs[moving]))
        if a_s > 0 and j_s > 0:
            break
        v_s *= 0.7
    else:
        raise TrajectoryError("the path is too curved to time within the limits")
    path = _ruckig(MotionState.at_rest([0.0]), MotionLimits.of(1, v_s, a_s, j_s),
                   [knots[-1]])
    end = float(on_nanoseconds(path.duration))
    crossings = [path.get_first_time_at_position(0, float(x)) for x in knots[1:-1]]
    times = np.sort(np.concatenate([_phase_boundaries(path, 1),
                                    sample_times(end, sample_period),
                                    on_nanoseconds([t for t in crossings if t is not None])]))
    times = times[np.concatenate([[True], np.diff(times) > KNOT_MERGE])]
    times[-1] = end
    s, s1, s2 = (np.array(x)[:, 0]
                 for x in zip(*(path.at_time(float(x)) for x in times), strict=False))
    if spline is None:
        d = (W[1] - W[0]) / knots[-1]
        pos, vel, acc = W[0] + np.outer(s, d), np.outer(s1, d), np.outer(s2, d)
    else:
        d1 = spline(s, 1)
        pos = spline(s)
        vel = d1 * s1[:, None]
        acc = spline(s, 2) * (s1 ** 2)[:, None] + d1 * s2[:, None]
    pos[0] = W[0]
    pos[-1] = last
    vel[-1] = 0.0
    acc[-1] = 0.0
    return Trajectory(times, pos, vel, acc)


# -- Cartesian interpolation ---------------------------------------------------------------

def pose_distance(T0, T1):
    """(translation distance, rotation angle in rad) between two 4x4 poses."""
    dp = float(np.linalg.norm(np.asarray(T1)[:3, 3] - np.asarray(T0)[:3, 3]))
    R = np.asarray(T0)[:3, :3].T @ np.asarray(T1)[:3, :3]
    c = np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0)
    return dp, float(np.arccos(c))


def interpolate_pose(T0, T1, u):
    """The pose a fraction ``u`` of the way from T0 to T1: position lerp, rotation slerp."""
    T0 = np.asarray(T0, dtype=float)
    T1 = np.asarray(T1, dtype=float)
    T = np.eye(4)
    T[:3, 3] = (1.0 - u) * T0[:3, 3] + u * T1[:3, 3]
    q = slerp(matrix_to_quaternion(T0[:3, :3]), matrix_to_quaternion(T1[:3, :3]), u)
    T[:3, :3] = quaternion_to_matrix(q)
    return T


def cartesian_waypoints(T0, T1, max_step, max_angle_step, max_waypoints=1000):
    """Poses along the straight line from T0 to T1 (T0 excluded, T1 included, exactly),
    spaced at most ``max_step`` in translation and ``max_angle_step`` in rotation."""
    if not (max_step > 0 and max_angle_step > 0):
        raise ValueError("max_step and max_angle_step must be positive")
    dp, dr = pose_distance(T0, T1)
    count = int(max(1, np.ceil(dp / max_step), np.ceil(dr / max_angle_step)))
    if count > max_waypoints:
        raise ValueError(f"the straight line needs {count} waypoints, more than "
                         f"{max_waypoints}")
    poses = [interpolate_pose(T0, T1, k / count) for k in range(1, count)]
    poses.append(np.array(T1, dtype=float))
    return poses
