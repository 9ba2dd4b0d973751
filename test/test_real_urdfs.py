"""Real URDFs as users bring them: every arm URDF shipped in the PyPI packages
example-robot-data and rtb-data (installed by scripts/setup_env.sh, nothing downloaded
here) loads through ``load_robot`` and solves FK-checked targets, or is refused with a
message that names the reason and the fix. Every chain of every URDF in both packages is
walked too. The FK they are checked against is computed here from the XML, joint by joint,
with scipy rotations: it shares no code with ``urdf.py``."""
import functools
import os
import re
import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bench.real_urdfs import (  # noqa: E402
    ARMS,
    NOT_ARMS,
    PACKAGES,
    installed,
    package_urdfs,
    relative_path,
    urdf_path,
)
from ros2_residual_ik import ConfigError, EmptyChainError, load_robot, solve  # noqa: E402
from ros2_residual_ik.model.urdf import URDFWarning  # noqa: E402
from ros2_residual_ik.oracle import pose_errors  # noqa: E402

from conftest import assert_solution

MISSING = [p for p in PACKAGES if not installed(p)]
pytestmark = pytest.mark.skipif(bool(MISSING), reason=f"{MISSING} not installed "
                                "(scripts/setup_env.sh installs them)")


# -- an independent FK, straight from the XML ---------------------------------------------
@functools.cache
def xml_root(path):
    """The parsed URDF, read once per file (the tests only read it)."""
    return ET.parse(path).getroot()


def xml_chain(path, base, tip):
    """The <joint> elements from base to tip, walked from the XML here."""
    root = xml_root(path)
    by_child = {j.find("child").get("link"): j for j in root.findall("joint")}
    chain, link = [], tip
    while link != base:
        j = by_child[link]
        chain.append(j)
        link = j.find("parent").get("link")
    return chain[::-1]


def _floats(element, key, default):
    if element is None or element.get(key) is None:
        return np.array(default, float)
    return np.array([float(v) for v in element.get(key).split()])


def xml_fk(chain, values):
    """Tip pose for joint values by name: origin (URDF rpy is extrinsic x-y-z, scipy's
    'xyz'), then a rotation about or a slide along the axis."""
    T = np.eye(4)
    for j in chain:
        origin = j.find("origin")
        step = np.eye(4)
        step[:3, :3] = Rotation.from_euler("xyz", _floats(origin, "rpy", [0, 0, 0])).as_matrix()
        step[:3, 3] = _floats(origin, "xyz", [0, 0, 0])
        T = T @ step
        if j.get("type") == "fixed":
            continue
        axis = _floats(j.find("axis"), "xyz", [1, 0, 0])
        axis = axis / np.linalg.norm(axis)
        motion = np.eye(4)
        if j.get("type") == "prismatic":
            motion[:3, 3] = axis * values[j.get("name")]
        else:
            motion[:3, :3] = Rotation.from_rotvec(axis * values[j.get("name")]).as_matrix()
        T = T @ motion
    return T


def assert_fk_matches_xml(robot, path, rng, count=5):
    chain = xml_chain(path, robot.base_frame, robot.tip_frame)
    moving = [j.get("name") for j in chain if j.get("type") != "fixed"]
    assert robot.joint_names == moving
    for _ in range(count):
        q = robot.random_q(rng)
        pos, ori = pose_errors(xml_fk(chain, dict(zip(moving, q, strict=False))), robot.fk(q))
        assert pos < 1e-9 and ori < 1e-9, (robot.name, pos, ori)


def load_quietly(path, base, tip, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", URDFWarning)
        return load_robot(path, base_link=base, tip_link=tip, **kw)


# -- every arm ------------------------------------------------------------------------------
@pytest.mark.parametrize("arm", ARMS, ids=lambda a: a.name)
def test_every_arm_urdf_loads_and_solves_or_is_refused_clearly(arm):
    path = urdf_path(arm)
    if arm.refused:
        with pytest.raises(ConfigError, match=arm.refused) as info:
            load_robot(path, base_link=arm.base_link, tip_link=arm.tip_link)
        assert info.value.parameter, "a refusal names the parameter"
        return
    robot = load_quietly(path, arm.base_link, arm.tip_link)
    rng = np.random.default_rng(8)
    assert_fk_matches_xml(robot, path, rng)
    for seed_kind in ("mid", "random", "near"):
        for _ in range(4):
            q = robot.random_q(rng)
            target = robot.fk(q)
            seed = {"mid": None, "random": robot.random_q(rng),
                    "near": np.clip(q + rng.uniform(-0.1, 0.1, robot.n),
                                    robot.lower, robot.upper)}[seed_kind]
            result = solve(robot, target, seed=seed, timeout=0.5)
            assert result.success, (arm.name, seed_kind, result.message)
            assert_solution(robot, result.q, target)


def test_the_arm_list_covers_every_urdf_in_both_packages():
    """Every .urdf in the packages is either an arm listed in ARMS or a robot NOT_ARMS
    explains; rtb-data's files are all listed as arms."""
    listed = {(a.package, a.file) for a in ARMS}
    for package in PACKAGES:
        files = {relative_path(package, p) for p in package_urdfs(package)}
        assert files, package
        unlisted = {f for f in files if (package, f) not in listed and f not in NOT_ARMS}
        assert not unlisted, f"{package}: files neither in ARMS nor NOT_ARMS: {unlisted}"
        if package == "rtb-data":
            assert not files & set(NOT_ARMS)
    for a in ARMS:
        assert os.path.isfile(urdf_path(a)), a


# -- every chain of every URDF ------------------------------------------------------------
ALL_URDFS = [(p, f) for p in PACKAGES for f in package_urdfs(p)]
REFUSAL_HAS_A_FIX = re.compile(r"Fix:|swap|give the URDF")


def _roots_and_leaves(root):
    joints = root.findall("joint")
    parents = {j.find("parent").get("link") for j in joints}
    children = {j.find("child").get("link") for j in joints}
    links = [link.get("name") for link in root.findall("link")]
    return [k for k in links if k not in children], [k for k in links if k not in parents]


@pytest.mark.parametrize("package,path", ALL_URDFS,
                         ids=[os.path.basename(f) for _, f in ALL_URDFS])
def test_every_chain_of_every_packaged_urdf_loads_or_is_refused_with_a_fix(package, path):
    try:
        root = xml_root(path)
    except ET.ParseError:
        with pytest.raises(ConfigError, match="not valid XML"):
            load_robot(path, base_link="base_link", tip_link="tool0")
        return
    roots, leaves = _roots_and_leaves(root)
    rng = np.random.default_rng(3)
    loaded = 0
    for base in roots:
        for tip in leaves:
            try:
                robot = load_quietly(path, base, tip)
            except EmptyChainError:
                continue
            except ConfigError as exc:
                assert REFUSAL_HAS_A_FIX.search(str(exc)), str(exc)
                assert "mimics joint" in str(exc), str(exc)  # the only refusal met here
                continue
            loaded += 1
            assert_fk_matches_xml(robot, path, rng, count=2)
            q = robot.random_q(rng)
            target = robot.fk(q)
            result = solve(robot, target, timeout=0.5)
            assert result.success, (os.path.basename(path), base, tip, result.message)
            assert_solution(robot, result.q, target)
    if root.findall("joint") and any(j.get("type") != "fixed" for j in root.findall("joint")):
        assert loaded, f"no chain of {path} loaded"


# -- what these files exercise ----------------------------------------------------------
def test_puma560_velocity_zero_warns_and_times_with_the_default_or_the_override():
    from ros2_residual_ik.model.urdf import DEFAULT_MAX_VELOCITY
    path = urdf_path(next(a for a in ARMS if a.name == "puma560"))
    with pytest.warns(URDFWarning, match=r"velocity limit 0.*j1, j2, j3, j4, j5, j6"):
        robot = load_robot(path, base_link="link1", tip_link="link7")
    np.testing.assert_array_equal(robot.max_velocity, DEFAULT_MAX_VELOCITY)
    with warnings.catch_warnings():
        warnings.simplefilter("error", URDFWarning)
        robot = load_robot(path, base_link="link1", tip_link="link7",
                           max_velocity=[2.0, 2.0, 2.0, 3.0, 3.0, 3.0])
    np.testing.assert_array_equal(robot.max_velocity, [2.0, 2.0, 2.0, 3.0, 3.0, 3.0])


def test_pr2_uses_its_safety_controller_soft_limits_unless_turned_off():
    """PR2's arm joints carry soft limits inside the hard ones; the loaded range is their
    intersection (as MoveIt reads it), and soft_limits=False gives the hard limits."""
    arm = next(a for a in ARMS if a.name == "pr2_left")
    path = urdf_path(arm)
    soft = load_quietly(path, arm.base_link, arm.tip_link)
    hard = load_quietly(path, arm.base_link, arm.tip_link, soft_limits=False)
    moving = [j for j in xml_chain(path, arm.base_link, arm.tip_link)
              if j.get("type") != "fixed"]
    narrower = 0
    for i, j in enumerate(moving):
        if j.get("type") == "continuous":
            assert not soft.limited[i] and not hard.limited[i]
            continue
        limit, safety = j.find("limit"), j.find("safety_controller")
        lo, hi = float(limit.get("lower")), float(limit.get("upper"))
        assert (hard.lower[i], hard.upper[i]) == (lo, hi)
        assert soft.lower[i] == max(lo, float(safety.get("soft_lower_limit")))
        assert soft.upper[i] == min(hi, float(safety.get("soft_upper_limit")))
        narrower += (soft.upper[i] - soft.lower[i]) < (hi - lo)
    assert narrower >= 4
    # Solutions keep the soft limits.
    rng = np.random.default_rng(2)
    for _ in range(5):
        target = soft.fk(soft.random_q(rng))
        result = solve(soft, target, seed=soft.random_q(rng), timeout=0.5)
        assert result.success
        assert_solution(soft, result.q, target)


def test_a_finger_chain_with_a_mimic_joint_is_refused_naming_the_joint_and_the_fix():
    path = urdf_path(next(a for a in ARMS if a.name == "panda"))
    with pytest.raises(ConfigError, match=r"joint 'panda_finger_joint2' .* mimics joint "
                       r"'panda_finger_joint1'.*Fix: .*tip_link 'panda_hand'") as info:
        load_robot(path, base_link="panda_link0", tip_link="panda_rightfinger")
    assert info.value.parameter == "tip_frame"
