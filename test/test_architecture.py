"""The folder tree's lines. The ROS line: the core (ros2_residual_ik/ and its subpackages,
except ros/) imports no ROS, and only cli.py, the command line's composition root, reaches
into ros/. The layers: errors <- model <- ik <- motion <- ros, every import (lazy ones
inside functions included) going down LAYER_TABLE, never up."""
import ast
import os
import subprocess
import sys

import pytest

from conftest import ROOT

PACKAGE = os.path.join(ROOT, "ros2_residual_ik")
ROS_PREFIXES = ("rclpy", "rcl_interfaces", "builtin_interfaces", "ament_index_python",
                "launch", "launch_ros", "tf2_ros", "ros2_residual_ik_interfaces")


def core_modules(include_ros=False):
    """The core's files as paths below the package ("model/robot.py"), subpackages
    included, ros/ left out unless ``include_ros``."""
    for folder, dirs, files in os.walk(PACKAGE):
        rel = os.path.relpath(folder, PACKAGE)
        dirs[:] = sorted(d for d in dirs if d != "__pycache__"
                         and (include_ros or not (rel == "." and d == "ros")))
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


# -- the layers -------------------------------------------------------------------------------

#: What each part of the package may import from the package (itself always). The
#: layers: errors <- model <- ik <- motion <- ros. oracle, the independent check, needs
#: errors only; cli is the composition root; the package's __init__ re-exports the public
#: API of model and ik.
LAYER_TABLE = {
    "errors": set(),
    "model": {"errors"},
    "ik": {"errors", "model"},
    "motion": {"errors", "model", "ik"},
    "ros": {"errors", "model", "ik", "motion", "oracle"},
    "oracle": {"errors"},
    "cli": {"errors", "model", "ik", "motion", "ros", "oracle", "package"},
    "package": {"errors", "model", "ik"},
}
#: Libraries beyond the standard library a part may import, where the table limits them.
THIRD_PARTY = {"oracle": {"numpy", "scipy"}}
TOP = "ros2_residual_ik"


def part_of(module):
    """The LAYER_TABLE entry of a dotted module name of the package, "package" for the
    package itself, None for a module outside it; KeyError for a module the table lacks."""
    parts = module.split(".")
    if parts[0] != TOP:
        return None
    if len(parts) == 1:
        return "package"
    if parts[1] not in LAYER_TABLE or parts[1] == "package":
        raise KeyError(f"{module}: {parts[1]!r} is not in the layer table")
    return parts[1]


def _is_module(dotted, package_dir):
    """Whether ``dotted`` (of the package) names a module or a subpackage on disk."""
    path = os.path.join(package_dir, *dotted.split(".")[1:])
    return os.path.isfile(path + ".py") or os.path.isdir(path)


def package_imports(source, module, is_package=False, package_dir=PACKAGE):
    """(line, imported module) of every import of the package in ``source``, the text of
    ``module`` (a dotted name; ``is_package`` for an __init__), relative ones resolved,
    and (line, top-level name) of every other import. ``from X import name`` counts as an
    import of X.name when that is a module, else of X."""
    here = module.split(".") if is_package else module.split(".")[:-1]
    own, other = [], []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                (own if alias.name.split(".")[0] == TOP else other).append(
                    (node.lineno, alias.name))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[:len(here) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            if target.split(".")[0] != TOP:
                other.append((node.lineno, target))
                continue
            names = [f"{target}.{a.name}" for a in node.names
                     if _is_module(f"{target}.{a.name}", package_dir)]
            whole = len(names) < len(node.names)
            own += [(node.lineno, n) for n in names] + ([(node.lineno, target)] if whole
                                                         else [])
    return own, other


def layer_violations(source, module, is_package=False, package_dir=PACKAGE):
    """Every import of ``source`` (module ``module``) against LAYER_TABLE / THIRD_PARTY,
    as readable lines; empty when it follows the layers."""
    part = part_of(module)
    own, other = package_imports(source, module, is_package, package_dir)
    bad = []
    for line, target in own:
        try:
            to = part_of(target)
        except KeyError as exc:
            bad.append(f"line {line}: {exc.args[0]}")
            continue
        if to != part and to not in LAYER_TABLE[part]:
            allowed = ", ".join(sorted(LAYER_TABLE[part] | {part})) or "nothing"
            bad.append(f"line {line}: {module} ({part}) imports {target} ({to}); {part} "
                       f"may import {allowed}")
    if part in THIRD_PARTY:
        for line, target in other:
            top = target.split(".")[0]
            if top not in sys.stdlib_module_names and top not in THIRD_PARTY[part]:
                bad.append(f"line {line}: {module} ({part}) imports {target}; {part} may "
                           f"import only {', '.join(sorted(THIRD_PARTY[part]))} beyond "
                           "the standard library")
    return bad


@pytest.mark.parametrize("name", list(core_modules(include_ros=True)))
def test_every_import_follows_the_layers(name):
    path = os.path.join(PACKAGE, name)
    source = open(path, encoding="utf-8").read()
    bad = layer_violations(source, module_name(name), name.endswith("__init__.py"))
    assert not bad, "\n".join(bad)


def test_every_module_is_in_the_layer_table():
    for name in core_modules(include_ros=True):
        assert part_of(module_name(name)) in LAYER_TABLE, name


PLANTED = {
    # a lazy import inside a function, the way Robot.seed_table once reached into ik
    ("ros2_residual_ik.model.robot", False):
        "def seed_table(robot):\n    from ..ik.seeds import SeedTable\n"
        "    return SeedTable(robot)\n",
    # an absolute import upwards
    ("ros2_residual_ik.model.frames", False):
        "from ros2_residual_ik.motion.trajectory import slerp\n",
    # a subpackage's __init__ and a module named in `from .. import`
    ("ros2_residual_ik.ik", True): "from ..motion import planning\n",
    ("ros2_residual_ik.ik.solver", False):
        "import numpy as np\nfrom .. import ros\n",
    # the oracle may not use the solver, nor a library beyond numpy and scipy
    ("ros2_residual_ik.oracle", False):
        "import yaml\nfrom .ik.solver import solve\nfrom .errors import IKError\n",
    # a module the table does not know
    ("ros2_residual_ik.helpers", False): "from .errors import IKError\n",
}


@pytest.mark.parametrize("module, is_package", list(PLANTED))
def test_the_layer_check_reports_a_planted_wrong_way_import(module, is_package):
    """The check can fail: each planted text imports against the table and is named."""
    source = PLANTED[(module, is_package)]
    if module == "ros2_residual_ik.helpers":
        with pytest.raises(KeyError, match="helpers"):
            layer_violations(source, module)
        return
    bad = layer_violations(source, module, is_package)
    assert bad, source
    expected = {  # module: (violations, fragments of the report)
        "ros2_residual_ik.model.robot": (1, ["line 2", "ros2_residual_ik.ik.seeds (ik)"]),
        "ros2_residual_ik.model.frames": (1, ["ros2_residual_ik.motion.trajectory"]),
        "ros2_residual_ik.ik": (1, ["ros2_residual_ik.motion.planning (motion)"]),
        "ros2_residual_ik.ik.solver": (1, ["ros2_residual_ik.ros (ros)"]),
        "ros2_residual_ik.oracle": (2, ["yaml", "ros2_residual_ik.ik.solver (ik)"])}
    count, fragments = expected[module]
    text = "\n".join(bad)
    assert len(bad) == count, text
    for fragment in fragments:
        assert fragment in text, text


def test_the_layer_check_reads_a_module_file_like_the_tree_s(tmp_path):
    """A planted module in a copy of the layout (tmp_path, the real tree untouched): the
    same downward imports pass, one upward lazy import is reported with its line."""
    pkg = tmp_path / TOP
    for sub in ("model", "ik", "motion"):
        (pkg / sub).mkdir(parents=True)
        (pkg / sub / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "errors.py").write_text("")
    for sub, name in (("model", "robot"), ("ik", "seeds"), ("motion", "trajectory")):
        (pkg / sub / f"{name}.py").write_text("")
    good = "from ..errors import IKError\nfrom . import robot\n"
    planted = good + "\n\ndef table(r):\n    from ..ik import seeds\n    return seeds\n"
    (pkg / "model" / "kinematics.py").write_text(planted)
    source = (pkg / "model" / "kinematics.py").read_text()
    assert layer_violations(good, f"{TOP}.model.kinematics", package_dir=str(pkg)) == []
    bad = layer_violations(source, f"{TOP}.model.kinematics", package_dir=str(pkg))
    assert len(bad) == 1 and bad[0].startswith("line 6:") and f"{TOP}.ik.seeds (ik)" in bad[0]
    ok = "from ..model.robot import Robot\nfrom . import trajectory\nimport numpy\n"
    assert layer_violations(ok, f"{TOP}.motion.trajectory", package_dir=str(pkg)) == []
