"""The arm URDFs that ship in the PyPI packages example-robot-data and rtb-data, as users
bring them to ``load_robot``. Nothing is downloaded at run time: both packages install
their files (``scripts/setup_env.sh`` installs them for the tests, ``bench/requirements.txt``
for the benchmark).

``ARMS`` names, for every arm URDF of the two packages (an arm alone, or an arm on a
mobile, legged or flying base), the base and tip links a user would choose for it, and
what loading it should give: ``None`` (it loads) or a regular expression the refusal's
message must match. Humanoids, legged robots and hands are not listed here; the tests
walk every chain of every URDF in the packages anyway (``package_urdfs``).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, distribution

PACKAGES = ("example-robot-data", "rtb-data")


@dataclass(frozen=True)
class Arm:
    name: str            # short name used by the benchmark and the test ids
    package: str
    file: str            # path of the URDF inside the package, from its data folder
    base_link: str
    tip_link: str
    refused: str | None = None   # regex of the expected ConfigError, None: it loads


_ERD = "example-robot-data"
_RTB = "rtb-data"
ARMS = (
    # example-robot-data: arms
    Arm("panda", _ERD, "panda_description/urdf/panda.urdf", "panda_link0", "panda_hand_tcp"),
    Arm("panda_collision", _ERD, "panda_description/urdf/panda_collision.urdf",
        "panda_link0", "panda_hand_tcp"),
    Arm("ur3", _ERD, "ur_description/urdf/ur3_robot.urdf", "base_link", "tool0"),
    Arm("ur3_joint_limited", _ERD, "ur_description/urdf/ur3_joint_limited_robot.urdf",
        "base_link", "tool0"),
    Arm("ur3_gripper", _ERD, "ur_description/urdf/ur3_gripper.urdf", "base_link", "tool0"),
    Arm("ur3_empty", _ERD, "ur_description/urdf/ur3.urdf", "base_link", "tool0",
        refused="has no links or joints"),
    Arm("ur5", _ERD, "ur_description/urdf/ur5_robot.urdf", "base_link", "tool0"),
    Arm("ur5_joint_limited", _ERD, "ur_description/urdf/ur5_joint_limited_robot.urdf",
        "base_link", "tool0"),
    Arm("ur5_gripper", _ERD, "ur_description/urdf/ur5_gripper.urdf", "base_link", "tool0"),
    Arm("ur10", _ERD, "ur_description/urdf/ur10_robot.urdf", "base_link", "tool0"),
    Arm("ur10_joint_limited", _ERD, "ur_description/urdf/ur10_joint_limited_robot.urdf",
        "base_link", "tool0"),
    Arm("kinova", _ERD, "kinova_description/robots/kinova.urdf", "base",
        "j2s6s200_end_effector"),
    Arm("xarm7", _ERD, "xarm_description/urdf/xarm7.urdf", "link_base", "link_eef"),
    Arm("z1", _ERD, "z1_description/urdf/z1.urdf", "link00", "link06"),
    Arm("so100", _ERD, "so_arm_description/urdf/so100.urdf", "base", "gripper"),
    Arm("so101", _ERD, "so_arm_description/urdf/so101.urdf", "base_link",
        "gripper_frame_link"),
    Arm("talos_left_arm", _ERD, "talos_data/robots/talos_left_arm.urdf", "arm_left_1_link",
        "gripper_left_base_link"),
    Arm("finger_edu", _ERD, "finger_edu_description/robots/finger_edu.urdf", "base_link",
        "finger_tip_link"),
    Arm("two_dofs", _ERD, "asr_twodof_description/urdf/TwoDofs.urdf", "world", "Tip"),
    Arm("double_pendulum", _ERD, "double_pendulum_description/urdf/double_pendulum.urdf",
        "base_link", "link2"),
    Arm("double_pendulum_continuous", _ERD,
        "double_pendulum_description/urdf/double_pendulum_continuous.urdf", "base_link",
        "link2"),
    Arm("double_pendulum_simple", _ERD,
        "double_pendulum_description/urdf/double_pendulum_simple.urdf", "base_link", "link3"),
    # example-robot-data: arms on a mobile, legged or flying base
    Arm("baxter_left", _ERD, "baxter_description/urdf/baxter.urdf", "base", "left_gripper"),
    Arm("baxter_right", _ERD, "baxter_description/urdf/baxter.urdf", "base", "right_gripper"),
    Arm("pr2_left", _ERD, "pr2_description/urdf/pr2.urdf", "torso_lift_link",
        "l_gripper_tool_frame"),
    Arm("pr2_right", _ERD, "pr2_description/urdf/pr2.urdf", "torso_lift_link",
        "r_gripper_tool_frame"),
    Arm("tiago", _ERD, "tiago_description/robots/tiago.urdf", "torso_lift_link",
        "arm_tool_link"),
    Arm("tiago_no_hand", _ERD, "tiago_description/robots/tiago_no_hand.urdf",
        "torso_lift_link", "arm_tool_link"),
    Arm("tiago_dual_left", _ERD, "tiago_description/robots/tiago_dual.urdf",
        "torso_lift_link", "arm_left_tool_link"),
    Arm("tiago_dual_right", _ERD, "tiago_description/robots/tiago_dual.urdf",
        "torso_lift_link", "arm_right_tool_link"),
    Arm("tiago_pro_left", _ERD, "tiago_pro_description/robots/tiago_pro.urdf",
        "torso_lift_link", "arm_left_tool_link"),
    Arm("tiago_pro_right", _ERD, "tiago_pro_description/robots/tiago_pro.urdf",
        "torso_lift_link", "arm_right_tool_link"),
    Arm("centauro_arm1", _ERD, "centauro_description/urdf/centauro.urdf", "torso_2",
        "arm1_8"),
    Arm("anymal_kinova", _ERD, "anymal_b_simple_description/robots/anymal-kinova.urdf",
        "base", "j2s6s200_end_effector"),
    Arm("b1_z1", _ERD, "b1_description/urdf/b1-z1.urdf", "base", "link06"),
    Arm("borinot_flying_arm", _ERD, "borinot_description/urdf/borinot_flying_arm_2.urdf",
        "borinot__base_link", "flying_arm_2__ee"),
    Arm("hextilt_flying_arm", _ERD, "hextilt_description/urdf/hextilt_flying_arm_5.urdf",
        "hextilt__base_link", "flying_arm_5__gripper"),
    # rtb-data: every .urdf file (the .xacro files need xacro first)
    Arm("irb140", _RTB, "xacro/abb_irb140_description/urdf/irb140.urdf", "base_link",
        "tool0"),
    Arm("irb140qt", _RTB, "xacro/abb_irb140_description/urdf/irb140QT.urdf", "base_link",
        "tool0"),
    Arm("kr120", _RTB, "xacro/kuka_description/kuka_kr120/urdf/kr120r2500pro.urdf",
        "base_link", "tool0"),
    Arm("kr16", _RTB, "xacro/kuka_description/kuka_kr16/urdf/kr16_2.urdf", "base_link",
        "tool0"),
    Arm("kr210", _RTB, "xacro/kuka_description/kuka_kr210/urdf/kr210l150.urdf", "base_link",
        "tool0"),
    Arm("iiwa14", _RTB, "xacro/kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf",
        "base_link", "tool0"),
    Arm("al5d", _RTB, "xacro/lynxmotion_al5d_description/urdf/al5d_robot.urdf", "base",
        "link4"),
    Arm("puma560", _RTB, "xacro/unimation_puma560_description/urdf/puma560_robot.urdf",
        "link1", "link7"),
    Arm("rtb_test_file", _RTB, "data/test.urdf", "base_link", "tool0",
        refused="not valid XML"),
)
ARMS_BY_NAME = {a.name: a for a in ARMS}

#: example-robot-data files that are not arms, and why: the robots whose chains are legs,
#: hands, heads or a humanoid's limbs. Their chains are still loaded by the tests.
NOT_ARMS = {
    "a1_description/urdf/a1.urdf": "quadruped",
    "alex_description/urdf/alex_nub_hands.urdf": "humanoid upper body",
    "alex_description/urdf/alex_psyonic_hands.urdf": "humanoid upper body",
    "alex_description/urdf/alex_sake_hands.urdf": "humanoid upper body",
    "alexander_description/urdf/alexander_v1.lowerBodyOnly.urdf": "biped legs",
    "allegro_hand_description/urdf/allegro_left_hand.urdf": "hand",
    "allegro_hand_description/urdf/allegro_right_hand.urdf": "hand",
    "anymal_b_simple_description/robots/anymal.urdf": "quadruped",
    "anymal_c_simple_description/urdf/anymal.urdf": "quadruped",
    "b1_description/urdf/b1.urdf": "quadruped",
    "bolt_description/robots/bolt.urdf": "biped",
    "g1_description/urdf/g1_29dof_rev_1_0.urdf": "humanoid",
    "g1_description/urdf/g1_29dof_with_hand_rev_1_0.urdf": "humanoid",
    "go1_description/urdf/go1.urdf": "quadruped",
    "go2_description/urdf/go2.urdf": "quadruped",
    "hector_description/robots/quadrotor_base.urdf": "quadrotor, no joints",
    "human_description/robots/human.urdf": "human body model",
    "hyq_description/robots/hyq_no_sensors.urdf": "quadruped",
    "icub_description/robots/icub.urdf": "humanoid",
    "icub_description/robots/icub_reduced.urdf": "humanoid",
    "iris_description/robots/iris.urdf": "quadrotor, rotor joints only",
    "iris_description/robots/iris_simple.urdf": "quadrotor, no moving joint",
    "laikago_description/urdf/laikago.urdf": "quadruped",
    "quadruped_description/urdf/quadruped.urdf": "quadruped",
    "romeo_description/urdf/romeo.urdf": "humanoid",
    "romeo_description/urdf/romeo_laas_small.urdf": "humanoid",
    "romeo_description/urdf/romeo_small.urdf": "humanoid",
    "simple_humanoid_description/urdf/simple_humanoid.urdf": "humanoid",
    "simple_humanoid_description/urdf/simple_humanoid_classical.urdf": "humanoid",
    "solo_description/robots/solo.urdf": "quadruped",
    "solo_description/robots/solo12.urdf": "quadruped",
    "talos_data/robots/talos_full_v2.urdf": "humanoid",
    "talos_data/robots/talos_full_v2_box.urdf": "humanoid",
    "talos_data/robots/talos_reduced.urdf": "humanoid",
    "talos_data/robots/talos_reduced_box.urdf": "humanoid",
    "talos_data/robots/talos_reduced_corrected.urdf": "humanoid",
}

#: The package folder that a package's URDF paths (``Arm.file``) are relative to.
_DATA_ROOT = {_ERD: "cmeel.prefix/share/example-robot-data/robots", _RTB: "rtbdata"}


def installed(package: str) -> bool:
    try:
        distribution(package)
    except PackageNotFoundError:
        return False
    return True


def urdf_path(arm: Arm) -> str:
    """The installed file of an ``Arm`` (raises FileNotFoundError when the package or the
    file is missing)."""
    try:
        dist = distribution(arm.package)
    except PackageNotFoundError as exc:
        raise FileNotFoundError(f"{arm.package} is not installed (pip install "
                                f"{arm.package})") from exc
    path = str(dist.locate_file(f"{_DATA_ROOT[arm.package]}/{arm.file}"))
    if not os.path.isfile(path):
        raise FileNotFoundError(path)
    return path


def relative_path(package: str, path: str) -> str:
    """A package file's path as ``Arm.file`` and ``NOT_ARMS`` spell it."""
    dist = distribution(package)
    root = str(dist.locate_file(_DATA_ROOT[package]))
    return os.path.relpath(path, root).replace(os.sep, "/")


def package_urdfs(package: str) -> list[str]:
    """Every ``.urdf`` file an installed package ships, sorted; [] when not installed."""
    try:
        dist = distribution(package)
    except PackageNotFoundError:
        return []
    return sorted(str(dist.locate_file(f)) for f in (dist.files or [])
                  if str(f).endswith(".urdf"))


#: The arms whose package ships an SRDF too (MoveIt's disabled collision pairs): the
#: collision tests and bench/collision_bench.py load them with it.
SRDFS = {"panda": "panda_description/srdf/panda.srdf",
         "ur5": "ur_description/srdf/ur5.srdf",
         "z1": "z1_description/srdf/z1.srdf"}


def srdf_path(name: str) -> str:
    """The installed SRDF of an arm of ``SRDFS``."""
    arm = ARMS_BY_NAME[name]
    path = urdf_path(arm)
    root = path[:-len(arm.file)]
    srdf = os.path.join(root, SRDFS[name])
    if not os.path.isfile(srdf):
        raise FileNotFoundError(srdf)
    return srdf


def load_with_srdf(name: str, **options):
    """``load_robot`` of an arm of ``SRDFS`` with its SRDF."""
    from ros2_residual_ik import load_robot
    arm = ARMS_BY_NAME[name]
    return load_robot(urdf_path(arm), arm.base_link, arm.tip_link, srdf=srdf_path(name),
                      **options)
