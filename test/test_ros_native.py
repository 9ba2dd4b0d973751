"""The node among other ROS nodes, over real DDS on loopback: targets in tf frames from a
real static and a real dynamic broadcaster, /diagnostics, RViz markers, and two robots in
two namespaces side by side."""
import threading
import time

import numpy as np
import pytest
import yaml

from support.node import (
    CONFIG,
    Q_HOME,
    C,
    Harness,
    SolveIK,
    assert_good_solution,
    check_controller_rules,
    goal,
    rclpy,
    request_for,
    wait_for,
)

# support.node skips (or fails) the module before the ROS imports below
# isort: split

tf2_msgs = pytest.importorskip("tf2_msgs.msg", reason="tf2_msgs not built "
                               "(scripts/setup_env.sh)")

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import PoseStamped, TransformStamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402

from ros2_residual_ik import load_robot  # noqa: E402
from ros2_residual_ik.oracle import pose_errors  # noqa: E402
from ros2_residual_ik.oracle import pose_matrix as matrix  # noqa: E402
from ros2_residual_ik.ros.conversions import pose_stamped_from_matrix  # noqa: E402
from ros2_residual_ik.ros.node import ResidualIKNode  # noqa: E402
from ros2_residual_ik.ros.tf import TF_QOS  # noqa: E402

TFMessage = tf2_msgs.TFMessage
PANDA = CONFIG.replace("seed_7dof", "panda")
# tf2_ros's StaticTransformBroadcaster and TransformBroadcaster profiles
STATIC_BROADCASTER_QOS = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                                    reliability=ReliabilityPolicy.RELIABLE)
JAZZY_TFMESSAGE_HASH = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"


def transform_msg(parent, child, T, stamp):
    ts = TransformStamped()
    ts.header.frame_id, ts.child_frame_id = parent, child
    ts.header.stamp = stamp
    q = Rotation.from_matrix(T[:3, :3]).as_quat()
    t, r = ts.transform.translation, ts.transform.rotation
    t.x, t.y, t.z = (float(v) for v in T[:3, 3])
    r.x, r.y, r.z, r.w = (float(v) for v in q)
    return ts


WORLD_BASE = matrix([0.4, -0.3, 0.2], Rotation.from_euler("xyz", [0.1, -0.2, 0.8]).as_quat())


def world_tool(t):
    """The moving tool frame in world at time t [s]: a straight line at constant speed and
    a turn about one fixed axis at constant rate, so that tf's lerp + slerp between any
    two samples gives exactly this pose."""
    s = t % 1000.0
    R = Rotation.from_rotvec(0.3 * s * np.array([0.0, 0.6, 0.8])) * \
        Rotation.from_euler("x", 0.4)
    return matrix(np.array([1.0, 0.2, 0.5]) + 0.05 * s * np.array([1.0, -0.5, 0.2]),
                  R.as_quat())


class Broadcasters:
    """A static broadcaster (world -> base_link, once, latched) and a dynamic one
    (world -> tool at 50 Hz, stamped with the ROS clock), each a real publisher."""

    def __init__(self, context):
        self.node = rclpy.create_node("tf_broadcasters", context=context)
        self.static_pub = self.node.create_publisher(TFMessage, "/tf_static",
                                                     STATIC_BROADCASTER_QOS)
        self.tf_pub = self.node.create_publisher(TFMessage, "/tf", TF_QOS)
        clock = self.node.get_clock()
        self.static_pub.publish(TFMessage(transforms=[
            transform_msg("world", "base_link", WORLD_BASE, clock.now().to_msg())]))
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        clock = self.node.get_clock()
        while not self.stop.wait(0.02):
            now = clock.now()
            t = now.nanoseconds * 1e-9
            self.tf_pub.publish(TFMessage(transforms=[
                transform_msg("world", "tool", world_tool(t), now.to_msg())]))

    def close(self):
        self.stop.set()
        self.thread.join(2.0)
        self.node.destroy_node()


@pytest.fixture(scope="module")
def tf(context):
    b = Broadcasters(context)   # before the node: the static transform must be latched
    yield b
    b.close()


@pytest.fixture(scope="module")
def ik(context, tf):
    h = Harness(context, cli_args=["--ros-args", "--params-file", CONFIG],
                parameter_overrides=[Parameter("tf.transform_tolerance", value=0.0)])
    assert wait_for(lambda: {"world", "tool", "base_link"} <= set(
        h.node.frames.transforms.frames()), 10.0), h.node.frames.transforms.frames()

    # the moving frame has been heard for a while
    assert wait_for(lambda: has_tool_data(
        h, h.client_node.get_clock().now().nanoseconds * 1e-9 - 0.5), 10.0)
    yield h
    h.close()


def stamp_of(seconds):
    from builtin_interfaces.msg import Time
    ns = int(round(seconds * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def test_tf2_msgs_has_jazzys_type_hash():
    """Identical definitions give the hash that real tf2 publishers announce."""
    import json
    import os

    import tf2_msgs as pkg
    share = os.path.join(os.path.dirname(pkg.__file__), *[".."] * 4, "share")
    path = os.path.join(share, "tf2_msgs", "msg", "TFMessage.json")
    if not os.path.exists(path):  # a ROS install keeps share/ elsewhere
        from ament_index_python.packages import get_package_share_directory
        path = os.path.join(get_package_share_directory("tf2_msgs"), "msg",
                            "TFMessage.json")
    hashes = {h["type_name"]: h["hash_string"]
              for h in json.load(open(path))["type_hashes"]}
    assert hashes["tf2_msgs/msg/TFMessage"] == JAZZY_TFMESSAGE_HASH


def test_target_in_world_through_the_static_transform(ik):
    robot = ik.robot
    T_base = goal(robot)
    res = ik.call(request_for(WORLD_BASE @ T_base, frame="world", seed=Q_HOME))
    assert_good_solution(robot, res, T_base)          # FK of the answer, in base_link


def has_tool_data(ik, t):
    try:
        ik.node.frames.transforms.lookup("world", "tool", t, 0.0)
    except Exception:
        return False
    return True


def test_target_in_the_moving_tool_frame_at_its_stamp(ik):
    """header.stamp selects the time: the tool frame is interpolated (lerp + slerp) to it,
    and the answer's FK is the target carried through world -> tool at that time."""
    robot = ik.robot
    T_base = goal(robot)
    now = ik.client_node.get_clock().now().nanoseconds * 1e-9
    for back in (0.3, 0.137, 0.05):           # between the 50 Hz samples, not on them
        t = now - back
        assert wait_for(lambda t=t: has_tool_data(ik, t), 5.0)   # a loaded machine lags
        T_tool = np.linalg.inv(world_tool(t)) @ WORLD_BASE @ T_base
        req = request_for(T_tool, frame="tool", seed=Q_HOME)
        req.target.header.stamp = stamp_of(t)
        res = ik.call(req)
        assert_good_solution(robot, res, T_base, pos_tol=2e-5, rot_tol=2e-5)


def test_stamp_zero_uses_the_latest_transform(ik, tf):
    """A frame with two samples on /tf: a target stamped 0 is carried by the newer one."""
    robot = ik.robot
    T_base = goal(robot)
    now = tf.node.get_clock().now().nanoseconds * 1e-9
    old_pose, new_pose = world_tool(now - 40.0), world_tool(now + 40.0)

    def both():
        # sent again on every poll, as a broadcaster does: on a loaded machine one sample
        # can be pushed out of the node's /tf queue by the 50 Hz tool frames
        tf.tf_pub.publish(TFMessage(transforms=[
            transform_msg("world", "probe", old_pose, stamp_of(now - 0.2))]))
        tf.tf_pub.publish(TFMessage(transforms=[
            transform_msg("world", "probe", new_pose, stamp_of(now - 0.1))]))
        try:
            # between the two samples (at a sample's own stamp, the float round trip
            # through sec/nanosec can land one ulp outside, and tolerance 0 refuses it)
            ik.node.frames.transforms.lookup("world", "probe", now - 0.15, 0.0)
            return np.allclose(ik.node.frames.transforms.lookup("world", "probe", None, 0.0),
                               new_pose)
        except Exception:
            return False
    assert wait_for(both, 5.0)
    res = ik.call(request_for(np.linalg.inv(new_pose) @ WORLD_BASE @ T_base, frame="probe",
                              seed=Q_HOME))
    assert_good_solution(robot, res, T_base)


def test_teleop_target_in_world_is_followed(ik):
    robot = ik.robot
    ik.hold_state(Q_HOME)
    T_base = goal(robot)
    before = ik.traj_count()
    ik.target_pub.publish(pose_stamped_from_matrix(WORLD_BASE @ T_base, "world"))
    assert wait_for(lambda: ik.traj_count() > before, 10.0)
    check_controller_rules(robot, ik.trajectories[-1][1], T_base)


def test_frame_failures_name_the_frames_and_the_reason(ik, tf):
    robot = ik.robot
    T = goal(robot)
    res = ik.call(request_for(T, frame="camera_link", seed=Q_HOME))
    assert res.error_code == C.FRAME_TRANSFORM_FAILURE
    assert "camera_link" in res.message and "unknown frame" in res.message
    assert "base_link" in res.message
    # a stamp 5 s ahead of the newest tool transform: extrapolation
    req = request_for(T, frame="tool", seed=Q_HOME)
    req.target.header.stamp = stamp_of(ik.client_node.get_clock().now().nanoseconds * 1e-9
                                       + 5.0)
    res = ik.call(req)
    assert res.error_code == C.FRAME_TRANSFORM_FAILURE
    assert "extrapolation" in res.message and "'world' -> 'tool'" in res.message
    # a second tree: map -> odom, not connected to world
    tf.static_pub.publish(TFMessage(transforms=[
        transform_msg("map", "odom", np.eye(4), tf.node.get_clock().now().to_msg())]))
    assert wait_for(lambda: "odom" in ik.node.frames.transforms.frames())
    res = ik.call(request_for(T, frame="odom", seed=Q_HOME))
    assert res.error_code == C.FRAME_TRANSFORM_FAILURE
    assert "not connected" in res.message and "'map'" in res.message


def test_transform_tolerance_lets_a_slightly_future_stamp_use_the_latest(ik):
    robot = ik.robot
    T_base = goal(robot)
    ahead = ik.client_node.get_clock().now().nanoseconds * 1e-9 + 0.15
    req = request_for(T_base, seed=Q_HOME)
    req.target = pose_stamped_from_matrix(WORLD_BASE @ T_base, "world", stamp_of(ahead))
    assert ik.call(req).success          # world -> base_link is static: any stamp
    req = request_for(T_base, frame="tool", seed=Q_HOME)
    req.target.header.stamp = stamp_of(ahead)
    assert ik.call(req).error_code == C.FRAME_TRANSFORM_FAILURE   # tolerance 0
    assert all(r.successful for r in ik.set_params(tf__transform_tolerance=1.0))
    try:
        res = ik.call(req)
        assert res.error_code != C.FRAME_TRANSFORM_FAILURE, res.message
    finally:
        ik.set_params(tf__transform_tolerance=0.0)


# -- diagnostics ----------------------------------------------------------------------------

class Listener:
    def __init__(self, node, kind, topic, qos=10):
        self.messages = []
        self.lock = threading.Lock()
        node.create_subscription(kind, topic, self._on, qos)

    def _on(self, msg):
        with self.lock:
            self.messages.append(msg)

    def latest(self, predicate=lambda m: True):
        with self.lock:
            hits = [m for m in self.messages if predicate(m)]
        return hits[-1] if hits else None


def statuses(msg, prefix="residual_ik: "):
    return {s.name[len(prefix):]: s for s in msg.status if s.name.startswith(prefix)}


def values(status):
    return {kv.key: kv.value for kv in status.values}


def test_diagnostics_report_the_node_at_1_hz(ik):
    listener = Listener(ik.client_node, DiagnosticArray, "/diagnostics")
    ik.call(request_for(goal(ik.robot), seed=Q_HOME))
    ik.call(request_for(goal(ik.robot), frame="nowhere", seed=Q_HOME))

    def reported():
        m = listener.latest(lambda m: "IK solver" in statuses(m))
        return m is not None and int(values(statuses(m)["IK solver"])[
            "requests in period"]) >= 2
    assert wait_for(reported, 5.0)
    got = statuses(listener.latest(lambda m: "IK solver" in statuses(m)))
    assert set(got) == {"IK solver", "joint states", "teleop", "frames", "collisions"}
    assert values(got["collisions"])["collision model"] == "none"   # seed_7dof: DH, no capsules
    solver = got["IK solver"]
    assert solver.hardware_id == "seed_7dof"
    v = values(solver)
    assert v["robot"] == "seed_7dof" and v["joints"] == "7"
    assert "-21: " in v["error codes in period"]
    assert got["frames"].level == DiagnosticStatus.WARN
    assert values(got["frames"])["tf"] in ("tf_topics", "tf2_ros")
    # about 1 Hz: arrays ~1 s apart
    n0 = len(listener.messages)
    time.sleep(3.5)
    assert 2 <= len(listener.messages) - n0 <= 5


def test_diagnostics_levels_follow_the_joint_state(ik):
    listener = Listener(ik.client_node, DiagnosticArray, "/diagnostics")
    assert all(r.successful for r in ik.set_params(joint_state_timeout=0.5))
    try:
        ik.hold_state(Q_HOME)
        stop = threading.Event()

        def stream():
            while not stop.wait(0.05):
                ik.publish_state(Q_HOME)
        th = threading.Thread(target=stream, daemon=True)
        th.start()
        assert wait_for(lambda: (m := listener.latest()) is not None and statuses(m)[
            "joint states"].level == DiagnosticStatus.OK, 5.0)
        stop.set()
        th.join()
        listener.messages.clear()
        assert wait_for(lambda: (m := listener.latest()) is not None and statuses(m)[
            "joint states"].level == DiagnosticStatus.WARN, 5.0)
        assert "stale" in statuses(listener.latest())["joint states"].message
    finally:
        ik.set_params(joint_state_timeout=1.0)


# -- markers --------------------------------------------------------------------------------

def test_markers_show_target_reached_pose_and_error_coloured_by_code(ik):
    robot = ik.robot
    listener = Listener(ik.client_node, MarkerArray, "residual_ik/markers")
    assert all(r.successful for r in ik.set_params(markers__enabled=True))
    try:
        T = goal(robot)
        res = ik.call(request_for(WORLD_BASE @ T, frame="world", seed=Q_HOME))
        assert res.success
        assert wait_for(lambda: listener.latest() is not None, 5.0)
        by_id = {m.id: m for m in listener.latest().markers}
        target, reached = by_id[0], by_id[1]
        assert target.header.frame_id == robot.base_frame == reached.header.frame_id
        assert target.type == Marker.ARROW and target.action == Marker.ADD

        def pose(m):
            p, o = m.pose.position, m.pose.orientation
            return matrix([p.x, p.y, p.z], [o.x, o.y, o.z, o.w])
        assert max(pose_errors(T, pose(target))) < 1e-9      # the target, in base_link
        fk = robot.fk(np.array(res.solution.position))
        assert max(pose_errors(fk, pose(reached))) < 1e-9    # FK of the answer
        assert (target.color.g, target.color.r) > (0.5, 0.5) or target.color.g > 0.5
        assert by_id[3].text.startswith("SUCCESS")
        # an unreachable target: orange; a frame failure: red, target marker deleted
        far = T.copy()
        far[:3, 3] = [50.0, 0.0, 0.0]
        listener.messages.clear()
        assert ik.call(request_for(far, seed=Q_HOME, timeout=0.05)).error_code == \
            C.NO_IK_SOLUTION
        assert wait_for(lambda: listener.latest() is not None, 5.0)
        text = {m.id: m for m in listener.latest().markers}[3]
        assert text.text.startswith("NO_IK_SOLUTION") and text.color.r == 1.0
        listener.messages.clear()
        ik.call(request_for(T, frame="nowhere", seed=Q_HOME))
        assert wait_for(lambda: listener.latest() is not None, 5.0)
        by_id = {m.id: m for m in listener.latest().markers}
        assert by_id[0].action == Marker.DELETE
        assert by_id[3].text.startswith("FRAME_TRANSFORM_FAILURE")
        assert by_id[3].color.r > 0.8 and by_id[3].color.g < 0.2
    finally:
        ik.set_params(markers__enabled=False)
    listener.messages.clear()
    ik.call(request_for(goal(robot), seed=Q_HOME))
    time.sleep(0.3)
    assert listener.latest() is None          # off again: nothing drawn


# -- many robots on one graph ---------------------------------------------------------------

def parameter_file(tmp_path, source, key):
    """``source``'s parameters under the top key ``key`` (e.g. '/**' or a full name)."""
    doc = yaml.safe_load(open(source))
    params = next(iter(doc.values()))
    path = tmp_path / f"{key.strip('/').replace('/', '_').replace('*', 'any') or 'x'}.yaml"
    path.write_text(yaml.safe_dump({key: params}))
    return str(path)


def test_shipped_parameter_files_match_the_node_in_any_namespace(context):
    for ns in (None, "/cell_3/arm"):
        node = ResidualIKNode(context=context, namespace=ns,
                              cli_args=["--ros-args", "--params-file", PANDA])
        try:
            assert node.robot is not None and node.robot.name == "panda"
        finally:
            node.destroy_node()


def test_two_robots_in_two_namespaces_side_by_side(context, tmp_path):
    """/left: seed_7dof from a '/**:' file; /right: panda from a file keyed by the node's
    full name. Each has its own service, joint states, targets and trajectories."""
    left_file = parameter_file(tmp_path, CONFIG, "/**")
    right_file = parameter_file(tmp_path, PANDA, "/right/residual_ik")
    left = Harness(context, namespace="/left", cli_args=["--ros-args", "--params-file",
                                                         left_file])
    right = Harness(context, namespace="/right", cli_args=["--ros-args", "--params-file",
                                                           right_file])
    try:
        assert left.robot.name == "seed_7dof" and right.robot.name == "panda"
        assert left.node.get_fully_qualified_name() == "/left/residual_ik"
        for h in (left, right):        # each service answers for its own robot
            T = goal(h.robot) if h is left else h.robot.fk(np.array(
                [0.1, -0.5, 0.2, -2.0, 0.1, 1.6, 0.3]))
            res = h.call(request_for(T, frame=h.robot.base_frame,
                                     seed=h.robot.mid))
            assert_good_solution(h.robot, res, T)
            assert list(res.solution.name) == h.robot.joint_names
        # joint states reach only their own node
        left.hold_state(Q_HOME)
        time.sleep(0.2)
        assert right.node.joint_states.snapshot()[2] == right.robot.joint_names
        q_right = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
        right.hold_state(q_right)
        # a teleop target on /left moves only /left
        n_left, n_right = left.traj_count(), right.traj_count()
        T_left = goal(left.robot)
        left.target_pub.publish(pose_stamped_from_matrix(T_left, "base_link"))
        assert wait_for(lambda: left.traj_count() > n_left, 10.0)
        check_controller_rules(left.robot, left.trajectories[-1][1], T_left)
        time.sleep(0.3)
        assert right.traj_count() == n_right
        T_right = right.robot.fk(q_right + 0.1)
        right.target_pub.publish(pose_stamped_from_matrix(T_right, "panda_link0"))
        assert wait_for(lambda: right.traj_count() > n_right, 10.0)
        msg = right.trajectories[-1][1]
        assert list(msg.joint_names) == right.robot.joint_names
        check_controller_rules(right.robot, msg, T_right)
        assert left.traj_count() == n_left + 1
        # one /diagnostics topic, told apart by the node's full name and hardware id
        listener = Listener(left.client_node, DiagnosticArray, "/diagnostics")

        def both():
            with listener.lock:
                names = {s.name for m in listener.messages for s in m.status}
            return {"left/residual_ik: IK solver", "right/residual_ik: IK solver"} <= names
        assert wait_for(both, 5.0)
    finally:
        left.close()
        right.close()


# -- managed lifecycle ----------------------------------------------------------------------

def test_managed_node_transitions_by_lifecycle_services(context):
    from lifecycle_msgs.msg import State, Transition
    from lifecycle_msgs.srv import ChangeState, GetState

    from ros2_residual_ik.ros.node import ManagedResidualIKNode
    node = ManagedResidualIKNode(context=context, namespace="/managed",
                                 cli_args=["--ros-args", "--params-file", CONFIG])
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    client = rclpy.create_node("lifecycle_test_client", context=context)
    client_executor = SingleThreadedExecutor(context=context)
    client_executor.add_node(client)
    threads = [threading.Thread(target=e.spin, daemon=True) for e in (executor,
                                                                         client_executor)]
    for t in threads:
        t.start()
    change = client.create_client(ChangeState, "/managed/residual_ik/change_state")
    get = client.create_client(GetState, "/managed/residual_ik/get_state")
    solve = client.create_client(SolveIK, "/managed/solve_ik")
    js_pub = client.create_publisher(JointState, "/managed/joint_states", 10)
    target_pub = client.create_publisher(PoseStamped, "/managed/target_pose", 10)
    names = load_robot(CONFIG).joint_names
    trajectories = []
    client.create_subscription(JointTrajectory, "/managed/joint_trajectory",
                               trajectories.append, 10)

    def call(cli, request):
        assert cli.wait_for_service(timeout_sec=10.0)
        done = threading.Event()
        future = cli.call_async(request)
        future.add_done_callback(lambda _: done.set())
        assert done.wait(30.0)
        return future.result()

    def transition(tid):
        return call(change, ChangeState.Request(transition=Transition(id=tid))).success

    def state():
        return call(get, GetState.Request()).current_state.id

    def service_up():
        return bool(client.get_service_names_and_types_by_node("residual_ik", "/managed")
                    and any(n == "/managed/solve_ik" for n, _ in
                            client.get_service_names_and_types_by_node("residual_ik",
                                                                       "/managed")))

    def publish_state(q):
        msg = JointState(name=names, position=[float(v) for v in q])
        js_pub.publish(msg)

    try:
        assert state() == State.PRIMARY_STATE_UNCONFIGURED
        assert node.robot is None and not service_up()
        assert transition(Transition.TRANSITION_CONFIGURE)
        assert state() == State.PRIMARY_STATE_INACTIVE
        assert node.robot is not None and node.robot.name == "seed_7dof"
        assert not service_up()                     # inactive: no service yet
        # inactive, the joint state is taken in already
        assert wait_for(lambda: (publish_state(Q_HOME), time.sleep(0.02),
                                 not node.joint_states.snapshot()[2])[-1], 10.0)
        assert transition(Transition.TRANSITION_ACTIVATE)
        assert state() == State.PRIMARY_STATE_ACTIVE
        T = goal(node.robot)
        res = call(solve, request_for(T))           # seeded from the joint state
        assert_good_solution(node.robot, res, T)
        target_pub.publish(pose_stamped_from_matrix(T, "base_link"))
        publish_state(Q_HOME)
        assert wait_for(lambda: len(trajectories) >= 1, 10.0)
        assert transition(Transition.TRANSITION_DEACTIVATE)
        assert state() == State.PRIMARY_STATE_INACTIVE
        assert wait_for(lambda: not service_up(), 5.0)
        n = len(trajectories)
        for _ in range(5):                          # teleop is off
            target_pub.publish(pose_stamped_from_matrix(T, "base_link"))
            time.sleep(0.05)
        time.sleep(0.3)
        assert len(trajectories) == n
        assert node.robot is not None              # state kept
        assert transition(Transition.TRANSITION_ACTIVATE)
        assert call(solve, request_for(T, seed=Q_HOME)).success
        assert transition(Transition.TRANSITION_DEACTIVATE)
        assert transition(Transition.TRANSITION_CLEANUP)
        assert state() == State.PRIMARY_STATE_UNCONFIGURED and node.robot is None
    finally:
        for e in (executor, client_executor):
            e.shutdown()
        client.destroy_node()
        node.destroy_node()


def test_lifecycle_flag_is_read_from_the_programs_own_arguments():
    from ros2_residual_ik.ros.node import _managed
    assert _managed(["residual_ik_node", "--lifecycle", "--ros-args", "-r", "__ns:=/a"])
    assert not _managed(["residual_ik_node", "--ros-args", "-p", "x:=--lifecycle"])
    assert not _managed(["residual_ik_node"])
