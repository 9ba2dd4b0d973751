#!/usr/bin/env python3
"""Teleop benchmark: the node's joint_trajectory stream executed by the mock
joint_trajectory_controller (Jazzy's rules, 500 Hz), in both bridge modes, through a link
that delivers each message late.

    .venv/bin/python bench/teleop_bench.py                  # panda + seed_7dof, 32 runs
    .venv/bin/python bench/teleop_bench.py --quick          # 6 s circles, no service calls
    .venv/bin/python bench/teleop_bench.py --robots seed_7dof --rates 50 --delays 0,50
    .venv/bin/python bench/teleop_bench.py --render bench/results/teleop_bench-X.json  # no run

For each robot the IK node runs as a subprocess (its defaults, config/<robot>.yaml) in a DDS
domain of its own, and so does the mock controller (ros2_residual_ik.ros.mock_controller,
joint_states at 100 Hz from its command), as JTC runs beside the node, with a delivery
delay drawn uniformly in [0, --delays] ms per message, order kept, counted from the
controller's receipt (on top of the transport) or, with --delay-from stamp, from the
node's stamp. One run per (robot, target rate, bridge mode, delay), each from home on a
fresh controller, in phases:

1. circle: target_pose along a 5 cm circle at 0.25 Hz (7.9 cm/s at the tip) for --seconds;
   the steady part is from 1 s after the first target to the last;
2. held: the circle's last target republished at 30 Hz; once the commanded tip is within
   1 mm of it, the messages the node publishes over --held seconds;
3. stop: the circle resumed from there for --stop seconds, then the stream stops;
4. far (seed_7dof only): a fresh controller at the paper's theta(0), the paper's target
   FK(theta(1)) published once.

Per run:
- the largest commanded |v|, |a|, |jerk| against the limits from the first target to the
  end of the stop phase (jerk: the change of commanded acceleration per control tick);
- trajectories the controller rejected (delivered after their own end);
- on the steady circle: stop-and-go ticks (commanded tip speed under 20 % of the target's,
  7.9 cm/s; the controller's cycles lie on a 2 ms grid, see the mock controller), tracking
  (commanded tip to the latest target sent: median, max; the lag that best aligns the tip
  with the target path), acceleration sign changes per joint per second (ticks with
  |a| under 1e-6 of the limit skipped), RMS jerk (jerk / limit over joints and ticks) and
  the peak |a| / limit of each joint;
- held: JointTrajectory messages per second;
- stop: overshoot, the largest distance the commanded tip goes past the last target along
  the target's direction of motion there (the projection of tip - last target on that
  unit direction, over every tick after the last target was sent; 0 if it never passes),
  and where it settles;
- far: reached (FK of the final command within 1e-4 of the target in position [m] and
  orientation [rad]) and within the limits (|v|, |a|, |jerk| at most 1.0 x the limits,
  checked at the printed 3 decimals, and the joint limits).
Then the service round trip (SolveIK with a trajectory) beside the transport baseline (the
node's get_parameters), interleaved call by call, median and p99 (--calls, 0 to skip).

The targets relative to today (RMS jerk and sign changes at most a third) are checked
against the matching rows of --baseline, by default bench/baselines/teleop_today.json: the
node before the delay issue (59e4d24), 8 s circles, docs/benchmarks.md.

Results: bench/results/teleop_bench-<time>.json, .md and .png (gitignored).
"""
import argparse
import json
import math
import multiprocessing
import os
import sys
import threading
import time

if __package__ in (None, ""):          # run as a script: the repository root first
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from bench.common import (  # noqa: E402
    RADIUS,
    RESULTS,
    ROOT,
    TURN_HZ,
    circle,
    circle_points,
    home,
    joint_range,
    load_average,
    local_dds,
    percentiles,
    report_header,
    wait_for,
    write_report,
)
from bench.common import progress as _progress  # noqa: E402
from bench.harness import BenchClient, NodeProcess, pose_stamped  # noqa: E402
from ros2_residual_ik import load_robot  # noqa: E402
from ros2_residual_ik.ik import paper  # noqa: E402
from ros2_residual_ik.model.config import find_robot_config  # noqa: E402
from ros2_residual_ik.oracle import pose_errors  # noqa: E402

local_dds()

TICK_NS = 2_000_000            # the controller's period at 500 Hz
LINK_WINDOW_S = 2.2            # a run waits this long for the node's joint_states delays
HELD_RATE = 30.0               # a held device republishes its pose this often [Hz]
REACHED_M = 1e-3               # the held target counts as reached within this [m]
FAR_TOLERANCE = 1e-4           # far target reached: position [m] and orientation [rad]
LIMIT_SLACK = 5e-4             # a ratio that prints as 1.000 is within the limit
SIGN_DEADBAND = 1e-6           # |a| / limit under this has no sign
CIRCLE_SPEED = 2 * np.pi * RADIUS * TURN_HZ    # the target's speed on the circle [m/s]
TODAY = os.path.join(os.path.dirname(os.path.abspath(__file__)), "baselines",
                     "teleop_today.json")      # the delay issue's "today's" node

# The targets, in the order of the summary table.
TARGETS = [
    ("limits", "velocity, acceleration, jerk, delays 0–100 ms, 50 and 100 Hz, both bridge "
               "modes", "≤ 1.0× the limits"),
    ("rejected", "messages JTC rejects", "0"),
    ("stop_and_go", "stop-and-go ticks on the circle", "0"),
    ("tracking_0", "tracking at 7.9 cm/s, no added delay", "median ≤ 3 mm, max ≤ 6 mm, "
                                                          "lag ≤ 40 ms"),
    ("tracking_50", "tracking at 50 ms delay", "median ≤ 5 mm"),
    ("peak_a", "peak |a| on the steady circle, every joint", "≤ 0.2× the limit"),
    ("smooth", "RMS jerk and acceleration sign changes on the steady circle",
     "at most a third of today's"),
    ("held", "messages while a reached target is held", "0 per second"),
    ("overshoot", "overshoot when the stream stops", "≤ 1 mm"),
    ("far", "the paper's target published on target_pose from θ(0)",
     "reached, within the limits"),
]


def progress(text):
    _progress("teleop_bench", text)


def burn(stop):
    while not stop.is_set():
        pass


def points_in(raw):
    """The number of points of a serialized JointTrajectory (CDR, little endian): past
    the header's stamp and frame_id and the joint names."""
    def u32(offset):
        offset += -(offset - 4) % 4          # aligned from the payload's start
        return offset + 4, int.from_bytes(raw[offset:offset + 4], "little")
    offset, length = u32(12)                 # encapsulation (4), stamp (8), frame_id
    offset, names = u32(offset + length)
    for _ in range(names):
        offset, length = u32(offset)
        offset += length
    return u32(offset)[1]


class Bench(BenchClient):
    def __init__(self, domain, robot):
        from rcl_interfaces.srv import GetParameters
        from trajectory_msgs.msg import JointTrajectory
        super().__init__(domain, "teleop_bench")
        self.domain = domain
        self.robot = robot
        self.param_cli = self.node.create_client(GetParameters, "residual_ik/get_parameters")
        from diagnostic_msgs.msg import DiagnosticArray
        self.messages = []             # (receipt [ns], points) of every joint_trajectory
        self.notes = {}                # the node's latest teleop notes on /diagnostics
        self.joint_states_at = None    # when /diagnostics last said they are fresh [ns]
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics,
                                      10)
        pose_stamped(np.eye(4), "")    # its first call imports the conversions (0.4 s)
        # raw: this process only counts the messages and their points; deserializing
        # every one in Python took CPU the node and the controller share on 2 cores
        self.node.create_subscription(JointTrajectory, "joint_trajectory",
                                      self._on_trajectory, 100, raw=True)
        self.start()

    def _on_diagnostics(self, msg):
        keys = ("prediction lag [ms]", "stamp to publish median / p95 / max",
                "joint_states stamp to receipt median / p95 / max")
        for status in msg.status:
            found = {kv.key: kv.value for kv in status.values if kv.key in keys}
            if found:
                with self.lock:
                    self.notes.update(found)
            if status.name.endswith(": joint states"):
                values = {kv.key: kv.value for kv in status.values}
                try:
                    fresh = not values.get("missing joints") \
                        and float(values.get("age [s]", "nan")) < 0.5
                except ValueError:
                    fresh = False
                with self.lock:
                    self.joint_states_at = self.now() if fresh else None

    def node_has_joint_states(self, since):
        """The node's /diagnostics, received after ``since`` [ns], report every joint's
        state, fresh."""
        with self.lock:
            return self.joint_states_at is not None and self.joint_states_at > since

    def _on_trajectory(self, raw):
        with self.lock:
            self.messages.append((self.now(), points_in(raw)))

    def now(self):
        return self.node.get_clock().now().nanoseconds

    def publish(self, T):
        """Publish target ``T`` stamped now; (stamp [ns], position). The message is built
        before it is stamped: the first build imports the conversions (0.4 s), which
        the first target's stamp must not include."""
        msg = pose_stamped(T, "")
        stamp = self.node.get_clock().now()
        msg.header.stamp = stamp.to_msg()
        self.target_pub.publish(msg)
        return stamp.nanoseconds, T[:3, 3].copy()

    def messages_between(self, t0, t1):
        with self.lock:
            return [m for m in self.messages if t0 <= m[0] < t1]


def _serve_controller(conn, domain, overrides):
    """The mock controller's process: it spins here while a thread answers the bench's
    questions over ``conn``, until "close"."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from ros2_residual_ik.ros.mock_controller import MockJointTrajectoryController
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = MockJointTrajectoryController(context=ctx, parameter_overrides=[
        Parameter(name, value=value) for name, value in overrides.items()])
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    closing = threading.Event()

    def answer():
        while True:
            question, arg = conn.recv()
            history = node.history
            if question == "close":
                closing.set()
                return
            if question == "latest":
                conn.send(history[-1] if history else None)
            elif question == "at_rest":
                conn.send(_at_rest(list(history), node.report().waiting, arg))
            elif question == "connected":
                conn.send(node.connected())
            elif question == "moved":
                conn.send(any(np.any(v) for _, _, v, _ in list(history)[-arg:]))
            elif question == "result":
                conn.send({"history": list(history), "rejected": node.rejected,
                           "received": node.received, "delays": list(node.delays),
                           "deliveries": list(node.deliveries)})
    threading.Thread(target=answer, daemon=True).start()
    conn.send("ready")
    while not closing.is_set():
        executor.spin_once(timeout_sec=0.05)
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)
    conn.send("closed")


class Controller:
    """A mock controller in a process of its own, as JTC runs beside the node. In this
    process its receipts and joint_states waited on the bench's own work: stamp to
    controller p99 25-118 ms with no added delay (bench/results/teleop-final)."""

    def __init__(self, bench, robot_file, q0, from_desired, delay_ms, seed, seconds,
                 delay_from="receipt", delay_min_ms=0.0):
        overrides = {
            "robot_file": robot_file,
            "initial_positions": [float(x) for x in q0],
            "interpolate_from_desired_state": bool(from_desired),
            "history_length": int(600 * (seconds + 5)),
            "delivery_delay": float(delay_min_ms) * 1e-3,
            "delivery_delay_max": float(delay_ms) * 1e-3,
            "delivery_seed": int(seed),
            "delivery_delay_from": delay_from}
        spawn = multiprocessing.get_context("spawn")
        self._conn, child = spawn.Pipe()
        self._process = spawn.Process(target=_serve_controller,
                                      args=(child, bench.domain, overrides), daemon=True)
        self._process.start()
        if not self._conn.poll(60.0) or self._conn.recv() != "ready":
            self._process.kill()
            raise RuntimeError("the mock controller's process did not start")

    def _ask(self, question, arg=None):
        self._conn.send((question, arg))
        return self._conn.recv()

    def wait_connected(self, bench, timeout=30.0):
        """Wait until the IK node and this controller have discovered each other and the
        node's /diagnostics (1 Hz) say it has this controller's joint_states, then
        LINK_WINDOW_S; False if not within ``timeout`` [s]. (A controller seen connected
        could still leave the node without joint_states for over a second: its first
        targets were refused.)"""
        since = bench.now()
        ok = wait_for(lambda: self._ask("connected"), timeout, 0.05)
        ok = wait_for(lambda: bench.node_has_joint_states(since + 200_000_000),
                      timeout, 0.05) and ok
        # the node's joint_states link window (2 s at 100 Hz) then holds only this
        # controller's delays, not the previous run's link
        time.sleep(LINK_WINDOW_S)
        return ok

    def latest(self):
        """The last commanded (time, position, velocity, acceleration), or None."""
        return self._ask("latest")

    def at_rest(self, since_s=0.3):
        return self._ask("at_rest", since_s)

    def moved(self, ticks=50):
        """Any of the last ``ticks`` commanded states moves."""
        return self._ask("moved", ticks)

    def result(self):
        """{"history", "rejected", "received", "delays" [ns]}."""
        return self._ask("result")

    def close(self):
        try:
            self._ask("close")
        except (EOFError, OSError):
            pass
        self._process.join(10.0)
        if self._process.is_alive():
            self._process.kill()


def _at_rest(history, waiting, since_s):
    """The command has not moved for ``since_s`` and nothing waits for delivery."""
    if waiting or not history:
        return False
    t_last = history[-1][0]
    for t, _, v, a in reversed(history):
        if t < t_last - since_s * 1e9:
            return True
        if np.any(v) or np.any(a):
            return False
    return False


# -- phases --------------------------------------------------------------------------------

def paced(rate, count, send):
    """Call ``send(k)`` for k < count at ``rate``; their results. Periods this process
    missed (a stall) are skipped, as a device sampling its pose on a timer skips them:
    a burst of targets stamped together is not what teleop sends."""
    out = []
    t0 = time.monotonic()
    k = 0
    while k < count:
        wait = t0 + k / rate - time.monotonic()
        if wait < -1.0 / rate:             # on to the next period's slot
            k = min(count - 1, math.ceil((time.monotonic() - t0) * rate))
            wait = t0 + k / rate - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        out.append(send(k))
        k += 1
    return out


def phase_circle(bench, T0, rate, seconds):
    return paced(rate, int(seconds * rate), lambda k: bench.publish(circle(T0, k / rate)))


def phase_held(bench, robot, ctl, T, held_s, reach_s=3.0):
    """Republish ``T`` at HELD_RATE; once the commanded tip is within REACHED_M of it,
    count the node's messages over ``held_s``. (reached at [ns] or None, messages, sent)"""
    target = T[:3, 3]
    sent, reached = [], None
    t_start = time.monotonic()
    k = 0
    while True:
        wait = t_start + k / HELD_RATE - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        sent.append(bench.publish(T))
        k += 1
        last = ctl.latest()
        if reached is None and last is not None \
                and np.linalg.norm(robot.fk(last[1])[:3, 3] - target) <= REACHED_M:
            reached = bench.now()
        if reached is not None and bench.now() >= reached + held_s * 1e9:
            break
        if reached is None and time.monotonic() > t_start + reach_s:
            break
    if reached is None:
        return None, None, sent
    return reached, len(bench.messages_between(reached, reached + int(held_s * 1e9))), sent


def phase_far(bench, robot, config, from_desired, delay_ms, seed, args):
    """The paper's target, published once on target_pose from theta(0) on a fresh
    controller there."""
    ctl = Controller(bench, config, paper.THETA_0, from_desired, delay_ms, seed, 20.0,
                     args.delay_from)
    try:
        ctl.wait_connected(bench)          # joint_states at theta(0) reach the node
        T = robot.fk(paper.THETA_1)
        t_sent, _ = bench.publish(T)
        moved = wait_for(ctl.moved, 2.0, 0.02)
        if moved:
            wait_for(lambda: ctl.at_rest(0.5), 15.0, 0.1)
        result = ctl.result()
        history = [h for h in result["history"] if h[0] >= t_sent]
        rejected = result["rejected"]
    finally:
        ctl.close()
    q = history[-1][1]
    dp, dr = pose_errors(T, robot.fk(q))
    peaks = limit_peaks(robot, history)
    inside = all(robot.within_limits(x[1], tol=1e-9) for x in history)
    motion = [x[0] for x in history if np.any(x[2]) or np.any(x[3])]
    return {"moved": bool(moved), "position_error": float(dp), "orientation_error": float(dr),
            "reached": bool(dp <= FAR_TOLERANCE and dr <= FAR_TOLERANCE),
            "max_velocity_ratio": peaks[0], "max_acceleration_ratio": peaks[1],
            "max_jerk_ratio": peaks[2], "inside_joint_limits": bool(inside),
            "within_limits": bool(inside and max(peaks) <= 1.0 + LIMIT_SLACK),
            "rejected": rejected,
            "motion_s": (motion[-1] - motion[0]) * 1e-9 if motion else 0.0}


# -- analysis ------------------------------------------------------------------------------

def arrays(history):
    t = np.array([h[0] for h in history], dtype=np.int64)
    return (t, np.array([h[1] for h in history]), np.array([h[2] for h in history]),
            np.array([h[3] for h in history]))


def jerks(t, A):
    """|jerk| per tick (K-1, n): the change of commanded acceleration per tick."""
    return np.abs(np.diff(A, axis=0)) / (np.diff(t) * 1e-9)[:, None]


def limit_peaks(robot, history):
    """Largest |v|, |a|, |jerk| / limit over ``history`` (any joint)."""
    if len(history) < 2:
        return [0.0, 0.0, 0.0]
    t, _, V, A = arrays(history)
    return [float(np.max(np.abs(V) / robot.max_velocity)),
            float(np.max(np.abs(A) / robot.max_acceleration)),
            float(np.max(jerks(t, A) / robot.max_jerk))]


def sign_changes(A, limit):
    """Sign changes of each joint's acceleration, skipping |a| under the deadband."""
    out = []
    for j in range(A.shape[1]):
        a = A[:, j]
        s = np.sign(a[np.abs(a) > SIGN_DEADBAND * limit[j]])
        out.append(int(np.sum(s[1:] != s[:-1])))
    return np.array(out)


def analyse_circle(robot, T0, sent, t, P, V, A):
    """The steady circle's figures: from 1 s after the first target to the last."""
    first, last = sent[0][0], sent[-1][0]
    steady = (t >= first + 1_000_000_000) & (t <= last)
    ts, As = t[steady], A[steady]
    seconds = (ts[-1] - ts[0]) * 1e-9
    tips = np.array([robot.fk(q)[:3, 3] for q in P[steady]])
    speed = np.linalg.norm(np.diff(tips, axis=0), axis=1) / (np.diff(ts) * 1e-9)
    med_speed = float(np.median(speed))
    sent_t = np.array([s[0] for s in sent], dtype=np.int64)
    sent_p = np.array([s[1] for s in sent])
    idx = np.searchsorted(sent_t, ts, side="right") - 1
    err = np.linalg.norm(tips - sent_p[np.clip(idx, 0, None)], axis=1)
    rel = (ts[::10] - first) * 1e-9
    lags = np.arange(0.0, 0.3, 0.001)
    med = [np.median(np.linalg.norm(tips[::10] - circle_points(T0, rel - lag), axis=1))
           for lag in lags]
    jerk = jerks(ts, As) / robot.max_jerk
    changes = sign_changes(As, robot.max_acceleration) / seconds
    return {
        "ticks": int(np.sum(steady)), "seconds": float(seconds),
        "stop_and_go_ticks": int(np.sum(speed < 0.2 * CIRCLE_SPEED)),
        "tip_speed_median_m_s": med_speed,
        "tracking_mm": percentiles(err * 1e3),
        "lag_ms": float(lags[int(np.argmin(med))] * 1e3),
        "sign_changes_per_joint_s": changes.tolist(),
        "sign_changes_per_s": float(np.mean(changes)),
        "rms_jerk_ratio": float(np.sqrt(np.mean(jerk ** 2))),
        "rms_jerk_ratio_per_joint": np.sqrt(np.mean(jerk ** 2, axis=0)).tolist(),
        "peak_acceleration_ratio_per_joint": np.max(np.abs(As) / robot.max_acceleration,
                                                    axis=0).tolist(),
        "peak_acceleration_ratio": float(np.max(np.abs(As) / robot.max_acceleration)),
    }


def analyse_stop(robot, stop_sent, t, P):
    """Overshoot past the last target along the target's direction there, and the settled
    distance; also the largest distance from it after the tip first came within 1 mm."""
    (t_last, p_last), (_, p_prev) = stop_sent[-1], stop_sent[-2]
    u = (p_last - p_prev) / np.linalg.norm(p_last - p_prev)
    after = t >= t_last
    tips = np.array([robot.fk(q)[:3, 3] for q in P[after]])
    along = (tips - p_last) @ u
    dist = np.linalg.norm(tips - p_last, axis=1)
    near = np.flatnonzero(dist <= 1e-3)
    return {"overshoot_mm": float(max(0.0, np.max(along)) * 1e3),
            "settled_error_mm": float(dist[-1] * 1e3),
            "max_error_after_within_1mm_mm":
                float(np.max(dist[near[0]:]) * 1e3) if near.size else None}


# -- one run -------------------------------------------------------------------------------

def run_case(bench, robot, config, rate, from_desired, delay_ms, args, seed, keep_series):
    q0 = home(robot)
    T0 = robot.fk(q0)
    total = args.seconds + args.held + args.stop + 10
    ctl = Controller(bench, config, q0, from_desired, delay_ms, seed, total, args.delay_from)
    try:
        ctl.wait_connected(bench)   # joint_states reach the node; its last motion has ended
        circle_sent = phase_circle(bench, T0, rate, args.seconds)
        time.sleep(1.1)                # the node's /diagnostics of the circle (1 Hz)
        with bench.lock:
            notes = dict(bench.notes)
        k0 = int(args.seconds * rate) - 1      # the circle's last target (paced sends it)
        T_held = circle(T0, k0 / rate)
        reached, held_messages, _ = phase_held(bench, robot, ctl, T_held, args.held)
        stop_sent = paced(rate, int(args.stop * rate),
                          lambda k: bench.publish(circle(T0, (k0 + k + 1) / rate)))
        wait_for(ctl.at_rest, 5.0, 0.05)
        time.sleep(0.2)
        result = ctl.result()
        history = result["history"]
        rejected, received = result["rejected"], result["received"]
        delays = np.array(result["delays"]) * 1e-6
        receipts = np.array([r - st for st, r, _ in result["deliveries"] if st]) * 1e-6
    finally:
        ctl.close()
    t, P, V, A = arrays([h for h in history if h[0] >= circle_sent[0][0]])
    jerk = jerks(t, A)
    messages = bench.messages_between(circle_sent[0][0], t[-1])
    out = {
        "rate_hz": rate, "bridge": "desired" if from_desired else "measured",
        "delay_ms": delay_ms, "delivery_seed": seed,
        "max_velocity_ratio": float(np.max(np.abs(V) / robot.max_velocity)),
        "max_acceleration_ratio": float(np.max(np.abs(A) / robot.max_acceleration)),
        "max_jerk_ratio": float(np.max(jerk / robot.max_jerk)),
        "inside_joint_limits": bool(all(robot.within_limits(q, tol=1e-9) for q in P)),
        "rejected": rejected, "received": received,
        "stamp_to_controller_ms": percentiles(delays),
        "stamp_to_receipt_ms": percentiles(receipts),
        "node_notes": notes,
        "points_per_message": percentiles([m[1] for m in messages]),
        "messages": len(messages),
        "held": {"reached": reached is not None,
                 "messages_per_s": None if reached is None else held_messages / args.held},
        "stop": analyse_stop(robot, stop_sent, t, P),
    }
    out.update(analyse_circle(robot, T0, circle_sent, t, P, V, A))
    if keep_series:
        out["series"] = {"t": ((t - t[0]) * 1e-9).tolist(), "v": (V / robot.max_velocity).tolist(),
                         "a": (A / robot.max_acceleration).tolist()}
    if robot.name == "seed_7dof" and not args.no_far:
        out["far"] = phase_far(bench, robot, config, from_desired, delay_ms, seed, args)
    return out


def service_round_trips(bench, robot, calls, rng):
    """SolveIK calls with publish_trajectory (near targets, as in tracking) interleaved
    with get_parameters calls to the same node."""
    from rcl_interfaces.srv import GetParameters
    lo, hi = joint_range(robot)
    q0 = home(robot)
    solve, base = [], []
    get = GetParameters.Request(names=["solver.tolerance"])
    for k in range(calls):
        q = np.clip(q0 + rng.uniform(-0.05, 0.05, robot.n), lo, hi)
        req = bench.SolveIK.Request()
        req.target = pose_stamped(robot.fk(q))
        req.seed.name = robot.joint_names
        req.seed.position = [float(v) for v in q0]
        req.publish_trajectory = True
        t = time.perf_counter()
        res = bench.call(req)
        solve.append((time.perf_counter() - t) * 1e3)
        if res is None or not res.success:
            progress(f"  call {k}: {res.message if res else 'no answer'}")
        t = time.perf_counter()
        bench.call(get, client=bench.param_cli)
        base.append((time.perf_counter() - t) * 1e3)
    return {"solve_ik_with_trajectory_ms": percentiles(solve),
            "get_parameters_ms": percentiles(base)}


def run_robot(name, args, domain):
    config = str(find_robot_config(name))
    robot = load_robot(config)
    overrides = [a for kv in args.param for a in ("-p", kv)]
    node = NodeProcess(domain, config, overrides,
                       log=os.path.join(args.out, f"teleop-node-{robot.name}.log"),
                       log_level="error")
    bench = Bench(domain, robot)
    out = {"robot": robot.name, "runs": []}
    try:
        if not bench.cli.wait_for_service(timeout_sec=180.0):
            raise RuntimeError(f"the node for {name} did not come up; see {node.log_path}")
        for rate in args.rates:
            for bridge in args.bridges:
                for delay in args.delays:
                    if not node.alive():
                        raise RuntimeError(f"the node for {name} died; see {node.log_path}")
                    seed = args.seed + len(out["runs"])
                    progress(f"{robot.name}: {rate:g} Hz, bridge from the {bridge} state, "
                             f"delay 0-{delay:g} ms, {args.seconds:g} s circle")
                    run = run_case(bench, robot, config, rate, bridge == "desired", delay,
                                   args, seed, keep_series=not out["runs"])
                    if not node.alive():     # the figures are of a dead node's stream
                        raise RuntimeError(f"the node for {name} died during the run; see "
                                           f"{node.log_path}")
                    out["runs"].append(run)
                    progress("  " + run_summary(run))
        if args.calls:
            ctl = Controller(bench, config, home(robot), False, 0, 0, 1.0)
            ctl.wait_connected(bench)
            progress(f"{robot.name}: {args.calls} service calls beside get_parameters")
            out["service"] = service_round_trips(bench, robot, args.calls,
                                                 np.random.default_rng(args.seed))
            ctl.close()
        return out
    finally:
        bench.close()
        node.stop(timeout=10.0)


def run_summary(run):
    far = run.get("far")
    return (f"v {run['max_velocity_ratio']:.3f} a {run['max_acceleration_ratio']:.3f} "
            f"j {run['max_jerk_ratio']:.3f} x limit, rejected {run['rejected']}, "
            f"stop-and-go {run['stop_and_go_ticks']}, tracking median "
            f"{run['tracking_mm']['median']:.2f} max {run['tracking_mm']['max']:.2f} mm, "
            f"lag {run['lag_ms']:.0f} ms, held {fmt(run['held']['messages_per_s'], 1)}/s, "
            f"overshoot {run['stop']['overshoot_mm']:.2f} mm"
            + (f", far {'reached' if far['reached'] else 'not reached'}" if far else ""))


# -- the report ----------------------------------------------------------------------------

def fmt(x, digits=2):
    return "—" if x is None else f"{x:.{digits}f}"


def baseline_runs(path):
    """{(robot, rate, bridge, delay): run} of an earlier report."""
    if not path:
        return {}
    with open(path) as f:
        report = json.load(f)
    return {(r["robot"], run["rate_hz"], run["bridge"], run["delay_ms"]): run
            for r in report["robots"] for run in r["runs"]}


def shown(path):
    if not path:
        return "none: these figures are today's"
    rel = os.path.relpath(os.path.abspath(path), ROOT)
    return f"`{path if rel.startswith('..') else rel}`"


def checks(robot, run, base):
    """{target key: True / False} for the targets that apply to this run."""
    out = {"limits": max(run["max_velocity_ratio"], run["max_acceleration_ratio"],
                         run["max_jerk_ratio"]) <= 1.0 + LIMIT_SLACK
           and run["inside_joint_limits"],
           "rejected": run["rejected"] == 0,
           "stop_and_go": run["stop_and_go_ticks"] == 0,
           "peak_a": run["peak_acceleration_ratio"] <= 0.2,
           "held": run["held"]["messages_per_s"] == 0,
           "overshoot": run["stop"]["overshoot_mm"] <= 1.0}
    tr = run["tracking_mm"]
    if run["delay_ms"] == 0:
        out["tracking_0"] = tr["median"] <= 3.0 and tr["max"] <= 6.0 and run["lag_ms"] <= 40
    if run["delay_ms"] == 50:
        out["tracking_50"] = tr["median"] <= 5.0
    if base is not None:
        out["smooth_rms"] = run["rms_jerk_ratio"] <= base["rms_jerk_ratio"] / 3
        out["smooth_sign"] = run["sign_changes_per_s"] <= base["sign_changes_per_s"] / 3
        out["smooth"] = out["smooth_rms"] and out["smooth_sign"]
    if "far" in run:
        out["far"] = run["far"]["reached"] and run["far"]["within_limits"]
    return out


def mark(ok):
    return "" if ok is None or ok else " ✗"


def markdown(report):
    base_path = report["settings"].get("baseline")
    base_runs = baseline_runs(base_path)
    lines = [f"# Teleop benchmark ({report['date']})", "", f"Command: `{report['command']}`  ",
             f"Machine: {report['machine']}  ",
             f"Load average at start / end: {report['load_start']} / {report['load_end']}"
             + (f" (plus {report['settings']['load']} busy processes)"
                if report["settings"]["load"] else "") + "  ",
             f"Baseline (today's) for the relative targets: {shown(base_path)}",
             "", "Delay: each message handed to the controller after a uniform draw in "
             f"[0, delay] ms from its {report['settings'].get('delay_from', 'receipt')}, "
             "order kept (the transport's own delay is in the stamp→controller column "
             "below). ✗: the issue's target (second row) is missed.", ""]
    head = ["robot", "rate", "bridge", "delay ms", "max v / a / jerk × limit", "rejected",
            "stop-and-go ticks", "tracking median / max mm", "lag ms",
            "a sign changes /joint/s", "RMS jerk × limit", "peak |a| circle × limit (worst "
            "joint)", "held msgs/s", "overshoot mm", "far target"]
    target_row = ["target", "", "", "", "≤ 1.0", "0", "0", "0 ms: ≤ 3 / ≤ 6; 50 ms: ≤ 5",
                  "0 ms: ≤ 40", "≤ ⅓ today's", "≤ ⅓ today's", "≤ 0.2", "0", "≤ 1",
                  "reached, within the limits"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head),
              "| " + " | ".join(f"**{x}**" if x else "" for x in target_row) + " |"]
    verdicts = {k: [] for k, _, _ in TARGETS}
    for r in report["robots"]:
        for run in r["runs"]:
            base = base_runs.get((r["robot"], run["rate_hz"], run["bridge"], run["delay_ms"]))
            ok = checks(r["robot"], run, base)
            for k, v in ok.items():
                verdicts.setdefault(k, []).append((v, r["robot"], run))
            tr = run["tracking_mm"]
            track_ok = ok.get("tracking_0", ok.get("tracking_50"))
            far = run.get("far")
            far_text = "—" if far is None else (
                ("reached" if far["reached"] else "not reached") + ", "
                + ("within" if far["within_limits"] else "outside") + " the limits"
                + mark(ok["far"]))
            held = run["held"]["messages_per_s"]
            lines.append("| " + " | ".join([
                r["robot"], f"{run['rate_hz']:g} Hz", run["bridge"], f"{run['delay_ms']:g}",
                f"{run['max_velocity_ratio']:.3f} / {run['max_acceleration_ratio']:.3f} / "
                f"{run['max_jerk_ratio']:.3f}{mark(ok['limits'])}",
                f"{run['rejected']} of {run['received']}{mark(ok['rejected'])}",
                f"{run['stop_and_go_ticks']} of {run['ticks']}{mark(ok['stop_and_go'])}",
                f"{tr['median']:.2f} / {tr['max']:.2f}{mark(track_ok)}",
                f"{run['lag_ms']:.0f}{mark(ok.get('tracking_0'))}",
                f"{run['sign_changes_per_s']:.1f}{mark(ok.get('smooth_sign'))}",
                f"{run['rms_jerk_ratio']:.3f}{mark(ok.get('smooth_rms'))}",
                f"{run['peak_acceleration_ratio']:.3f}{mark(ok['peak_a'])}",
                ("not reached ✗" if held is None else f"{held:.1f}{mark(ok['held'])}"),
                f"{run['stop']['overshoot_mm']:.2f}{mark(ok['overshoot'])}", far_text]) + " |")
    lines += ["", "## The issue's targets", "", "| target | required | measured | met |",
              "|---|---|---|---|"]
    for key, what, required in TARGETS:
        lines.append(f"| {what} | {required} | {summary(key, verdicts[key])} | "
                     f"{met(verdicts[key])} |")
    lines += ["", "## Per run: delivery, messages, stop, far target", "",
              "| robot | rate | bridge | delay ms | stamp→receipt median / p99 / max ms "
              "| stamp→controller median / p99 / max ms | messages | points/msg median (max) "
              "| settled after the stop mm | node after the circle: prediction lag ms; "
              "stamp→publish and joint_states link median / p95 / max "
              "| far: position / orientation error, max v / a / jerk × limit, motion s |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in report["robots"]:
        for run in r["runs"]:
            d, pts, far = run["stamp_to_controller_ms"], run["points_per_message"], \
                run.get("far")
            rc = run.get("stamp_to_receipt_ms", {})
            far_text = "—" if far is None else (
                f"{far['position_error']:.2g} / {far['orientation_error']:.2g}, "
                f"{far['max_velocity_ratio']:.3f} / {far['max_acceleration_ratio']:.3f} / "
                f"{far['max_jerk_ratio']:.3f}, {far['motion_s']:.2f}")
            lines.append(
                f"| {r['robot']} | {run['rate_hz']:g} Hz | {run['bridge']} | "
                f"{run['delay_ms']:g} | {fmt(rc.get('median'), 1)} / {fmt(rc.get('p99'), 1)} / "
                f"{fmt(rc.get('max'), 1)} | {fmt(d.get('median'), 1)} / {fmt(d.get('p99'), 1)} / "
                f"{fmt(d.get('max'), 1)} | {run['messages']} | {fmt(pts.get('median'), 0)} "
                f"({fmt(pts.get('max'), 0)}) | {run['stop']['settled_error_mm']:.2f} | "
                f"{node_notes(run)} | {far_text} |")
    services = [r for r in report["robots"] if "service" in r]
    if services:
        lines += ["", "| robot | SolveIK with trajectory median / p99 ms "
                  "| get_parameters (transport) median / p99 ms | p99 difference ms |",
                  "|---|---|---|---|"]
        for r in services:
            s, b = r["service"]["solve_ik_with_trajectory_ms"], r["service"]["get_parameters_ms"]
            lines.append(f"| {r['robot']} | {s['median']:.2f} / {s['p99']:.2f} "
                         f"| {b['median']:.2f} / {b['p99']:.2f} | {s['p99'] - b['p99']:+.2f} |")
    return "\n".join(lines) + "\n"


def node_notes(run):
    notes = run.get("node_notes") or {}
    if not notes:
        return "—"
    return "; ".join(notes.get(k, "n/a") for k in (
        "prediction lag [ms]", "stamp to publish median / p95 / max",
        "joint_states stamp to receipt median / p95 / max"))


def summary(key, verdicts):
    """The worst figure over the runs a target applies to, and where."""
    if not verdicts:
        return "no run (needs --baseline)" if key == "smooth" else "no run"
    runs = [(robot, run) for _, robot, run in verdicts]

    def where(robot, run):
        return f"{robot} {run['rate_hz']:g} Hz {run['bridge']} {run['delay_ms']:g} ms"

    def worst(f):
        robot, run = max(runs, key=lambda x: f(x[1]))
        return f(run), where(robot, run)
    if key == "limits":
        v, w = worst(lambda r: r["max_velocity_ratio"])
        a, _ = worst(lambda r: r["max_acceleration_ratio"])
        j, wj = worst(lambda r: r["max_jerk_ratio"])
        return f"worst v {v:.3f}, a {a:.3f}, jerk {j:.3f}× ({wj})"
    if key == "rejected":
        n, w = worst(lambda r: r["rejected"])
        return f"{sum(r['rejected'] for _, r in runs)} in all; worst {n} ({w})"
    if key == "stop_and_go":
        n, w = worst(lambda r: r["stop_and_go_ticks"])
        return f"worst {n} ticks ({w})"
    if key in ("tracking_0", "tracking_50"):
        m, w = worst(lambda r: r["tracking_mm"]["median"])
        mx, _ = worst(lambda r: r["tracking_mm"]["max"])
        lag, _ = worst(lambda r: r["lag_ms"])
        return (f"median up to {m:.2f} mm ({w}), max up to {mx:.2f} mm"
                + (f", lag up to {lag:.0f} ms" if key == "tracking_0" else ""))
    if key == "peak_a":
        a, w = worst(lambda r: r["peak_acceleration_ratio"])
        return f"worst {a:.3f}× ({w})"
    if key == "smooth":
        return (f"both at most a third of today's in {sum(v for v, _, _ in verdicts)} of "
                f"{len(verdicts)} runs")
    if key == "held":
        unreached = sum(r["held"]["messages_per_s"] is None for _, r in runs)
        rates = [r["held"]["messages_per_s"] for _, r in runs
                 if r["held"]["messages_per_s"] is not None]
        return (f"{min(rates):.1f}–{max(rates):.1f} per second" if rates else "") + (
            f"; not reached in {unreached} runs" if unreached else "")
    if key == "overshoot":
        o, w = worst(lambda r: r["stop"]["overshoot_mm"])
        return f"worst {o:.2f} mm ({w})"
    if key == "far":
        reached = sum(r["far"]["reached"] for _, r in runs)
        inside = sum(r["far"]["within_limits"] for _, r in runs)
        return f"reached in {reached} of {len(runs)} runs, within the limits in {inside}"
    return ""


def met(verdicts):
    if not verdicts:
        return "—"
    good = sum(v for v, _, _ in verdicts)
    return "yes" if good == len(verdicts) else f"no ({good} of {len(verdicts)} runs)"


def plot(report, path):
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        progress("matplotlib missing: no plot (pip install matplotlib)")
        return
    r = report["robots"][0]
    run = r["runs"][0]
    t = np.array(run["series"]["t"])
    v = np.abs(np.array(run["series"]["v"]))
    a = np.abs(np.array(run["series"]["a"]))
    keep = (t >= 1.0) & (t <= 9.0)
    fig, ax = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    ax[0].plot(t[keep], v[keep], lw=0.7)
    ax[0].axhline(1.0, color="k", ls="--", lw=1)
    ax[0].set_ylabel("|v| / limit")
    ax[1].plot(t[keep], a[keep], lw=0.7)
    ax[1].axhline(1.0, color="k", ls="--", lw=1)
    ax[1].set_ylabel("|a| / limit")
    ax[1].set_xlabel("s since the first target")
    ax[0].set_title(f"{r['robot']}: commanded by the mock controller, {run['rate_hz']:g} Hz "
                    f"teleop, bridge from the {run['bridge']} state, delay 0-"
                    f"{run['delay_ms']:g} ms (each joint a line)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    progress(f"wrote {path}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robots", default="panda,seed_7dof")
    ap.add_argument("--rates", default="50,100", help="target rates [Hz]")
    ap.add_argument("--bridges", default="measured,desired",
                    help="the controller's bridge modes: measured, desired "
                         "(interpolate_from_desired_state)")
    ap.add_argument("--delays", default="0,20,50,100",
                    help="delivery delays [ms]: each message uniform in [0, value]")
    ap.add_argument("--delay-from", choices=("receipt", "stamp"), default="receipt",
                    help="the delay counts from the controller's receipt (added to the "
                         "transport) or from the node's stamp (the whole link's delay)")
    ap.add_argument("--seconds", type=float, default=12.0, help="circle length [s]")
    ap.add_argument("--held", type=float, default=2.0, help="held phase, once reached [s]")
    ap.add_argument("--stop", type=float, default=1.5,
                    help="the circle resumed before the stream stops [s]")
    ap.add_argument("--no-far", action="store_true", help="skip the far-target phase")
    ap.add_argument("--quick", action="store_true",
                    help="6 s circles, no service calls (32 runs, about 7 minutes)")
    ap.add_argument("--calls", type=int, default=300, help="service calls (0: none)")
    ap.add_argument("--baseline", default=TODAY, metavar="JSON",
                    help="an earlier run's report: today's figures for the relative targets "
                         "(default: bench/baselines/teleop_today.json; '' for none)")
    ap.add_argument("--render", default=None, metavar="JSON",
                    help="no run: print the tables of an earlier run's report (with "
                         "--baseline, against that one)")
    ap.add_argument("--load", type=int, default=0, help="busy processes during the run")
    ap.add_argument("--seed", type=int, default=3, help="seeds the delays and the calls")
    ap.add_argument("--param", action="append", default=[], metavar="NAME:=VALUE",
                    help="a node parameter to override, e.g. trajectory.replan_lead:=0.03")
    ap.add_argument("--out", default=RESULTS)
    args = ap.parse_args(argv)
    args.baseline = args.baseline or None
    if args.render:
        with open(args.render) as f:
            report = json.load(f)
        report["settings"]["baseline"] = args.baseline
        print(markdown(report))
        return 0
    if args.quick:
        args.seconds, args.calls = 6.0, 0
    args.rates = [float(x) for x in args.rates.split(",")]
    args.delays = [float(x) for x in args.delays.split(",")]
    args.bridges = [x for x in args.bridges.split(",") if x]
    if any(b not in ("measured", "desired") for b in args.bridges):
        ap.error("--bridges takes measured and/or desired")
    if args.seconds < 2.0:
        ap.error("--seconds must be at least 2 (the steady part starts after 1 s)")
    os.makedirs(args.out, exist_ok=True)
    stop = multiprocessing.Event()
    burners = [multiprocessing.Process(target=burn, args=(stop,), daemon=True)
               for _ in range(args.load)]
    for b in burners:
        b.start()
    report = dict(report_header("teleop_bench.py", argv, dict(vars(args))), robots=[])
    try:
        base = 40 + os.getpid() % 150
        for k, name in enumerate(n for n in args.robots.split(",") if n):
            report["robots"].append(run_robot(name, args, base + k))
    finally:
        stop.set()
    report["load_end"] = load_average()
    text = markdown(report)
    path = write_report(args.out, "teleop_bench", report, text)
    plot(report, path + ".png")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
