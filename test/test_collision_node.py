"""Collision checking in the node, over DDS: the SRDF from robot_description_semantic, an
obstacle added at run time in another frame changing the answer, GOAL_IN_COLLISION naming
the pair, a motion refused because its path collides, COLLISION_CHECKING_UNAVAILABLE, and
teleop keeping the last safe goal short of an obstacle. Answers are checked by FK against
the request's pose, the limits, and the collision model on their own."""
import time

import numpy as np
import pytest

from support.node import CONFIG, C, Harness, SolveIK, request_for, wait_for

# support.node skips (or fails) the module before the ROS imports below
# isort: split
from geometry_msgs.msg import Pose
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from shape_msgs.msg import SolidPrimitive
from std_msgs.msg import String

from bench.real_urdfs import ARMS_BY_NAME, installed, load_with_srdf, srdf_path, urdf_path
from ros2_residual_ik.motion.trajectory import Trajectory
from ros2_residual_ik.oracle import pose_errors
from ros2_residual_ik.ros.conversions import pose_stamped_from_matrix
from ros2_residual_ik_interfaces.msg import Obstacle
from ros2_residual_ik_interfaces.srv import ApplyObstacles

pytestmark = pytest.mark.skipif(not installed("example-robot-data"),
                                reason="example-robot-data not installed")
ARM = ARMS_BY_NAME["ur5"]
SHELF = [0.0, 0.4, 0.0, 0.0, 0.0, 0.0, 1.0]     # fixed frame `shelf`: x y z qx qy qz qw


def ur5_parameters(**extra):
    values = {"kinematics": "urdf", "urdf_path": urdf_path(ARM),
              "base_frame": ARM.base_link, "tip_frame": ARM.tip_link,
              "fixed_frames.names": ["shelf"], "fixed_frames.poses": SHELF,
              "max_request_timeout": 10.0}
    values.update(extra)
    return [Parameter(k, value=v) for k, v in values.items()]


@pytest.fixture(scope="module")
def ur5(context):
    h = Harness(context, namespace="/coll", parameter_overrides=ur5_parameters())
    yield h
    h.close()


@pytest.fixture(scope="module")
def reference():
    return load_with_srdf("ur5")


def apply(h, *obstacles):
    cli = h.client_node.create_client(ApplyObstacles, "/coll/residual_ik/apply_obstacles")
    assert cli.wait_for_service(timeout_sec=10.0)
    future = cli.call_async(ApplyObstacles.Request(obstacles=list(obstacles)))
    assert wait_for(future.done, 10.0)
    h.client_node.destroy_client(cli)
    return future.result()


def sphere(oid, centre_in_frame, radius, frame):
    T = np.eye(4)
    T[:3, 3] = centre_in_frame
    return Obstacle(id=oid, operation=Obstacle.ADD, pose=pose_stamped_from_matrix(T, frame),
                    primitives=[SolidPrimitive(type=SolidPrimitive.SPHERE,
                                               dimensions=[radius])],
                    primitive_poses=[Pose()])


def remove_all(h):
    assert apply(h, Obstacle(operation=Obstacle.REMOVE)).success


def check_answer(robot, res, T):
    assert res.success and res.error_code == C.SUCCESS, res.message
    q = np.array(res.solution.position)
    assert robot.within_limits(q)
    dp, dr = pose_errors(T, robot.fk(q))
    assert dp < 1e-4 and dr < 1e-4
    return q


def free_state(reference, seed):
    checker = reference.collision.checker()
    rng = np.random.default_rng(seed)
    while True:
        q = reference.random_q(rng)
        if checker.contact(q) is None and reference.collision.checker().contact(q) is None:
            return q


def test_the_srdf_on_robot_description_semantic_drops_its_pairs(ur5, reference):
    before = len(ur5.node.robot.collision.pairs)
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         reliability=ReliabilityPolicy.RELIABLE)
    pub = ur5.client_node.create_publisher(String, "/coll/robot_description_semantic",
                                           latched)
    with open(srdf_path("ur5"), encoding="utf-8") as f:
        pub.publish(String(data=f.read()))
    assert wait_for(lambda: len(ur5.node.robot.collision.pairs)
                    == len(reference.collision.pairs), 30.0)
    assert len(ur5.node.robot.collision.pairs) < before


def test_an_obstacle_in_another_frame_changes_the_answer(ur5, reference):
    remove_all(ur5)
    q = free_state(reference, 1)
    T = reference.fk(q)
    first = check_answer(reference, ur5.call(request_for(T, seed=q)), T)
    assert np.allclose(first, q, atol=1e-3)
    # a sphere on the forearm (wrist_1's origin) of that solution, given in `shelf`
    elbow = reference.fk(q, all_frames=True)[3][:3, 3]
    res = apply(ur5, sphere("ball", elbow - np.array(SHELF[:3]), 0.05, "shelf"))
    assert res.success, res.message
    checker = ur5.node.robot.collision.checker()
    assert checker.contact(q) is not None
    second = ur5.call(request_for(T, seed=q, timeout=0.05))
    if second.success:
        q2 = check_answer(reference, second, T)
        assert checker.contact(q2) is None and not np.allclose(q2, q, atol=1e-3)
    else:
        assert second.error_code == C.GOAL_IN_COLLISION, second.message
    ignored = ur5.call(request_for(T, seed=q, collisions=SolveIK.Request.COLLISIONS_IGNORE))
    assert np.allclose(check_answer(reference, ignored, T), q, atol=1e-3)
    remove_all(ur5)


def test_goal_in_collision_names_the_obstacle(ur5, reference):
    remove_all(ur5)
    q = free_state(reference, 2)
    T = reference.fk(q)
    box = Obstacle(id="crate", operation=Obstacle.ADD,
                   pose=pose_stamped_from_matrix(T, ARM.base_link),
                   primitives=[SolidPrimitive(type=SolidPrimitive.BOX,
                                              dimensions=[0.25, 0.25, 0.25])])
    assert apply(ur5, box).success
    res = ur5.call(request_for(T, seed=q, timeout=0.02))
    assert not res.success and res.error_code == C.GOAL_IN_COLLISION
    assert "obstacle:crate" in res.message
    # a bad change is refused as a whole, naming the reason
    bad = apply(ur5, Obstacle(id="x", operation=Obstacle.MOVE,
                              pose=pose_stamped_from_matrix(np.eye(4), "")))
    assert not bad.success and "no obstacle 'x'" in bad.message
    bad = apply(ur5, sphere("y", [0, 0, 0], 0.1, "nowhere"))
    assert not bad.success and "nowhere" in bad.message
    assert [o.id for o in ur5.node.robot.collision.world.obstacles()] == ["crate"]
    remove_all(ur5)


def test_a_motion_through_an_obstacle_is_not_published(ur5, reference):
    remove_all(ur5)
    q_a = np.array([0.0, -1.2, 1.2, -1.5, -1.5, 0.0])
    q_b = np.array([1.4, -1.2, 1.2, -1.5, -1.5, 0.0])
    T_b = reference.fk(q_b)
    ur5.hold_state(q_a)
    plain = ur5.call(request_for(T_b, seed=q_b, publish_trajectory=True,
                                 collisions=SolveIK.Request.COLLISIONS_IGNORE))
    check_answer(reference, plain, T_b)
    msg = plain.trajectory
    times = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec
                      for p in msg.points])
    traj = Trajectory(times, np.array([p.positions for p in msg.points]),
                      np.array([p.velocities for p in msg.points]),
                      np.array([p.accelerations for p in msg.points]))
    middle = traj.at(0.5 * traj.duration).position
    tip = reference.fk(middle)[:3, 3]
    checker = reference.collision.checker()
    ball = sphere("post", tip, 0.05, ARM.base_link)
    assert apply(ur5, ball).success
    node_checker = ur5.node.robot.collision.checker()
    assert node_checker.contact(q_a) is None and node_checker.contact(q_b) is None
    assert node_checker.contact(middle) is not None and checker.contact(middle) is None
    ur5.wait_idle(q_a)
    count = ur5.traj_count()
    res = ur5.call(request_for(T_b, seed=q_b, publish_trajectory=True))
    assert not res.success and res.error_code == C.INVALID_MOTION_PLAN, res.message
    assert "obstacle:post" in res.message and "s after it takes over" in res.message
    time.sleep(0.3)
    assert ur5.traj_count() == count and len(res.trajectory.points) == 0
    remove_all(ur5)


def test_teleop_keeps_the_last_safe_goal_short_of_an_obstacle(ur5, reference):
    remove_all(ur5)
    q_a = np.array([0.0, -1.2, 1.2, -1.5, -1.5, 0.0])
    ur5.wait_idle(q_a)
    T_a = reference.fk(q_a)
    wall = T_a.copy()
    wall[:3, :3] = np.eye(3)
    wall[0, 3] += 0.12          # a plate 12 cm ahead of the tip along x
    assert apply(ur5, Obstacle(id="wall", operation=Obstacle.ADD,
                               pose=pose_stamped_from_matrix(wall, ARM.base_link),
                               primitives=[SolidPrimitive(type=SolidPrimitive.BOX,
                                                          dimensions=[0.02, 0.2, 0.2])])
                 ).success
    before = ur5.stats()
    count = ur5.traj_count()
    checker = ur5.node.robot.collision.checker()
    assert checker.contact(q_a) is None
    # targets stepping toward and into the plate, 1 cm apart
    for k in range(1, 21):
        T = T_a.copy()
        T[0, 3] += 0.01 * k
        ur5.target_pub.publish(pose_stamped_from_matrix(T, ARM.base_link))
        ur5.publish_state(q_a)
        time.sleep(0.05)
    assert wait_for(lambda: ur5.stats()["targets_received"]
                    >= before["targets_received"] + 20, 10.0)
    time.sleep(0.5)
    after = ur5.stats()
    assert after["targets_in_collision"] + after["motions_in_collision"] > \
        before["targets_in_collision"] + before["motions_in_collision"]
    with ur5.traj_lock:
        sent = [m for _, m in ur5.trajectories[count:]]
    assert sent, "teleop moved nowhere"
    for m in sent:            # every published point is free of the wall
        for p in m.points:
            assert checker.contact(np.array(p.positions)) is None
    remove_all(ur5)


def test_collisions_avoid_without_geometry_is_unavailable(context):
    h = Harness(context, namespace="/nogeom", cli_args=["--ros-args", "--params-file",
                                                        CONFIG])
    try:
        robot = h.node.robot
        T = robot.fk(robot.mid)
        res = h.call(request_for(T, frame=robot.base_frame, seed=robot.mid,
                                 collisions=SolveIK.Request.COLLISIONS_AVOID))
        assert res.error_code == C.COLLISION_CHECKING_UNAVAILABLE
        assert "no collision geometry" in res.message
        res = h.call(request_for(T, frame=robot.base_frame, seed=robot.mid))
        assert res.success, res.message        # the default: solved, unchecked
        res = h.call(request_for(T, frame=robot.base_frame, seed=robot.mid, collisions=7))
        assert res.error_code == C.INVALID_GOAL_CONSTRAINTS
    finally:
        h.close()


def test_markers_show_the_obstacles_and_the_pair_in_collision(reference):
    from ros2_residual_ik.model import collision
    from ros2_residual_ik.ros import markers
    robot = load_with_srdf("ur5")
    q = np.array([0.0, -1.0, 2.9, 0.0, 0.0, 0.0])        # forearm into the upper arm
    contact = robot.collision.checker().contact(q)
    assert contact is not None
    T = np.eye(4)
    T[:3, 3] = [0.5, 0.0, 0.2]
    robot.collision.world.add(collision.obstacle("crate", collision.Box((0.1, 0.2, 0.3)), T))
    shown = markers.world_markers("base_link", None, robot.collision.world.obstacles(),
                                  contact)
    crate = [m for m in shown.markers if m.action == m.ADD]
    assert len(crate) == 1 and crate[0].type == crate[0].CUBE
    assert (crate[0].scale.x, crate[0].scale.y, crate[0].scale.z) == (0.1, 0.2, 0.3)
    assert crate[0].pose.position.x == 0.5 and crate[0].color.r < 0.7   # grey: not hit
    red = markers.contact_markers("base_link", None, robot.collision, q, contact)
    spheres = [m for m in red.markers if m.action == m.ADD]
    assert len(spheres) >= 2 and all(m.color.r > 0.8 for m in spheres)
    # each sphere holds its link's frame origin region: the two links' origins are close
    frames = robot.fk(q, all_frames=True)
    centres = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z]
                        for m in spheres])
    assert np.min(np.linalg.norm(centres[:, None] - frames[None, :, :3, 3], axis=2)) < 0.6
