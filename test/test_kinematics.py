"""Forward kinematics, Jacobians and robot-file checking."""
import glob
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ros2_residual_ik import ConfigError, EmptyChainError, Joint, Robot, load_robot
from ros2_residual_ik.model.config import read_parameter_file, robot_from_parameters
from ros2_residual_ik.model.robot import xyz_rpy_transform
from support.geometry import rot_x, rot_y, rot_z

CONFIG = os.path.join(os.path.dirname(__file__), "..", "config")
ROBOT_FILES = sorted(glob.glob(os.path.join(CONFIG, "*.yaml")))
ROBOTS = {os.path.splitext(os.path.basename(p))[0]: load_robot(p) for p in ROBOT_FILES}
HALF_PI = np.pi / 2


def q_strategy(robot):
    lo = np.where(robot.limited, robot.lower, -np.pi)
    hi = np.where(robot.limited, robot.upper, np.pi)
    return st.tuples(*[st.floats(float(a), float(b), allow_nan=False)
                       for a, b in zip(lo, hi, strict=False)]).map(np.array)


def test_shipped_robots_are_there():
    for name in ("seed_7dof", "puma560", "ur5", "ur5_urdf", "panda", "iiwa14"):
        assert name in ROBOTS, name


@pytest.mark.parametrize("path", ROBOT_FILES, ids=os.path.basename)
def test_robot_file_cites_source_and_sets_solver(path):
    with open(path, encoding="utf-8") as f:
        first = f.readline()
    assert first.startswith("#"), "every robot file starts with a comment giving its sources"
    params = read_parameter_file(path)
    assert params["solver.tolerance"] == 1.0e-5
    assert params["solver.timeout"] == 0.005
    robot = ROBOTS[os.path.splitext(os.path.basename(path))[0]]
    assert np.all(robot.max_velocity > 0) and np.all(robot.max_acceleration > 0)
    assert robot.solver_settings["tolerance"] == 1.0e-5


# -- known poses ------------------------------------------------------------------------------
def test_seed_7dof_paper_pose():
    """Goldenberg, Benhabib & Fenton (1985), eqs. 42-43: theta(0) -> T7(0)."""
    theta0 = [0.2172, 0.3914, 0.1651, 0.4032, 1.0723, -0.4137, 0.0601]
    expected = np.array([[0.522, -0.467, 0.714, 1.688],
                         [-0.821, -0.047, 0.569, 0.373],
                         [-0.232, -0.883, -0.408, 2.347]])
    T = ROBOTS["seed_7dof"].fk(theta0)
    np.testing.assert_allclose(T[:3], expected, atol=1e-3)
    np.testing.assert_array_equal(T[3], [0, 0, 0, 1])


# UR5: standard DH d1 = 0.089159, a2 = -0.425, a3 = -0.39225, d4 = 0.10915, d5 = 0.09465,
# d6 = 0.0823. At q = 0 (frame 0 = UR's DH base): A1 = Tz(d1) Rx(pi/2), A2 = Tx(a2),
# A3 = Tx(a3), A4 = Tz(d4) Rx(pi/2), A5 = Tz(d5) Rx(-pi/2), A6 = Tz(d6): the translations
# run along x, x, x, -y, -z, -y, so p = (a2 + a3, -(d4 + d6), d1 - d5), R = Rx(pi/2).
# The file's base_link is that frame turned by pi about z.
UR5_D1, UR5_A2, UR5_A3, UR5_D4, UR5_D5, UR5_D6 = 0.089159, -0.425, -0.39225, 0.10915, \
    0.09465, 0.0823


def ur5_in_base_link(R, p):
    T = np.eye(4)
    T[:3, :3] = rot_z(np.pi) @ R
    T[:3, 3] = rot_z(np.pi) @ np.asarray(p)
    return T


@pytest.mark.parametrize("name", ["ur5", "ur5_urdf"])
def test_ur5_zero_pose(name):
    expected = ur5_in_base_link(rot_x(HALF_PI), [UR5_A2 + UR5_A3, -(UR5_D4 + UR5_D6),
                                                 UR5_D1 - UR5_D5])
    np.testing.assert_allclose(ROBOTS[name].fk(np.zeros(6)), expected, atol=1e-12)
    np.testing.assert_allclose(expected[:3, 3], [0.81725, 0.19145, -0.005491], atol=1e-12)


@pytest.mark.parametrize("name", ["ur5", "ur5_urdf"])
def test_ur5_upright_pose(name):
    # q2 = q4 = -pi/2 (rotations about -y0 by -pi/2, i.e. about +y0 by +pi/2): the upper arm
    # and forearm point straight up, the wrist 1 rotation cancels it again so d5 is
    # vertical; p = (0, -(d4 + d6), d1 - a2 - a3 + d5), R = Rx(pi/2) Rz(pi).
    q = [0.0, -HALF_PI, 0.0, -HALF_PI, 0.0, 0.0]
    expected = ur5_in_base_link(rot_x(HALF_PI) @ rot_z(np.pi),
                                [0.0, -(UR5_D4 + UR5_D6), UR5_D1 - UR5_A2 - UR5_A3 + UR5_D5])
    np.testing.assert_allclose(ROBOTS[name].fk(q), expected, atol=1e-12)


def test_panda_zero_pose():
    # Franka's modified DH at q = 0: the column 0.333 + 0.316 + 0.384 = 1.033 m high, the
    # joint 4/5 offsets (+-0.0825) cancel, a7 = 0.088 sideways, then the 0.107 m flange
    # points down (the frame after joint 7 is Rx(pi)).
    T = ROBOTS["panda"].fk(np.zeros(7))
    np.testing.assert_allclose(T[:3, 3], [0.088, 0.0, 1.033 - 0.107], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-12)


def test_panda_ready_pose():
    # Franka's default "ready" pose q = (0, -pi/4, 0, -3pi/4, 0, pi/2, pi/4). Joints 2, 4, 6
    # turn about +y, -y, -y by -45, -135, 90 deg (net +90, then 0 about +y): shoulder to
    # elbow (0.0825, 0.316) turned by -45 deg, elbow to wrist (-0.0825, 0.384) turned by
    # +90 deg, wrist to flange (0.088, -0.107) unturned; joint 7 turns about -z by 45 deg.
    c = np.sqrt(0.5)
    elbow = np.array([0.0825 * c - 0.316 * c, 0.0, 0.333 + 0.0825 * c + 0.316 * c])
    wrist = elbow + [0.384, 0.0, 0.0825]
    flange = wrist + [0.088, 0.0, -0.107]
    T = ROBOTS["panda"].fk([0, -np.pi / 4, 0, -3 * np.pi / 4, 0, HALF_PI, np.pi / 4])
    np.testing.assert_allclose(T[:3, 3], flange, atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], [0.30689, 0.0, 0.59028], atol=1e-5)
    np.testing.assert_allclose(T[:3, :3], np.diag([1.0, -1.0, -1.0]) @ rot_z(np.pi / 4),
                               atol=1e-12)


def test_iiwa14_poses():
    robot = ROBOTS["iiwa14"]
    # Upright: 0.36 + 0.42 + 0.40 + 0.126 m straight up, no rotation.
    T = robot.fk(np.zeros(7))
    np.testing.assert_allclose(T[:3, 3], [0, 0, 1.306], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-12)
    # Joint 2 (axis +y at 0.36 m) at +90 deg lays the arm along +x.
    T = robot.fk([0, HALF_PI, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(T[:3, 3], [0.946, 0, 0.36], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], rot_y(HALF_PI), atol=1e-12)
    # Joint 4 (axis -y at 0.78 m) at +90 deg folds the forearm towards -x.
    T = robot.fk([0, 0, 0, HALF_PI, 0, 0, 0])
    np.testing.assert_allclose(T[:3, 3], [-0.526, 0, 0.78], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], rot_y(-HALF_PI), atol=1e-12)


def test_puma560_zero_pose():
    # A1 = Tz(0.672) Rx(pi/2), A2 = Tx(0.4318), A3 = Tz(0.15005) Tx(0.0203) Rx(-pi/2),
    # A4 = Tz(0.4318) Rx(pi/2), A5 = Rx(-pi/2), A6 = I: d3 runs along -y, d4 along +z.
    T = ROBOTS["puma560"].fk(np.zeros(6))
    np.testing.assert_allclose(T[:3, 3], [0.4318 + 0.0203, -0.15005, 0.672 + 0.4318],
                               atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-12)


# -- Jacobian against finite differences -------------------------------------------------
def numeric_jacobians(robot, q, h=1e-6):
    T = robot.fk(q)
    R = T[:3, :3]
    J_base = np.empty((6, robot.n))
    J_ee = np.empty((6, robot.n))
    for i in range(robot.n):
        dq = np.zeros(robot.n)
        dq[i] = h
        Tp, Tm = robot.fk(q + dq), robot.fk(q - dq)
        dp = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
        dR = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h)
        W = dR @ R.T  # skew(omega) in the base frame
        w = np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]]) / 2
        J_base[:, i] = np.r_[dp, w]
        J_ee[:, i] = np.r_[R.T @ dp, R.T @ w]
    return J_ee, J_base


def check_jacobian(robot, q):
    J_ee_num, J_base_num = numeric_jacobians(robot, q)
    scale = max(1.0, float(np.abs(robot.fk(q)[:3, 3]).max()))
    np.testing.assert_allclose(robot.jacobian(q), J_ee_num, atol=1e-6 * scale)
    np.testing.assert_allclose(robot.jacobian(q, frame="base"), J_base_num, atol=1e-6 * scale)


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_jacobian_matches_finite_differences(name):
    robot = ROBOTS[name]

    @settings(max_examples=40, deadline=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture])
    @given(q_strategy(robot))
    def check(q):
        check_jacobian(robot, q)

    check()


def mixed_chain():
    """Revolute, prismatic and continuous joints on arbitrary axes and origins."""
    return Robot([
        Joint("r1", "revolute", xyz_rpy_transform([0.1, 0, 0.3], [0.2, 0, 0.1]),
              [0, 0, 1], -2.0, 2.0, 1.0, 2.0),
        Joint("p2", "prismatic", xyz_rpy_transform([0, 0.2, 0], [0, 0.5, 0]),
              [1, 1, 0], -0.3, 0.5, 0.2, 1.0),
        Joint("c3", "continuous", xyz_rpy_transform([0.3, 0, 0.05], [-0.4, 0.1, 0.9]),
              [0.2, -0.5, 1.0], max_velocity=2.0, max_acceleration=3.0),
        Joint("p4", "prismatic", xyz_rpy_transform([0, 0, 0.1], [0.3, -0.2, 0]),
              [0, 0, 1], 0.0, 0.4, 0.2, 1.0),
        Joint("r5", "revolute", xyz_rpy_transform([0, 0.1, 0.2], [0, 0, 0]),
              [0, 1, 0], -1.5, 1.5, 1.0, 2.0),
    ], tip=xyz_rpy_transform([0.05, 0.02, 0.1], [0.1, 0.2, 0.3]), name="mixed")


def dh_prismatic_chain():
    """A Stanford-arm-like standard DH chain with a prismatic third joint."""
    return robot_from_parameters({
        "robot_name": "stanford_like", "kinematics": "dh",
        "joint_names": ["j1", "j2", "j3", "j4", "j5", "j6"],
        "joint_types": ["revolute", "revolute", "prismatic", "revolute", "revolute",
                        "revolute"],
        "dh_a": [0.0] * 6,
        "dh_alpha": [-HALF_PI, HALF_PI, 0.0, -HALF_PI, HALF_PI, 0.0],
        "dh_d": [0.412, 0.154, 0.3, 0.0, 0.0, 0.263],
        "dh_theta": [0.0, 0.0, -HALF_PI, 0.0, 0.0, 0.0],
        "lower_limits": [-3.0, -2.0, 0.0, -3.0, -2.0, -3.0],
        "upper_limits": [3.0, 2.0, 0.9, 3.0, 2.0, 3.0],
        "max_velocity": [1.0, 1.0, 0.5, 2.0, 2.0, 2.0],
        "max_acceleration": [2.0, 2.0, 1.0, 4.0, 4.0, 4.0]})


@pytest.mark.parametrize("make", [mixed_chain, dh_prismatic_chain])
def test_jacobian_with_prismatic_joints(make):
    robot = make()
    assert "prismatic" in robot.joint_types

    @settings(max_examples=60, deadline=None)
    @given(q_strategy(robot))
    def check(q):
        check_jacobian(robot, q)

    check()


def test_dh_prismatic_joint_slides_along_z():
    robot = dh_prismatic_chain()
    q = np.array([0.3, -0.4, 0.2, 0.1, 0.5, -0.2])
    dq = np.zeros(6)
    dq[2] = 0.25
    T0, T1 = robot.fk(q), robot.fk(q + dq)
    # The slide is along z of DH frame 2, which is also z of the prismatic joint's own
    # moving frame (all_frames[2]; a slide along z leaves that axis unchanged).
    z2 = robot.fk(q, all_frames=True)[2][:3, 2]
    np.testing.assert_allclose(T1[:3, 3] - T0[:3, 3], 0.25 * z2, atol=1e-12)
    np.testing.assert_allclose(T1[:3, :3], T0[:3, :3], atol=1e-12)


# -- frames, limits ------------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_all_frames(name):
    robot = ROBOTS[name]
    q = robot.random_q(np.random.default_rng(7))
    frames = robot.fk(q, all_frames=True)
    assert frames.shape == (robot.n + 1, 4, 4)
    np.testing.assert_allclose(frames[-1], robot.fk(q), atol=1e-12)
    np.testing.assert_allclose(frames[:, 3], np.tile([0, 0, 0, 1.0], (robot.n + 1, 1)))
    for F in frames:
        np.testing.assert_allclose(F[:3, :3] @ F[:3, :3].T, np.eye(3), atol=1e-12)


def test_continuous_joint_has_infinite_limits():
    robot = mixed_chain()
    i = robot.joint_names.index("c3")
    assert robot.lower[i] == -np.inf and robot.upper[i] == np.inf
    assert not robot.limited[i] and robot.mid[i] == 0.0
    assert robot.within_limits(np.where(robot.limited, robot.mid, 100.0))
    # The same through a parameter file, whatever limits it lists.
    params = base_params()
    params["joint_types"] = ["revolute", "continuous"]
    robot = robot_from_parameters(params)
    assert robot.lower[1] == -np.inf and robot.upper[1] == np.inf


# -- bad configurations ------------------------------------------------------------------------
def base_params():
    return {"robot_name": "two", "kinematics": "dh", "joint_names": ["a", "b"],
            "joint_types": ["revolute", "revolute"], "dh_a": [0.5, 0.5],
            "dh_alpha": [0.0, 0.0], "dh_d": [0.0, 0.0], "dh_theta": [0.0, 0.0],
            "lower_limits": [-1.0, -1.0], "upper_limits": [1.0, 1.0],
            "max_velocity": [1.0, 1.0], "max_acceleration": [1.0, 1.0]}


def test_base_params_load():
    robot = robot_from_parameters(base_params())
    np.testing.assert_allclose(robot.fk([0, 0])[:3, 3], [1.0, 0, 0], atol=1e-12)


@pytest.mark.parametrize("key,value,parameter", [
    ("dh_a", [0.5], "dh_a"),
    ("dh_alpha", [0.0, 0.0, 0.0], "dh_alpha"),
    ("dh_d", [0.0], "dh_d"),
    ("dh_theta", [0.0], "dh_theta"),
    ("lower_limits", [-1.0], "lower_limits"),
    ("upper_limits", [1.0, 1.0, 1.0], "upper_limits"),
    ("max_velocity", [1.0], "max_velocity"),
    ("max_acceleration", [1.0], "max_acceleration"),
    ("joint_types", ["revolute"], "joint_types"),
    ("joint_types", ["revolute", "spherical"], "joint_types"),
    ("lower_limits", [-1.0, 2.0], "lower_limits"),
    ("joint_names", [], "joint_names"),
    ("kinematics", "screw", "kinematics"),
    ("dh_a", [0.5, "x"], "dh_a"),
    ("dh_d", [0.0, float("nan")], "dh_d"),
    ("max_velocity", [1.0, 0.0], "max_velocity"),
    ("joint_names", ["a", "a"], "joint_names"),
])
def test_bad_config_names_parameter(key, value, parameter):
    params = base_params()
    params[key] = value
    with pytest.raises(ConfigError) as info:
        robot_from_parameters(params)
    assert info.value.parameter == parameter
    assert parameter in str(info.value)


def test_missing_array_is_named():
    params = base_params()
    del params["upper_limits"]
    with pytest.raises(ConfigError, match="upper_limits"):
        robot_from_parameters(params)


def test_empty_chain():
    with pytest.raises(EmptyChainError, match="joint_names"):
        Robot([])
    with pytest.raises(ConfigError, match="joint_names"):
        robot_from_parameters(dict(base_params(), joint_names=[]))
