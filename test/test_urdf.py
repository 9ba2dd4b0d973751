"""URDF import (chain extraction, fixed-joint folding, limits, errors) and export."""
import glob
import os
import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from ros2_residual_ik import (
    ConfigError,
    EmptyChainError,
    Joint,
    Robot,
    load_robot,
    solve,
)
from ros2_residual_ik.model.config import robot_from_parameters
from ros2_residual_ik.model.robot import JERK_PER_ACCELERATION, rpy_matrix, xyz_rpy_transform
from ros2_residual_ik.model.urdf import (
    DEFAULT_MAX_ACCELERATION,
    DEFAULT_MAX_VELOCITY,
    URDFWarning,
    matrix_rpy,
    parse_urdf,
    robot_to_urdf,
)

from conftest import assert_solution

# URDFWarnings (defaults taken for what IK does not need) are asserted where they matter.
pytestmark = pytest.mark.filterwarnings("ignore::ros2_residual_ik.model.urdf.URDFWarning")
CONFIG = os.path.join(os.path.dirname(__file__), "..", "config")
ROBOT_FILES = sorted(glob.glob(os.path.join(CONFIG, "*.yaml")))


def T_of(xyz=(0, 0, 0), rpy=(0, 0, 0)):
    """Independent pose: URDF rpy is extrinsic x-y-z (scipy's lower-case 'xyz')."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()
    T[:3, 3] = xyz
    return T


def rot_about(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(axis * angle).as_matrix()
    return T


def slide_along(axis, d):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    T = np.eye(4)
    T[:3, 3] = axis * d
    return T


ARM = """<?xml version="1.0"?>
<robot name="arm">
  <link name="world"/>
  <link name="base"/>
  <link name="l1"/>
  <link name="l1_mount"/>
  <link name="l2"/>
  <link name="l3"/>
  <link name="tool"/>
  <link name="camera"/>
  <link name="free_body"/>
  <joint name="world_to_base" type="fixed">
    <origin xyz="1 2 0" rpy="0 0 0.5"/>
    <parent link="world"/><child link="base"/>
  </joint>
  <joint name="j1" type="revolute">
    <origin xyz="0 0 0.3" rpy="0.1 -0.2 0.3"/>
    <parent link="base"/><child link="l1"/>
    <axis xyz="0 2 2"/>
    <limit lower="-1.5" upper="2.5" velocity="1.25" effort="10"/>
  </joint>
  <joint name="l1_fixed" type="fixed">
    <origin xyz="0.2 0 0" rpy="0 0.4 0"/>
    <parent link="l1"/><child link="l1_mount"/>
  </joint>
  <joint name="j2" type="prismatic">
    <parent link="l1_mount"/><child link="l2"/>
    <limit lower="0" upper="0.5" velocity="0.2" effort="100"/>
  </joint>
  <joint name="j3" type="continuous">
    <origin xyz="0 0.1 0.05"/>
    <parent link="l2"/><child link="l3"/>
    <axis xyz="0 0 -1"/>
  </joint>
  <joint name="l3_to_tool" type="fixed">
    <origin xyz="0 0 0.12" rpy="3.141592653589793 0 0"/>
    <parent link="l3"/><child link="tool"/>
  </joint>
  <joint name="camera_mount" type="fixed">
    <origin xyz="0 0 0.5"/>
    <parent link="base"/><child link="camera"/>
  </joint>
  <joint name="free" type="floating">
    <parent link="world"/><child link="free_body"/>
  </joint>
</robot>
"""


def arm_fk(q, from_world=False):
    """FK of ARM written out joint by joint with scipy rotations."""
    T = T_of([1, 2, 0], [0, 0, 0.5]) if from_world else np.eye(4)
    T = T @ T_of([0, 0, 0.3], [0.1, -0.2, 0.3]) @ rot_about([0, 1, 1], q[0])
    T = T @ T_of([0.2, 0, 0], [0, 0.4, 0]) @ slide_along([1, 0, 0], q[1])
    T = T @ T_of([0, 0.1, 0.05]) @ rot_about([0, 0, -1], q[2])
    return T @ T_of([0, 0, 0.12], [np.pi, 0, 0])


def test_parse_folds_fixed_joints():
    joints, tip = parse_urdf(ARM, "base", "tool")
    assert [j.name for j in joints] == ["j1", "j2", "j3"]
    assert [j.type for j in joints] == ["revolute", "prismatic", "continuous"]
    np.testing.assert_allclose(joints[0].origin, T_of([0, 0, 0.3], [0.1, -0.2, 0.3]),
                               atol=1e-14)
    # The fixed joint l1 -> l1_mount is folded into j2 (which has no <origin> of its own).
    np.testing.assert_allclose(joints[1].origin, T_of([0.2, 0, 0], [0, 0.4, 0]), atol=1e-14)
    np.testing.assert_allclose(joints[2].origin, T_of([0, 0.1, 0.05]), atol=1e-14)
    np.testing.assert_allclose(tip, T_of([0, 0, 0.12], [np.pi, 0, 0]), atol=1e-14)
    robot = Robot(joints, tip)
    rng = np.random.default_rng(1)
    for _ in range(50):
        q = rng.uniform([-1.5, 0, -4], [2.5, 0.5, 4])
        np.testing.assert_allclose(robot.fk(q), arm_fk(q), atol=1e-12)


def test_parse_folds_fixed_joints_before_the_first_moving_joint():
    joints, tip = parse_urdf(ARM, "world", "tool")
    np.testing.assert_allclose(joints[0].origin, T_of([1, 2, 0], [0, 0, 0.5])
                               @ T_of([0, 0, 0.3], [0.1, -0.2, 0.3]), atol=1e-14)
    robot = Robot(joints, tip)
    q = np.array([0.4, 0.3, -2.0])
    np.testing.assert_allclose(robot.fk(q), arm_fk(q, from_world=True), atol=1e-12)


def test_parse_axes_and_limits():
    joints, _ = parse_urdf(ARM, "base", "tool", default_max_acceleration=7.0)
    j1, j2, j3 = joints
    np.testing.assert_allclose(j1.axis, [0, np.sqrt(0.5), np.sqrt(0.5)], atol=1e-15)
    np.testing.assert_allclose(j2.axis, [1, 0, 0])  # URDF's default axis
    np.testing.assert_allclose(j3.axis, [0, 0, -1])
    assert (j1.lower, j1.upper, j1.max_velocity) == (-1.5, 2.5, 1.25)
    assert (j2.lower, j2.upper, j2.max_velocity) == (0.0, 0.5, 0.2)
    assert j3.lower == -np.inf and j3.upper == np.inf
    assert j3.max_velocity == DEFAULT_MAX_VELOCITY
    assert all(j.max_acceleration == 7.0 for j in joints)
    joints, _ = parse_urdf(ARM, "base", "tool")
    assert all(j.max_acceleration == DEFAULT_MAX_ACCELERATION for j in joints)
    robot = Robot(joints)
    assert list(robot.limited) == [True, True, False]


def test_parse_accepts_bytes_and_partial_chains():
    joints, tip = parse_urdf(ARM.encode(), "l1", "l3")
    assert [j.name for j in joints] == ["j2", "j3"]
    np.testing.assert_allclose(tip, np.eye(4))


# -- errors ----------------------------------------------------------------------------------
def replace(old, new, text=ARM):
    assert old in text
    return text.replace(old, new)


@pytest.mark.parametrize("text,base,tip,match", [
    ("<robot><link name='a'/>", "a", "a", "not valid XML"),
    ("this is not xml", "a", "b", "not valid XML"),
    ("", "a", "b", "empty"),
    ("<sdf><link name='a'/></sdf>", "a", "a", "<robot>"),
    (ARM, "nowhere", "tool", "'nowhere' is not in the URDF"),
    (ARM, "base", "gripper", "'gripper' is not in the URDF"),
    (ARM, "tool", "base", "not a descendant"),
    (ARM, "camera", "tool", "not a descendant"),
    (replace('<limit lower="-1.5" upper="2.5" velocity="1.25" effort="10"/>', ""),
     "base", "tool", "revolute joint 'j1' has no range.*Fix: add a <limit>"),
    (replace('<limit lower="0" upper="0.5" velocity="0.2" effort="100"/>', ""),
     "base", "tool", "prismatic joint 'j2' has no range"),
    (replace('lower="-1.5" upper="2.5"', 'lower="2.5" upper="-1.5"'), "base", "tool",
     "lower limit 2.5 > upper limit -1.5; swap them"),
    (replace('<axis xyz="0 2 2"/>', '<axis xyz="0 0 0"/>'), "base", "tool", "zero axis"),
    (replace('<axis xyz="0 2 2"/>', '<axis xyz="0 2"/>'), "base", "tool", "3 finite numbers"),
    (replace('xyz="0.2 0 0"', 'xyz="0.2 zero 0"'), "base", "tool", "3 finite numbers"),
    (replace('name="j2" type="prismatic"', 'name="j2" type="floating"'), "base", "tool",
     "'j2' .* is floating .* base_link 'l2'"),
    (replace('name="j3" type="continuous"', 'name="j3" type="planar"'), "base", "tool",
     "'j3' .* is planar .* base_link 'l3'"),
    (replace('name="j3" type="continuous"', 'name="j3" type="ball"'), "base", "tool",
     "unknown type 'ball'"),
    (replace('<axis xyz="0 0 -1"/>', '<axis xyz="0 0 -1"/><mimic joint="j1"/>'), "base",
     "tool", "joint 'j3' .* mimics joint 'j1'.*tip_link 'l2'"),
    (replace('<parent link="l2"/><child link="l3"/>', '<parent link="l2"/><child link="l2"/>'
             ).replace('<link name="l3"/>', ''), "base", "l2", "child of two joints"),
])
def test_parse_errors(text, base, tip, match):
    with pytest.raises(ConfigError, match=match):
        parse_urdf(text, base, tip)


@pytest.mark.parametrize("base,tip", [("l3", "tool"), ("world", "base"), ("base", "base")])
def test_chain_without_movable_joint(base, tip):
    with pytest.raises(EmptyChainError, match="no movable joint"):
        parse_urdf(ARM, base, tip)


def test_unknown_links_name_the_parameter():
    with pytest.raises(ConfigError) as info:
        parse_urdf(ARM, "nowhere", "tool")
    assert info.value.parameter == "base_frame"
    with pytest.raises(ConfigError) as info:
        parse_urdf(ARM, "base", "nowhere")
    assert info.value.parameter == "tip_frame"


def test_floating_joint_off_the_chain_is_ignored():
    joints, _ = parse_urdf(ARM, "world", "tool")
    assert [j.name for j in joints] == ["j1", "j2", "j3"]


# -- through the parameter-file loader -----------------------------------------------------
def test_ur5_urdf_matches_ur5_dh_exactly():
    dh = load_robot(os.path.join(CONFIG, "ur5.yaml"))
    urdf = load_robot(os.path.join(CONFIG, "ur5_urdf.yaml"))
    assert urdf.joint_names == dh.joint_names
    assert (urdf.base_frame, urdf.tip_frame) == (dh.base_frame, dh.tip_frame)
    np.testing.assert_allclose(urdf.lower, dh.lower)
    np.testing.assert_allclose(urdf.upper, dh.upper)
    np.testing.assert_allclose(urdf.max_velocity, dh.max_velocity)
    np.testing.assert_allclose(urdf.max_acceleration, dh.max_acceleration)
    rng = np.random.default_rng(5)
    for _ in range(200):
        q = dh.random_q(rng)
        np.testing.assert_allclose(urdf.fk(q), dh.fk(q), atol=1e-12)
        np.testing.assert_allclose(urdf.jacobian(q), dh.jacobian(q), atol=1e-12)


def test_ur5_urdf_base_link_is_dh_base_turned_by_pi():
    path = os.path.join(CONFIG, "urdf", "ur5.urdf")
    # "base" (UR's DH base frame) is a side branch of base_link, not on the way to tool0.
    with open(path, encoding="utf-8") as f:
        text = f.read()
    with pytest.raises(ConfigError, match="not a descendant"):
        parse_urdf(text, "base", "tool0")
    dh_base = load_robot(os.path.join(CONFIG, "ur5.yaml"), base_rpy=[0.0, 0.0, 0.0])
    from_base_link = load_robot(path, base_link="base_link", tip_link="tool0")
    from_world = load_robot(path, base_link="world", tip_link="tool0")
    q = np.array([0.3, -1.2, 0.8, -0.4, 1.1, 0.2])
    np.testing.assert_allclose(from_base_link.fk(q), T_of(rpy=[0, 0, np.pi]) @ dh_base.fk(q),
                               atol=1e-12)
    np.testing.assert_allclose(from_world.fk(q), from_base_link.fk(q), atol=1e-15)


def test_loader_checks_joint_names_against_urdf():
    with pytest.raises(ConfigError, match="joint_names"):
        load_robot(os.path.join(CONFIG, "ur5_urdf.yaml"),
                   joint_names=["a", "b", "c", "d", "e", "f"])


def test_loader_overrides_urdf_limits():
    robot = load_robot(os.path.join(CONFIG, "ur5_urdf.yaml"),
                       lower_limits=[-1.0] * 6, upper_limits=[1.0] * 6)
    np.testing.assert_allclose(robot.lower, -1.0)
    np.testing.assert_allclose(robot.upper, 1.0)


# -- export ----------------------------------------------------------------------------------
def assert_same_robot(a, b, rng, count=100):
    assert a.joint_names == b.joint_names
    assert a.joint_types == b.joint_types
    np.testing.assert_array_equal(a.lower, b.lower)
    np.testing.assert_array_equal(a.upper, b.upper)
    np.testing.assert_array_equal(a.max_velocity, b.max_velocity)
    for _ in range(count):
        q = a.random_q(rng)
        np.testing.assert_allclose(b.fk(q), a.fk(q), atol=1e-12)


@pytest.mark.parametrize("path", ROBOT_FILES, ids=os.path.basename)
def test_round_trip_of_shipped_robots(path):
    robot = load_robot(path)
    text = robot_to_urdf(robot)
    root = ET.fromstring(text)
    links = {link.get("name") for link in root.iter("link")}
    assert robot.base_frame in links and robot.tip_frame in links
    joints, tip = parse_urdf(text, robot.base_frame, robot.tip_frame,
                             default_max_acceleration=3.0)
    again = Robot(joints, tip)
    assert_same_robot(robot, again, np.random.default_rng(11))
    # Loading the exported file as a URDF robot gives the same too.
    params = {"kinematics": "urdf", "robot_description": text,
              "base_frame": robot.base_frame, "tip_frame": robot.tip_frame}
    assert_same_robot(robot, robot_from_parameters(params), np.random.default_rng(12), 20)


def test_round_trip_of_mixed_chain_with_awkward_names():
    robot = Robot([
        Joint("a&b", "prismatic", xyz_rpy_transform([0.1, 0, 0], [0, np.pi / 2, 0]),
              [1, 2, 3], -0.2, 0.4, 0.3, 1.0),
        Joint("tool0", "continuous", xyz_rpy_transform([0, 0.3, 0], [0.3, -np.pi / 2, 1.0]),
              [0, -1, 0], max_velocity=4.0),
        Joint("c", "revolute", xyz_rpy_transform([0, 0, 0.2], [np.pi, 0.2, -np.pi]),
              [0, 0, 1], -3.0, 3.0, 2.0, 5.0),
    ], tip=xyz_rpy_transform([0, 0, 0.1], [0, 0, np.pi]), base_frame="c_link",
        tip_frame="tool0")
    text = robot_to_urdf(robot)
    again = Robot(*parse_urdf(text, "c_link", "tool0"))
    assert_same_robot(robot, again, np.random.default_rng(3))
    np.testing.assert_allclose(again.axes[0], np.array([1, 2, 3]) / np.sqrt(14), atol=1e-15)


angles = st.floats(-np.pi, np.pi, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(angles, st.one_of(angles, st.sampled_from([np.pi / 2, -np.pi / 2])), angles)
def test_matrix_rpy_inverts_rpy_matrix(roll, pitch, yaw):
    R = rpy_matrix(roll, pitch, yaw)
    np.testing.assert_allclose(rpy_matrix(*matrix_rpy(R)), R, atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4))
def test_matrix_rpy_of_random_rotations(quat):
    if np.linalg.norm(quat) < 1e-3:
        return
    R = Rotation.from_quat(quat).as_matrix()
    np.testing.assert_allclose(rpy_matrix(*matrix_rpy(R)), R, atol=1e-12)


# -- what IK does not need never refuses a robot --------------------------------------------


def quiet_parse(text, base="base", tip="tool", **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", URDFWarning)
        return parse_urdf(text, base, tip, **kw)


J1_LIMIT = '<limit lower="-1.5" upper="2.5" velocity="1.25" effort="10"/>'


@pytest.mark.parametrize("limit", [
    '<limit lower="-1.5" upper="2.5" velocity="0" effort="10"/>',
    '<limit lower="-1.5" upper="2.5" effort="10"/>',
    '<limit lower="-1.5" upper="2.5" velocity="fast" effort="10"/>',
    '<limit lower="-1.5" upper="2.5" velocity="-2" effort="10"/>',
])
def test_a_velocity_ik_does_not_need_warns_and_timing_uses_the_default(limit):
    with pytest.warns(URDFWarning, match=r"velocity limit 0, missing or unusable on "
                      r"joint\(s\) j1, j3.*max_velocity in the robot file"):
        joints, _ = parse_urdf(replace(J1_LIMIT, limit), "base", "tool")
    assert joints[0].max_velocity == DEFAULT_MAX_VELOCITY
    assert (joints[0].lower, joints[0].upper) == (-1.5, 2.5)
    joints, _ = quiet_parse(replace(J1_LIMIT, limit), default_max_velocity=0.7)
    assert joints[0].max_velocity == 0.7


def test_the_robot_files_max_velocity_overrides_and_silences_the_velocity_warning():
    text = replace(J1_LIMIT, '<limit lower="-1.5" upper="2.5" velocity="0" effort="1"/>')
    params = {"kinematics": "urdf", "robot_description": text, "base_frame": "base",
              "tip_frame": "tool"}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = robot_from_parameters({**params, "max_velocity": [0.5, 0.25, 2.0]})
    assert not [w for w in caught if "velocity" in str(w.message)]
    np.testing.assert_array_equal(robot.max_velocity, [0.5, 0.25, 2.0])
    robot = robot_from_parameters({**params, "max_velocity": 0.3})  # one number: all joints
    np.testing.assert_array_equal(robot.max_velocity, 0.3)


def test_effort_zero_or_missing_only_warns():
    for limit in ('<limit lower="-1.5" upper="2.5" velocity="1.25" effort="0"/>',
                  '<limit lower="-1.5" upper="2.5" velocity="1.25"/>'):
        with pytest.warns(URDFWarning, match=r"effort 0 or missing on joint\(s\) j1;"):
            joints, _ = parse_urdf(replace(J1_LIMIT, limit), "base", "tool")
        assert joints[0].max_velocity == 1.25


def test_a_continuous_joint_needs_no_limit_and_keeps_a_given_velocity():
    joints, _ = quiet_parse(ARM)
    assert joints[2].type == "continuous" and joints[2].upper == np.inf
    text = replace('<axis xyz="0 0 -1"/>', '<axis xyz="0 0 -1"/><limit velocity="3" '
                   'effort="2"/>')
    with warnings.catch_warnings():
        warnings.simplefilter("error", URDFWarning)
        joints, _ = parse_urdf(text, "base", "tool")
    assert joints[2].max_velocity == 3.0


def _with_safety(attrs, limit=J1_LIMIT):
    return replace(J1_LIMIT, limit + f"<safety_controller {attrs} k_velocity='5'/>")


def test_safety_controller_soft_limits_narrow_the_range():
    joints, _ = quiet_parse(_with_safety('soft_lower_limit="-1.0" soft_upper_limit="2.0" '
                                         'k_position="10"'))
    assert (joints[0].lower, joints[0].upper) == (-1.0, 2.0)
    # soft limits outside the hard ones do not widen them (MoveIt takes the intersection)
    joints, _ = quiet_parse(_with_safety('soft_lower_limit="-3" soft_upper_limit="2.0"'))
    assert (joints[0].lower, joints[0].upper) == (-1.5, 2.0)
    # a missing soft attribute leaves that side at the hard limit (not URDF's 0)
    joints, _ = quiet_parse(_with_safety('soft_upper_limit="1.0"'))
    assert (joints[0].lower, joints[0].upper) == (-1.5, 1.0)
    joints, _ = quiet_parse(_with_safety(''))
    assert (joints[0].lower, joints[0].upper) == (-1.5, 2.5)


def test_soft_limits_can_be_turned_off():
    text = _with_safety('soft_lower_limit="-1.0" soft_upper_limit="2.0"')
    joints, _ = quiet_parse(text, soft_limits=False)
    assert (joints[0].lower, joints[0].upper) == (-1.5, 2.5)
    params = {"kinematics": "urdf", "robot_description": text, "base_frame": "base",
              "tip_frame": "tool"}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", URDFWarning)
        assert robot_from_parameters(params).upper[0] == 2.0
        assert robot_from_parameters({**params, "soft_limits": False}).upper[0] == 2.5
        with pytest.raises(ConfigError, match="soft_limits: must be true or false"):
            robot_from_parameters({**params, "soft_limits": "no"})


def test_soft_limits_without_a_range_inside_the_hard_ones_warn_and_keep_the_hard_ones():
    with pytest.warns(URDFWarning, match="soft limits of joint.*j1.*hard limits are used"):
        joints, _ = parse_urdf(_with_safety('soft_lower_limit="2.6" soft_upper_limit="3"'),
                               "base", "tool")
    assert (joints[0].lower, joints[0].upper) == (-1.5, 2.5)


def test_soft_limits_give_a_range_to_a_joint_without_limit():
    joints, _ = quiet_parse(_with_safety('soft_lower_limit="-1" soft_upper_limit="1"',
                                         limit='<limit velocity="1" effort="1"/>'))
    assert (joints[0].lower, joints[0].upper) == (0.0, 0.0)  # URDF: missing lower/upper = 0
    joints, _ = quiet_parse(_with_safety('soft_lower_limit="-1" soft_upper_limit="1"',
                                         limit=''))
    assert (joints[0].lower, joints[0].upper) == (-1.0, 1.0)


def test_a_zero_range_joint_warns_is_held_and_the_rest_still_solves():
    text = replace(J1_LIMIT, '<limit velocity="1.25" effort="10"/>')
    with pytest.warns(URDFWarning, match=r"j1 have lower = upper"):
        joints, tip = parse_urdf(text, "base", "tool")
    assert (joints[0].lower, joints[0].upper) == (0.0, 0.0)
    robot = Robot(joints, tip)
    rng = np.random.default_rng(4)
    for _ in range(10):
        q = robot.random_q(rng)
        assert q[0] == 0.0
        target = robot.fk(q)
        result = solve(robot, target, seed=robot.random_q(rng), timeout=0.5)
        assert result.success and result.q[0] == 0.0
        assert_solution(robot, result.q, target)


def test_a_revolute_joint_with_no_real_limit_is_read_as_continuous():
    text = replace(J1_LIMIT, '<limit lower="-1e16" upper="1e16" velocity="1" effort="1"/>')
    with pytest.warns(URDFWarning, match="j1 have limits beyond"):
        joints, _ = parse_urdf(text, "base", "tool")
    assert joints[0].type == "continuous" and joints[0].lower == -np.inf


def test_joints_off_the_chain_are_never_looked_at():
    junk = """
  <link name="wheel"/><link name="flyer"/><link name="finger"/><link name="odd"/>
  <joint name="wheel_joint" type="planar"><parent link="base"/><child link="wheel"/></joint>
  <joint name="fly" type="floating"><origin xyz="not numbers"/>
    <parent link="world"/><child link="flyer"/></joint>
  <joint name="finger_joint" type="prismatic"><parent link="base"/><child link="finger"/>
    <mimic joint="j1"/></joint>
  <joint name="odd_joint" type="gear"><parent link="base"/><child link="odd"/></joint>
  <joint name="orphan" type="revolute"/>
</robot>"""
    text = ARM.replace("</robot>", junk)
    joints, tip = quiet_parse(text, "world", "tool")
    assert [j.name for j in joints] == ["j1", "j2", "j3"]
    q = np.array([0.4, 0.3, -2.0])
    np.testing.assert_allclose(Robot(joints, tip).fk(q), arm_fk(q, from_world=True),
                               atol=1e-12)


def test_a_floating_joint_on_the_chain_names_the_base_link_to_start_after_it():
    text = replace('name="world_to_base" type="fixed"', 'name="world_to_base" type="floating"')
    with pytest.raises(ConfigError, match=r"'world_to_base' .* floating .*Fix: start the "
                       r"chain after it, with base_link 'base'") as info:
        parse_urdf(text, "world", "tool")
    assert info.value.parameter == "base_frame"
    joints, _ = quiet_parse(text, "base", "tool")  # the fix works
    assert len(joints) == 3


def test_a_xacro_file_is_refused_with_the_command_that_expands_it():
    text = """<?xml version="1.0"?>
<robot name="arm" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:property name="len" value="0.3"/>
  <link name="base"/><link name="tool"/>
  <joint name="j" type="revolute"><parent link="base"/><child link="tool"/>
    <limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
</robot>"""
    with pytest.raises(ConfigError, match=r"xacro file.*xacro robot.urdf.xacro > robot.urdf"):
        parse_urdf(text, "base", "tool")
    # a declared but unused xacro namespace (generated files keep it) is fine
    plain = text.replace('  <xacro:property name="len" value="0.3"/>\n', "")
    joints, _ = parse_urdf(plain, "base", "tool")
    assert [j.name for j in joints] == ["j"]


def test_swapped_base_and_tip_are_named():
    with pytest.raises(ConfigError, match="swap base_link and tip_link"):
        parse_urdf(ARM, "tool", "base")


# -- MoveIt joint_limits.yaml and jerk -------------------------------------------------------
JOINT_LIMITS_YAML = """
default_velocity_scaling_factor: 0.1
default_acceleration_scaling_factor: 0.1
joint_limits:
  j1:
    has_velocity_limits: true
    max_velocity: 0.8
    has_acceleration_limits: true
    max_acceleration: 2.5
    has_jerk_limits: true
    max_jerk: 30.0
  j2:
    has_position_limits: true
    min_position: 0.1
    max_position: 0.3
    has_velocity_limits: false
    max_velocity: 0
    has_acceleration_limits: false
    max_acceleration: 0
  j3:
    has_velocity_limits: true
    max_velocity: 4.0
    has_position_limits: true
    min_position: -1
    max_position: 1
  gripper_joint:
    has_velocity_limits: true
    max_velocity: 0.1
"""


def _urdf_robot_file(tmp_path, extra="", yaml_text=JOINT_LIMITS_YAML):
    (tmp_path / "arm.urdf").write_text(ARM)
    (tmp_path / "limits.yaml").write_text(yaml_text)
    (tmp_path / "robot.yaml").write_text(
        "residual_ik:\n  ros__parameters:\n    kinematics: urdf\n    urdf_path: arm.urdf\n"
        "    base_frame: base\n    tip_frame: tool\n    joint_limits_path: limits.yaml\n"
        + extra)
    return tmp_path / "robot.yaml"


def test_moveit_joint_limits_override_the_urdf(tmp_path):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = load_robot(_urdf_robot_file(tmp_path))
    # j3 (continuous, no <limit>) gets its velocity from the yaml: no velocity warning
    assert not [w for w in caught if "velocity limit" in str(w.message)]
    np.testing.assert_array_equal(robot.max_velocity, [0.8, 0.2, 4.0])  # j2: URDF's 0.2
    np.testing.assert_array_equal(robot.max_acceleration, [2.5, DEFAULT_MAX_ACCELERATION,
                                                           DEFAULT_MAX_ACCELERATION])
    # j2, j3: no jerk limit known -> JERK_PER_ACCELERATION x their acceleration limit
    default_jerk = JERK_PER_ACCELERATION * DEFAULT_MAX_ACCELERATION
    np.testing.assert_array_equal(robot.max_jerk, [30.0, default_jerk, default_jerk])
    np.testing.assert_array_equal(robot.lower[:2], [-1.5, 0.1])
    np.testing.assert_array_equal(robot.upper[:2], [2.5, 0.3])
    assert not robot.limited[2]  # position limits do not apply to a continuous joint


def test_robot_file_arrays_override_the_joint_limits_file(tmp_path):
    robot = load_robot(_urdf_robot_file(tmp_path, "    max_velocity: [1.0, 1.0, 1.0]\n"
                                                  "    max_jerk: [5.0, 6.0, 7.0]\n"))
    np.testing.assert_array_equal(robot.max_velocity, 1.0)
    np.testing.assert_array_equal(robot.max_jerk, [5.0, 6.0, 7.0])


def test_joint_limits_file_for_a_dh_robot_adds_jerk(tmp_path):
    (tmp_path / "limits.yaml").write_text(
        "joint_limits:\n  shoulder_pan_joint:\n    has_jerk_limits: true\n    max_jerk: 9\n"
        "    has_velocity_limits: true\n    max_velocity: 0.01\n")
    robot = load_robot(os.path.join(CONFIG, "ur5.yaml"),
                       joint_limits_path=str(tmp_path / "limits.yaml"))
    dh = load_robot(os.path.join(CONFIG, "ur5.yaml"))
    assert robot.max_jerk[0] == 9.0
    np.testing.assert_array_equal(robot.max_jerk[1:],
                                  JERK_PER_ACCELERATION * dh.max_acceleration[1:])
    np.testing.assert_array_equal(robot.max_velocity, dh.max_velocity)  # the arrays win


@pytest.mark.parametrize("yaml_text,match", [
    ("joint_limits: [1, 2]", "no 'joint_limits:' map"),
    ("just: text", "no 'joint_limits:' map"),
    ("joint_limits:\n  j1: 3\n", r"joint_limits\.j1: must be a map"),
    ("joint_limits:\n  j1:\n    has_velocity_limits: yes please\n",
     "has_velocity_limits must be true or false"),
    ("joint_limits:\n  j1:\n    has_velocity_limits: true\n",
     "has_velocity_limits is true but max_velocity is None"),
    ("joint_limits:\n  j1:\n    has_jerk_limits: true\n    max_jerk: .nan\n",
     "max_jerk is nan"),
    (("joint_limits:\n  j1:\n    has_position_limits: true\n    min_position: 1\n"
      "    max_position: 0\n"), "min_position 1.0 > max_position 0.0"),
    ("joint_limits: {j1: [unclosed", "not valid YAML"),
])
def test_a_bad_joint_limits_file_is_a_config_error_naming_the_entry(tmp_path, yaml_text,
                                                                      match):
    with pytest.raises(ConfigError, match=match) as info:
        load_robot(_urdf_robot_file(tmp_path, yaml_text=yaml_text))
    assert info.value.parameter.startswith("joint_limits_path")


def test_a_missing_joint_limits_file_is_named(tmp_path):
    path = _urdf_robot_file(tmp_path)
    os.remove(tmp_path / "limits.yaml")
    with pytest.raises(ConfigError, match="joint_limits_path: cannot read"):
        load_robot(path)


def test_a_non_positive_moveit_limit_is_ignored_with_a_warning(tmp_path):
    text = "joint_limits:\n  j1:\n    has_velocity_limits: true\n    max_velocity: 0\n"
    with pytest.warns(UserWarning, match="'j1' has max_velocity 0 with has_velocity_limits"):
        robot = load_robot(_urdf_robot_file(tmp_path, yaml_text=text))
    assert robot.max_velocity[0] == 1.25  # the URDF's


def test_moveit_map_under_robot_description_planning(tmp_path):
    text = ("robot_description_planning:\n  joint_limits:\n    j1:\n"
            "      has_velocity_limits: true\n      max_velocity: 0.6\n")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", URDFWarning)
        assert load_robot(_urdf_robot_file(tmp_path, yaml_text=text)).max_velocity[0] == 0.6


def test_robot_max_jerk_defaults_from_the_acceleration_and_is_checked():
    robot = Robot([Joint("a", "revolute", max_acceleration=2.0)])
    assert robot.max_jerk[0] == JERK_PER_ACCELERATION * 2.0
    for bad in (0.0, np.inf):
        with pytest.raises(ConfigError, match="max jerk must be positive"):
            Robot([Joint("a", "revolute", max_jerk=bad)])
    with pytest.raises(ConfigError, match="max_velocity must be a finite positive"):
        Robot([Joint("a", "revolute", max_velocity=np.inf)])
