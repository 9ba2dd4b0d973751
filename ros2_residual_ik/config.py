"""Robot parameter files: the ROS 2 ``<node>: ros__parameters:`` layout, read without ROS.

The same file serves ``load_robot`` here and the node through ``--params-file``. Nested
maps (``solver:``, ``trajectory:``) are ROS's dotted parameter names.
"""
import os
import sys
from pathlib import Path
from typing import Optional

import numpy as np
import yaml

from .errors import ConfigError, EmptyChainError
from .robot import Joint, Robot, dh_chain, joint_transform, xyz_rpy_transform
from .solver import SETTING_NAMES
from .urdf import parse_urdf

KINEMATICS = ("dh", "modified_dh", "urdf")
PACKAGE = "ros2_residual_ik"


def config_dirs() -> list[Path]:
    """Where the shipped robot files are: ./config, the source tree's config/, and the
    installed package's share/ros2_residual_ik/config (ament index, then sys.prefix)."""
    dirs = [Path.cwd() / "config", Path(__file__).resolve().parent.parent / "config"]
    try:
        from ament_index_python.packages import get_package_share_directory
        dirs.append(Path(get_package_share_directory(PACKAGE)) / "config")
    except Exception:  # not installed with ament, or ament_index missing
        pass
    dirs.append(Path(sys.prefix) / "share" / PACKAGE / "config")
    return dirs


def find_robot_config(name) -> Path:
    """The robot file for a path, a file name ('panda.yaml') or a robot name ('panda'),
    searched in ``config_dirs()``."""
    p = Path(name)
    if p.is_file():
        return p
    file_name = p.name if p.suffix in (".yaml", ".yml", ".urdf") else f"{p.name}.yaml"
    candidates = [d / file_name for d in config_dirs()]
    for c in candidates:
        if c.is_file():
            return c
    raise ConfigError(f"no robot file {name!r} (looked in "
                      f"{', '.join(str(c.parent) for c in candidates)})")


def flatten(tree, prefix=""):
    """{'solver': {'tolerance': 1e-5}} -> {'solver.tolerance': 1e-5}, as ROS names them."""
    out = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, name + "."))
        else:
            out[name] = value
    return out


def read_parameter_file(path):
    """The flat parameter dict of the first node in a ROS 2 parameter file."""
    try:
        with open(path, encoding="utf-8") as f:
            doc = yaml.safe_load(f)
    except OSError as exc:
        raise ConfigError(f"cannot read parameter file {path}: {exc.strerror}") from exc
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path} is not valid YAML: {exc}") from exc
    if not isinstance(doc, dict) or not doc:
        raise ConfigError(f"{path} is not a ROS 2 parameter file (expected "
                          "'<node>: ros__parameters: ...')")
    node = next(iter(doc.values()))
    if not isinstance(node, dict) or not isinstance(node.get("ros__parameters"), dict):
        raise ConfigError(f"{path}: expected '<node>: ros__parameters:' at the top")
    return flatten(node["ros__parameters"])


def _array(params, key, n, default=None):
    value = params.get(key, default)
    if value is None:
        raise ConfigError("is required", key)
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"must be a list, got {value!r}", key)
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"must hold numbers only, got {value!r}", key) from exc
    if n is not None and arr.shape != (n,):
        raise ConfigError(f"has {arr.size} entries but there are {n} joints", key)
    if not np.all(np.isfinite(arr)):
        raise ConfigError("contains NaN or inf", key)
    return arr


def _transform(params, prefix):
    xyz = _array(params, f"{prefix}_xyz", 3, [0.0, 0.0, 0.0])
    rpy = _array(params, f"{prefix}_rpy", 3, [0.0, 0.0, 0.0])
    return xyz_rpy_transform(xyz, rpy)


def robot_from_parameters(params: dict, base_dir: str = ".") -> Robot:
    """Build a Robot from a flat parameter dict (dotted names), checking every array."""
    kind = params.get("kinematics", "dh")
    if kind not in KINEMATICS:
        raise ConfigError(f"is {kind!r}; expected one of {', '.join(KINEMATICS)}",
                          "kinematics")
    solver = {k[len("solver."):]: v for k, v in params.items() if k.startswith("solver.")}
    for key in solver:
        if key not in SETTING_NAMES:
            raise ConfigError(f"unknown solver setting; known: {', '.join(sorted(SETTING_NAMES))}",
                              f"solver.{key}")
    base_frame = str(params.get("base_frame", "base_link"))
    tip_frame = str(params.get("tip_frame", "tool0"))
    name = str(params.get("robot_name", "robot"))

    if kind == "urdf":
        text = params.get("robot_description") or ""
        if not text:
            path = params.get("urdf_path")
            if not path:
                raise ConfigError("kinematics 'urdf' needs urdf_path or robot_description",
                                  "urdf_path")
            path = os.path.join(base_dir, path) if not os.path.isabs(path) else path
            try:
                with open(path, encoding="utf-8") as f:
                    text = f.read()
            except OSError as exc:
                raise ConfigError(f"cannot read {path}: {exc.strerror}", "urdf_path") from exc
        joints, tip = parse_urdf(text, base_frame, tip_frame)
        n = len(joints)
        names = params.get("joint_names")
        if names is not None and list(names) != [j.name for j in joints]:
            raise ConfigError(f"{list(names)} differ from the URDF chain "
                              f"{[j.name for j in joints]}", "joint_names")
        # Arrays given in the file override the URDF's values.
        for key, attr in (("lower_limits", "lower"), ("upper_limits", "upper"),
                          ("max_velocity", "max_velocity"),
                          ("max_acceleration", "max_acceleration"), ("max_jerk", "max_jerk")):
            if key in params:
                values = _array(params, key, n)
                for j, v in zip(joints, values):
                    setattr(j, attr, float(v))
        offsets = _array(params, "joint_offsets", n, [0.0] * n)
        for j, off in zip(joints, offsets):
            if off:
                j.origin = j.origin @ joint_transform(j.axis, j.type, off)
    else:
        names = params.get("joint_names")
        if isinstance(names, (list, tuple)) and len(names) == 0:
            raise EmptyChainError("the kinematic chain has no movable joint", "joint_names")
        if not names or not isinstance(names, (list, tuple)):
            raise ConfigError("must be a non-empty list of joint names", "joint_names")
        n = len(names)
        types = params.get("joint_types", ["revolute"] * n)
        if not isinstance(types, (list, tuple)) or len(types) != n:
            raise ConfigError(f"must list one type for each of the {n} joints", "joint_types")
        origins, tip = dh_chain(_array(params, "dh_a", n), _array(params, "dh_alpha", n),
                                _array(params, "dh_d", n),
                                _array(params, "dh_theta", n, [0.0] * n),
                                types, names, modified=(kind == "modified_dh"))
        lower = _array(params, "lower_limits", n)
        upper = _array(params, "upper_limits", n)
        vel = _array(params, "max_velocity", n)
        acc = _array(params, "max_acceleration", n)
        jerk = _array(params, "max_jerk", n) if "max_jerk" in params else [None] * n
        joints = [Joint(str(names[i]), str(types[i]), origins[i], np.array([0.0, 0.0, 1.0]),
                        lower[i], upper[i], vel[i], acc[i], jerk[i]) for i in range(n)]
    if joints:
        joints[0].origin = _transform(params, "base") @ joints[0].origin
    tip = tip @ _transform(params, "tool")
    return Robot(joints, tip, name=name, base_frame=base_frame, tip_frame=tip_frame,
                 solver_settings=solver)


def load_robot(path, base_link: Optional[str] = None, tip_link: Optional[str] = None,
               **overrides) -> Robot:
    """A Robot from a ROS 2 parameter file, or from a URDF file with ``base_link`` and
    ``tip_link``. Keyword ``overrides`` replace parameters (dotted names allowed as
    ``solver__tolerance``)."""
    path = os.fspath(path)
    if path.lower().endswith(".urdf") or path.lower().endswith(".xml"):
        if not base_link or not tip_link:
            raise ConfigError("a URDF needs base_link= and tip_link=", "base_link")
        params = {"kinematics": "urdf", "urdf_path": os.path.abspath(path),
                  "base_frame": base_link, "tip_frame": tip_link,
                  "robot_name": os.path.splitext(os.path.basename(path))[0]}
        base_dir = "."
    else:
        params = read_parameter_file(path)
        base_dir = os.path.dirname(os.path.abspath(path))
        if base_link:
            params["base_frame"] = base_link
        if tip_link:
            params["tip_frame"] = tip_link
    for key, value in overrides.items():
        params[key.replace("__", ".")] = value
    robot = robot_from_parameters(params, base_dir)
    robot.source = path
    return robot
