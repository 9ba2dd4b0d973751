"""Following a target stream, without ROS: the stream's velocity fit, the latency
allowance, and the tracking motion (smooth, within the limits, at rest on the newest
target), executed by the controller model over a whole stream with delivery delays."""
import numpy as np
import pytest

from ros2_residual_ik.motion.jtc_model import (
    JointTrajectoryControllerModel,
    Message,
    TrajectoryRejected,
)
from ros2_residual_ik.motion.planning import CommandTimeline
from ros2_residual_ik.motion.streaming import (
    LateDelivery,
    LatencyAllowance,
    TargetStream,
    tracking_motion,
)
from ros2_residual_ik.motion.trajectory import MotionLimits, MotionState, joint_motion


def test_the_stream_velocity_is_the_line_through_the_samples():
    stream = TargetStream(window=5)
    v = np.array([0.3, -0.2])
    for k in range(8):
        stream.add(0.02 * k, np.array([1.0, 2.0]) + v * 0.02 * k)
    q, fitted = stream.estimate()
    assert np.allclose(fitted, v) and np.allclose(q, [1.0, 2.0] + v * 0.14)


def test_a_held_stream_has_velocity_zero_exactly_and_an_old_one_is_forgotten():
    stream = TargetStream(window=3, max_age=0.1)
    for k in range(3):
        stream.add(0.02 * k, np.array([0.5 + 0.01 * k]))
    for k in range(3, 6):
        stream.add(0.02 * k, np.array([0.7]))
    assert np.array_equal(stream.estimate()[1], [0.0])
    stream.add(0.2, np.array([0.9]))          # after a pause: one recent sample
    stream.add(1.0, np.array([1.0]))
    assert np.array_equal(stream.estimate()[1], [0.0])


def test_the_lead_covers_the_largest_recent_delays_within_its_range():
    lead = LatencyAllowance(0.02, 0.15, margin=0.005, span=5.0, late_span=30.0)
    assert lead.lead(1.0) == pytest.approx(0.02)      # nothing measured: the least
    lead.own.add(1.0, 0.004)
    lead.link.add(1.0, 0.061)
    assert lead.lead(1.0) == pytest.approx(0.07)
    lead.link.add(2.0, 0.5)                           # never beyond the maximum
    assert lead.lead(2.0) == 0.15
    assert lead.lead(7.5) == pytest.approx(0.02)      # older than the span: forgotten
    lead.late.add(8.0, 0.08)                          # found late: kept longer
    assert lead.lead(20.0) == pytest.approx(0.085)


def test_a_message_executed_after_its_takeover_is_found_late():
    """The controller still on the previous motion past the newest one's takeover: the
    newest arrived late, by at least the time since its stamp."""
    from ros2_residual_ik.motion.streaming import LateDelivery
    from ros2_residual_ik.motion.trajectory import joint_motion
    limits = limits3()
    first = joint_motion(MotionState.at_rest(np.zeros(3)), np.full(3, 0.2), limits)
    timeline = CommandTimeline()
    timeline.sent(0, first)
    now, takeover = 100_000_000, 120_000_000
    ref = timeline.state_at(takeover)
    second = timeline.prefix(now, takeover, ref).then(
        joint_motion(ref, np.full(3, -0.1), limits))
    late = LateDelivery()
    late.sent(0, 0, first)
    late.sent(now, takeover, second)
    t = 150_000_000                                  # 30 ms past the takeover
    on_first = first.at(t * 1e-9).position
    on_second = second.at((t - now) * 1e-9).position
    assert late.lateness(t, on_first) == pytest.approx(0.05)
    assert late.lateness(t, on_second) is None       # it arrived in time
    assert late.lateness(110_000_000, on_first) is None   # before the takeover: alike


def limits3():
    return MotionLimits.of(3, np.full(3, 2.0), np.full(3, 10.0), np.full(3, 5000.0))


def test_a_tracking_motion_arrives_moving_and_ends_at_rest_on_the_target():
    limits = limits3()
    start = MotionState(np.zeros(3), np.full(3, 0.1), np.zeros(3))
    aim, v, rest = np.full(3, 0.004), np.full(3, 0.1), np.full(3, 0.003)
    traj = tracking_motion(start, aim, v, rest, 0.03, limits)
    mid = traj.at(0.03)
    assert np.allclose(mid.position, aim) and np.allclose(mid.velocity, v)
    end = traj.at(traj.duration)
    assert np.allclose(end.position, rest, atol=1e-9) and np.allclose(end.velocity, 0)
    assert np.allclose(end.acceleration, 0)


def test_a_tracking_quintic_beyond_the_limits_becomes_ruckig_s_motion():
    limits = limits3()
    start = MotionState.at_rest(np.zeros(3))
    far = np.full(3, 0.5)                   # 0.5 rad in 30 ms: far beyond 10 rad/s^2
    traj = tracking_motion(start, far, np.full(3, 0.1), far, 0.03, limits)
    t = np.linspace(0, traj.duration, 4000)
    a = np.array([traj.at(x).acceleration for x in t])
    assert np.max(np.abs(a)) <= 10.0 * (1 + 1e-6)
    assert traj.duration > 0.03               # the quintic could not do it in 30 ms


def to_rest(ref, aim, v, q, duration, limits):
    """Each target planned as a motion to rest on it (the node before prediction)."""
    return joint_motion(ref, q, limits)


def executed(robot_n, rate, delay, seconds=3.0, lead_range=(0.02, 0.15), seed=3,
             plan=tracking_motion, both_ways=True):
    """A stream of joint targets on a sine (the joints of a moving target) followed by
    tracking motions, delivered with a uniform delay in [0, delay] (order kept) to the
    controller model at 500 Hz; (commanded states, rejected, limits)."""
    rng = np.random.default_rng(seed)
    limits = MotionLimits.of(robot_n, np.full(robot_n, 2.0), np.full(robot_n, 10.0),
                             np.full(robot_n, 1000.0))
    names = [f"j{i}" for i in range(robot_n)]
    jtc = JointTrajectoryControllerModel(names, np.zeros(robot_n))
    timeline, stream = CommandTimeline(), TargetStream(window=5)
    allowance = LatencyAllowance(*lead_range)
    late = LateDelivery()
    tick, period, t0 = 2_000_000, int(1e9 / rate), 10**12
    inbox, last, states = [], 0, []
    next_target = t0 + 1_000_000_000          # joint_states flow for 1 s before the stream
    for now in range(t0, t0 + int((seconds + 2.0) * 1e9), tick):
        while inbox and inbox[0][0] <= now:
            try:
                jtc.receive(inbox.pop(0)[1], now)
            except TrajectoryRejected:
                pass
        states.append(jtc.update(now))
        t = (now - t0) * 1e-9
        if (now - t0) % 10_000_000 == 0:           # joint_states at 100 Hz
            if both_ways:       # the link delays them too: their stamps show it
                allowance.link.add(t, rng.uniform(0.0, delay))
            found = late.lateness(now, states[-1].position)
            if found is not None:
                allowance.late.add(t, found + 0.01)
        if now >= next_target and now < t0 + int((seconds + 1.0) * 1e9):
            q = 0.05 * np.sin(2 * np.pi * 0.5 * t + np.arange(robot_n))
            stream.add(t, q)
            lead = allowance.lead(t)
            takeover = now + int(lead * 1e9)
            ref = timeline.state_at(takeover) if timeline.running(now) \
                else MotionState.at_rest(np.zeros(robot_n))
            q_fit, v = stream.estimate()
            aim = q_fit + v * (lead - lead_range[0])
            traj = timeline.prefix(now, takeover, ref).then(
                plan(ref, aim, v, q, 0.03, limits))
            traj = traj.lasting(lead_range[1] + 0.05)
            timeline.sent(now, traj)
            late.sent(now, takeover, traj)
            msg = Message(names, now, np.round(traj.times * 1e9).astype(np.int64),
                          traj.positions, traj.velocities, traj.accelerations)
            arrive = max(last, now + int(rng.uniform(0.0, delay) * 1e9))
            last = arrive
            inbox.append((arrive, msg))
            next_target += period
    return states, jtc.rejected, limits


@pytest.mark.parametrize("delay", [0.0, 0.05, 0.1])
@pytest.mark.parametrize("rate", [50, 100])
def test_a_delayed_stream_executes_within_the_limits_with_no_rejection(rate, delay):
    states, rejected, limits = executed(3, rate, delay)
    a = np.array([s.acceleration for s in states])
    v = np.array([s.velocity for s in states])
    jerk = np.abs(np.diff(a, axis=0)) / 0.002
    assert rejected == 0
    assert np.max(np.abs(v) / limits.velocity) <= 1.0 + 1e-6
    assert np.max(np.abs(a) / limits.acceleration) <= 1.0 + 1e-6
    assert np.max(jerk / limits.jerk) <= 1.0 + 1e-3


def test_the_stream_is_tracked_smoothly_not_bang_bang():
    """The moving part needs a small share of the acceleration limit: the tracking
    motion uses at most 0.2 of it, and a third of what planning to rest on every target
    uses (which accelerates and brakes within each target period)."""
    def steady_peak(plan):
        states, _, limits = executed(3, 50, 0.0, plan=plan)
        a = np.array([s.acceleration for s in states])[750:1900]     # 0.5 s to 2.8 s in
        return np.max(np.abs(a) / limits.acceleration)
    tracking, rest = steady_peak(tracking_motion), steady_peak(to_rest)
    assert tracking <= 0.2, tracking
    assert tracking <= rest / 3, (tracking, rest)
