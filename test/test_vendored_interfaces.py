"""The vendored moveit_msgs and object_recognition_msgs definitions against their upstream
text (vendor/UPSTREAM.json, recorded by scripts/vendor_type_hashes.py from git clones of
the upstream repositories at the commits it names): the files byte for byte, the file
lists the CMake builds take, and the RIHS01 type hashes rosidl computes from them and
the installed packages announce. Identical hashes are what lets real MoveIt clients talk
to the node (test_moveit.py checks them over DDS as well)."""
import json
import os
import re
import sys
from pathlib import Path

import pytest

from conftest import ROOT, ros_import

sys.path.insert(0, os.path.join(ROOT, "scripts"))
import vendor_type_hashes as vth  # noqa: E402

RECORD = json.loads(Path(ROOT, "vendor", "UPSTREAM.json").read_text())
PACKAGES = list(vth.PACKAGES)


def test_git_blob_id_is_gits():
    """The checksum the record keeps is git's object id (what `git ls-tree` of the
    upstream repository lists), here for the empty file and one known text."""
    assert vth.git_blob_id(b"") == "e69de29bb2d1d6434b8b29ae775ad8c2e48c5391"
    assert vth.git_blob_id(b"hello\n") == "ce013625030ba8dba906f756967f9e9ca394464a"


@pytest.mark.parametrize("package", PACKAGES)
def test_vendored_files_are_the_upstream_bytes(package):
    record = RECORD["packages"][package]
    assert record["commit"] == vth.SOURCES[package]["commit"]
    assert record["ref"] == vth.SOURCES[package]["ref"]
    folder = Path(ROOT, "vendor", package)
    present = sorted(str(p.relative_to(folder)) for p in folder.rglob("*")
                     if p.suffix in (".msg", ".srv", ".action"))
    assert present == sorted(record["files"]), "vendored files and the record differ"
    for rel, sums in record["files"].items():
        assert vth.checksums((folder / rel).read_bytes()) == sums, rel


def test_a_changed_byte_changes_the_checksums():
    data = Path(ROOT, "vendor", "moveit_msgs", "msg", "RobotState.msg").read_bytes()
    recorded = RECORD["packages"]["moveit_msgs"]["files"]["msg/RobotState.msg"]
    assert vth.checksums(data) == recorded
    assert vth.checksums(data.replace(b"is_diff", b"is_dif")) != recorded
    assert vth.checksums(data + b"\n") != recorded


@pytest.mark.parametrize("package", PACKAGES)
def test_cmake_builds_exactly_the_vendored_files(package):
    cmake = Path(ROOT, "vendor", package, "CMakeLists.txt").read_text()
    listed = re.findall(r'"((?:msg|srv|action)/[A-Za-z0-9_]+\.(?:msg|srv|action))"', cmake)
    assert sorted(listed) == sorted(RECORD["packages"][package]["files"])
    assert f"project({package})" in cmake
    assert Path(ROOT, "vendor", package, "COLCON_IGNORE").exists()


def test_the_set_is_closed():
    """Every type a vendored file names is vendored, or is in a PyPI message package."""
    on_pypi = {"builtin_interfaces", "std_msgs", "geometry_msgs", "sensor_msgs",
               "shape_msgs", "trajectory_msgs"}
    vendored = {f"{pkg}/{Path(rel).stem}" for pkg in PACKAGES
                for rel in RECORD["packages"][pkg]["files"] if rel.startswith("msg/")}
    for pkg in PACKAGES:
        for rel in RECORD["packages"][pkg]["files"]:
            for line in Path(ROOT, "vendor", pkg, rel).read_text().splitlines():
                words = line.split("#", 1)[0].split()
                if len(words) < 2 or "=" in words[1] or words[0] == "---":
                    continue
                name = re.sub(r"\[.*\]$", "", words[0])
                if name[0].islower() and "/" not in name:
                    continue              # a primitive type
                full = name if "/" in name else f"{pkg}/{name}"
                assert full in vendored or full.split("/")[0] in on_pypi, (rel, full)


def test_rosidl_hashes_of_the_vendored_files_are_the_recorded_upstream_ones():
    """The hashes rosidl's generators compute from the vendored text (in a temporary
    folder, as the build does) equal those recorded from the upstream text."""
    ros_import("rosidl_generator_type_description")
    computed = vth.type_hashes(vth.vendored_texts())
    assert computed == RECORD["type_hashes"]
    assert len(computed) == 20    # 11 + 1 messages, 2 services with Request/Response/Event


def test_a_changed_definition_changes_its_hash_and_its_users():
    ros_import("rosidl_generator_type_description")
    texts = vth.vendored_texts()
    texts["moveit_msgs"]["msg/JointConstraint.msg"] = texts["moveit_msgs"][
        "msg/JointConstraint.msg"].replace(b"float64 weight", b"float32 weight")
    changed = vth.type_hashes(texts)
    for name in ("moveit_msgs/msg/JointConstraint", "moveit_msgs/msg/Constraints",
                 "moveit_msgs/msg/PositionIKRequest", "moveit_msgs/srv/GetPositionIK"):
        assert changed[name] != RECORD["type_hashes"][name], name
    assert changed["moveit_msgs/msg/RobotState"] == RECORD["type_hashes"][
        "moveit_msgs/msg/RobotState"]


def installed_hashes(package):
    """The hashes the installed package's generated type descriptions carry."""
    module = ros_import(f"{package}.msg")
    share = Path(module.__file__).parents[5] / "share" / package
    if not share.exists():         # a ROS install keeps share/ elsewhere
        from ament_index_python.packages import get_package_share_directory
        share = Path(get_package_share_directory(package))
    hashes = {}
    for path in share.glob("*/*.json"):
        for entry in json.loads(path.read_text())["type_hashes"]:
            if entry["type_name"].startswith(f"{package}/"):
                hashes[entry["type_name"]] = entry["hash_string"]
    return hashes


@pytest.mark.parametrize("package", PACKAGES)
def test_installed_package_has_the_upstream_hashes(package):
    """The package the node imports (built from vendor/, or a ROS install's own) carries
    the hashes recorded from upstream for every vendored type."""
    hashes = installed_hashes(package)
    for name, value in RECORD["type_hashes"].items():
        if name.startswith(f"{package}/"):
            assert hashes.get(name) == value, name
