"""The package as ROS tools see it: package.xml declares what the code imports (REP 149),
setup.py installs every shipped file, the shipped robot files are found through the ament
index, and CI's RESIDUAL_IK_REQUIRE_ROS switch turns a missing rclpy into a failure.

The colcon build of a fresh copy in a ws/src workspace is run by .ci/run
(scripts/colcon_check.sh), not here: it takes a minute."""
import ast
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from conftest import ROOT

PACKAGE = "ros2_residual_ik"
# Python modules that are not ROS packages, by their rosdep key.
# Imports that need another package at run time: rclpy's lifecycle node serves the
# lifecycle_msgs services (~/change_state, ...), whose types it loads from lifecycle_msgs.
IMPLIED = {"rclpy.lifecycle": "lifecycle_msgs"}
PYTHON_KEYS = {"numpy": "python3-numpy", "scipy": "python3-scipy", "yaml": "python3-yaml",
               "numba": "python3-numba", "setuptools": "python3-setuptools",
               "ruckig": "python3-ruckig-pip", "llvmlite": "python3-llvmlite",
               "pinocchio": "pinocchio", "coal": "pinocchio"}   # pin: pinocchio with coal


def manifest(path):
    from catkin_pkg.package import parse_package
    pkg = parse_package(path)
    pkg.validate()
    return pkg


def imported_top_level_modules(paths):
    """{top-level module: [files importing it]} of every absolute import in ``paths``, and
    the packages those imports imply (IMPLIED)."""
    found = {}
    for path in paths:
        tree = ast.parse(Path(path).read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                where = os.path.relpath(path, ROOT)
                found.setdefault(name.split(".")[0], []).append(where)
                if name in IMPLIED:
                    found.setdefault(IMPLIED[name], []).append(where)
    return found


def test_package_xml_declares_every_runtime_import():
    """Every module that the installed code (the package and the launch file) imports is
    an exec_depend: a ROS package by its own name, a Python one by its rosdep key. The
    standard library and the package itself need none."""
    sources = sorted(Path(ROOT, PACKAGE).rglob("*.py")) + sorted(Path(ROOT, "launch").glob("*.py"))
    imports = imported_top_level_modules(sources)
    pkg = manifest(os.path.join(ROOT, "package.xml"))
    declared = {d.name for d in pkg.exec_depends + pkg.run_depends}
    missing = {}
    for module, files in sorted(imports.items()):
        if module in sys.stdlib_module_names or module in (PACKAGE, "__future__"):
            continue
        key = PYTHON_KEYS.get(module, module)
        if key not in declared:
            missing[key] = sorted(set(files))
    assert not missing, f"package.xml lacks exec_depend for {missing}"
    # ... and declares nothing the code does not use
    used = {PYTHON_KEYS.get(m, m) for m in imports}
    assert declared - used == set(), declared - used


def test_interface_package_declares_what_its_srv_uses():
    pkg = manifest(os.path.join(ROOT, "ros2_residual_ik_interfaces", "package.xml"))
    srv = Path(ROOT, "ros2_residual_ik_interfaces", "srv", "SolveIK.srv").read_text()
    used = {line.split("/")[0] for line in srv.splitlines()
            if "/" in line.split("#")[0].split(" ")[0]}
    declared = {d.name for d in pkg.build_depends} & {d.name for d in pkg.exec_depends}
    assert used and used <= declared, used - declared
    assert "rosidl_interface_packages" in [g.name for g in pkg.member_of_groups]


def test_setup_installs_every_shipped_file():
    """What `colcon build` installs into share/ros2_residual_ik: the manifest, the ament
    index marker, every robot file (also in sub-folders) and the launch files."""
    from distutils.core import run_setup

    import setuptools  # noqa: F401  (before distutils: setuptools provides it)
    cwd = os.getcwd()
    try:
        os.chdir(ROOT)
        dist = run_setup("setup.py", stop_after="init")
    finally:
        os.chdir(cwd)
    installed = {os.path.normpath(src) for _, files in dist.data_files for src in files}
    shipped = {os.path.relpath(p, ROOT) for d in ("config", "launch")
               for p in Path(ROOT, d).rglob("*") if p.is_file()}
    shipped |= {"package.xml", os.path.join("resource", PACKAGE)}
    assert shipped - installed == set(), shipped - installed
    targets = {dest for dest, _ in dist.data_files}
    assert "share/ament_index/resource_index/packages" in targets
    scripts = {e.split("=")[0].strip() for e in dist.entry_points["console_scripts"]}
    assert {"residual-ik", "residual_ik_node"} <= scripts


def test_robot_files_are_found_through_the_ament_index(tmp_path, monkeypatch):
    """An install tree's share/ros2_residual_ik/config is among the places searched, as
    colcon installs it, wherever the command runs from."""
    pytest.importorskip("ament_index_python")  # a ROS wheel; the core runs without it
    from ros2_residual_ik.model.config import config_dirs
    prefix = tmp_path / "install" / PACKAGE
    (prefix / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (prefix / "share" / "ament_index" / "resource_index" / "packages" / PACKAGE).touch()
    (prefix / "share" / PACKAGE / "config").mkdir(parents=True)
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    monkeypatch.chdir(tmp_path)
    assert prefix / "share" / PACKAGE / "config" in config_dirs()


BLOCKER = """
    import sys

    class _Missing:
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in ("rclpy", "ros2_residual_ik_interfaces"):
                raise ModuleNotFoundError(f"No module named {name!r} (blocked by the test)")
            return None

    sys.meta_path.insert(0, _Missing())
"""


@pytest.mark.parametrize("require", ["0", "1"])
def test_require_ros_turns_a_missing_rclpy_into_a_failure(tmp_path, require):
    """With rclpy and the interfaces made unimportable, the ROS tests skip locally, and
    fail under RESIDUAL_IK_REQUIRE_ROS=1, as .ci/run sets it."""
    (tmp_path / "sitecustomize.py").write_text(textwrap.dedent(BLOCKER))
    env = dict(os.environ, RESIDUAL_IK_REQUIRE_ROS=require,
               PYTHONPATH=os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]))
    env.pop("PYTEST_ADDOPTS", None)   # the outer run's options (-v, --durations) would
                                      # change the output read below
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
         "test/test_node.py", "test/test_client.py::test_error_code_names_match_the_srv_constants"],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    out = proc.stdout + proc.stderr
    if require == "0":
        assert proc.returncode == 0, out
        assert "2 skipped" in out and "failed" not in out and "error" not in out, out
    else:
        assert proc.returncode != 0, out
        assert "RESIDUAL_IK_REQUIRE_ROS" in out, out
