"""MoveIt's side of the world model over DDS: CollisionObject messages on /collision_object
(ADD, MOVE, APPEND, REMOVE, frames, refusals) change what compute_ik answers, and
compute_ik's avoid_collisions (pymoveit2 always sets it) gives collision-free answers on a
robot with geometry, checked by FK, the limits and the collision model on their own."""
import json
from pathlib import Path

import numpy as np
import pytest

from support.node import Harness, wait_for

from conftest import ROOT, ros_import

# support.node skips (or fails) the module before the ROS imports below
# isort: split

ros_import("moveit_msgs.msg", reason="moveit_msgs not built (scripts/setup_env.sh)")

from geometry_msgs.msg import Point, Pose  # noqa: E402
from moveit_msgs.msg import CollisionObject, MoveItErrorCodes  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from shape_msgs.msg import Mesh, MeshTriangle, Plane, SolidPrimitive  # noqa: E402
from test_moveit import MoveItClient, ik_request, solution_q  # noqa: E402

from bench.real_urdfs import ARMS_BY_NAME, installed, load_with_srdf, urdf_path  # noqa: E402
from ros2_residual_ik.oracle import pose_errors  # noqa: E402
from ros2_residual_ik.ros.collision_objects import QOS, TOPIC  # noqa: E402
from ros2_residual_ik.ros.conversions import pose_stamped_from_matrix  # noqa: E402

pytestmark = pytest.mark.skipif(not installed("example-robot-data"),
                                reason="example-robot-data not installed")
E = MoveItErrorCodes
ARM = ARMS_BY_NAME["ur5"]
SHELF = [0.0, 0.4, 0.0, 0.0, 0.0, 0.0, 1.0]
UPSTREAM = json.loads(Path(ROOT, "vendor", "UPSTREAM.json").read_text())["type_hashes"]


@pytest.fixture(scope="module")
def ur5(context):
    values = {"robot_name": "ur5_robot", "kinematics": "urdf", "urdf_path": urdf_path(ARM),
              "base_frame": ARM.base_link,
              "tip_frame": ARM.tip_link, "fixed_frames.names": ["shelf"],
              "fixed_frames.poses": SHELF}
    h = Harness(context, namespace="/mcoll",
                parameter_overrides=[Parameter(k, value=v) for k, v in values.items()])
    h.moveit = MoveItClient(h, "/mcoll")
    h.co_pub = h.client_node.create_publisher(CollisionObject, TOPIC, QOS)
    assert wait_for(lambda: h.co_pub.get_subscription_count() > 0, 10.0)
    yield h
    h.close()


@pytest.fixture(scope="module")
def reference():
    return load_with_srdf("ur5")


def world_ids(h):
    return sorted(o.id for o in h.node.robot.collision.world.obstacles())


def publish(h, msg, expect_ids):
    h.co_pub.publish(msg)
    assert wait_for(lambda: world_ids(h) == sorted(expect_ids), 10.0), world_ids(h)


def clear(h):
    msg = CollisionObject(operation=CollisionObject.REMOVE)
    msg.header.frame_id = ARM.base_link
    publish(h, msg, [])


def box_object(oid, T, size, frame=ARM.base_link, op=CollisionObject.ADD):
    msg = CollisionObject(id=oid, operation=op)
    ps = pose_stamped_from_matrix(T, frame)
    msg.header, msg.pose = ps.header, ps.pose
    msg.primitives = [SolidPrimitive(type=SolidPrimitive.BOX, dimensions=list(size))]
    msg.primitive_poses = [Pose()]
    msg.primitive_poses[0].orientation.w = 1.0
    return msg


def free_state(h, reference, seed):
    """A random state free of collisions in the node's model (no SRDF: more pairs than
    the reference's)."""
    checker = h.node.robot.collision.checker()
    rng = np.random.default_rng(seed)
    while True:
        q = reference.random_q(rng)
        if checker.contact(q) is None:
            return q


def assert_collision_free_success(h, reference, res, T):
    assert res.error_code.val == E.SUCCESS, res.error_code.message
    q = solution_q(reference, res)
    dp, dr = pose_errors(T, reference.fk(q))
    assert dp < 1e-4 and dr < 1e-4
    assert reference.within_limits(q)
    assert h.node.robot.collision.checker().contact(q) is None
    return q


def test_collision_object_subscription_has_the_upstream_hash(ur5):
    infos = ur5.client_node.get_subscriptions_info_by_topic(TOPIC)
    assert infos
    assert {str(i.topic_type_hash) for i in infos} == {
        UPSTREAM["moveit_msgs/msg/CollisionObject"]}


def test_an_added_object_makes_the_goal_collide_and_move_and_remove_undo_it(ur5, reference):
    clear(ur5)
    q = free_state(ur5, reference, 3)
    T = reference.fk(q)
    assert_collision_free_success(ur5, reference, ur5.moveit.ik(ik_request(
        reference, T, seed=q, avoid_collisions=True)), T)
    publish(ur5, box_object("crate", T, (0.25, 0.25, 0.25)), ["crate"])
    res = ur5.moveit.ik(ik_request(reference, T, seed=q, timeout=(0, 20_000_000),
                                   avoid_collisions=True))
    assert res.error_code.val == E.GOAL_IN_COLLISION, res.error_code.message
    assert "collides" in res.error_code.message
    assert len(res.solution.joint_state.name) == 0
    # move_group ignores collisions when avoid_collisions is false
    ignored = ur5.moveit.ik(ik_request(reference, T, seed=q, avoid_collisions=False))
    assert ignored.error_code.val == E.SUCCESS
    assert np.allclose(solution_q(reference, ignored), q, atol=1e-3)
    # MOVE: 3 m away (the shapes of a MOVE are not read)
    away = T.copy()
    away[:3, 3] += [3.0, 0.0, 0.0]
    moved = CollisionObject(id="crate", operation=CollisionObject.MOVE)
    ps = pose_stamped_from_matrix(away, ARM.base_link)
    moved.header, moved.pose = ps.header, ps.pose
    ur5.co_pub.publish(moved)
    world = ur5.node.robot.collision.world
    assert wait_for(lambda: np.allclose(world.obstacles()[0].pose[:3, 3], away[:3, 3]), 10.0)
    assert_collision_free_success(ur5, reference, ur5.moveit.ik(ik_request(
        reference, T, seed=q, avoid_collisions=True)), T)
    clear(ur5)


def test_avoid_collisions_finds_a_collision_free_solution(ur5, reference):
    """pymoveit2's call (avoid_collisions=True) with an object on the seed's forearm:
    another, collision-free solution, or GOAL_IN_COLLISION; never a colliding SUCCESS."""
    clear(ur5)
    q = free_state(ur5, reference, 1)
    T = reference.fk(q)
    elbow = reference.fk(q, all_frames=True)[3][:3, 3]
    ball = np.eye(4)
    ball[:3, 3] = elbow - np.array(SHELF[:3])          # given in the fixed frame `shelf`
    msg = CollisionObject(id="ball", operation=CollisionObject.ADD)
    ps = pose_stamped_from_matrix(ball, "shelf")
    msg.header, msg.pose = ps.header, ps.pose
    msg.primitives = [SolidPrimitive(type=SolidPrimitive.SPHERE, dimensions=[0.05])]
    msg.primitive_poses = [Pose()]
    publish(ur5, msg, ["ball"])
    assert ur5.node.robot.collision.checker().contact(q) is not None
    res = ur5.moveit.ik(ik_request(reference, T, seed=q, timeout=(0, 50_000_000),
                                   avoid_collisions=True))
    if res.error_code.val == E.SUCCESS:
        q2 = assert_collision_free_success(ur5, reference, res, T)
        assert not np.allclose(q2, q, atol=1e-3)
    else:
        assert res.error_code.val == E.GOAL_IN_COLLISION, res.error_code.message
    clear(ur5)


def test_append_adds_shapes_and_a_mesh_counts(ur5, reference):
    clear(ur5)
    q = free_state(ur5, reference, 4)
    T = reference.fk(q)
    far = np.eye(4)
    far[:3, 3] = [2.0, 2.0, 0.0]
    publish(ur5, box_object("pile", far, (0.1, 0.1, 0.1)), ["pile"])
    assert ur5.node.robot.collision.checker().contact(q) is None
    # APPEND a tetrahedron mesh around the tip, in the object's frame (2 m away)
    extra = CollisionObject(id="pile", operation=CollisionObject.APPEND)
    ps = pose_stamped_from_matrix(far, ARM.base_link)
    extra.header, extra.pose = ps.header, ps.pose
    tip = T[:3, 3] - far[:3, 3]
    r = 0.15
    corners = [tip + r * np.array(v) for v in ((1, 1, 1), (1, -1, -1), (-1, 1, -1),
                                               (-1, -1, 1))]
    extra.meshes = [Mesh(vertices=[Point(x=float(c[0]), y=float(c[1]), z=float(c[2]))
                                   for c in corners],
                         triangles=[MeshTriangle(vertex_indices=t) for t in
                                    ((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3))])]
    extra.mesh_poses = [Pose()]
    extra.mesh_poses[0].orientation.w = 1.0
    ur5.co_pub.publish(extra)
    assert wait_for(lambda: len(ur5.node.robot.collision.world.obstacles()[0].parts) == 2,
                    10.0)
    res = ur5.moveit.ik(ik_request(reference, T, seed=q, timeout=(0, 20_000_000),
                                   avoid_collisions=True))
    assert res.error_code.val == E.GOAL_IN_COLLISION, res.error_code.message
    assert "obstacle:pile" in str(ur5.node.robot.collision.checker().contact(q))
    clear(ur5)


def test_what_the_world_cannot_hold_is_refused_and_changes_nothing(ur5):
    clear(ur5)
    keep = box_object("keep", np.eye(4) @ np.diag([1, 1, 1, 1]), (0.1, 0.1, 0.1))
    keep.pose.position.x = 2.0
    publish(ur5, keep, ["keep"])
    before = ur5.node.collision_objects.refused
    plane = CollisionObject(id="floor", operation=CollisionObject.ADD,
                            planes=[Plane(coef=[0.0, 0.0, 1.0, 0.0])], plane_poses=[Pose()])
    plane.header.frame_id = ARM.base_link
    bad_frame = box_object("lost", np.eye(4), (0.1, 0.1, 0.1), frame="nowhere")
    bad_op = box_object("odd", np.eye(4), (0.1, 0.1, 0.1), op=bytes([7]))
    for msg in (plane, bad_frame, bad_op):
        ur5.co_pub.publish(msg)
    assert wait_for(lambda: ur5.node.collision_objects.refused == before + 3, 10.0)
    assert world_ids(ur5) == ["keep"]
    clear(ur5)


def pymoveit2_ik_request(group, base_link, position, quat_xyzw, joint_state, stamp):
    """GetPositionIK as pymoveit2 5.0.0's MoveIt2.compute_ik_async builds it (its source,
    moveit2.py): group name, is_diff false, avoid_collisions true, the pose in its base
    link stamped now, no ik_link_name, no timeout, the start (or current) joint state."""
    from moveit_msgs.srv import GetPositionIK
    req = GetPositionIK.Request()
    req.ik_request.group_name = group
    req.ik_request.robot_state.is_diff = False
    req.ik_request.avoid_collisions = True
    req.ik_request.pose_stamped.header.frame_id = base_link
    req.ik_request.pose_stamped.header.stamp = stamp
    p, o = req.ik_request.pose_stamped.pose.position, req.ik_request.pose_stamped.pose.orientation
    p.x, p.y, p.z = (float(v) for v in position)
    o.x, o.y, o.z, o.w = (float(v) for v in quat_xyzw)
    req.ik_request.robot_state.joint_state = joint_state
    return req


def test_pymoveit2s_compute_ik_and_fk_requests_get_collision_free_answers(ur5, reference):
    """pymoveit2 does not import here (it needs all of moveit_msgs, its actions and
    control_msgs); its two requests, built as its source builds them, get answers that
    its get_compute_ik_result / get_compute_fk_result accept (error_code SUCCESS)."""
    from moveit_msgs.srv import GetPositionFK
    from sensor_msgs.msg import JointState

    from ros2_residual_ik.model.transforms import matrix_to_pose
    clear(ur5)
    q = free_state(ur5, reference, 5)
    T = reference.fk(q)
    position, quaternion = matrix_to_pose(T)
    stamp = ur5.client_node.get_clock().now().to_msg()
    ur5.hold_state(q + 0.05)           # pymoveit2 sends its latest joint_states message
    current = JointState(name=reference.joint_names + ["finger_joint"],
                         position=[float(v) for v in q + 0.05] + [0.01])
    res = ur5.moveit.ik(pymoveit2_ik_request("ur5_robot", ARM.base_link, position,
                                             quaternion, current, stamp))
    q_ik = assert_collision_free_success(ur5, reference, res, T)
    assert res.solution.joint_state.name[-1] == "finger_joint"
    fk = GetPositionFK.Request()
    fk.header.frame_id, fk.header.stamp = ARM.base_link, stamp
    fk.fk_link_names = [ARM.tip_link]
    fk.robot_state.is_diff = False
    fk.robot_state.joint_state = res.solution.joint_state
    answer = ur5.moveit.fk(fk)
    assert answer.error_code.val == E.SUCCESS, answer.error_code.message
    p, o = answer.pose_stamped[0].pose.position, answer.pose_stamped[0].pose.orientation
    from ros2_residual_ik.oracle import pose_matrix
    dp, dr = pose_errors(reference.fk(q_ik), pose_matrix([p.x, p.y, p.z],
                                                          [o.x, o.y, o.z, o.w]))
    assert dp < 1e-9 and dr < 1e-9
