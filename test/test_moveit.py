"""MoveIt's compute_ik and compute_fk over DDS, field by field (docs/moveit.md): every
SUCCESS checked by independent FK (oracle.py) against the request's own pose and against
the joint limits (narrowed ones included), every refusal by its code and message, and the
type hashes the node announces against those recorded from the upstream definitions."""
import json
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from support.node import CONFIG, Q_HOME, TABLE, Harness, goal, wait_for

from conftest import ROOT, assert_within_limits, config_path, ros_import

# support.node skips (or fails) the module before the ROS imports below
# isort: split

moveit_msgs = ros_import("moveit_msgs.srv", reason="moveit_msgs not built "
                         "(scripts/setup_env.sh)")

from builtin_interfaces.msg import Duration  # noqa: E402
from geometry_msgs.msg import Pose  # noqa: E402
from moveit_msgs.msg import (  # noqa: E402
    Constraints,
    JointConstraint,
    MoveItErrorCodes,
    OrientationConstraint,
    PositionConstraint,
    VisibilityConstraint,
)
from rclpy.parameter import Parameter  # noqa: E402
from shape_msgs.msg import SolidPrimitive  # noqa: E402

from ros2_residual_ik import load_robot  # noqa: E402
from ros2_residual_ik.oracle import pose_errors, pose_matrix  # noqa: E402
from ros2_residual_ik.ros.conversions import pose_stamped_from_matrix  # noqa: E402

GetPositionIK, GetPositionFK = moveit_msgs.GetPositionIK, moveit_msgs.GetPositionFK
E = MoveItErrorCodes
UPSTREAM = json.loads(Path(ROOT, "vendor", "UPSTREAM.json").read_text())["type_hashes"]
UR5 = config_path("ur5_urdf")


class MoveItClient:
    """compute_ik / compute_fk clients on a harness's client node."""

    def __init__(self, harness, ns=""):
        self.h = harness
        c = harness.client_node
        self.ik_cli = c.create_client(GetPositionIK, f"{ns}/compute_ik")
        self.fk_cli = c.create_client(GetPositionFK, f"{ns}/compute_fk")
        assert self.ik_cli.wait_for_service(timeout_sec=10.0)
        assert self.fk_cli.wait_for_service(timeout_sec=10.0)

    @staticmethod
    def _call(cli, request, timeout=30.0):
        done = threading.Event()
        future = cli.call_async(request)
        future.add_done_callback(lambda _: done.set())
        assert done.wait(timeout), "no answer"
        return future.result()

    def ik(self, request):
        return self._call(self.ik_cli, request)

    def fk(self, request):
        return self._call(self.fk_cli, request)


def ik_request(robot, T, frame=None, seed=None, names=None, group=None, link="",
               timeout=(0, 0), avoid_collisions=False):
    req = GetPositionIK.Request()
    r = req.ik_request
    r.group_name = robot.name if group is None else group
    r.pose_stamped = pose_stamped_from_matrix(T, robot.base_frame if frame is None else frame)
    r.ik_link_name = link
    r.avoid_collisions = avoid_collisions
    r.timeout = Duration(sec=timeout[0], nanosec=timeout[1])
    if seed is not None:
        r.robot_state.joint_state.name = list(names or robot.joint_names)
        r.robot_state.joint_state.position = [float(v) for v in seed]
    return req


def solution_q(robot, res):
    """The chain's joints of a compute_ik answer, by name."""
    js = res.solution.joint_state
    by_name = dict(zip(js.name, js.position, strict=True))
    return np.array([by_name[n] for n in robot.joint_names])


def assert_ik_success(robot, res, T_link, link_pose=None, within=None, tol=1e-4):
    """SUCCESS, and independent FK of the answer reaches the request's own pose (of the
    tip, or ``link_pose(q)`` of another link), inside the joint limits (and ``within``)."""
    assert res.error_code.val == E.SUCCESS, res.error_code.message
    assert res.error_code.source == "residual_ik"
    q = solution_q(robot, res)
    actual = robot.fk(q) if link_pose is None else link_pose(q)
    dp, dr = pose_errors(T_link, actual)
    assert dp < tol and dr < tol, (dp, dr)
    assert_within_limits(robot, q)
    if within is not None:
        lo, hi = within
        assert np.all(q >= lo - 1e-12) and np.all(q <= hi + 1e-12), (q, lo, hi)
    return q


@pytest.fixture(scope="module")
def ik(context):
    h = Harness(context, cli_args=["--ros-args", "--params-file", CONFIG],
                parameter_overrides=[Parameter("fixed_frames.names", value=["table"]),
                                     Parameter("fixed_frames.poses", value=TABLE)])
    h.moveit = MoveItClient(h)
    yield h
    h.close()


@pytest.fixture(scope="module")
def ur5(context):
    h = Harness(context, namespace="/ur5", cli_args=["--ros-args", "--params-file", UR5])
    h.moveit = MoveItClient(h, "/ur5")
    yield h
    h.close()


# -- the types: identical definitions, identical hashes ----------------------------------
def test_the_node_announces_the_upstream_type_hashes_over_dds(ik):
    """What the node's compute_ik and compute_fk announce in DDS discovery is the hash
    rosidl computes from the upstream moveit_msgs 2.6.0 text: a client built against
    the upstream definitions (a MoveIt install's) matches them."""
    c = ik.client_node

    def announced(topic):
        infos = c.get_subscriptions_info_by_topic(topic, no_mangle=True)
        return {str(i.topic_type_hash) for i in infos}
    for service, kind in (("compute_ik", "GetPositionIK"), ("compute_fk", "GetPositionFK")):
        topic = f"rq/{service}Request"
        assert wait_for(lambda t=topic: announced(t), 10.0), topic
        assert announced(topic) == {UPSTREAM[f"moveit_msgs/srv/{kind}_Request"]}, topic
    # and the messages the test's own client sends
    pub = c.create_publisher(moveit_msgs_msg().RobotState, "/moveit_hash_probe", 1)
    try:
        assert wait_for(lambda: c.get_publishers_info_by_topic("/moveit_hash_probe"), 10.0)
        (info,) = c.get_publishers_info_by_topic("/moveit_hash_probe")
        assert str(info.topic_type_hash) == UPSTREAM["moveit_msgs/msg/RobotState"]
    finally:
        c.destroy_publisher(pub)


def moveit_msgs_msg():
    import moveit_msgs.msg
    return moveit_msgs.msg


# -- compute_ik ---------------------------------------------------------------------------
def test_compute_ik_answers_with_fk_checked_joints_and_the_seeds_other_joints(ik):
    robot = ik.robot
    T = goal(robot)
    names = list(reversed(robot.joint_names)) + ["gripper_finger_joint"]
    seed = list(reversed(Q_HOME.tolist())) + [0.025]
    res = ik.moveit.ik(ik_request(robot, T, seed=seed, names=names))
    assert_ik_success(robot, res, T)
    js = res.solution.joint_state
    assert list(js.name) == robot.joint_names + ["gripper_finger_joint"]
    assert js.position[-1] == 0.025                # the other joint, as in the seed
    assert js.header.stamp.sec > 0


def test_empty_robot_state_is_the_current_joint_states(ik):
    robot = ik.robot
    ik.hold_state(Q_HOME)
    T = goal(robot)
    res = ik.moveit.ik(ik_request(robot, T))
    q = assert_ik_success(robot, res, T)
    assert list(res.solution.joint_state.name) == robot.joint_names
    # speed mode from Q_HOME lands on the branch nearest it (as solve_ik from Q_HOME)
    solve_ik = ik.call(_solve_ik_request(robot, T, Q_HOME))
    np.testing.assert_allclose(q, solve_ik.solution.position, atol=1e-6)


def _solve_ik_request(robot, T, seed):
    from support.node import request_for
    return request_for(T, seed=seed)


def test_partial_robot_state_takes_the_rest_from_joint_states(ik):
    robot = ik.robot
    ik.hold_state(Q_HOME)
    T = goal(robot)
    seed = Q_HOME.copy()
    seed[0] = 0.35
    res = ik.moveit.ik(ik_request(robot, T, seed=[0.35], names=[robot.joint_names[0]]))
    assert_ik_success(robot, res, T)
    full = ik.moveit.ik(ik_request(robot, T, seed=seed))
    np.testing.assert_allclose(solution_q(robot, res), solution_q(robot, full), atol=1e-9)


@pytest.mark.parametrize("names, positions, text", [
    (None, [0.1] * 7, "no names"),
    (["j1", "j2"], [0.1], "2 names and 1 positions"),
    (["j1", "j1"], [0.1, 0.2], "twice"),
    (["j1"], [float("nan")], "NaN"),
])
def test_a_bad_robot_state_is_invalid_robot_state(ik, names, positions, text):
    robot = ik.robot
    req = ik_request(robot, goal(robot))
    js = req.ik_request.robot_state.joint_state
    js.name = [] if names is None else names
    js.position = positions
    res = ik.moveit.ik(req)
    assert res.error_code.val == E.INVALID_ROBOT_STATE
    assert text in res.error_code.message
    assert len(res.solution.joint_state.name) == 0


def test_group_name(ik):
    robot = ik.robot
    T = goal(robot)
    for group in ("manipulator", ""):
        res = ik.moveit.ik(ik_request(robot, T, seed=Q_HOME, group=group))
        assert res.error_code.val == E.INVALID_GROUP_NAME
        assert f"serves the group {robot.name!r}" in res.error_code.message
    assert all(r.successful for r in ik.set_params(moveit__group_name="arm"))
    try:
        assert_ik_success(robot, ik.moveit.ik(ik_request(robot, T, seed=Q_HOME, group="arm")),
                          T)
        res = ik.moveit.ik(ik_request(robot, T, seed=Q_HOME))
        assert res.error_code.val == E.INVALID_GROUP_NAME
    finally:
        ik.set_params(moveit__group_name="")


def test_pose_in_a_fixed_frame(ik):
    robot = ik.robot
    T = goal(robot)
    table = pose_matrix(TABLE[:3], TABLE[3:])
    res = ik.moveit.ik(ik_request(robot, np.linalg.inv(table) @ T, frame="table", seed=Q_HOME))
    assert_ik_success(robot, res, T)


def test_unknown_frame_is_frame_transform_failure(ik):
    robot = ik.robot
    res = ik.moveit.ik(ik_request(robot, goal(robot), frame="nowhere", seed=Q_HOME))
    assert res.error_code.val == E.FRAME_TRANSFORM_FAILURE
    assert "nowhere" in res.error_code.message


def test_sub_second_timeout_is_honoured(ik):
    """0.2 s is solved for 0.2 s (move_group passes only timeout.sec: 0, its default)."""
    robot = ik.robot
    T = goal(robot)
    T[:3, 3] = [5.0, 0.0, 0.0]              # out of reach: the solve takes its whole budget
    t0 = time.monotonic()
    res = ik.moveit.ik(ik_request(robot, T, seed=Q_HOME, timeout=(0, 200_000_000)))
    elapsed = time.monotonic() - t0
    assert res.error_code.val == E.NO_IK_SOLUTION, res.error_code.message
    assert 0.2 <= elapsed < 0.2 + 0.3, elapsed
    # 0: the node's default (solver.timeout, 5 ms for this robot)
    t0 = time.monotonic()
    res = ik.moveit.ik(ik_request(robot, T, seed=Q_HOME))
    assert res.error_code.val == E.NO_IK_SOLUTION
    assert time.monotonic() - t0 < 0.2


@pytest.mark.parametrize("timeout, text", [((-1, 0), "not a duration"),
                                           ((11, 0), "max_request_timeout")])
def test_a_bad_timeout_is_refused(ik, timeout, text):
    robot = ik.robot
    res = ik.moveit.ik(ik_request(robot, goal(robot), seed=Q_HOME, timeout=timeout))
    assert res.error_code.val == E.INVALID_GOAL_CONSTRAINTS
    assert text in res.error_code.message


def test_avoid_collisions_without_a_collision_model(ik):
    robot = ik.robot
    assert getattr(robot, "collision", None) is None
    res = ik.moveit.ik(ik_request(robot, goal(robot), seed=Q_HOME, avoid_collisions=True))
    assert res.error_code.val == E.COLLISION_CHECKING_UNAVAILABLE
    assert "no collision model" in res.error_code.message
    assert len(res.solution.joint_state.name) == 0


def test_tip_link_by_name_or_empty(ik):
    robot = ik.robot
    T = goal(robot)
    for link in (robot.tip_frame, ""):
        assert_ik_success(robot, ik.moveit.ik(ik_request(robot, T, seed=Q_HOME, link=link)), T)
    req = ik_request(robot, T, seed=Q_HOME)
    req.ik_request.ik_link_names = [robot.tip_frame]
    req.ik_request.pose_stamped_vector = [req.ik_request.pose_stamped]
    req.ik_request.pose_stamped = pose_stamped_from_matrix(np.eye(4), "unused")
    assert_ik_success(robot, ik.moveit.ik(req), T)


def test_more_than_one_ik_link_is_refused(ik):
    robot = ik.robot
    req = ik_request(robot, goal(robot), seed=Q_HOME)
    req.ik_request.ik_link_names = [robot.tip_frame, robot.base_frame]
    req.ik_request.pose_stamped_vector = [req.ik_request.pose_stamped] * 2
    res = ik.moveit.ik(req)
    assert res.error_code.val == E.INVALID_LINK_NAME
    assert "this node solves one tip" in res.error_code.message


@pytest.mark.parametrize("link, text", [("no_such_link", "is not a link"),
                                        ("base_link", "does not move rigidly")])
def test_a_link_off_the_tip_is_invalid_link_name(ik, link, text):
    robot = ik.robot
    res = ik.moveit.ik(ik_request(robot, goal(robot), seed=Q_HOME, link=link))
    assert res.error_code.val == E.INVALID_LINK_NAME
    assert text in res.error_code.message


def ur5_link_fk(link):
    """FK of a UR5 link from its own chain read from the URDF (base_link to that link),
    independent of the node's link table."""
    chain = load_robot(str(Path(ROOT, "config", "urdf", "ur5.urdf")), base_link="base_link",
                       tip_link=link)
    return lambda q: chain.fk(np.asarray(q)[:chain.n])


def test_a_link_rigidly_on_the_tip_is_solved_for(ur5):
    """ur5's tip is tool0; flange and wrist_3_link are fixed to it: the pose is theirs."""
    robot = ur5.robot
    q_true = np.array([0.3, -1.2, 1.4, -0.8, 1.1, 0.4])
    seed = q_true + 0.1
    for link in ("flange", "wrist_3_link"):
        fk = ur5_link_fk(link)
        T_link = fk(q_true)
        res = ur5.moveit.ik(ik_request(robot, T_link, seed=seed, link=link))
        assert_ik_success(robot, res, T_link, link_pose=fk)


def test_joint_constraints_narrow_the_limits(ik):
    robot = ik.robot
    T = goal(robot)
    free = solution_q(robot, ik.moveit.ik(ik_request(robot, T, seed=Q_HOME)))
    req = ik_request(robot, T, seed=Q_HOME)
    lo, hi = robot.lower.copy(), robot.upper.copy()
    for i in (0, 3):
        jc = JointConstraint(joint_name=robot.joint_names[i], position=float(free[i]) + 0.01,
                             tolerance_above=0.02, tolerance_below=0.03, weight=1.0)
        req.ik_request.constraints.joint_constraints.append(jc)
        lo[i], hi[i] = free[i] + 0.01 - 0.03, free[i] + 0.01 + 0.02
    assert_ik_success(robot, ik.moveit.ik(req), T, within=(lo, hi))
    # a window the solution is not in: another solution, inside the window, or none
    req = ik_request(robot, T, seed=Q_HOME, timeout=(0, 50_000_000))
    req.ik_request.constraints.joint_constraints = [JointConstraint(
        joint_name=robot.joint_names[0], position=float(free[0]) + 1.0,
        tolerance_above=0.05, tolerance_below=0.05)]
    res = ik.moveit.ik(req)
    if res.error_code.val == E.SUCCESS:
        lo, hi = robot.lower.copy(), robot.upper.copy()
        lo[0], hi[0] = free[0] + 0.95, free[0] + 1.05
        assert_ik_success(robot, res, T, within=(lo, hi))
    else:
        assert res.error_code.val == E.NO_IK_SOLUTION


@pytest.mark.parametrize("jc, text", [
    (dict(joint_name="elbow"), "not a joint of the chain"),
    (dict(tolerance_above=-0.1), "tolerances >= 0"),
    (dict(position=float("inf")), "must be finite"),
    (dict(position=5.0, tolerance_above=0.1, tolerance_below=0.1), "leaves nothing"),
])
def test_bad_joint_constraints_are_invalid_goal_constraints(ik, jc, text):
    robot = ik.robot
    req = ik_request(robot, goal(robot), seed=Q_HOME)
    fields = dict(joint_name=robot.joint_names[1], position=0.0, tolerance_above=0.1,
                  tolerance_below=0.1)
    fields.update(jc)
    req.ik_request.constraints.joint_constraints = [JointConstraint(**fields)]
    res = ik.moveit.ik(req)
    assert res.error_code.val == E.INVALID_GOAL_CONSTRAINTS
    assert text in res.error_code.message


def box_region(center, size, frame="base_link"):
    pc = PositionConstraint()
    pc.header.frame_id = frame
    pc.constraint_region.primitives = [SolidPrimitive(type=SolidPrimitive.BOX,
                                                      dimensions=list(size))]
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in center)
    pose.orientation.w = 1.0
    pc.constraint_region.primitive_poses = [pose]
    return pc


def test_position_constraints_are_checked_on_the_answer(ik):
    robot = ik.robot
    T = goal(robot)
    req = ik_request(robot, T, seed=Q_HOME)
    pc = box_region(T[:3, 3], (0.01, 0.01, 0.01))
    pc.link_name = robot.tip_frame
    req.ik_request.constraints.position_constraints = [pc]
    assert_ik_success(robot, ik.moveit.ik(req), T)
    # the region 5 cm beside the target: the answer (at the target) is outside it
    pc = box_region(T[:3, 3] + [0.05, 0.0, 0.0], (0.02, 0.02, 0.02))
    pc.link_name = robot.tip_frame
    req.ik_request.constraints.position_constraints = [pc]
    res = ik.moveit.ik(req)
    assert res.error_code.val == E.GOAL_CONSTRAINTS_VIOLATED
    assert "outside its region" in res.error_code.message
    # the same region, seen from the tip's offset point 5 cm along base x: inside again
    T_local = np.linalg.inv(T[:3, :3]) @ np.array([0.05, 0.0, 0.0])
    pc.target_point_offset.x, pc.target_point_offset.y, pc.target_point_offset.z = \
        (float(v) for v in T_local)
    assert_ik_success(robot, ik.moveit.ik(req), T)


def test_orientation_constraints_are_checked_on_the_answer(ik):
    robot = ik.robot
    T = goal(robot)
    from scipy.spatial.transform import Rotation
    for parameterization, turn in ((0, 0.3), (1, 0.3)):
        req = ik_request(robot, T, seed=Q_HOME)
        oc = OrientationConstraint(link_name=robot.tip_frame, parameterization=parameterization)
        oc.header.frame_id = robot.base_frame
        R = T[:3, :3] @ Rotation.from_rotvec([0.0, 0.0, turn]).as_matrix()
        x, y, z, w = Rotation.from_matrix(R).as_quat()
        oc.orientation.x, oc.orientation.y, oc.orientation.z, oc.orientation.w = x, y, z, w
        oc.absolute_x_axis_tolerance = oc.absolute_y_axis_tolerance = 0.01
        oc.absolute_z_axis_tolerance = turn + 0.01
        req.ik_request.constraints.orientation_constraints = [oc]
        assert_ik_success(robot, ik.moveit.ik(req), T)
        oc.absolute_z_axis_tolerance = turn - 0.01
        res = ik.moveit.ik(req)
        assert res.error_code.val == E.GOAL_CONSTRAINTS_VIOLATED, parameterization
        assert "orientation is off by" in res.error_code.message


def test_visibility_constraints_are_refused(ik):
    robot = ik.robot
    req = ik_request(robot, goal(robot), seed=Q_HOME)
    req.ik_request.constraints = Constraints(visibility_constraints=[VisibilityConstraint()])
    res = ik.moveit.ik(req)
    assert res.error_code.val == E.INVALID_GOAL_CONSTRAINTS
    assert "visibility constraints: not supported" in res.error_code.message


@pytest.mark.parametrize("spoil, text", [
    (lambda pc: setattr(pc, "link_name", "nowhere"), "not a link"),
    (lambda pc: pc.constraint_region.primitives[0].__setattr__("type", 4), "only BOX"),
    (lambda pc: pc.constraint_region.primitive_poses.pop(), "one pose for each"),
])
def test_bad_position_constraints_are_refused(ik, spoil, text):
    robot = ik.robot
    T = goal(robot)
    req = ik_request(robot, T, seed=Q_HOME)
    pc = box_region(T[:3, 3], (0.01, 0.01, 0.01))
    pc.link_name = robot.tip_frame
    spoil(pc)
    req.ik_request.constraints.position_constraints = [pc]
    res = ik.moveit.ik(req)
    assert res.error_code.val == E.INVALID_GOAL_CONSTRAINTS
    assert text in res.error_code.message


def test_compute_ik_and_solve_ik_share_the_queue_and_its_busy_answers(context):
    """One worker, one waiting place: a burst over both services gets busy answers
    (TIMED_OUT, nothing solved) from the one queue, and every SUCCESS is FK-checked."""
    h = Harness(context, namespace="/busy", cli_args=["--ros-args", "--params-file", CONFIG],
                parameter_overrides=[Parameter("service.queue_size", value=1)])
    try:
        m = MoveItClient(h, "/busy")
        robot = h.robot
        T = goal(robot)
        far = T.copy()
        far[:3, 3] = [5.0, 0.0, 0.0]
        futures = []
        from support.node import request_for
        for _ in range(6):
            futures.append(("solve_ik", h.cli.call_async(request_for(far, seed=Q_HOME,
                                                                     timeout=0.15))))
            futures.append(("compute_ik", m.ik_cli.call_async(
                ik_request(robot, T, seed=Q_HOME))))
        assert wait_for(lambda: all(f.done() for _, f in futures), 30.0)
        busy = {"solve_ik": 0, "compute_ik": 0}
        for kind, f in futures:
            res = f.result()
            if kind == "compute_ik":
                if res.error_code.val == E.TIMED_OUT:
                    busy[kind] += 1
                    assert res.error_code.message.startswith("busy, not solved")
                else:
                    assert_ik_success(robot, res, T)
            elif res.error_code == E.TIMED_OUT:
                busy[kind] += 1
        assert busy["compute_ik"] > 0 and busy["solve_ik"] > 0, busy
        assert h.stats()["service_busy"] == sum(busy.values())
    finally:
        h.close()


# -- compute_fk ---------------------------------------------------------------------------
def fk_request(names, q=None, robot=None, frame=""):
    req = GetPositionFK.Request()
    req.header.frame_id = frame
    req.fk_link_names = list(names)
    if q is not None:
        req.robot_state.joint_state.name = list(robot.joint_names)
        req.robot_state.joint_state.position = [float(v) for v in q]
    return req


def test_compute_fk_of_every_chain_link(ur5):
    robot = ur5.robot
    q = np.array([0.3, -1.2, 1.4, -0.8, 1.1, 0.4])
    links = ["shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link",
             "wrist_2_link", "wrist_3_link", "flange", "tool0"]
    res = ur5.moveit.fk(fk_request(links, q, robot))
    assert res.error_code.val == E.SUCCESS, res.error_code.message
    assert list(res.fk_link_names) == links
    for link, ps in zip(links, res.pose_stamped, strict=True):
        assert ps.header.frame_id == "base_link"
        p, o = ps.pose.position, ps.pose.orientation
        dp, dr = pose_errors(ur5_link_fk(link)(q), pose_matrix([p.x, p.y, p.z],
                                                                [o.x, o.y, o.z, o.w]))
        assert dp < 1e-9 and dr < 1e-9, link
    res = ur5.moveit.fk(fk_request(["base_link"], q, robot))
    p = res.pose_stamped[0].pose.position
    assert (p.x, p.y, p.z) == (0.0, 0.0, 0.0)


def test_compute_fk_in_a_fixed_frame_from_the_current_state(ik):
    robot = ik.robot
    ik.hold_state(Q_HOME)
    res = ik.moveit.fk(fk_request([robot.tip_frame], frame="table"))
    assert res.error_code.val == E.SUCCESS, res.error_code.message
    ps = res.pose_stamped[0]
    assert ps.header.frame_id == "table"
    p, o = ps.pose.position, ps.pose.orientation
    table = pose_matrix(TABLE[:3], TABLE[3:])
    dp, dr = pose_errors(table @ pose_matrix([p.x, p.y, p.z], [o.x, o.y, o.z, o.w]),
                         robot.fk(Q_HOME))
    assert dp < 1e-9 and dr < 1e-9


@pytest.mark.parametrize("names, frame, code, text", [
    (["tool0", "elbow_link"], "", E.INVALID_LINK_NAME, "elbow_link"),
    (["tool0"], "nowhere", E.FRAME_TRANSFORM_FAILURE, "nowhere"),
])
def test_compute_fk_refusals(ik, names, frame, code, text):
    res = ik.moveit.fk(fk_request(names, Q_HOME, ik.robot, frame=frame))
    assert res.error_code.val == code
    assert text in res.error_code.message
    assert len(res.pose_stamped) == 0


def test_compute_fk_with_a_bad_state(ik):
    robot = ik.robot
    req = fk_request([robot.tip_frame], Q_HOME, robot)
    req.robot_state.joint_state.position[2] = float("nan")
    res = ik.moveit.fk(req)
    assert res.error_code.val == E.INVALID_ROBOT_STATE


def test_pose_and_fk_frame_in_a_tf_frame(ik):
    """pose_stamped and compute_fk's header in a frame only tf knows (a latched static
    transform world -> base_link, as tf2_ros's StaticTransformBroadcaster sends it)."""
    tf2_msgs = ros_import("tf2_msgs.msg")
    from geometry_msgs.msg import TransformStamped
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from scipy.spatial.transform import Rotation
    robot = ik.robot
    world_base = pose_matrix([0.4, -0.3, 0.2],
                             Rotation.from_euler("xyz", [0.1, -0.2, 0.8]).as_quat())
    ts = TransformStamped()
    ts.header.frame_id, ts.child_frame_id = "world", robot.base_frame
    ts.header.stamp = ik.client_node.get_clock().now().to_msg()
    t, r = ts.transform.translation, ts.transform.rotation
    t.x, t.y, t.z = (float(v) for v in world_base[:3, 3])
    r.x, r.y, r.z, r.w = (float(v) for v in Rotation.from_matrix(world_base[:3, :3]).as_quat())
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         reliability=ReliabilityPolicy.RELIABLE)
    pub = ik.client_node.create_publisher(tf2_msgs.TFMessage, "/tf_static", latched)
    try:
        pub.publish(tf2_msgs.TFMessage(transforms=[ts]))
        assert wait_for(lambda: "world" in ik.node.frames.transforms.frames(), 10.0)
        T = goal(robot)
        res = ik.moveit.ik(ik_request(robot, world_base @ T, frame="world", seed=Q_HOME))
        q = assert_ik_success(robot, res, T)
        fk = ik.moveit.fk(fk_request([robot.tip_frame], q, robot, frame="world"))
        assert fk.error_code.val == E.SUCCESS, fk.error_code.message
        p, o = fk.pose_stamped[0].pose.position, fk.pose_stamped[0].pose.orientation
        dp, dr = pose_errors(world_base @ robot.fk(q),
                             pose_matrix([p.x, p.y, p.z], [o.x, o.y, o.z, o.w]))
        assert dp < 1e-9 and dr < 1e-9
        assert fk.pose_stamped[0].header.frame_id == "world"
    finally:
        ik.client_node.destroy_publisher(pub)


# -- the command line -----------------------------------------------------------------------
def run_cli(capsys, *argv):
    from ros2_residual_ik import cli
    code = cli.main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_compute_ik_and_compute_fk(ik, capsys):
    robot = ik.robot
    T = goal(robot)
    from ros2_residual_ik.model.transforms import matrix_to_pose
    position, quaternion = matrix_to_pose(T)
    target = " ".join(f"{v:.12f}" for v in list(position) + list(quaternion))
    seed = " ".join(str(v) for v in Q_HOME)
    code, out, err = run_cli(capsys, "compute-ik", "--target", target, "--group", robot.name,
                             "--seed", seed, "--joint-names", *robot.joint_names,
                             "--timeout", "0.05", "--json",
                             "--joint-constraint", f"{robot.joint_names[0]} 0.0 3.0 3.0")
    assert code == 0, err
    d = json.loads(out)
    assert d["error_code"]["name"] == "SUCCESS"
    assert d["solution"]["name"] == robot.joint_names
    q = np.array(d["solution"]["position"])
    dp, dr = pose_errors(T, robot.fk(q))
    assert dp < 1e-4 and dr < 1e-4
    assert_within_limits(robot, q)
    code, out, err = run_cli(capsys, "compute-fk", "--links", robot.tip_frame, "--seed",
                             " ".join(str(v) for v in q), "--joint-names", *robot.joint_names,
                             "--json")
    assert code == 0, err
    pose = json.loads(out)["poses"][0]
    dp, dr = pose_errors(T, pose_matrix(pose["position"], pose["quaternion"]))
    assert dp < 1e-4 and dr < 1e-4
    # a refusal is the node's code and message, exit 1; bad text is exit 2, one line
    code, out, err = run_cli(capsys, "compute-ik", "--target", target, "--group", "other")
    assert code == 1 and "INVALID_GROUP_NAME (-15)" in out
    code, out, err = run_cli(capsys, "compute-ik", "--target", "1 2", "--group", "x")
    assert code == 2 and err.count("\n") == 1
    code, out, err = run_cli(capsys, "compute-fk", "--links", "tool0", "--seed", "0.1")
    assert code == 2 and "--joint-names" in err


def test_compute_ik_answers_count_on_diagnostics(ik):
    """compute_ik's answers go into the IK solver status beside solve_ik's, with their
    codes and solve times."""
    robot = ik.robot
    T = goal(robot)
    health = ik.node.health
    with health._answers_lock:
        before = len(health._answers)
    res = ik.moveit.ik(ik_request(robot, T, seed=Q_HOME))
    assert_ik_success(robot, res, T)
    bad = ik.moveit.ik(ik_request(robot, T, seed=Q_HOME, group="no_such_group"))
    assert bad.error_code.val == E.INVALID_GROUP_NAME

    def counted():
        with health._answers_lock:
            new = list(health._answers)[before:]
        return [c for c, _ in new] == [E.SUCCESS, E.INVALID_GROUP_NAME] and new[0][1] > 0
    assert wait_for(counted, 5.0)
