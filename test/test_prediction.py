"""Teleop prediction without ROS: the stream's curve, its stop point and regular clock, and
a stream of targets followed through the joint_trajectory_controller model with a link
that delivers every message late, in both bridge modes."""
import numpy as np
import pytest

from bench.common import circle, home
from ros2_residual_ik import load_robot
from ros2_residual_ik.ik.solver import Solver
from ros2_residual_ik.model.config import find_robot_config
from ros2_residual_ik.motion.jtc_model import JointTrajectoryControllerModel, Message
from ros2_residual_ik.motion.planning import CommandTimeline, PlanningSettings, motion_limits
from ros2_residual_ik.motion.prediction import (
    LAG_HEADROOM,
    StreamCurve,
    TargetStream,
    plan_on_stream,
    stream_motion,
)
from ros2_residual_ik.motion.trajectory import (
    MotionLimits,
    MotionState,
    joint_motion,
    stop_displacement,
)

MS = 1_000_000
LIMITS = MotionLimits.of(2, 2.0, 10.0, 500.0)


def path(t):
    """A smooth two-joint path and its derivatives."""
    t = np.asarray(t, dtype=float)
    p = np.stack([0.3 * np.sin(2.0 * t), 0.1 * t + 0.05 * t ** 2], axis=-1)
    v = np.stack([0.6 * np.cos(2.0 * t), 0.1 + 0.1 * t], axis=-1)
    a = np.stack([-1.2 * np.sin(2.0 * t), 0.1 + 0.0 * t], axis=-1)
    return p, v, a


def test_the_curve_passes_every_target_with_the_paths_velocity_and_acceleration():
    times = np.arange(6) * 0.02
    P, V, A = path(times)
    curve = StreamCurve(times, P)
    assert np.allclose(curve.positions, P)
    # interior knots: the parabola through the neighbours, exact to O(h^2)
    assert np.allclose(curve.velocities[1:-1], V[1:-1], atol=2e-4)
    assert np.allclose(curve.accelerations[1:-1], A[1:-1], atol=2e-2)
    for k in range(1, 5):      # continuous across each knot
        left, right = curve.state(times[k] - 1e-9), curve.state(times[k] + 1e-9)
        assert np.allclose(left.position, right.position, atol=1e-9)
        assert np.allclose(left.velocity, right.velocity, atol=1e-6)
        assert np.allclose(left.acceleration, right.acceleration, atol=1e-3)


def test_a_stop_from_the_stop_point_does_not_pass_the_last_target_and_one_later_does():
    times = np.arange(6) * 0.02
    curve = StreamCurve(times, path(times)[0])
    stop = curve.stop_point(LIMITS)
    assert times[0] < stop < times[-1]

    def past(s):
        st = curve.state(s)
        landing = st.position + stop_displacement(st.velocity, st.acceleration, LIMITS)
        return float((landing - curve.positions[-1]) @ st.velocity)
    assert past(stop) <= 0.0
    assert past(stop + 1e-3) > 0.0


def test_the_regular_clock_takes_out_stamp_jitter_and_a_gap_starts_a_new_stream():
    rng = np.random.default_rng(0)
    stream = TargetStream(window=6)
    t0 = 1_797_000_000.0
    for k in range(40):
        stamp = t0 + 0.02 * k + rng.uniform(0.0, 0.005)    # a publisher that stamps late
        stream.add(stamp, [0.01 * k], stamp + 0.001)
    spacing = np.diff(np.array(stream._times))
    assert np.all(np.abs(spacing - 0.02) < 0.0006), spacing
    assert stream.period() is not None
    stream.add(t0 + 0.02 * 40 + 1.0, [0.0], t0 + 2.0)          # after a pause
    assert len(stream) == 1
    stream.add(t0 + 0.5, [0.0], t0 + 2.01)                       # older than the last
    assert len(stream) == 1


def test_a_stream_too_fast_for_the_limits_is_not_followed():
    stream = TargetStream()
    for k in range(5):
        stream.add(100.0 + 0.02 * k, [0.5 * k, 0.0], 100.0 + 0.02 * k)   # 25 rad/s
    start = MotionState.at_rest([0.0, 0.0])
    assert plan_on_stream(stream, lambda t: start, int(100.1e9), 0.002, 0.02,
                          LIMITS) is None


def test_the_motion_along_the_curve_is_the_curve_itself():
    times = np.arange(6) * 0.02
    curve = StreamCurve(times, path(times)[0])
    begin, stop = 0.031, curve.stop_point(LIMITS)
    found = stream_motion(curve.state(begin), curve, begin, stop, LIMITS)
    assert found is not None
    motion, on_curve = found
    assert 0.0 < on_curve <= stop - begin
    for s in np.linspace(begin, stop, 20):
        assert np.allclose(motion.at(s - begin).position, curve.state(s).position,
                           atol=1e-9)
    assert np.allclose(motion.positions[-1], curve.positions[-1], atol=1e-8)
    assert np.all(motion.velocities[-1] == 0.0)


# -- a stream through the controller model --------------------------------------------------

def follow_circle(robot_name, rate, delay_max, from_desired, prediction=True, seconds=3.0,
                  seed=1, estimate=None, lags=None):
    """The node's teleop rule (plan_on_stream, else a stop on the target) on a circle at
    ``rate`` Hz, each message delivered a uniform [0, delay_max] s late (order kept),
    executed by the JTC model at 500 Hz; then the stream stops. ``estimate(k)``: the
    delivery estimate [s] at target k (default the delay plus 5 ms); ``lags`` gets
    (k, the stream's lag). (robot, commanded states per tick, tick times [ns], targets
    sent (time [ns], tip), rejected)."""
    robot = load_robot(find_robot_config(robot_name))
    solver = Solver(robot)
    limits = motion_limits(robot, PlanningSettings())
    q0 = home(robot)
    T0 = robot.fk(q0)
    rng = np.random.default_rng(seed)
    timeline, stream = CommandTimeline(), TargetStream()
    period = int(round(1e9 / rate))
    t0 = 1_797_000_000 * 1_000_000_000
    if estimate is None:                  # what the node estimates (own delay + link)
        def estimate(k):
            return delay_max + 0.005
    inbox, sent, last = [], [], 0

    def state_at(t):
        return MotionState.at_rest(q0) if timeline.trajectory is None \
            else timeline.state_at(t)
    for k in range(int(seconds * rate)):
        stamp = t0 + k * period
        now = stamp + MS
        T = circle(T0, k / rate)
        sent.append((stamp, T[:3, 3].copy()))
        delivery = estimate(k)
        lead = max(0.02, delivery)
        takeover = now + int(lead * 1e9)
        reference = state_at(takeover)
        seed_q = stream.latest if len(stream) else reference.position
        q = robot.unwrap(seed_q, solver.solve(T, robot.wrap(seed_q)).q)
        motion = None
        if prediction:
            stream.add(stamp * 1e-9, q, now * 1e-9 - 0.0005)
            plan = plan_on_stream(stream, state_at, now, delivery, lead, limits)
            if plan is not None:
                motion, takeover, reference = plan.trajectory, plan.takeover, plan.start
                if lags is not None:
                    lags.append((k, plan.lag))
        if motion is None:
            motion = joint_motion(reference, q, limits)
        traj = timeline.prefix(now, takeover, reference).then(motion)
        timeline.sent(now, traj)
        last = max(last, now + int(rng.uniform(0.0, delay_max) * 1e9))
        inbox.append((last, Message(robot.joint_names, now,
                                    np.round(traj.times * 1e9).astype(np.int64),
                                    traj.positions, traj.velocities, traj.accelerations)))
    ctl = JointTrajectoryControllerModel(robot.joint_names, q0,
                                         interpolate_from_desired_state=from_desired)
    ticks = np.arange(t0, t0 + int((seconds + 1.0) * 1e9), 2 * MS)
    states = []
    for t in ticks:
        while inbox and inbox[0][0] <= t:
            ctl.receive(inbox.pop(0)[1], t)
        states.append(ctl.update(t))
    return robot, states, ticks, sent, ctl.rejected


def figures(robot, states, ticks, sent):
    A = np.array([s.acceleration for s in states])
    V = np.array([s.velocity for s in states])
    P = np.array([s.position for s in states])
    jerk = np.abs(np.diff(A, axis=0)) / 0.002
    steady = (ticks >= sent[0][0] + 1_000_000_000) & (ticks <= sent[-1][0])
    tips = np.array([robot.fk(q)[:3, 3] for q in P])
    speed = np.linalg.norm(np.diff(tips, axis=0), axis=1) / 0.002
    changes = []
    for j in range(robot.n):
        a = A[steady, j]
        s = np.sign(a[np.abs(a) > 1e-6 * robot.max_acceleration[j]])
        changes.append(np.sum(s[1:] != s[:-1]))
    (t_last, p_last), (_, p_prev) = sent[-1], sent[-2]
    u = (p_last - p_prev) / np.linalg.norm(p_last - p_prev)
    after = ticks >= t_last
    seconds = np.sum(steady) * 0.002
    return {"v": np.max(np.abs(V) / robot.max_velocity),
            "a": np.max(np.abs(A) / robot.max_acceleration),
            "jerk": np.max(jerk / robot.max_jerk),
            "steady_a": np.max(np.abs(A[steady]) / robot.max_acceleration),
            "sign_changes": np.mean(changes) / seconds,
            "stop_and_go": int(np.sum(speed[steady[1:]] < 0.2 * 0.0785)),
            "overshoot": max(0.0, float(np.max((tips[after] - p_last) @ u))),
            "settled": float(np.linalg.norm(tips[-1] - p_last)),
            "inside": all(robot.within_limits(q, tol=1e-9) for q in P)}


@pytest.mark.parametrize("robot_name, rate, delay, from_desired", [
    ("panda", 50, 0.0, False),
    ("panda", 100, 0.05, True),
    ("seed_7dof", 50, 0.1, False),
    ("seed_7dof", 100, 0.02, True),
])
def test_a_predicted_stream_keeps_the_limits_at_any_delay_and_stops_on_the_last_target(
        robot_name, rate, delay, from_desired):
    robot, states, ticks, sent, rejected = follow_circle(robot_name, rate, delay,
                                                         from_desired)
    f = figures(robot, states, ticks, sent)
    assert rejected == 0
    assert f["inside"]
    assert f["v"] <= 1.0005 and f["a"] <= 1.0005 and f["jerk"] <= 1.0005, f
    assert f["stop_and_go"] == 0, f
    assert f["steady_a"] <= 0.25, f          # the circle's own needs, not bang-bang
    assert f["sign_changes"] <= 6.0, f
    assert f["overshoot"] <= 1e-4, f         # [m]
    assert f["settled"] <= 1e-5, f    # FK of the final command: the last target (IK tolerance)


def test_prediction_ends_the_bang_bang_of_stopping_on_every_target():
    with_prediction = figures(*follow_circle("panda", 50, 0.0, False)[:4])
    without = figures(*follow_circle("panda", 50, 0.0, False, prediction=False)[:4])
    assert without["steady_a"] >= 0.9                 # full acceleration every period
    assert with_prediction["steady_a"] <= 0.25 * without["steady_a"]
    assert with_prediction["sign_changes"] <= without["sign_changes"] / 3


def test_a_lag_raised_by_a_slow_spell_comes_back_down_within_the_limits():
    """A delivery estimate of 100 ms for the stream's first half second (a stalled link),
    5 ms after: the lag grows at once, then comes down step by step, each step a join
    that keeps the limits, to the lag the fast link needs."""
    lags, steady = [], []
    run = follow_circle("panda", 50, 0.0, False, seconds=6.0, lags=lags,
                        estimate=lambda k: 0.1 if k < 25 else 0.005)
    f = figures(*run[:4])
    follow_circle("panda", 50, 0.0, False, seconds=6.0, lags=steady)
    assert run[4] == 0
    assert f["v"] <= 1.0005 and f["a"] <= 1.0005 and f["jerk"] <= 1.0005, f
    assert f["overshoot"] <= 1e-4 and f["settled"] <= 1e-5, f
    high = max(lag for _, lag in lags[:30])
    assert high >= steady[-1][1] + 0.08          # the slow spell raised it
    # and it came back down, to what it needs with twice the headroom (the hysteresis)
    assert lags[-1][1] <= steady[-1][1] + 2 * LAG_HEADROOM
    assert all(b <= a + 1e-12 for (_, a), (_, b) in zip(lags[30:], lags[31:], strict=False))
