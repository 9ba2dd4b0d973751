"""Fuzz tests (hypothesis) over every field of SolveIK.Request, JointState and PoseStamped:
NaN, inf, +-1e308, denormals, zero and huge quaternions, empty and huge strings and
arrays, repeated and unknown names.

1. The conversion functions directly: they return a valid result or raise the named error.
2. The node's request handling in-process (``ResidualIKNode._serve``, no DDS): every
   answer's code is documented and allowed for its input, a SUCCESS reaches the request's
   own pose by the independent FK check, nothing is outside the limits
   (``ros2_residual_ik.ros.answer_contract``, the rules the robustness bench holds it to).
3. A real-DDS smoke run of the same property, with garbage on joint_states and
   target_pose meanwhile; every published trajectory is checked point by point.
"""
import math
import os
import threading
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import ROOT

rclpy = pytest.importorskip("rclpy")
srv = pytest.importorskip("ros2_residual_ik_interfaces.srv",
                          reason="interface package not built (scripts/setup_env.sh)")

from geometry_msgs.msg import Pose, PoseStamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from bench.adversarial import SPECIAL_FLOATS, quaternion  # noqa: E402
from bench.harness import TABLE  # noqa: E402
from ros2_residual_ik import load_robot  # noqa: E402
from ros2_residual_ik.errors import InvalidSeedError, InvalidTargetError  # noqa: E402
from ros2_residual_ik.oracle import pose_matrix  # noqa: E402
from ros2_residual_ik.ros import answer_contract as rules  # noqa: E402
from ros2_residual_ik.ros import codes as C  # noqa: E402
from ros2_residual_ik.ros.conversions import (  # noqa: E402
    joint_state_size_error,
    matrix_from_pose,
    seed_from_joint_state,
)
from ros2_residual_ik.ros.joint_states import JointStateCache  # noqa: E402
from ros2_residual_ik.ros.node import ResidualIKNode  # noqa: E402

SolveIK = srv.SolveIK
CONFIG = os.path.join(ROOT, "config", "panda.yaml")
ROBOT = load_robot(CONFIG)
NAMES = ROBOT.joint_names
FRAMES = rules.frames_for(ROBOT, ["table"], TABLE)
FRAME_OVERRIDES = [Parameter("fixed_frames.names", value=["table"]),
                   Parameter("fixed_frames.poses", value=TABLE)]

# -- strategies ----------------------------------------------------------------------------

special = st.sampled_from(SPECIAL_FLOATS)
any_float = st.one_of(special, st.floats(allow_nan=True, allow_infinity=True),
                      st.floats(-3.0, 3.0))
names = st.one_of(st.sampled_from(NAMES), st.sampled_from(["gripper_joint", "", "  "]),
                  st.text(max_size=30))
huge_text = st.builds(lambda k, s: s * k, st.sampled_from([256, 257, 2000, 100_000]),
                      st.sampled_from(["x", "ä", "/"]))
frames = st.one_of(st.sampled_from(["", ROBOT.base_frame, "/" + ROBOT.base_frame, "table",
                                    "/table", "camera_link"]), st.text(max_size=40),
                   huge_text)
modes = st.one_of(st.sampled_from(["", "speed", "distance", "objective", "fastest"]),
                  st.text(max_size=20), huge_text)
timeouts = st.one_of(st.sampled_from([0.0, 0.005, 0.02, 5e-324, -0.0]), any_float)
float_arrays = st.one_of(st.lists(any_float, max_size=10),
                         st.lists(st.floats(-3.0, 3.0), min_size=7, max_size=7),
                         st.integers(250, 3000).map(lambda k: [0.1] * k))
name_arrays = st.one_of(st.permutations(NAMES), st.lists(names, max_size=10),
                        st.just(NAMES[:-1] + NAMES[:1]), st.just(NAMES + ["gripper"]),
                        st.integers(250, 3000).map(lambda k: ["j"] * k))


@st.composite
def joint_vectors(draw):
    u = draw(st.lists(st.floats(0.0, 1.0), min_size=ROBOT.n, max_size=ROBOT.n))
    return ROBOT.lower + np.asarray(u) * (ROBOT.upper - ROBOT.lower)


def sometimes(draw, good, bad, one_in=5):
    """``bad`` about once in ``one_in`` draws, else ``good``: each field of a request is
    fuzzed on its own, so that many requests have no defect or exactly one."""
    return draw(bad) if draw(st.integers(0, one_in - 1)) == 0 else draw(good)


@st.composite
def poses(draw, T=None):
    """A geometry_msgs/Pose: of a reachable FK target, its quaternion scaled by anything
    from 1e-300 to 1e154, sometimes with fields replaced by fuzzed floats."""
    if T is None:
        T = ROBOT.fk(draw(joint_vectors()))
    quat = quaternion(T) * draw(st.sampled_from([1.0, -1.0, 2.0, 1e-300, 1e154,
                                                        5e-310]))
    values = list(T[:3, 3]) + list(quat)
    if draw(st.integers(0, 3)) == 0:
        for i in draw(st.lists(st.integers(0, 6), min_size=1, max_size=3)):
            values[i] = draw(any_float)
        if draw(st.integers(0, 4)) == 0:
            values[3:] = [0.0] * 4
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in values[:3])
    o = pose.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in values[3:])
    return pose


@st.composite
def seeds(draw, q=None):
    """A seed JointState: empty (the current state), good (named in any order, or
    unnamed), or with fuzzed names, positions, velocities, efforts and header."""
    js = JointState()
    if q is None:
        q = draw(joint_vectors())
    q = np.asarray(q)
    kind = draw(st.integers(0, 4))
    if kind == 0:
        return js
    if kind == 1:
        order = draw(st.permutations(range(ROBOT.n)))
        js.name = [NAMES[i] for i in order]
        js.position = [float(q[i]) for i in order]
        return js
    if kind == 2:
        js.position = [float(v) for v in q]
        return js
    js.name = draw(st.one_of(st.just([]), name_arrays))
    js.position = draw(st.one_of(st.just([float(v) for v in q]), float_arrays))
    if draw(st.booleans()):
        js.velocity = draw(float_arrays)
    if draw(st.booleans()):
        js.effort = draw(float_arrays)
    js.header.frame_id = draw(frames)
    return js


good_frames = st.sampled_from(["", ROBOT.base_frame, "/" + ROBOT.base_frame, "table"])
good_timeouts = st.sampled_from([0.0, 0.0, 0.005, 0.02])
good_modes = st.sampled_from(["", "", "speed", "distance"])


@st.composite
def requests(draw):
    """A SolveIK.Request for a reachable target, each field fuzzed now and then."""
    req = SolveIK.Request()
    q = draw(joint_vectors())
    frame = sometimes(draw, good_frames, frames)
    frame_pose = FRAMES.get(frame.lstrip("/"), np.eye(4))
    req.target.header.frame_id = frame
    req.target.header.stamp.sec = draw(st.integers(-2**31, 2**31 - 1))
    req.target.header.stamp.nanosec = draw(st.integers(0, 2**32 - 1))
    req.target.pose = draw(poses(np.linalg.inv(frame_pose) @ ROBOT.fk(q)))
    near = np.clip(q + np.asarray(draw(st.lists(st.floats(-0.2, 0.2), min_size=ROBOT.n,
                                                max_size=ROBOT.n))), ROBOT.lower, ROBOT.upper)
    req.seed = draw(seeds(near))
    req.timeout = sometimes(draw, good_timeouts, timeouts)
    req.mode = sometimes(draw, good_modes, modes)
    req.position_only = draw(st.booleans())
    req.publish_trajectory = draw(st.booleans())
    req.collisions = sometimes(draw, st.sampled_from([0, 1, 2]), st.integers(0, 255))
    return req


FUZZ = settings(max_examples=300, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

# -- 1. the conversions ---------------------------------------------------------------------


@FUZZ
@given(poses())
def test_matrix_from_pose_is_a_rotation_or_invalid_target(pose):
    p, o = pose.position, pose.orientation
    quaternion = [o.x, o.y, o.z, o.w]
    finite = all(math.isfinite(v) for v in [p.x, p.y, p.z] + quaternion)
    if not finite or not any(quaternion):
        with pytest.raises(InvalidTargetError):
            matrix_from_pose(pose)
        return
    T, _ = matrix_from_pose(pose)
    R = T[:3, :3]
    assert np.all(np.isfinite(T))
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.linalg.det(R) > 0
    # the same rotation as the oracle's, built by scipy from the raw numbers
    assert np.allclose(T, pose_matrix([p.x, p.y, p.z], quaternion), atol=1e-12, rtol=1e-15)


@FUZZ
@given(seeds())
def test_seed_from_joint_state_is_finite_and_named_or_invalid_seed(js):
    limit = 256
    try:
        q = seed_from_joint_state(ROBOT, js, limit)
    except InvalidSeedError as exc:
        assert str(exc) and len(str(exc)) < 2000       # a named, bounded message
        return
    assert joint_state_size_error(js, limit) is None
    assert q.shape == (ROBOT.n,) and np.all(np.isfinite(q))
    if js.name:
        assert sorted(js.name) == sorted(NAMES)
        assert [q[NAMES.index(n)] for n in js.name] == list(js.position)
    else:
        assert list(q) == list(js.position)


@FUZZ
@given(st.lists(st.tuples(name_arrays, float_arrays), min_size=1, max_size=5))
def test_joint_state_cache_never_takes_a_non_finite_position(messages):
    cache = JointStateCache(NAMES)
    for k, (msg_names, positions) in enumerate(messages):
        hit = cache.update(msg_names, positions, float(k))
        assert hit == -1 if len(msg_names) != len(positions) else 0 <= hit <= len(msg_names)
    q, age, missing = cache.snapshot(10.0)
    heard = np.isfinite(q)
    assert sorted(missing) == sorted(n for n, h in zip(NAMES, heard, strict=False) if not h)
    assert (age == math.inf) == bool(missing)


# -- 2. the node's request handling, in-process ---------------------------------------------

@pytest.fixture(scope="module")
def node(context):
    n = ResidualIKNode(context=context, cli_args=["--ros-args", "--params-file", CONFIG],
                       parameter_overrides=FRAME_OVERRIDES)
    yield n
    n.destroy_node()


def fresh_state(node, q=None):
    msg = JointState()
    msg.name = list(NAMES)
    msg.position = [float(v) for v in (ROBOT.mid if q is None else q)]
    node.joint_states._on_joint_state(msg)


@FUZZ
@given(requests())
def test_every_answer_is_documented_allowed_and_true(node, request):
    fresh_state(node)
    ctx = rules.Context(ROBOT, FRAMES, state_fresh=True)
    response = node.service.serve(request, SolveIK.Response())
    problems, facts = rules.answer_problems(ctx, request, response, over_dds=False)
    assert not problems, (problems, response.message[:300])


def test_the_fuzzed_requests_reach_every_code(node):
    """The property above is not vacuous: the same strategy reaches success and each
    refusal."""
    seen = set()

    @settings(max_examples=300, deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    @given(requests())
    def run(request):
        fresh_state(node)
        seen.add(node.service.serve(request, SolveIK.Response()).error_code)
    run()
    assert {C.SUCCESS, C.INVALID_GOAL_CONSTRAINTS, C.FRAME_TRANSFORM_FAILURE,
            C.INVALID_ROBOT_STATE} <= seen, seen
    assert C.FAILURE not in seen


# -- 3. a real-DDS smoke run ----------------------------------------------------------------

class Garbage:
    """Publishes joint_states and target_pose messages, good and bad, until stopped."""

    def __init__(self, node, rng):
        self.js = node.create_publisher(JointState, "joint_states", 10)
        self.target = node.create_publisher(PoseStamped, "target_pose", 10)
        self.rng = rng
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True)

    def run(self):
        rng = self.rng
        while not self.stop.is_set():
            msg = JointState()
            msg.name = list(NAMES)
            msg.position = [float(v) for v in ROBOT.mid]
            self.js.publish(msg)                     # a good state keeps it fresh
            bad = JointState()
            k = int(rng.integers(0, 4))
            bad.name = [NAMES[0], "gripper", NAMES[0]][:k] if k < 3 else ["j"] * 3000
            bad.position = [float(rng.choice(SPECIAL_FLOATS)) for _ in range(
                len(bad.name) if rng.random() < 0.7 else 2)]
            self.js.publish(bad)
            target = PoseStamped()
            target.header.frame_id = str(rng.choice(["", "table", "nowhere"]))
            q = ROBOT.random_q(rng)
            T = ROBOT.fk(q)
            target.pose.position.x, target.pose.position.y, target.pose.position.z = (
                float(v) if rng.random() < 0.8 else float(rng.choice(SPECIAL_FLOATS))
                for v in T[:3, 3])
            quat = quaternion(T) * float(rng.choice([1.0, 1e154, 0.0, 1e-300]))
            o = target.pose.orientation
            o.x, o.y, o.z, o.w = (float(v) for v in quat)
            self.target.publish(target)
            time.sleep(0.01)


def test_dds_smoke_fuzzed_requests_with_garbage_on_the_topics(context):
    node = ResidualIKNode(context=context, namespace="/fuzz",
                          cli_args=["--ros-args", "--params-file", CONFIG],
                          parameter_overrides=FRAME_OVERRIDES + [
                              Parameter(k, value=v) for k, v in
                              __import__("ros2_residual_ik.model.config", fromlist=["x"])
                              .read_parameter_file(CONFIG).items()])
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    client = rclpy.create_node("fuzz_client", namespace="/fuzz", context=context)
    client_executor = SingleThreadedExecutor(context=context)
    client_executor.add_node(client)
    trajectories, lock = [], threading.Lock()

    def on_traj(msg):
        with lock:
            trajectories.append(msg)
    client.create_subscription(JointTrajectory, "joint_trajectory", on_traj, 1000)
    cli = client.create_client(SolveIK, "solve_ik")
    threads = [threading.Thread(target=e.spin, daemon=True) for e in (executor, client_executor)]
    for t in threads:
        t.start()
    garbage = Garbage(client, np.random.default_rng(3))
    try:
        assert cli.wait_for_service(timeout_sec=10.0)
        garbage.thread.start()
        ctx = rules.Context(ROBOT, FRAMES, state_fresh=True, state_may_be_bad=True)
        codes = []

        @settings(max_examples=150, deadline=None, database=None,
                  suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
        @given(requests())
        def run(request):
            done = threading.Event()
            future = cli.call_async(request)
            future.add_done_callback(lambda _: done.set())
            assert done.wait(30.0), "no answer"
            response = future.result()
            problems, facts = rules.answer_problems(ctx, request, response)
            assert not problems, (problems, response.message[:300])
            codes.append(facts["code"])
        run()
        garbage.stop.set()
        garbage.thread.join(5.0)
        assert len(codes) >= 100
        # every trajectory the node published, for a request or a target, is sound
        with lock:
            published = list(trajectories)
        for msg in published:
            assert not rules.trajectory_problems(ROBOT, msg)
        stats = node.health.stats()
        assert stats["service_calls"] == stats["service_answered"] >= len(codes)
        assert stats["guard_rejections"] == 0
        # and it still answers a plain request correctly
        req = SolveIK.Request()
        req.target.pose = Pose()
        T = ROBOT.fk(ROBOT.mid + 0.1)
        req.target.pose.position.x, req.target.pose.position.y, req.target.pose.position.z = \
            (float(v) for v in T[:3, 3])
        o = req.target.pose.orientation
        o.x, o.y, o.z, o.w = (float(v) for v in quaternion(T))
        req.seed.position = [float(v) for v in ROBOT.mid]
        done = threading.Event()
        future = cli.call_async(req)
        future.add_done_callback(lambda _: done.set())
        assert done.wait(10.0)
        assert future.result().success
        assert not rules.answer_problems(ctx, req, future.result())[0]
    finally:
        garbage.stop.set()
        for e in (executor, client_executor):
            e.shutdown()
        client.destroy_node()
        node.destroy_node()


def test_the_rules_flag_a_false_success_a_wrong_code_and_a_bad_point():
    """The benchmark's rules can fail: a SUCCESS off the pose, a code the input does not
    allow, and a trajectory point outside a limit are each reported."""
    ctx = rules.Context(ROBOT, FRAMES, state_fresh=True)
    q = ROBOT.mid + 0.1
    T = ROBOT.fk(q)
    req = SolveIK.Request()
    req.target.pose = Pose()
    p, o = req.target.pose.position, req.target.pose.orientation
    p.x, p.y, p.z = (float(v) for v in T[:3, 3])
    o.x, o.y, o.z, o.w = (float(v) for v in quaternion(T))
    req.seed.position = [float(v) for v in ROBOT.mid]
    good = SolveIK.Response(success=True, error_code=C.SUCCESS)
    good.solution.name = NAMES
    good.solution.position = [float(v) for v in q]
    assert rules.answer_problems(ctx, req, good)[0] == []
    wrong = SolveIK.Response(success=True, error_code=C.SUCCESS)
    wrong.solution.name = NAMES
    wrong.solution.position = [float(v) for v in q + 1e-3]
    assert any("FALSE SUCCESS" in x for x in rules.answer_problems(ctx, req, wrong)[0])
    refused = SolveIK.Response(success=False, error_code=C.FRAME_TRANSFORM_FAILURE)
    assert any("not allowed" in x for x in rules.answer_problems(ctx, req, refused)[0])
    odd = SolveIK.Response(success=False, error_code=-99)      # no code of SolveIK.srv
    assert -99 not in C.CODE_NAMES
    assert any("undocumented" in x for x in rules.answer_problems(ctx, req, odd)[0])
    msg = JointTrajectory()
    msg.joint_names = NAMES
    from trajectory_msgs.msg import JointTrajectoryPoint
    for k, row in enumerate([ROBOT.mid, ROBOT.upper + 1e-3]):
        msg.points.append(JointTrajectoryPoint(positions=[float(v) for v in row],
                                               velocities=[0.0] * ROBOT.n,
                                               accelerations=[0.0] * ROBOT.n))
        msg.points[-1].time_from_start.nanosec = 1000 * k
    assert any("outside a limit" in x for x in rules.trajectory_problems(ROBOT, msg))
