"""The ROS line of the folder tree: the core (ros2_residual_ik/ and its subpackages, except
ros/) imports no ROS, and only cli.py, the command line's composition root, reaches into
ros/."""
import ast
import os
import subprocess
import sys

import pytest

from conftest import ROOT

PACKAGE = os.path.join(ROOT, "ros2_residual_ik")
ROS_PREFIXES = ("rclpy", "rcl_interfaces", "builtin_interfaces", "ament_index_python",
                "launch", "launch_ros", "tf2_ros", "ros2_residual_ik_interfaces")


def core_modules():
    """The core's files as paths below the package ("model/robot.py"), subpackages
    included, ros/ left out."""
    for folder, dirs, files in os.walk(PACKAGE):
        rel = os.path.relpath(folder, PACKAGE)
        dirs[:] = sorted(d for d in dirs if d != "__pycache__"
                         and not (rel == "." and d == "ros"))
        for name in sorted(files):
            if name.endswith(".py"):
                yield os.path.normpath(os.path.join(rel, name))


def module_name(path):
    """"model/robot.py" -> "ros2_residual_ik.model.robot" ("__init__.py": the package)."""
    parts = ["ros2_residual_ik"] + path[:-3].split(os.sep)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(path):
    tree = ast.parse(open(path, encoding="utf-8").read(), path)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, 0
        elif isinstance(node, ast.ImportFrom):
            yield node.module or "", node.level


def is_ros(module):
    top = module.split(".")[0]
    return top in ROS_PREFIXES or top.endswith("_msgs") or top.endswith("_srvs")


@pytest.mark.parametrize("name", list(core_modules()))
def test_core_module_imports_no_ros(name):
    path = os.path.join(PACKAGE, name)
    bad = [m for m, level in imported_modules(path) if level == 0 and is_ros(m)]
    # ament_index_python is looked up, guarded, to find installed configs
    bad = [m for m in bad if not (name == os.path.join("model", "config.py")
                                  and m.startswith("ament_index_python"))]
    assert not bad, f"{name} imports ROS: {bad}"
    depth = name.count(os.sep) + 1      # the level of a relative import of the package
    into_ros = [m for m, level in imported_modules(path)
                if (level == depth and (m == "ros" or m.startswith("ros.")))
                or m == "ros2_residual_ik.ros" or m.startswith("ros2_residual_ik.ros.")]
    if name != "cli.py":
        assert not into_ros, f"{name} imports the ROS layer: {into_ros}"


def test_importing_the_core_loads_no_ros():
    """Every core module imported in a fresh interpreter leaves rclpy and the message
    packages out of sys.modules (the ROS client's ROS imports are lazy)."""
    modules = [module_name(n) for n in core_modules()]
    code = ("import sys, importlib\n"
            f"for m in {modules!r}: importlib.import_module(m)\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
            f"{ROS_PREFIXES!r} or m.split('.')[0].endswith('_msgs'))\n"
            "print(','.join(bad))\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1:] in ([], [""]), out.stdout
