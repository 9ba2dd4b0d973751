"""Adversarial inputs for the robustness bench and the fuzz tests: SolveIK requests with
random defects in any field (``RequestFactory``), garbage on joint_states and target_pose
(``TopicGarbage``) and valid requests for a flood (``flood_requests``)."""
import math
import threading
import time
from collections import Counter

import numpy as np

from bench.common import joint_range
from bench.harness import joint_state, pose_stamped
from ros2_residual_ik.ik.solver import MODES
from ros2_residual_ik.ros.answer_contract import SEED_LIMIT_TOLERANCE

SPECIAL_FLOATS = [math.nan, math.inf, -math.inf, 1e308, -1e308, 1.7976931348623157e308,
                  5e-324, -5e-324, 2.2250738585072014e-308, 1e-300, 1e154, -1e154,
                  0.0, -0.0, 1.0, -1.0]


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
        self.lo, self.hi = joint_range(robot)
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
        quat = quaternion(T)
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


def quaternion(T):
    """The (x, y, z, w) quaternion of a 4x4, by scipy (not the package's transforms)."""
    from scipy.spatial.transform import Rotation
    return Rotation.from_matrix(T[:3, :3]).as_quat()   # x y z w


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


def flood_requests(robot, rng, count):
    """``count`` valid requests (FK targets, seeds near them, default timeout) as tuples
    the workers turn into messages: (target 4x4, seed)."""
    lo, hi = joint_range(robot)
    out = []
    for _ in range(count):
        q = rng.uniform(lo, hi)
        out.append((robot.fk(q), np.clip(q + rng.uniform(-0.1, 0.1, robot.n), lo, hi)))
    return out
