"""The joint_trajectory_controller model the mock controller runs: its rules on a single
message, and a replanned stream from CommandTimeline executed in both bridge modes."""
import numpy as np
import pytest

from ros2_residual_ik.motion.jtc_model import (
    JointTrajectoryControllerModel,
    Message,
    TrajectoryRejected,
)
from ros2_residual_ik.motion.planning import CommandTimeline
from ros2_residual_ik.motion.trajectory import MotionLimits, MotionState, joint_motion

NAMES = ["a", "b"]
MS = 1_000_000
LIMITS = MotionLimits.of(2, 1.0, 5.0, 50.0)


def message(traj, stamp_ns):
    times = np.round(traj.times * 1e9).astype(np.int64)
    return Message(NAMES, stamp_ns, times, traj.positions, traj.velocities,
                   traj.accelerations)


def run(ctl, start_ns, end_ns, tick=2 * MS, inbox=()):
    inbox, out = sorted(inbox, key=lambda x: x[0]), []
    for t in range(start_ns, end_ns, tick):
        while inbox and inbox[0][0] <= t:
            ctl.receive(inbox.pop(0)[1], t)
        out.append(ctl.update(t))
    return out


@pytest.mark.parametrize("spoil, reason", [
    (lambda m: setattr(m, "joint_names", ["a", "x"]), "joints"),
    (lambda m: setattr(m, "times", m.times[::-1].copy()), "increasing"),
    (lambda m: m.velocities.__setitem__(-1, [0.1, 0.0]), "nonzero velocity"),
    (lambda m: setattr(m, "stamp", 1), "past"),
])
def test_the_controller_refuses_what_jazzy_refuses(spoil, reason):
    traj = joint_motion(MotionState.at_rest([0.0, 0.0]), [0.2, -0.1], LIMITS)
    msg = message(traj, 5_000 * MS)
    spoil(msg)
    ctl = JointTrajectoryControllerModel(NAMES, [0.0, 0.0])
    with pytest.raises(TrajectoryRejected, match=reason):
        ctl.receive(msg, 5_000 * MS)
    assert ctl.rejected == 1


def test_stamp_zero_bridges_from_the_current_state():
    """With stamp 0 a first point 10 ms out is reached within 10 ms from wherever the
    controller is: the jump the old node's messages forced on it."""
    ctl = JointTrajectoryControllerModel(NAMES, [0.0, 0.0])
    msg = Message(NAMES, 0, np.array([10 * MS, 20 * MS]), np.array([[0.1, 0.0], [0.1, 0.0]]),
                  np.zeros((2, 2)), np.zeros((2, 2)))
    out = run(ctl, 1000 * MS, 1030 * MS, inbox=[(1000 * MS, msg)])
    speeds = np.array([abs(s.velocity[0]) for s in out])
    assert out[5].position[0] == pytest.approx(0.1)
    assert np.max(speeds) > 10.0      # 0.1 rad in 10 ms: far above a 1 rad/s limit


def test_a_stamp_in_the_past_samples_inside_with_no_bridge():
    traj = joint_motion(MotionState.at_rest([0.0, 0.0]), [0.3, -0.2], LIMITS)
    stamp = 1000 * MS
    for from_desired in (False, True):
        ctl = JointTrajectoryControllerModel(NAMES, [0.0, 0.0],
                                             interpolate_from_desired_state=from_desired)
        ctl.receive(message(traj, stamp), stamp + 100 * MS)
        s = ctl.update(stamp + 100 * MS)
        np.testing.assert_allclose(s.position, traj.at(0.1).position, atol=1e-12)
        np.testing.assert_allclose(s.velocity, traj.at(0.1).velocity, atol=1e-12)


@pytest.mark.parametrize("from_desired", [False, True])
@pytest.mark.parametrize("latency_ms", [1, 5, 15])
def test_replanning_from_the_timeline_keeps_the_command_continuous(from_desired, latency_ms):
    """A new goal every 20 ms, each planned from the commanded state 20 ms ahead and sent
    as the running trajectory up to then followed by the new motion: executed at 500 Hz
    with any latency below that lead, velocity, acceleration and jerk stay within limits
    and nothing jumps at a replacement."""
    rng = np.random.default_rng(4)
    ctl = JointTrajectoryControllerModel(NAMES, [0.0, 0.0],
                                         interpolate_from_desired_state=from_desired)
    timeline, lead = CommandTimeline(), 0.02
    inbox = []
    for k in range(40):
        now = 1_000_000_000 + 20 * MS * k + 1234   # [ns], off the 1 ms grid
        takeover = now + int(lead * 1e9)
        ref = timeline.state_at(takeover) if timeline.running(now) else \
            MotionState.at_rest([0.0, 0.0])
        goal = ref.position + rng.uniform(-0.05, 0.05, 2)
        traj = timeline.prefix(now, takeover, ref).then(joint_motion(ref, goal, LIMITS))
        timeline.sent(now, traj)
        inbox.append((now + latency_ms * MS, message(traj, now)))
    out = run(ctl, 1000 * MS, 3000 * MS, inbox=inbox)
    V = np.array([s.velocity for s in out])
    A = np.array([s.acceleration for s in out])
    assert np.all(np.abs(V) <= LIMITS.velocity * 1.01)
    assert np.all(np.abs(A) <= LIMITS.acceleration * 1.01)
    jerk = np.abs(np.diff(A, axis=0)) / 0.002
    assert np.all(jerk[1:] <= LIMITS.jerk * 1.01), np.max(jerk)
    assert ctl.rejected == 0
