#!/usr/bin/env python3
"""Robustness benchmark of the residual_ik node over real DDS (issue 9): adversarial
requests, a service flood, a target_pose burst, and the exit codes.

    .venv/bin/python bench/robustness.py                 # the full run (about 5 min)
    .venv/bin/python bench/robustness.py --quick         # a short one (about 1 min)

One node process (`python -m ros2_residual_ik.ros.node`, config/panda.yaml plus a fixed
frame `table`) runs in a DDS domain of its own; its RSS is read from /proc every second
over the whole run. This process is its client.

1. Adversarial: --adversarial SolveIK requests, each with random defects in any field
   (NaN, inf, +-1e308, denormals, zero and huge quaternions, empty and huge strings and
   arrays, repeated and unknown joint names, bad timeouts and modes), --window in flight
   at a time, while garbage and valid messages go to joint_states and target_pose at
   --garbage-rate Hz each. Every answer is checked independently of the node
   (``answer_problems``): its code must be documented and allowed for the defects of its
   request (``allowed_codes``); a SUCCESS must reach the request's own pose by FK
   (``oracle.pose_matrix`` of the raw message, ``oracle.check_solution``) within the
   limits; every published joint_trajectory is checked point by point
   (``trajectory_problems``).
2. Flood: valid requests at --flood-rate per second for --flood-seconds, from
   --flood-clients client processes, without waiting for answers (they send and take
   answers through the client handle, without an rclpy executor). Each must be answered,
   by a solution or busy (TIMED_OUT), within its timeout + 50 ms of being sent; latency is
   from sending to the DDS reception of the answer. The node's ~/stats give the rate it
   took requests off the queue, its throughput and its own late answers (taken to
   answered). A second, shorter flood at --overload-rate shows the drop rate above the
   rate the node can take requests off the queue.
3. Stream: target_pose at --stream-rate Hz for --stream-seconds, joint_states at 100 Hz;
   trajectories received, superseded and stale targets, bad points.
4. Stop: SIGINT to the node above (exit code); then a second node gets a 2 s solve and
   SIGTERM while it runs: the request must still be answered and the exit code be 0.

Results: bench/results/robustness-<time>.json and .md (gitignored); progress on stderr.
The checking functions are imported by test/test_fuzz.py, so the tests and the
benchmark hold the node to the same rules.
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import signal
import subprocess
import sys
import threading
import time
from collections import Counter

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402

from ros2_residual_ik.oracle import check_solution, limit_excess, pose_matrix  # noqa: E402
from ros2_residual_ik.solver import MODES  # noqa: E402
from ros2_residual_ik.ros.guard import RATE_SLACK  # noqa: E402

CONFIG = os.path.join(ROOT, "config", "panda.yaml")
TABLE = [0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]       # fixed frame `table`: x y z qx qy qz qw

# moveit_msgs/MoveItErrorCodes values, as SolveIK.srv mirrors them
SUCCESS, FAILURE, PLANNING_FAILED, TIMED_OUT = 1, 99999, -1, -6
INVALID_GOAL_CONSTRAINTS, INVALID_ROBOT_STATE = -16, -17
FRAME_TRANSFORM_FAILURE, NO_IK_SOLUTION = -21, -31
DOCUMENTED = {SUCCESS, FAILURE, PLANNING_FAILED, TIMED_OUT, INVALID_GOAL_CONSTRAINTS,
              INVALID_ROBOT_STATE, FRAME_TRANSFORM_FAILURE, NO_IK_SOLUTION}


# the node's defaults (ros/parameters.py), which the benchmark does not change
MAX_REQUEST_TIMEOUT = 10.0
MAX_FRAME_ID_LENGTH = 256
MAX_JOINT_STATE_LENGTH = 256
SEED_LIMIT_TOLERANCE = 1e-3
ROUNDING = 1e-12

SPECIAL_FLOATS = [math.nan, math.inf, -math.inf, 1e308, -1e308, 1.7976931348623157e308,
                  5e-324, -5e-324, 2.2250738585072014e-308, 1e-300, 1e154, -1e154,
                  0.0, -0.0, 1.0, -1.0]


def progress(text):
    print(f"[robustness {time.strftime('%H:%M:%S')}] {text}", file=sys.stderr, flush=True)


# -- the rules an answer is held to (shared with test/test_fuzz.py) -------------------------

class Context:
    """What the rules need to know of the node: its robot, the frames a target may be in
    (name -> 4x4 in the base frame, built by the oracle), the solver tolerance, whether a
    fresh joint state is being published, whether an objective is configured, and whether
    Cartesian trajectories are on."""

    def __init__(self, robot, frames, tolerance=1e-5, state_fresh=False,
                 has_objective=False, cartesian=False, default_timeout=0.005,
                 state_may_be_bad=False):
        self.robot = robot
        # garbage on joint_states may leave a state outside the limits: a request without
        # a seed may then be answered INVALID_ROBOT_STATE too
        self.state_may_be_bad = state_may_be_bad
        self.frames = dict(frames)
        self.frames.setdefault("", np.eye(4))
        self.frames.setdefault(robot.base_frame, np.eye(4))
        self.tolerance = tolerance
        self.state_fresh = state_fresh
        self.has_objective = has_objective
        self.cartesian = cartesian
        self.default_timeout = default_timeout


def frames_for(robot, names, poses):
    """The frame table of ``Context`` from fixed_frames.names / .poses values."""
    values = np.asarray(poses, dtype=float).reshape(-1)
    return {name: pose_matrix(values[7 * k:7 * k + 3], values[7 * k + 3:7 * k + 7])
            for k, name in enumerate(names)}


def _finite(values):
    return all(math.isfinite(v) for v in values)


def _seed_defective(ctx, seed) -> bool:
    """Whether a non-empty seed breaks the seed rules of docs/node.md."""
    robot = ctx.robot
    if max(len(seed.name), len(seed.position), len(seed.velocity),
           len(seed.effort)) > MAX_JOINT_STATE_LENGTH:
        return True
    positions = list(seed.position)
    if not seed.name:
        if len(positions) != robot.n:
            return True
        q = positions
    else:
        names = list(seed.name)
        if len(names) != len(positions) or len(set(names)) != len(names):
            return True
        if set(names) != set(robot.joint_names):
            return True
        by_name = dict(zip(names, positions))
        q = [by_name[n] for n in robot.joint_names]
    if not _finite(q):
        return True
    q = np.array(q)
    lim = robot.limited
    outside = np.maximum(robot.lower[lim] - q[lim], q[lim] - robot.upper[lim])
    return bool(np.any(outside > SEED_LIMIT_TOLERANCE))


def allowed_codes(ctx, request) -> set:
    """The codes docs/node.md allows for ``request``: one per defect it has; a request with
    none may be solved or not (and may be refused by a Cartesian plan). TIMED_OUT (busy) is
    allowed for any request sent over DDS and is added by the caller."""
    codes = set()
    state_may_be_refused = False
    t = request.timeout
    if not math.isfinite(t) or t < 0 or t > MAX_REQUEST_TIMEOUT:
        codes.add(INVALID_GOAL_CONSTRAINTS)
    if request.mode and (request.mode not in MODES
                         or (request.mode == "objective" and not ctx.has_objective)):
        codes.add(INVALID_GOAL_CONSTRAINTS)
    frame = request.target.header.frame_id
    if len(frame) > MAX_FRAME_ID_LENGTH or frame.lstrip("/") not in ctx.frames:
        codes.add(FRAME_TRANSFORM_FAILURE)
    p, o = request.target.pose.position, request.target.pose.orientation
    quaternion = (o.x, o.y, o.z, o.w)
    if not _finite((p.x, p.y, p.z)) or not _finite(quaternion) \
            or all(v == 0.0 for v in quaternion):
        codes.add(INVALID_GOAL_CONSTRAINTS)
    seed = request.seed
    if max(len(seed.name), len(seed.position), len(seed.velocity),
           len(seed.effort)) > MAX_JOINT_STATE_LENGTH:
        codes.add(INVALID_ROBOT_STATE)
    elif not seed.name and not seed.position:
        if not ctx.state_fresh:
            codes.add(INVALID_ROBOT_STATE)
        elif ctx.state_may_be_bad:       # the joint state is an input too
            state_may_be_refused = True
    elif _seed_defective(ctx, seed):
        codes.add(INVALID_ROBOT_STATE)
    if state_may_be_refused:
        codes.add(INVALID_ROBOT_STATE)
        if len(codes) > 1:
            return codes
    elif codes:
        return codes
    codes |= {SUCCESS, NO_IK_SOLUTION}
    if request.publish_trajectory and ctx.cartesian:
        codes.add(PLANNING_FAILED)
    return codes


def request_pose(ctx, request):
    """The request's own pose in the base frame, from the raw message (None if none)."""
    frame = request.target.header.frame_id.lstrip("/")
    p, o = request.target.pose.position, request.target.pose.orientation
    try:
        return ctx.frames[frame] @ pose_matrix((p.x, p.y, p.z), (o.x, o.y, o.z, o.w))
    except (KeyError, ValueError):
        return None


def trajectory_problems(robot, msg) -> list:
    """Why a JointTrajectory breaks the controller's rules or the robot's limits: every
    point finite, within the position limits, its velocity and acceleration within the
    robot's; time_from_start from 0 and strictly increasing; the last point at rest."""
    problems = []
    if list(msg.joint_names) != robot.joint_names:
        return [f"joint_names {list(msg.joint_names)[:8]}"]
    if not msg.points:
        return ["no points"]
    last_t = -1.0
    # the node's own last guard's allowance (ros2_residual_ik/ros/guard.py, RATE_SLACK)
    vmax = robot.max_velocity * (1 + RATE_SLACK)
    amax = robot.max_acceleration * (1 + RATE_SLACK)
    for k, point in enumerate(msg.points):
        t = point.time_from_start.sec + point.time_from_start.nanosec * 1e-9
        q, v, a = (np.array(x, dtype=float) for x in (point.positions, point.velocities,
                                                      point.accelerations))
        if not (q.shape == v.shape == a.shape == (robot.n,)):
            problems.append(f"point {k}: sizes {q.shape} {v.shape} {a.shape}")
            continue
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v)) and np.all(np.isfinite(a))):
            problems.append(f"point {k}: not finite")
        elif limit_excess(robot, q) > 1e-9:
            problems.append(f"point {k}: {limit_excess(robot, q):.3g} outside a limit")
        elif np.any(np.abs(v) > vmax) or np.any(np.abs(a) > amax):
            problems.append(f"point {k}: velocity {np.max(np.abs(v) / robot.max_velocity):.9g}"
                            f" or acceleration {np.max(np.abs(a) / robot.max_acceleration):.9g}"
                            " times the limit")
        if (k == 0 and t < 0.0) or (k > 0 and not t > last_t):
            problems.append(f"point {k}: time_from_start {t} not increasing")
        last_t = t
    if np.any(np.array(msg.points[-1].velocities) != 0.0):
        problems.append("the last point is not at rest")
    return problems


def answer_problems(ctx, request, response, over_dds=True) -> tuple[list, dict]:
    """(problems, facts) of one answer: problems break a rule (a false success, an
    undocumented or disallowed code, a solution or trajectory point outside the limits);
    facts are for counting (the code, whether the best effort of a failure happens to be
    within the tolerance)."""
    robot = ctx.robot
    code = response.error_code
    problems, facts = [], {"code": code}
    allowed = allowed_codes(ctx, request) | ({TIMED_OUT} if over_dds else set())
    if code not in DOCUMENTED:
        problems.append(f"undocumented code {code}")
    elif code not in allowed:
        problems.append(f"code {code} not allowed here (allowed {sorted(allowed)}): "
                        f"{response.message[:200]}")
    if response.success != (code == SUCCESS):
        problems.append(f"success={response.success} with code {code}")
    if len(response.message) > 2000:
        problems.append(f"message of {len(response.message)} characters")
    q = np.array(response.solution.position, dtype=float)
    if q.size:
        if q.shape != (robot.n,) or not np.all(np.isfinite(q)):
            problems.append(f"solution of shape {q.shape} or not finite")
        elif limit_excess(robot, q) > 0.0:
            problems.append(f"solution {limit_excess(robot, q):.3g} outside a limit")
    T = request_pose(ctx, request)
    orientation_tol = None if request.position_only else ctx.tolerance + ROUNDING
    verdict = None
    if T is not None and q.shape == (robot.n,):
        verdict = check_solution(robot, T, q, ctx.tolerance + ROUNDING, orientation_tol)
    if code == SUCCESS:
        if list(response.solution.name) != robot.joint_names:
            problems.append("solution names differ from the robot's joints")
        if verdict is None or not verdict.ok:
            problems.append("FALSE SUCCESS: " + (
                "no pose or no solution" if verdict is None else
                f"position error {verdict.position_error:.3g}, orientation error "
                f"{verdict.orientation_error:.3g}, limit excess {verdict.limit_excess:.3g}"))
        if request.publish_trajectory:
            bad = trajectory_problems(robot, response.trajectory)
            problems += [f"trajectory: {b}" for b in bad]
            end = robot.wrap(response.trajectory.points[-1].positions)
            if not bad and np.max(np.abs(end - robot.wrap(q))) > 1e-6:
                problems.append("trajectory does not end on the solution")
        elif response.trajectory.points:
            problems.append("a trajectory that was not asked for")
    else:
        if response.trajectory.points:
            problems.append(f"a trajectory with code {code}")
        facts["best_effort_within_tolerance"] = bool(verdict is not None and verdict.ok)
    return problems, facts


# -- adversarial requests -------------------------------------------------------------------

def _float(rng, typical):
    return float(rng.choice(SPECIAL_FLOATS)) if rng.random() < 0.5 else typical


def _text(rng, choices):
    r = rng.random()
    if r < 0.55:
        return str(rng.choice(choices))
    if r < 0.7:
        return ""
    if r < 0.8:
        return "".join(chr(int(c)) for c in rng.integers(32, 0x2FF, int(rng.integers(1, 40))))
    if r < 0.9:
        return "x" * int(rng.choice([255, 256, 257, 1000]))
    return "frame/" * int(rng.integers(1000, 20000))


class RequestFactory:
    """Random SolveIK requests for ``ctx``: about a third without defects (FK targets,
    seeds near them or none), the rest with one to three defective fields."""

    def __init__(self, ctx, rng, request_type):
        self.ctx, self.rng, self.Request = ctx, rng, request_type
        robot = ctx.robot
        self.lo = np.where(robot.limited, robot.lower, -np.pi)
        self.hi = np.where(robot.limited, robot.upper, np.pi)
        self.frame_names = [n for n in ctx.frames if n] + ["/" + robot.base_frame]

    def valid(self):
        rng, robot, ctx = self.rng, self.ctx.robot, self.ctx
        q = rng.uniform(self.lo, self.hi)
        frame = str(rng.choice(self.frame_names))
        T = np.linalg.inv(ctx.frames[frame.lstrip("/")]) @ robot.fk(q)
        req = self.Request()
        req.target.header.frame_id = frame
        x = req.target.pose.position
        x.x, x.y, x.z = (float(v) for v in T[:3, 3])
        quat = _quaternion(T)
        scale = float(rng.choice([1.0, 1.0, 1.0, 2.0, 1e-3, 1e154, 1e-300, -1.0]))
        o = req.target.pose.orientation
        o.x, o.y, o.z, o.w = (float(v) * scale for v in quat)
        kind = rng.random()
        if kind < 0.6:
            seed = np.clip(q + rng.uniform(-0.2, 0.2, robot.n), self.lo, self.hi)
            if rng.random() < 0.5:
                order = rng.permutation(robot.n)
                req.seed.name = [robot.joint_names[i] for i in order]
                req.seed.position = [float(seed[i]) for i in order]
            else:
                req.seed.position = [float(v) for v in seed]
        elif kind < 0.8:
            edge = np.where(rng.random(robot.n) < 0.5, robot.lower, robot.upper)
            edge = edge + rng.uniform(-SEED_LIMIT_TOLERANCE, SEED_LIMIT_TOLERANCE, robot.n) * 0.9
            req.seed.position = [float(v) for v in np.where(robot.limited, edge, 0.0)]
        req.timeout = float(rng.choice([0.0, 0.0, 0.005, 0.02, 5e-324]))
        req.mode = str(rng.choice(["", "", "speed", "distance"]))
        req.position_only = bool(rng.random() < 0.1)
        req.publish_trajectory = bool(rng.random() < 0.3)
        return req

    def adversarial(self):
        rng = self.rng
        req = self.valid()
        for _ in range(int(rng.integers(1, 4))):
            getattr(self, "_spoil_" + str(rng.choice(SPOILERS)))(req)
        return req

    def make(self):
        return self.valid() if self.rng.random() < 0.33 else self.adversarial()

    # one field each
    def _spoil_position(self, req):
        x = req.target.pose.position
        setattr(x, str(self.rng.choice(["x", "y", "z"])), _float(self.rng, 1e6))

    def _spoil_orientation(self, req):
        o = req.target.pose.orientation
        r = self.rng.random()
        if r < 0.3:
            o.x = o.y = o.z = o.w = 0.0
        elif r < 0.5:
            o.x, o.y, o.z, o.w = (float(v) for v in self.rng.normal(size=4) * 1e154)
        else:
            setattr(o, str(self.rng.choice(["x", "y", "z", "w"])), _float(self.rng, 3.0))

    def _spoil_frame(self, req):
        req.target.header.frame_id = _text(self.rng, self.frame_names + ["camera_link"])

    def _spoil_stamp(self, req):
        req.target.header.stamp.sec = int(self.rng.integers(-2**31, 2**31))
        req.target.header.stamp.nanosec = int(self.rng.integers(0, 2**32))

    def _spoil_timeout(self, req):
        req.timeout = _float(self.rng, float(self.rng.choice([-1.0, 11.0, 1e6])))

    def _spoil_mode(self, req):
        req.mode = _text(self.rng, list(MODES) + ["fastest", "SPEED", " speed"])

    def _spoil_seed_values(self, req):
        robot, rng = self.ctx.robot, self.rng
        q = list(req.seed.position) or [float(v) for v in robot.mid]
        i = int(rng.integers(0, len(q)))
        q[i] = _float(rng, float(rng.choice([10.0, robot.upper[i % robot.n] + 2e-3])))
        req.seed.position = q

    def _spoil_seed_names(self, req):
        robot, rng = self.ctx.robot, self.rng
        names = list(robot.joint_names)
        r = rng.random()
        if r < 0.25:
            names[int(rng.integers(0, len(names)))] = names[0]           # repeated
        elif r < 0.5:
            names[int(rng.integers(0, len(names)))] = "gripper_joint"    # unknown
        elif r < 0.65:
            names = names[:-1]                                           # missing
        elif r < 0.8:
            names = names + ["gripper_joint"]                            # extra
        else:
            names = [_text(rng, names) for _ in names]
        req.seed.name = names
        if not req.seed.position:
            req.seed.position = [float(v) for v in robot.mid]

    def _spoil_seed_size(self, req):
        rng = self.rng
        size = int(rng.choice([0, 1, 6, 8, 256, 257, 5000]))
        field = str(rng.choice(["name", "position", "velocity", "effort"]))
        if field == "name":
            setattr(req.seed, field, ["j"] * size)
        else:
            setattr(req.seed, field, [float(v) for v in rng.normal(size=size)])

    def _spoil_flags(self, req):
        req.position_only = not req.position_only
        req.publish_trajectory = not req.publish_trajectory


SPOILERS = ["position", "orientation", "frame", "stamp", "timeout", "mode", "seed_values",
            "seed_names", "seed_size", "flags"]


def _quaternion(T):
    from scipy.spatial.transform import Rotation
    return Rotation.from_matrix(T[:3, :3]).as_quat()   # x y z w


# -- the run --------------------------------------------------------------------------------

def percentiles(values_ms):
    a = np.asarray(values_ms, dtype=float)
    if a.size == 0:
        return {"n": 0}
    return {"n": int(a.size), "median_ms": float(np.median(a)),
            "p99_ms": float(np.percentile(a, 99)), "max_ms": float(np.max(a))}


def rss_kib(pid):
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


class NodeProcess:
    """The node under test as a subprocess, its RSS sampled once a second."""

    def __init__(self, domain, log_path, extra=()):
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain),
                   ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        env.pop("ROS_LOCALHOST_ONLY", None)
        self.log = open(log_path, "w")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "ros2_residual_ik.ros.node", "--ros-args",
             "--params-file", CONFIG, "-p", "fixed_frames.names:=[table]",
             "-p", f"fixed_frames.poses:={TABLE}", *extra,
             "--log-level", "residual_ik:=warn"],
            cwd=ROOT, env=env, stdout=self.log, stderr=subprocess.STDOUT)
        self.rss = []          # (monotonic time, KiB)
        self._stop = threading.Event()
        self._sampler = threading.Thread(target=self._sample, daemon=True)
        self._sampler.start()

    def _sample(self):
        while not self._stop.is_set() and self.proc.poll() is None:
            kib = rss_kib(self.proc.pid)
            if kib is not None:
                self.rss.append((time.monotonic(), kib))
            self._stop.wait(1.0)

    def alive(self):
        return self.proc.poll() is None

    def cpu_seconds(self):
        """User + system CPU time the node has used [s] (all its threads)."""
        try:
            with open(f"/proc/{self.proc.pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        except OSError:
            return math.nan

    def stop(self, sig=signal.SIGINT, timeout=30.0):
        """Send ``sig``; the exit code (None if it had to be killed)."""
        self._stop.set()
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            code = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            code = None
        self.log.close()
        return code


class Client:
    """This process's side: a SolveIK client, the topic publishers, the trajectory and
    ~/stats subscriptions, spinning on a thread of its own."""

    def __init__(self, domain, name="robustness"):
        import rclpy
        from geometry_msgs.msg import PoseStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String
        from trajectory_msgs.msg import JointTrajectory
        from ros2_residual_ik_interfaces.srv import SolveIK
        self.SolveIK = SolveIK
        self.rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        # a deep response queue: no answer may be lost on this side of the link
        self.cli = self.node.create_client(
            SolveIK, "solve_ik", qos_profile=QoSProfile(depth=100_000,
                                                        reliability=ReliabilityPolicy.RELIABLE))
        self.js_pub = self.node.create_publisher(JointState, "joint_states", 100)
        self.target_pub = self.node.create_publisher(PoseStamped, "target_pose", 100)
        self.lock = threading.Lock()
        self.trajectories = []
        self.stats = {}
        self.stats_count = 0
        self.node.create_subscription(JointTrajectory, "joint_trajectory", self._on_traj, 10_000)
        self.node.create_subscription(String, "residual_ik/stats", self._on_stats, 10)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _on_traj(self, msg):
        with self.lock:
            self.trajectories.append((time.monotonic(), msg))

    def _on_stats(self, msg):
        with self.lock:
            self.stats = json.loads(msg.data)
            self.stats_count += 1

    def fresh_stats(self, timeout=5.0):
        """The node's counters from a ~/stats message published after this call."""
        with self.lock:
            seen = self.stats_count
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            with self.lock:
                if self.stats_count >= seen + 2:
                    return dict(self.stats)
            time.sleep(0.05)
        with self.lock:
            return dict(self.stats)

    def take_trajectories(self):
        with self.lock:
            out, self.trajectories = self.trajectories, []
        return out

    def call(self, request, timeout=30.0):
        done = threading.Event()
        future = self.cli.call_async(request)
        future.add_done_callback(lambda _: done.set())
        done.wait(timeout)
        return future.result() if future.done() else None

    def close(self):
        self.executor.shutdown()
        self.thread.join(5.0)
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.ctx)


def joint_state(robot, q, names=None):
    from sensor_msgs.msg import JointState
    msg = JointState()
    msg.name = list(names if names is not None else robot.joint_names)
    msg.position = [float(v) for v in q]
    return msg


def pose_stamped(T, frame="", stamp=None):
    from ros2_residual_ik.ros.conversions import pose_stamped_from_matrix
    return pose_stamped_from_matrix(T, frame, stamp)


class TopicGarbage:
    """joint_states and target_pose at ``rate`` Hz each: a valid state every time (so a
    fresh one exists), then a garbage one; valid and garbage targets alternating."""

    def __init__(self, client, robot, rng, rate):
        self.client, self.robot, self.rng, self.period = client, robot, rng, 1.0 / rate
        self.stop = threading.Event()
        self.sent = Counter()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _garbage_state(self):
        robot, rng = self.robot, self.rng
        r = rng.random()
        if r < 0.3:
            return joint_state(robot, [float(rng.choice(SPECIAL_FLOATS))
                                       for _ in robot.joint_names])
        if r < 0.5:
            return joint_state(robot, [0.0] * 3000, ["j"] * 3000)
        if r < 0.7:
            return joint_state(robot, [0.1, 0.2], robot.joint_names[:3])      # mismatched
        if r < 0.85:
            return joint_state(robot, rng.normal(size=4), ["gripper", robot.joint_names[0],
                                                           robot.joint_names[0], ""])
        return joint_state(robot, robot.mid + rng.uniform(-5, 5, robot.n))   # off limits

    def _garbage_target(self):
        robot, rng = self.robot, self.rng
        T = robot.fk(robot.random_q(rng))
        msg = pose_stamped(T, str(rng.choice(["", robot.base_frame, "table", "nowhere",
                                              "x" * 300])))
        r = rng.random()
        o, p = msg.pose.orientation, msg.pose.position
        if r < 0.3:
            o.x, o.y, o.z, o.w = (v * float(rng.choice([1e154, 1e-300, 0.0, 1e300]))
                                  for v in (o.x, o.y, o.z, o.w))
        elif r < 0.6:
            setattr(p, str(rng.choice(["x", "y", "z"])), float(rng.choice(SPECIAL_FLOATS)))
        elif r < 0.8:
            msg.header.stamp.sec = int(rng.integers(0, 2**31))
        return msg

    def _run(self):
        robot, rng = self.robot, self.rng
        k = 0
        start = time.monotonic()
        while not self.stop.is_set():
            k += 1
            q = np.clip(robot.mid + rng.uniform(-0.3, 0.3, robot.n), robot.lower, robot.upper)
            self.client.js_pub.publish(joint_state(robot, q))
            self.client.js_pub.publish(self._garbage_state())
            if k % 2:
                T = robot.fk(robot.random_q(rng))
                self.client.target_pub.publish(pose_stamped(T))
                self.sent["valid_targets"] += 1
            else:
                self.client.target_pub.publish(self._garbage_target())
                self.sent["garbage_targets"] += 1
            self.sent["states"] += 2
            wait = start + k * self.period - time.monotonic()
            if wait > 0:
                time.sleep(wait)


def check_trajectories(robot, received):
    bad_points = 0
    examples = []
    for _, msg in received:
        problems = trajectory_problems(robot, msg)
        bad_points += len(problems)
        examples += problems[:2]
    return {"trajectories": len(received), "bad_points": bad_points,
            "points": int(sum(len(m.points) for _, m in received)),
            "examples": examples[:10]}


def adversarial_phase(client, robot, args, rng):
    from ros2_residual_ik_interfaces.srv import SolveIK
    ctx = Context(robot, frames_for(robot, ["table"], TABLE), state_fresh=True,
                  state_may_be_bad=True)
    factory = RequestFactory(ctx, rng, SolveIK.Request)
    garbage = TopicGarbage(client, robot, np.random.default_rng(args.seed + 1),
                           args.garbage_rate)
    client.take_trajectories()
    garbage.thread.start()
    codes, problems, facts_within = Counter(), [], 0
    false_success = undocumented = disallowed = unanswered = 0
    window = threading.Semaphore(args.window)
    lock = threading.Lock()
    pending = []
    t0 = time.monotonic()

    def record(request, future):
        nonlocal false_success, undocumented, disallowed, facts_within, unanswered
        response = future.result()
        found, facts = answer_problems(ctx, request, response)
        with lock:
            codes[facts["code"]] += 1
            facts_within += bool(facts.get("best_effort_within_tolerance"))
            false_success += any("FALSE SUCCESS" in p for p in found)
            undocumented += any("undocumented" in p for p in found)
            disallowed += any("not allowed" in p for p in found)
            if found and len(problems) < 30:
                problems.append(found[:3])
        window.release()

    for k in range(args.adversarial):
        window.acquire()
        request = factory.make()
        future = client.cli.call_async(request)
        future.add_done_callback(lambda f, r=request: record(r, f))
        pending.append(future)
        if (k + 1) % max(1, args.adversarial // 5) == 0:
            progress(f"  adversarial: {k + 1}/{args.adversarial} sent, codes {dict(codes)}")
    end = time.monotonic() + 30.0
    while time.monotonic() < end and not all(f.done() for f in pending):
        time.sleep(0.05)
    elapsed = time.monotonic() - t0
    unanswered = sum(not f.done() for f in pending)
    garbage.stop.set()
    garbage.thread.join(5.0)
    time.sleep(1.0)   # the last trajectories
    stats = client.fresh_stats()
    trajectories = check_trajectories(robot, client.take_trajectories())
    return {"requests": args.adversarial, "seconds": elapsed, "codes": dict(codes),
            "unanswered": unanswered, "false_successes": false_success,
            "undocumented_codes": undocumented, "disallowed_codes": disallowed,
            "best_efforts_within_tolerance": facts_within,
            "problems": problems, "topics_sent": dict(garbage.sent),
            "trajectories_checked": trajectories, "node_stats": stats}


def flood_requests(robot, rng, count):
    """``count`` valid requests (FK targets, seeds near them, default timeout) as tuples
    the workers turn into messages: (target 4x4, seed)."""
    lo = np.where(robot.limited, robot.lower, -np.pi)
    hi = np.where(robot.limited, robot.upper, np.pi)
    out = []
    for _ in range(count):
        q = rng.uniform(lo, hi)
        out.append((robot.fk(q), np.clip(q + rng.uniform(-0.1, 0.1, robot.n), lo, hi)))
    return out


def flood_worker(args):
    """One flood client (a process of its own): requests at --rate for --seconds from the
    wall-clock time --start; every answer's times and code to --out (JSON).

    It sends and takes answers through the client's handle, without an rclpy executor,
    so that little of its own time goes into the figures: a request's latency is from
    just before it is sent to the DDS reception time of its answer (both on this machine's
    clock); the node's reply time is the answer's DDS source time."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from ros2_residual_ik import load_robot
    from ros2_residual_ik_interfaces.srv import SolveIK
    robot = load_robot(CONFIG)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=args.domain)
    node = rclpy.create_node(f"flood_{args.seed}", context=ctx)
    cli = node.create_client(SolveIK, "solve_ik", qos_profile=QoSProfile(
        depth=100_000, reliability=ReliabilityPolicy.RELIABLE))
    count = int(args.rate * args.seconds)
    messages = []
    for T, seed in flood_requests(robot, np.random.default_rng(args.seed), count):
        req = SolveIK.Request()
        req.target = pose_stamped(T)
        req.seed.name = robot.joint_names
        req.seed.position = [float(v) for v in seed]
        messages.append(req)
    if not cli.wait_for_service(timeout_sec=60.0):
        raise SystemExit("no service")
    sent = np.zeros(count, dtype=np.int64)
    source = np.zeros(count, dtype=np.int64)
    received = np.zeros(count, dtype=np.int64)
    codes = np.zeros(count, dtype=np.int64)
    index = {}
    lock = threading.Lock()
    stop = threading.Event()

    def receive():
        while not stop.is_set():
            with lock:
                header, response = cli.handle.take_response(SolveIK.Response)
            if header is None:
                time.sleep(0.0005)
                continue
            k = index.get(header.request_id.sequence_number)
            if k is not None:
                source[k], received[k] = header.source_timestamp, header.received_timestamp
                codes[k] = response.error_code
    receiver = threading.Thread(target=receive, daemon=True)
    receiver.start()
    while time.time() < args.start:
        time.sleep(0.001)
    cpu0 = time.process_time()
    t0 = time.monotonic()
    for k, req in enumerate(messages):
        wait = t0 + k / args.rate - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        with lock:
            sent[k] = time.time_ns()
            index[cli.handle.send_request(req)] = k
    send_seconds = time.monotonic() - t0
    cpu = time.process_time() - cpu0
    end = time.monotonic() + 3.0
    while time.monotonic() < end and np.any(received == 0):
        time.sleep(0.05)
    stop.set()
    receiver.join(2.0)
    answered = received > 0
    with open(args.out, "w") as f:
        json.dump({"sent": (sent * 1e-9).tolist(),
                   "answered": np.where(answered, received * 1e-9, np.nan).tolist(),
                   "replied": np.where(answered, source * 1e-9, np.nan).tolist(),
                   "codes": codes.tolist(), "send_seconds": send_seconds,
                   "cpu_seconds": cpu}, f)
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)
    return 0


def flood_phase(client, node, domain, args, rate, seconds, label):
    """--flood-clients worker processes at ``rate`` in total for ``seconds``."""
    workers, outs = [], []
    start = time.time() + 8.0   # they load the robot and discover the service first
    stats0 = client.fresh_stats()
    for k in range(args.flood_clients):
        out = os.path.join(args.out, f"flood-{label}-{k}.json")
        outs.append(out)
        workers.append(subprocess.Popen(
            [sys.executable, os.path.abspath(__file__), "--flood-worker", "--domain",
             str(domain), "--rate", str(rate / args.flood_clients), "--seconds", str(seconds),
             "--start", str(start), "--seed", str(100 + k), "--worker-out", out],
            cwd=ROOT))
    while time.time() < start:
        time.sleep(0.01)
    cpu0, load0 = node.cpu_seconds(), os.getloadavg()[0]
    time.sleep(seconds)
    node_cpu = (node.cpu_seconds() - cpu0) / seconds
    load1 = os.getloadavg()[0]
    for w in workers:
        w.wait(timeout=seconds + 120)
    stats1 = client.fresh_stats()
    sent, lat, reply, codes, send_seconds, client_cpu = [], [], [], [], [], 0.0
    for out in outs:
        with open(out) as f:
            data = json.load(f)
        s, a, rp, c = (np.array(data[k], dtype=float) for k in ("sent", "answered",
                                                                 "replied", "codes"))
        sent.append(s)
        lat.append(a - s)
        reply.append(rp - s)
        codes.append(c)
        send_seconds.append(data["send_seconds"])
        client_cpu += data["cpu_seconds"] / seconds
    sent, lat, codes = np.concatenate(sent), np.concatenate(lat), np.concatenate(codes)
    reply = np.concatenate(reply)
    ok = ~np.isnan(lat)
    timeout = 0.005             # every flood request uses the default solver.timeout
    late = int(np.sum(lat[ok] > timeout + 0.05))
    taken = stats1.get("service_calls", 0) - stats0.get("service_calls", 0)
    busy = stats1.get("service_busy", 0) - stats0.get("service_busy", 0)
    solved = stats1.get("service_succeeded", 0) - stats0.get("service_succeeded", 0)
    node_late = stats1.get("service_late", 0) - stats0.get("service_late", 0)
    code_counts = Counter(int(c) for c in codes[ok])
    return {"rate_requested": rate, "seconds": seconds, "clients": args.flood_clients,
            "sent": int(sent.size), "send_seconds_max": float(max(send_seconds)),
            "answered": int(ok.sum()), "unanswered": int((~ok).sum()),
            "drop_rate": float((~ok).sum() / max(1, sent.size)),
            "answered_late": late, "codes": {str(k): v for k, v in code_counts.items()},
            "latency_all": percentiles(lat[ok] * 1e3),
            "node_reply_after_send": percentiles(reply[ok] * 1e3),
            "latency_busy": percentiles(lat[ok & (codes == TIMED_OUT)] * 1e3),
            "latency_solved": percentiles(lat[ok & (codes != TIMED_OUT)] * 1e3),
            "node_taken": taken, "node_taken_per_s": taken / seconds,
            "node_busy": busy, "node_solved": solved, "node_late": node_late,
            "node_in_node_max_ms_so_far": stats1.get("service_in_node_max_ms"),
            "node_throughput_per_s": (taken - busy) / seconds,
            "node_cpu_cores": node_cpu, "clients_cpu_cores": client_cpu,
            "load_average_1min": [load0, load1]}


def stream_phase(client, robot, args, rng):
    """target_pose at --stream-rate Hz for --stream-seconds (joint_states at 100 Hz)."""
    client.take_trajectories()
    stats0 = client.fresh_stats()
    q_home = np.clip(robot.mid + 0.2, robot.lower, robot.upper)
    T0 = robot.fk(q_home)
    count = int(args.stream_rate * args.stream_seconds)
    every = max(1, int(args.stream_rate / 100))
    t0 = time.monotonic()
    last_T = T0
    for k in range(count):
        wait = t0 + k / args.stream_rate - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        if k % every == 0:
            client.js_pub.publish(joint_state(robot, q_home))
        phase = 2 * np.pi * k / (args.stream_rate * 4.0)
        last_T = T0.copy()
        last_T[:3, 3] += 0.05 * np.array([np.cos(phase) - 1.0, np.sin(phase), 0.0])
        client.target_pub.publish(pose_stamped(last_T, stamp=client.node.get_clock()
                                               .now().to_msg()))
    send_seconds = time.monotonic() - t0
    for _ in range(20):   # the state stays fresh while the last targets are solved
        client.js_pub.publish(joint_state(robot, q_home))
        time.sleep(0.05)
    stats1 = client.fresh_stats()
    received = client.take_trajectories()
    delta = {k: stats1.get(k, 0) - stats0.get(k, 0) for k in
             ("targets_received", "targets_solved", "targets_superseded", "targets_stale",
              "targets_failed", "guard_rejections")}
    last_ok = False
    if received:
        q = np.array(received[-1][1].points[-1].positions)
        last_ok = check_solution(robot, last_T, q, 1e-5 + ROUNDING, 1e-5 + ROUNDING).ok
    return {"rate_hz": args.stream_rate, "seconds": args.stream_seconds, "sent": count,
            "send_seconds": send_seconds, "node": delta,
            "accounted": delta["targets_received"] == sum(
                delta[k] for k in ("targets_solved", "targets_superseded", "targets_stale",
                                   "targets_failed")),
            "last_trajectory_reaches_last_target": bool(last_ok),
            "trajectories_checked": check_trajectories(robot, received)}


def sigterm_phase(domain, args, robot):
    """A second node: SIGTERM while it solves an 8 s request, with two more waiting in its
    queue (service.max_queue_wait raised so that they wait): all three must be answered."""
    from ros2_residual_ik_interfaces.srv import SolveIK
    node = NodeProcess(domain, os.path.join(args.out, "node-sigterm.log"),
                       extra=("-p", "service.max_queue_wait:=20.0"))
    client = Client(domain, name="sigterm_client")

    def wait_taken(n):
        end = time.monotonic() + 20.0
        while client.fresh_stats(3.0).get("service_calls", 0) < n and \
                time.monotonic() < end:
            pass
    try:
        if not client.cli.wait_for_service(timeout_sec=120.0):
            raise RuntimeError("the node did not come up")
        far = robot.fk(robot.mid)
        far[:3, 3] = [5.0, 0.0, 0.0]
        futures = []
        for k in range(3):
            req = SolveIK.Request()
            req.target = pose_stamped(far if k == 0 else robot.fk(robot.mid))
            req.seed.position = [float(v) for v in robot.mid]
            req.timeout = 8.0 if k == 0 else 0.0
            futures.append(client.cli.call_async(req))
            if k in (0, 2):
                wait_taken(k + 1)
        solving = not futures[0].done()
        code = node.stop(signal.SIGTERM)
        end = time.monotonic() + 5.0
        while time.monotonic() < end and not all(f.done() for f in futures):
            time.sleep(0.05)
        answers = [f.result().error_code if f.done() else None for f in futures]
    finally:
        client.close()
        if node.alive():
            node.stop(signal.SIGKILL)
    return {"signal_during_solve": solving, "exit_code": code, "answers": answers,
            "all_answered": all(a is not None for a in answers)}


def markdown(r):
    lines = [f"# Robustness benchmark ({r['date']})", "",
             f"Command: `{r['command']}`  ", f"Machine: {r['machine']}  ",
             f"Load average at start / end: {r['load_start']} / {r['load_end']}", ""]
    if "adversarial" in r:
        lines += _adversarial_lines(r)
    if r["floods"]:
        lines += _flood_lines(r)
    if "stream" in r:
        lines += _stream_lines(r)
    lines += ["## Memory and exit", "",
              f"RSS after warm-up {r['rss']['start_mib']:.1f} MiB, at the end "
              f"{r['rss']['end_mib']:.1f} MiB, peak {r['rss']['peak_mib']:.1f} MiB: growth "
              f"{r['rss']['growth_mib']:.1f} MiB over {r['rss']['seconds']:.0f} s.  ",
              f"Exit code on SIGINT: {r['exit_sigint']}."]
    if "sigterm" in r:
        lines.append(f"On SIGTERM during a solve: {r['sigterm']['exit_code']} (answers "
                     f"{r['sigterm']['answers']}).")
    lines.append("")
    return "\n".join(lines)


def _adversarial_lines(r):
    a = r["adversarial"]
    lines = ["## Adversarial requests (panda, over DDS, garbage on both topics)", "",
             "| requests | answered | false successes | undocumented codes | disallowed codes "
             "| node crashes | trajectories checked | points | bad points |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
             f"| {a['requests']} | {a['requests'] - a['unanswered']} | {a['false_successes']} "
             f"| {a['undocumented_codes']} | {a['disallowed_codes']} "
             f"| {0 if r['node_alive_after_all'] else 1} "
             f"| {a['trajectories_checked']['trajectories']} "
             f"| {a['trajectories_checked']['points']} "
             f"| {a['trajectories_checked']['bad_points']} |", "",
             f"Codes: {a['codes']}; {a['seconds']:.1f} s.", ""]
    return lines


def _flood_lines(r):
    lines = ["## Service floods", "",
             "| rate req/s x s | clients | sent | answered | unanswered (drop rate) "
             "| later than timeout + 50 ms (client / in node) | busy | solved "
             "| taken by node /s | throughput /s | latency median / p99 / max ms "
             "| node / clients CPU cores |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---|"]
    for f in r["floods"]:
        lat = f["latency_all"]
        lines.append(
            f"| {f['rate_requested']:g} x {f['seconds']:g} | {f['clients']} | {f['sent']} "
            f"| {f['answered']} | {f['unanswered']} ({100 * f['drop_rate']:.2f} %) "
            f"| {f['answered_late']} / {f['node_late']} | {f['node_busy']} "
            f"| {f['node_solved']} | {f['node_taken_per_s']:.0f} "
            f"| {f['node_throughput_per_s']:.0f} "
            f"| {lat.get('median_ms', math.nan):.1f} / {lat.get('p99_ms', math.nan):.1f} / "
            f"{lat.get('max_ms', math.nan):.1f} "
            f"| {f['node_cpu_cores']:.2f} / {f['clients_cpu_cores']:.2f} |")
    return lines + [""]


def _stream_lines(r):
    s = r["stream"]
    n = s["node"]
    return ["## target_pose burst", "",
              "| rate x s | sent | received | solved | superseded | stale | failed "
              "| trajectories | bad points | last reaches last target |",
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|",
              f"| {s['rate_hz']:g} Hz x {s['seconds']:g} s | {s['sent']} "
              f"| {n['targets_received']} | {n['targets_solved']} | {n['targets_superseded']} "
              f"| {n['targets_stale']} | {n['targets_failed']} "
              f"| {s['trajectories_checked']['trajectories']} "
              f"| {s['trajectories_checked']['bad_points']} "
              f"| {s['last_trajectory_reaches_last_target']} |", ""]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--adversarial", type=int, default=10_000)
    ap.add_argument("--window", type=int, default=4, help="adversarial requests in flight")
    ap.add_argument("--garbage-rate", type=float, default=200.0)
    ap.add_argument("--flood-rate", type=float, default=1000.0)
    ap.add_argument("--flood-seconds", type=float, default=60.0)
    ap.add_argument("--flood-clients", type=int, default=2)
    ap.add_argument("--overload-rate", type=float, default=3000.0,
                    help="a second, shorter flood above the node's take rate (0: none)")
    ap.add_argument("--overload-seconds", type=float, default=10.0)
    ap.add_argument("--stream-rate", type=float, default=1000.0)
    ap.add_argument("--stream-seconds", type=float, default=60.0)
    ap.add_argument("--quick", action="store_true",
                    help="2000 adversarial, 10 s floods and stream")
    ap.add_argument("--only", default="adversarial,flood,stream,stop",
                    help="phases to run (a comma list of adversarial, flood, stream, stop)")
    ap.add_argument("--node-param", action="append", default=[], metavar="NAME:=VALUE",
                    help="a parameter for the node under test, e.g. service.qos_depth:=50")
    ap.add_argument("--seed", type=int, default=9)
    ap.add_argument("--out", default=os.path.join(ROOT, "bench", "results"))
    # a flood client process (started by the run itself)
    ap.add_argument("--flood-worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--domain", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--rate", type=float, help=argparse.SUPPRESS)
    ap.add_argument("--seconds", type=float, help=argparse.SUPPRESS)
    ap.add_argument("--start", type=float, help=argparse.SUPPRESS)
    ap.add_argument("--worker-out", dest="worker_out", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.flood_worker:
        args.out = args.worker_out
        return flood_worker(args)
    if args.quick:
        args.adversarial, args.flood_seconds, args.stream_seconds = 2000, 10.0, 10.0
        args.overload_seconds = 5.0
    os.makedirs(args.out, exist_ok=True)
    from ros2_residual_ik import load_robot
    robot = load_robot(CONFIG)
    robot.fk(robot.mid)
    domain = 20 + os.getpid() % 150
    report = {"date": datetime.datetime.now().isoformat(timespec="seconds"),
              "command": " ".join(["bench/robustness.py"] + (argv or sys.argv[1:])),
              "machine": f"{platform.platform()}, {os.cpu_count()} CPUs, Python "
                         f"{platform.python_version()}",
              "settings": vars(args), "load_start": " ".join(f"{x:.2f}"
                                                             for x in os.getloadavg())}
    phases = set(args.only.split(","))
    node = NodeProcess(domain, os.path.join(args.out, "node-robustness.log"),
                       extra=[x for p in args.node_param for x in ("-p", p)])
    client = Client(domain)
    rng = np.random.default_rng(args.seed)
    try:
        if not client.cli.wait_for_service(timeout_sec=120.0):
            raise RuntimeError("the node did not come up")
        progress("warm-up: 200 valid requests")
        for T, seed in flood_requests(robot, rng, 200):
            req = client.SolveIK.Request()
            req.target = pose_stamped(T)
            req.seed.position = [float(v) for v in seed]
            client.call(req)
        time.sleep(1.5)
        rss_start = (time.monotonic(), rss_kib(node.proc.pid))
        progress(f"adversarial: {args.adversarial} requests, garbage at {args.garbage_rate:g} "
                 "Hz on joint_states and target_pose")
        if "adversarial" in phases:
            report["adversarial"] = adversarial_phase(client, robot, args, rng)
        report["floods"] = []
        for rate, seconds, label in ((args.flood_rate, args.flood_seconds, "flood"),
                                     (args.overload_rate, args.overload_seconds, "overload")):
            if rate > 0 and seconds > 0 and "flood" in phases:
                progress(f"{label}: {rate:g} requests/s for {seconds:g} s from "
                         f"{args.flood_clients} client processes")
                report["floods"].append(flood_phase(client, node, domain, args, rate, seconds,
                                                    label))
                progress(f"  {report['floods'][-1]}")
        if "stream" in phases:
            progress(f"stream: target_pose at {args.stream_rate:g} Hz for "
                     f"{args.stream_seconds:g} s")
            report["stream"] = stream_phase(client, robot, args, rng)
        report["node_alive_after_all"] = node.alive()
        time.sleep(1.5)
        samples = [kib for t, kib in node.rss if t >= rss_start[0]]
        end_kib = samples[-1] if samples else rss_start[1]
        report["rss"] = {"start_mib": rss_start[1] / 1024, "end_mib": end_kib / 1024,
                         "peak_mib": max(samples or [rss_start[1]]) / 1024,
                         "growth_mib": (end_kib - rss_start[1]) / 1024,
                         "seconds": time.monotonic() - rss_start[0],
                         "series_mib": [round(k / 1024, 2) for _, k in node.rss]}
    finally:
        client.close()
        report["exit_sigint"] = node.stop(signal.SIGINT)
    if "stop" in phases:
        progress("SIGTERM during a solve, on a second node")
        report["sigterm"] = sigterm_phase(domain + 1, args, robot)
    report["load_end"] = " ".join(f"{x:.2f}" for x in os.getloadavg())
    stamp = time.strftime("%Y%m%d-%H%M%S")
    base = os.path.join(args.out, f"robustness-{stamp}")
    with open(base + ".json", "w") as f:
        json.dump(report, f, indent=1, default=str)
    text = markdown(report)
    with open(base + ".md", "w") as f:
        f.write(text)
    print(text)
    progress(f"wrote {base}.json and {base}.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
