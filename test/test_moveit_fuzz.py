"""Fuzz tests (hypothesis) of compute_ik and compute_fk, in-process (the components'
``serve`` and FK callback, no DDS): every field of GetPositionIK and GetPositionFK gets
NaN, inf, huge and empty values, unknown names and frames. Every answer carries one of the
documented codes (never FAILURE, which means an internal error), and every SUCCESS is true:
independent FK of the answer reaches the request's own pose, within the joint limits and
the joint constraints' windows."""
import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import ROOT, ros_import

rclpy = ros_import("rclpy")
ros_import("moveit_msgs.srv", reason="moveit_msgs not built (scripts/setup_env.sh)")
ros_import("ros2_residual_ik_interfaces.srv", reason="interface package not built")

from builtin_interfaces.msg import Duration  # noqa: E402
from geometry_msgs.msg import Pose  # noqa: E402
from moveit_msgs.msg import (  # noqa: E402
    JointConstraint,
    MoveItErrorCodes,
    OrientationConstraint,
    PositionConstraint,
)
from moveit_msgs.srv import GetPositionFK, GetPositionIK  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from shape_msgs.msg import SolidPrimitive  # noqa: E402

from bench.adversarial import SPECIAL_FLOATS  # noqa: E402
from ros2_residual_ik import load_robot  # noqa: E402
from ros2_residual_ik.oracle import pose_errors, pose_matrix  # noqa: E402
from ros2_residual_ik.ros.node import ResidualIKNode  # noqa: E402

E = MoveItErrorCodes
CONFIG = os.path.join(ROOT, "config", "panda.yaml")
ROBOT = load_robot(CONFIG)
NAMES = ROBOT.joint_names
TABLE = [0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
IK_CODES = {E.SUCCESS, E.NO_IK_SOLUTION, E.INVALID_GROUP_NAME, E.INVALID_LINK_NAME,
            E.INVALID_GOAL_CONSTRAINTS, E.INVALID_ROBOT_STATE, E.FRAME_TRANSFORM_FAILURE,
            E.GOAL_CONSTRAINTS_VIOLATED, E.GOAL_IN_COLLISION,
            E.COLLISION_CHECKING_UNAVAILABLE}
FK_CODES = {E.SUCCESS, E.INVALID_LINK_NAME, E.INVALID_ROBOT_STATE, E.FRAME_TRANSFORM_FAILURE}

special = st.sampled_from(SPECIAL_FLOATS)
any_float = st.one_of(special, st.floats(allow_nan=True, allow_infinity=True),
                      st.floats(-3.0, 3.0))
texts = st.one_of(st.sampled_from(["", "panda", "arm", ROBOT.tip_frame, ROBOT.base_frame,
                                   "table", "camera"]), st.text(max_size=20),
                  st.sampled_from(["x" * 300, "/" * 2000]))
link_names = st.one_of(st.sampled_from(["", ROBOT.tip_frame, ROBOT.base_frame, "panda_hand"]),
                       texts)
frames = st.one_of(st.sampled_from(["", ROBOT.base_frame, "table", "/table"]), texts)


@st.composite
def joint_vectors(draw):
    u = draw(st.lists(st.floats(0.0, 1.0), min_size=ROBOT.n, max_size=ROBOT.n))
    return ROBOT.lower + np.asarray(u) * (ROBOT.upper - ROBOT.lower)


def bad(draw, good, fuzzed, one_in=4):
    return draw(fuzzed) if draw(st.integers(0, one_in - 1)) == 0 else draw(good)


@st.composite
def pose_msgs(draw, q):
    T = ROBOT.fk(q)
    from ros2_residual_ik.model.transforms import matrix_to_pose
    p, quat = matrix_to_pose(T)
    values = list(p) + list(np.asarray(quat) * draw(st.sampled_from([1.0, -1.0, 3.0, 1e-300])))
    if draw(st.integers(0, 3)) == 0:
        for i in draw(st.lists(st.integers(0, 6), min_size=1, max_size=3)):
            values[i] = draw(any_float)
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in values[:3])
    o = pose.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in values[3:])
    return pose


@st.composite
def robot_states(draw, q):
    from moveit_msgs.msg import RobotState
    rs = RobotState()
    kind = draw(st.integers(0, 3))
    if kind == 0:
        return rs
    order = draw(st.permutations(range(ROBOT.n)))
    names = [NAMES[i] for i in order]
    positions = [float(q[i]) for i in order]
    if kind == 2:
        names.append(draw(st.sampled_from(["finger", "panda_finger_joint1"])))
        positions.append(draw(st.floats(-1, 1)))
    if kind == 3:
        names = draw(st.one_of(st.just(names[:-1]), st.lists(texts, max_size=8),
                               st.just([])))
        positions = draw(st.one_of(st.just(positions), st.lists(any_float, max_size=8)))
    rs.joint_state.name, rs.joint_state.position = names, positions
    return rs


@st.composite
def constraints(draw, q):
    from moveit_msgs.msg import Constraints
    c = Constraints()
    for _ in range(draw(st.integers(0, 2))):
        i = draw(st.integers(0, ROBOT.n - 1))
        c.joint_constraints.append(JointConstraint(
            joint_name=bad(draw, st.just(NAMES[i]), texts),
            position=bad(draw, st.just(float(q[i])), any_float),
            tolerance_above=bad(draw, st.floats(0.0, 0.5), any_float),
            tolerance_below=bad(draw, st.floats(0.0, 0.5), any_float)))
    if draw(st.integers(0, 4)) == 0:
        pc = PositionConstraint(link_name=bad(draw, st.just(ROBOT.tip_frame), link_names))
        pc.header.frame_id = draw(frames)
        kind = draw(st.sampled_from([1, 2, 3, 4, 9]))
        pc.constraint_region.primitives = [SolidPrimitive(
            type=kind, dimensions=draw(st.lists(st.one_of(st.floats(0, 3), any_float),
                                                max_size=4)))]
        pc.constraint_region.primitive_poses = draw(st.sampled_from([[Pose()], []]))
        c.position_constraints.append(pc)
    if draw(st.integers(0, 4)) == 0:
        oc = OrientationConstraint(link_name=bad(draw, st.just(ROBOT.tip_frame), link_names),
                                   parameterization=draw(st.integers(0, 3)))
        oc.orientation.w = bad(draw, st.just(1.0), any_float)
        oc.absolute_x_axis_tolerance = draw(st.one_of(st.floats(0, 4), any_float))
        oc.absolute_y_axis_tolerance = draw(st.floats(0, 4))
        oc.absolute_z_axis_tolerance = draw(st.floats(0, 4))
        c.orientation_constraints.append(oc)
    return c


@st.composite
def ik_requests(draw):
    q = draw(joint_vectors())
    req = GetPositionIK.Request()
    r = req.ik_request
    r.group_name = bad(draw, st.just("panda"), texts, one_in=6)
    r.pose_stamped.pose = draw(pose_msgs(q))
    r.pose_stamped.header.frame_id = bad(draw, st.just(ROBOT.base_frame), frames, 6)
    r.ik_link_name = bad(draw, st.sampled_from(["", ROBOT.tip_frame]), link_names, 6)
    if draw(st.integers(0, 7)) == 0:
        r.ik_link_names = draw(st.lists(link_names, max_size=3))
        r.pose_stamped_vector = [r.pose_stamped] * draw(st.integers(0, 3))
    seed = np.clip(q + 0.05, ROBOT.lower, ROBOT.upper)
    r.robot_state = draw(robot_states(seed))
    r.constraints = draw(constraints(q))
    r.avoid_collisions = draw(st.integers(0, 5)) == 0
    r.timeout = Duration(sec=bad(draw, st.just(0), st.sampled_from([-5, 0, 1, 2**31 - 1]), 8),
                         nanosec=bad(draw, st.sampled_from([0, 2_000_000]),
                                     st.sampled_from([999_999_999, 2**32 - 1]), 8))
    return req


@pytest.fixture(scope="module")
def node(context):
    n = ResidualIKNode(context=context, cli_args=["--ros-args", "--params-file", CONFIG],
                       parameter_overrides=[Parameter("fixed_frames.names", value=["table"]),
                                            Parameter("fixed_frames.poses", value=TABLE)])
    yield n
    n.destroy_node()


def request_target(r):
    """The request's own pose, in the base frame (the test's own table of frames)."""
    p, o = r.pose_stamped.pose.position, r.pose_stamped.pose.orientation
    T = pose_matrix([p.x, p.y, p.z], [o.x, o.y, o.z, o.w])
    if r.pose_stamped.header.frame_id.lstrip("/") == "table":
        T = pose_matrix(TABLE[:3], TABLE[3:]) @ T
    return T


@settings(max_examples=250, deadline=None, suppress_health_check=list(HealthCheck))
@given(request=ik_requests())
def test_every_compute_ik_answer_is_documented_and_true(node, request):
    response = node.moveit.serve(request, GetPositionIK.Response())
    code = response.error_code.val
    assert code in IK_CODES, (code, response.error_code.message)
    assert response.error_code.message or code == E.SUCCESS
    js = response.solution.joint_state
    if code != E.SUCCESS:
        assert len(js.name) == 0
        return
    r = request.ik_request
    assert list(js.name[:ROBOT.n]) == NAMES
    q = np.array(js.position[:ROBOT.n])
    dp, dr = pose_errors(request_target(r), ROBOT.fk(q))
    assert dp < 1e-4 and dr < 1e-4, (dp, dr)
    assert ROBOT.within_limits(q)
    for c in r.constraints.joint_constraints:
        i = NAMES.index(c.joint_name)
        assert c.position - c.tolerance_below - 1e-12 <= q[i] \
            <= c.position + c.tolerance_above + 1e-12
    assert not r.constraints.visibility_constraints
    seconds = r.timeout.sec + r.timeout.nanosec * 1e-9
    assert r.timeout.sec >= 0 and seconds <= 10.0


@st.composite
def fk_requests(draw):
    q = draw(joint_vectors())
    req = GetPositionFK.Request()
    req.header.frame_id = bad(draw, st.just(""), frames)
    req.fk_link_names = bad(draw, st.just([ROBOT.tip_frame]), st.lists(link_names, max_size=4))
    req.robot_state = draw(robot_states(q))
    return req


@settings(max_examples=200, deadline=None, suppress_health_check=list(HealthCheck))
@given(request=fk_requests())
def test_every_compute_fk_answer_is_documented_and_true(node, request):
    node.joint_states.forget()      # no current state: an empty robot_state is refused
    response = node.moveit._on_fk(request, GetPositionFK.Response())
    code = response.error_code.val
    assert code in FK_CODES, (code, response.error_code.message)
    if code != E.SUCCESS:
        assert len(response.pose_stamped) == 0
        return
    js = request.robot_state.joint_state
    q = np.array([dict(zip(js.name, js.position, strict=True))[n] for n in NAMES])
    assert list(response.fk_link_names) == list(request.fk_link_names)
    frame = pose_matrix(TABLE[:3], TABLE[3:]) if request.header.frame_id.lstrip("/") == \
        "table" else np.eye(4)
    for name, ps in zip(request.fk_link_names, response.pose_stamped, strict=True):
        p, o = ps.pose.position, ps.pose.orientation
        got = frame @ pose_matrix([p.x, p.y, p.z], [o.x, o.y, o.z, o.w])
        want = ROBOT.fk(q) if name == ROBOT.tip_frame else np.eye(4)
        assert name in (ROBOT.tip_frame, ROBOT.base_frame)
        dp, dr = pose_errors(want, got)
        assert dp < 1e-9 and dr < 1e-9 and all(math.isfinite(v) for v in (p.x, p.y, p.z))



def test_the_fuzzed_requests_reach_the_codes(node):
    """The properties above are not vacuous: the same strategies reach SUCCESS and each
    refusal (a fixed draw of 300 requests each, so that the set does not depend on luck)."""
    seen = {"ik": set(), "fk": set()}

    @settings(max_examples=300, deadline=None, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(ik=ik_requests(), fk=fk_requests())
    def run(ik, fk):
        node.joint_states.forget()
        seen["ik"].add(node.moveit.serve(ik, GetPositionIK.Response()).error_code.val)
        seen["fk"].add(node.moveit._on_fk(fk, GetPositionFK.Response()).error_code.val)
    run()
    assert {E.SUCCESS, E.INVALID_GROUP_NAME, E.INVALID_LINK_NAME, E.INVALID_ROBOT_STATE,
            E.INVALID_GOAL_CONSTRAINTS, E.FRAME_TRANSFORM_FAILURE} <= seen["ik"], seen["ik"]
    assert FK_CODES <= seen["fk"], seen["fk"]
    assert E.FAILURE not in seen["ik"] | seen["fk"]
