"""Robot parameter files: the ROS 2 ``<node>: ros__parameters:`` layout, read without ROS.

The same file serves ``load_robot`` here and the node through ``--params-file``. Nested
maps (``solver:``, ``trajectory:``) are ROS's dotted parameter names.
"""
import os
import sys
from pathlib import Path

import numpy as np
import yaml

from ..errors import ConfigError, EmptyChainError, closest, nearest
from .links import rigid_links
from .robot import Joint, Robot, dh_chain, joint_transform, xyz_rpy_transform
from .settings import SETTING_NAMES
from .urdf import complete, read_chain

KINEMATICS = ("dh", "modified_dh", "urdf")
PACKAGE = "ros2_residual_ik"

#: The robot-model keys of a robot file: what robot_from_parameters reads.
ROBOT_KEYS = frozenset({
    "kinematics", "robot_name", "base_frame", "tip_frame", "joint_names", "joint_types",
    "dh_a", "dh_alpha", "dh_d", "dh_theta", "lower_limits", "upper_limits", "max_velocity",
    "max_acceleration", "max_jerk", "joint_offsets", "base_xyz", "base_rpy", "tool_xyz",
    "tool_rpy", "urdf_path", "robot_description", "joint_limits_path", "soft_limits",
    "srdf_path", "robot_description_semantic", "collision.enabled", "collision.padding",
    "collision.package_dirs", "collision.disabled_pairs"})
#: The node's own parameters (ros/parameters.py's table, and ros/conversions' fixed
#: frames), which the same file may set: load_robot leaves them to the node.
#: test_unknown_settings.py holds this to the node's table.
NODE_KEYS = frozenset({
    "joint_state_timeout", "target_max_age", "max_request_timeout",
    "teleop.approximate", "teleop.approximate_max_error", "teleop.prediction",
    "service.qos_depth", "service.take_thread", "service.workers", "service.queue_size",
    "service.max_queue_wait",
    "limits.max_frame_id_length", "limits.max_joint_state_length",
    "tf.enabled", "tf.cache_time", "tf.transform_tolerance",
    "moveit.enabled", "moveit.group_name",
    "diagnostics.period", "diagnostics.hardware_id", "diagnostics.failure_ratio_warn",
    "diagnostics.teleop_lag_warn", "diagnostics.teleop_lag_error",
    "markers.enabled", "markers.scale",
    "trajectory.sample_period", "trajectory.velocity_scaling",
    "trajectory.acceleration_scaling", "trajectory.jerk_scaling", "trajectory.points",
    "trajectory.replan_lead", "trajectory.max_replan_lead", "trajectory.state_tolerance",
    "trajectory.cartesian",
    "trajectory.cartesian_step", "trajectory.cartesian_angle_step",
    "trajectory.cartesian_max_waypoints", "trajectory.max_joint_jump",
    "fixed_frames.names", "fixed_frames.poses"})
#: Parameters of every ROS 2 node (rclpy's own), and their prefixes.
ROS_KEYS = frozenset({"use_sim_time", "start_type_description_service"})
ROS_PREFIXES = ("qos_overrides.",)
#: Keys named by the user (a link, an obstacle): collision.capsules.<link>,
#: collision.obstacles.<id>.<field>.
COLLISION_PREFIXES = ("collision.capsules.", "collision.obstacles.")
OPEN_PREFIXES = ROS_PREFIXES + COLLISION_PREFIXES


def config_dirs() -> list[Path]:
    """Where the shipped robot files are: ./config, the source tree's config/, and the
    installed package's share/ros2_residual_ik/config (ament index, then sys.prefix)."""
    dirs = [Path.cwd() / "config", Path(__file__).resolve().parents[2] / "config"]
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


def _array(params, key, n, default=None, scalar_ok=False):
    value = params.get(key, default)
    if value is None:
        raise ConfigError("is required", key)
    if scalar_ok and n is not None and isinstance(value, (int, float)) \
            and not isinstance(value, bool):
        value = [value] * n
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


#: Robot-file arrays and the Joint attributes they set.
LIMIT_ARRAYS = (("lower_limits", "lower"), ("upper_limits", "upper"),
                ("max_velocity", "max_velocity"), ("max_acceleration", "max_acceleration"),
                ("max_jerk", "max_jerk"))

#: MoveIt joint_limits.yaml: (has_* flag, value key(s), Joint attribute(s)).
_MOVEIT_LIMITS = (("has_position_limits", ("min_position", "max_position"), ("lower", "upper")),
                  ("has_velocity_limits", ("max_velocity",), ("max_velocity",)),
                  ("has_acceleration_limits", ("max_acceleration",), ("max_acceleration",)),
                  ("has_jerk_limits", ("max_jerk",), ("max_jerk",)))


def read_joint_limits(path) -> dict:
    """A MoveIt ``joint_limits.yaml``: {joint name: {Joint attribute: value}}.

    Per joint, ``has_velocity_limits`` + ``max_velocity``, ``has_acceleration_limits`` +
    ``max_acceleration``, ``has_jerk_limits`` + ``max_jerk`` and ``has_position_limits`` +
    ``min_position``/``max_position`` are read; a value counts only when its ``has_*`` flag
    is true, as in MoveIt. A velocity, acceleration or jerk limit that is not positive is
    ignored with a warning (IK does not need it). Other keys (effort, the default scaling
    factors of MoveIt's planning pipeline) are not used. The map may sit at the top level
    or under ``robot_description_planning:``.
    """
    import warnings
    try:
        with open(path, encoding="utf-8") as f:
            doc = yaml.safe_load(f)
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc.strerror}", "joint_limits_path") from exc
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path} is not valid YAML: {exc}", "joint_limits_path") from exc
    if isinstance(doc, dict) and "joint_limits" not in doc \
            and isinstance(doc.get("robot_description_planning"), dict):
        doc = doc["robot_description_planning"]
    table = doc.get("joint_limits") if isinstance(doc, dict) else None
    if not isinstance(table, dict):
        raise ConfigError(f"{path} has no 'joint_limits:' map (MoveIt's joint_limits.yaml "
                          "format: joint_limits: {joint: {has_velocity_limits: true, "
                          "max_velocity: ...}})", "joint_limits_path")
    out = {}
    for name, entry in table.items():
        where = f"joint_limits_path: joint_limits.{name}"
        if not isinstance(entry, dict):
            raise ConfigError(f"must be a map of has_*/max_* keys, got {entry!r}", where)
        values = {}
        for flag, keys, attrs in _MOVEIT_LIMITS:
            has = entry.get(flag, False)
            if not isinstance(has, bool):
                raise ConfigError(f"{flag} must be true or false, got {has!r}", where)
            if not has:
                continue
            got = []
            for key in keys:
                v = entry.get(key)
                if isinstance(v, bool) or not isinstance(v, (int, float)) \
                        or not np.isfinite(v):
                    raise ConfigError(f"{flag} is true but {key} is {v!r}; give a finite "
                                      "number", where)
                got.append(float(v))
            if flag == "has_position_limits":
                if got[0] > got[1]:
                    raise ConfigError(f"min_position {got[0]} > max_position {got[1]}",
                                      where)
            elif got[0] <= 0:
                warnings.warn(f"{path}: joint {name!r} has {keys[0]} {got[0]:g} with {flag} "
                              "true; ignored (not a usable limit)", stacklevel=2)
                continue
            values.update(zip(attrs, got, strict=False))
        out[str(name)] = values
    return out


def apply_joint_limits(joints, limits, skip=()):
    """Set each joint's limits from ``read_joint_limits``' map (joints it does not name are
    left as they are; position limits do not apply to continuous joints)."""
    for j in joints:
        for attr, value in limits.get(j.name, {}).items():
            if attr in skip or (attr in ("lower", "upper") and j.type == "continuous"):
                continue
            setattr(j, attr, value)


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
            raise ConfigError("unknown solver setting; "
                              + closest(f"solver.{key}", [f"solver.{k}" for k in SETTING_NAMES]),
                              f"solver.{key}")
    base_frame = str(params.get("base_frame", "base_link"))
    tip_frame = str(params.get("tip_frame", "tool0"))
    name = str(params.get("robot_name", "robot"))

    soft_limits = params.get("soft_limits", True)
    if not isinstance(soft_limits, bool):
        raise ConfigError(f"must be true or false, got {soft_limits!r}", "soft_limits")
    joint_limits = None
    if params.get("joint_limits_path"):
        jl_path = str(params["joint_limits_path"])
        jl_path = jl_path if os.path.isabs(jl_path) else os.path.join(base_dir, jl_path)
        joint_limits = read_joint_limits(jl_path)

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
        chain = read_chain(text, base_frame, tip_frame, soft_limits=soft_limits)
        joints, tip = chain.joints, chain.tip
        n = len(joints)
        names = params.get("joint_names")
        if names is not None and list(names) != [j.name for j in joints]:
            raise ConfigError(f"{list(names)} differ from the URDF chain "
                              f"{[j.name for j in joints]}", "joint_names")
        # MoveIt's joint_limits.yaml overrides the URDF; arrays in the robot file override
        # both (a single number sets every joint).
        if joint_limits is not None:
            apply_joint_limits(joints, joint_limits)
        for key, attr in LIMIT_ARRAYS:
            if key in params:
                values = _array(params, key, n, scalar_ok=key.startswith("max_"))
                for j, v in zip(joints, values, strict=False):
                    setattr(j, attr, float(v))
        complete(chain)
        offsets = _array(params, "joint_offsets", n, [0.0] * n)
        for j, off in zip(joints, offsets, strict=False):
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
        jerk = _array(params, "max_jerk", n, scalar_ok=True) if "max_jerk" in params \
            else [None] * n
        joints = [Joint(str(names[i]), str(types[i]), origins[i], np.array([0.0, 0.0, 1.0]),
                        lower[i], upper[i], vel[i], acc[i], jerk[i]) for i in range(n)]
        # The arrays are the DH model itself; a joint_limits.yaml adds what they lack.
        if joint_limits is not None:
            given = {attr for key, attr in LIMIT_ARRAYS if key in params}
            apply_joint_limits(joints, joint_limits, skip=given)
    if joints:
        joints[0].origin = _transform(params, "base") @ joints[0].origin
    tip = tip @ _transform(params, "tool")
    robot = Robot(joints, tip, name=name, base_frame=base_frame, tip_frame=tip_frame,
                  solver_settings=solver)
    robot.collision_loader = collision_loader(params, robot, base_dir,
                                              text if kind == "urdf" else None,
                                              offsets if kind == "urdf" else None)
    if kind == "urdf":   # the named links MoveIt's services may ask for (model/links.py)
        robot.links = rigid_links(text, base_frame, robot.joint_names,
                                  _transform(params, "base"))
    return robot


def _path(params, key, base_dir):
    value = params.get(key)
    if not value:
        return None
    value = str(value)
    return value if os.path.isabs(value) else os.path.join(base_dir, value)


def collision_loader(params, robot, base_dir, urdf_text=None, offsets=None):
    """What builds the robot's collision model on first use (Robot.collision): the URDF's
    collision geometry, or the capsules of a DH robot file; the SRDF, padding and the
    static obstacles (collision.obstacles.<id>.{shape, size, xyz, rpy}). None when
    collision.enabled is false. The keys are checked here, at load."""
    enabled = params.get("collision.enabled", True)
    if not isinstance(enabled, bool):
        raise ConfigError(f"must be true or false, got {enabled!r}", "collision.enabled")
    padding = params.get("collision.padding", 0.0)
    if isinstance(padding, bool) or not isinstance(padding, (int, float)) \
            or not np.isfinite(padding) or padding < 0:
        raise ConfigError(f"must be a finite number >= 0 [m], got {padding!r}",
                          "collision.padding")
    dirs = params.get("collision.package_dirs") or []
    if isinstance(dirs, str):
        dirs = [dirs]
    if not isinstance(dirs, (list, tuple)) or not all(isinstance(d, str) for d in dirs):
        raise ConfigError(f"must be a list of directories, got {dirs!r}",
                          "collision.package_dirs")
    dirs = [d if os.path.isabs(d) else os.path.join(base_dir, d) for d in dirs]
    srdf = params.get("robot_description_semantic") or _path(params, "srdf_path", base_dir)
    capsules = {k[len("collision.capsules."):]: v for k, v in params.items()
                if k.startswith("collision.capsules.")}
    disabled = params.get("collision.disabled_pairs") or []
    if not isinstance(disabled, (list, tuple)) or len(disabled) % 2 \
            or not all(isinstance(x, str) for x in disabled):
        raise ConfigError("must list link names two by two (each pair is not checked), "
                          f"got {disabled!r}", "collision.disabled_pairs")
    disabled = [(disabled[i], disabled[i + 1]) for i in range(0, len(disabled), 2)]
    obstacles = static_obstacles(params)
    if not enabled:
        return None
    from . import collision

    def load():
        if urdf_text is not None:
            model = collision.CollisionModel.from_urdf(
                robot, urdf_text, srdf=collision.read_srdf(srdf) if srdf else None,
                package_dirs=collision.package_dirs(dirs), padding=padding,
                offsets=offsets, source=robot.name)
        else:
            model = collision.CollisionModel.from_capsules(robot, capsules, padding,
                                                           source=robot.name)
            if model is None:
                import warnings
                warnings.warn(collision.CollisionWarning(
                    f"{robot.name}: no collision geometry (a DH robot file may list "
                    "collision.capsules.<link>); solving without collision checks"),
                    stacklevel=3)
        if model is not None:
            model.disable_pairs(disabled)
            for item in obstacles:
                model.world.add(item)
        return model
    return load


OBSTACLE_FIELDS = ("shape", "size", "xyz", "rpy")


def static_obstacles(params) -> list:
    """The obstacles of collision.obstacles.<id>.{shape, size, xyz, rpy} (base frame)."""
    from . import collision
    found: dict = {}
    for key, value in params.items():
        if key.startswith("collision.obstacles."):
            rest = key[len("collision.obstacles."):]
            oid, _, name = rest.rpartition(".")
            if not oid or name not in OBSTACLE_FIELDS:
                raise ConfigError(f"expected collision.obstacles.<id>.<field> with a field "
                                  f"of {', '.join(OBSTACLE_FIELDS)}", key)
            found.setdefault(oid, {})[name] = value
    out = []
    for oid, fields in found.items():
        where = f"collision.obstacles.{oid}"
        if "shape" not in fields or "size" not in fields:
            raise ConfigError("needs a shape and a size", where)
        shape = collision.shape_from_values(str(fields["shape"]), fields["size"], where)
        pose = xyz_rpy_transform(_array(fields, "xyz", 3, [0.0] * 3),
                                 _array(fields, "rpy", 3, [0.0] * 3))
        out.append(collision.obstacle(oid, shape, pose))
    return out


def known_keys() -> frozenset:
    """Every key a robot file may hold: the robot model's, ``solver.<setting>``, the
    node's own and ROS's (any key under ROS_PREFIXES too)."""
    return ROBOT_KEYS | {f"solver.{k}" for k in SETTING_NAMES} | NODE_KEYS | ROS_KEYS


def check_keys(keys, where: str | None = None, spelling=lambda key: key) -> None:
    """ConfigError for the first of ``keys`` (dotted names) that nobody reads, naming the
    nearest known one as ``spelling`` writes keys (load_robot's keyword form), after
    ``where`` (the file)."""
    known = known_keys()
    for key in keys:
        if key in known or key.startswith(OPEN_PREFIXES):
            continue
        match = nearest(key, known)
        hint = f"did you mean {spelling(match)!r}?" if match else (
            f"known: {', '.join(sorted(ROBOT_KEYS))}, solver.<option> (README: Options) "
            "and the node's parameters")
        err = ConfigError(f"{where + ': ' if where else ''}unknown setting "
                          f"{spelling(key)!r}; {hint}")
        err.parameter = key
        raise err


def load_robot(path, base_link: str | None = None, tip_link: str | None = None,
               srdf=None, **overrides) -> Robot:
    """A Robot from a ROS 2 parameter file, or from a URDF file with ``base_link`` and
    ``tip_link``. ``srdf`` (a path) gives the SRDF whose disabled collision pairs the
    collision model leaves out. Keyword ``overrides`` replace parameters (dotted names
    allowed as ``solver__tolerance``, ``collision__padding``). A key of the file or an
    override that nobody reads (the robot model, the solver, the node) is a ConfigError
    naming the nearest known one."""
    path = os.fspath(path)
    if srdf is not None:
        overrides["srdf_path"] = os.path.abspath(os.fspath(srdf))
    if path.lower().endswith(".urdf") or path.lower().endswith(".xml"):
        if not base_link or not tip_link:
            raise ConfigError("a URDF needs base_link= and tip_link=", "base_link")
        params = {"kinematics": "urdf", "urdf_path": os.path.abspath(path),
                  "base_frame": base_link, "tip_frame": tip_link,
                  "robot_name": os.path.splitext(os.path.basename(path))[0]}
        base_dir = "."
    else:
        params = read_parameter_file(path)
        check_keys(params, where=path)
        base_dir = os.path.dirname(os.path.abspath(path))
        if base_link:
            params["base_frame"] = base_link
        if tip_link:
            params["tip_frame"] = tip_link
    check_keys([key.replace("__", ".") for key in overrides],
               spelling=lambda key: key.replace(".", "__"))
    for key, value in overrides.items():
        params[key.replace("__", ".")] = value
    robot = robot_from_parameters(params, base_dir)
    robot.source = path
    return robot
