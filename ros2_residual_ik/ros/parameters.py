"""Every parameter of the residual_ik node in one declarative table: name, default, type,
range, description and whether it is read-only, in the spirit of the YAML tables that
generate_parameter_library reads for pick_ik and joint_trajectory_controller.

The node declares these with ``ParameterDescriptor``s (so ``ros2 param describe`` shows
them) and checks every runtime update here, in ``check_update``. Robot-model parameters
(``kinematics``, ``joint_names``, ``dh_*``, limits, ``urdf_path``, ``fixed_frames.*``,
...) are whatever the parameter file sets; they are declared read-only.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor, ParameterType

from ..model.settings import SETTING_NAMES, Settings
from ..motion.planning import POINTS, PlanningSettings

Check = Callable[[Any], str | None]


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def positive(v) -> str | None:
    return None if _number(v) and v > 0 else f"must be a positive number, got {v!r}"


def non_negative(v) -> str | None:
    return None if _number(v) and v >= 0 else f"must be a number >= 0, got {v!r}"


def fraction(v) -> str | None:
    return None if _number(v) and 0 < v <= 1 else f"must lie in (0, 1], got {v!r}"


def boolean(v) -> str | None:
    return None if isinstance(v, bool) else f"must be true or false, got {v!r}"


def count(v) -> str | None:
    return None if isinstance(v, int) and not isinstance(v, bool) and v >= 1 \
        else f"must be an integer >= 1, got {v!r}"


def count_up_to(limit: int) -> Check:
    """An integer in [1, limit]: the bounds on what a message or a setting may make the
    node allocate."""
    def check(v) -> str | None:
        return None if isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= limit \
            else f"must be an integer in [1, {limit}], got {v!r}"
    check.constraint = f"integer in [1, {limit}]"
    return check


def period(v) -> str | None:
    """A trajectory sample period: at least 1 ms (a 1 kHz controller), so that one motion
    cannot ask for millions of points."""
    return None if _number(v) and 1e-3 <= v <= 1.0 else \
        f"must lie in [0.001, 1] s, got {v!r}"


def text(v) -> str | None:
    return None if isinstance(v, str) else f"must be a string, got {v!r}"


def anything(v) -> str | None:
    return None


def one_of(*choices) -> Check:
    def check(v) -> str | None:
        return None if v in choices else f"must be one of {', '.join(choices)}, got {v!r}"
    return check


points = one_of(*POINTS)


CONSTRAINTS = {positive: "> 0", non_negative: ">= 0 (0: off)", fraction: "in (0, 1]",
               boolean: "true | false", count: "integer >= 1", text: "", anything: "",
               period: "in [0.001, 1]", points: " | ".join(POINTS)}


@dataclass(frozen=True)
class ParameterSpec:
    name: str
    default: Any
    description: str
    check: Check
    read_only: bool = False

    def descriptor(self) -> ParameterDescriptor:
        # Floats are dynamically typed so that a file's `timeout: 1` is not a type error;
        # `check` keeps them numbers.
        kind = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
                str: ParameterType.PARAMETER_STRING}.get(type(self.default))
        return ParameterDescriptor(
            name=self.name, description=self.description, read_only=self.read_only,
            type=kind or ParameterType.PARAMETER_NOT_SET, dynamic_typing=kind is None,
            additional_constraints=CONSTRAINTS.get(
                self.check, getattr(self.check, "constraint", "")))


NODE_PARAMETERS = [
    ParameterSpec("joint_state_timeout", 1.0, "joint_states older than this [s] count as "
                  "stale (0: never)", non_negative),
    ParameterSpec("target_max_age", 0.5, "target_pose messages older than this [s] by "
                  "their header stamp are dropped", positive),
    ParameterSpec("max_request_timeout", 10.0, "largest SolveIK timeout [s] a request may "
                  "ask for", positive),
    ParameterSpec("robot_description", "", "URDF text, used when kinematics is 'urdf'; a "
                  "change reloads the robot", text),
    ParameterSpec("robot_description_semantic", "", "SRDF text: its disable_collisions "
                  "pairs are not checked (also read from the robot_description_semantic "
                  "topic)", text),
    ParameterSpec("teleop.approximate", False, "follow a target_pose without an exact "
                  "solution when the best effort is within teleop.approximate_max_error",
                  boolean),
    ParameterSpec("teleop.approximate_max_error", 0.01, "largest position error [m] (and "
                  "orientation error [rad]) an approximate teleop goal may have", positive),
    ParameterSpec("teleop.prediction", True, "follow the stream of targets along the "
                  "curve through their solutions, behind it by the lag that lets the next "
                  "target take over before the command must stop on the latest; false: "
                  "every target's motion stops on it", boolean),
    # -- load: the solve_ik service's queue (docs/node.md: the service queue) --
    ParameterSpec("service.qos_depth", 50, "depth of the solve_ik request queue in DDS "
                  "(reliable, keep last; ROS's default is 10): requests beyond it while the "
                  "node cannot take them off (a stall of the process) are lost in DDS, "
                  "unseen by the node; 50 covers a 50 ms stall at 1,000 req/s, and a deeper "
                  "queue loses fewer but lets them wait longer under overload",
                  count_up_to(100_000), read_only=True),
    ParameterSpec("service.take_thread", False, "take solve_ik and compute_ik requests "
                  "off DDS on a thread of their own as soon as they arrive, also while the "
                  "executor is busy (false: the executor takes them, up to 64 per wake-up, "
                  "which lost fewer in floods on a loaded machine)", boolean, read_only=True),
    ParameterSpec("service.workers", 1, "threads that solve SolveIK requests, each with "
                  "its own solver", count_up_to(64), read_only=True),
    ParameterSpec("service.queue_size", 8, "requests that may wait for a worker; one "
                  "more is answered TIMED_OUT (busy) at once", count_up_to(100_000)),
    ParameterSpec("service.max_queue_wait", 0.02, "a request that has waited this long "
                  "[s] for a worker is answered TIMED_OUT (busy)", positive),
    # -- input bounds (docs/node.md: Error codes) --
    ParameterSpec("limits.max_frame_id_length", 256, "longest header.frame_id accepted; "
                  "a longer one is answered FRAME_TRANSFORM_FAILURE", count_up_to(1_000_000)),
    ParameterSpec("limits.max_joint_state_length", 256, "most entries in any array of a "
                  "seed or a joint_states message; a longer seed is answered "
                  "INVALID_ROBOT_STATE, a longer joint_states message is ignored",
                  count_up_to(1_000_000)),
]

# tf lookups, MoveIt's services, /diagnostics and RViz markers (docs/node.md)
INTERFACE_PARAMETERS = [
    ParameterSpec("moveit.enabled", True, "serve MoveIt's compute_ik and compute_fk "
                  "(moveit_msgs; docs/moveit.md)", boolean, read_only=True),
    ParameterSpec("moveit.group_name", "", "the group_name compute_ik answers to (empty: "
                  "the robot's name, robot_name); any other is INVALID_GROUP_NAME", text),
    ParameterSpec("tf.enabled", True, "look target frames up in the tf tree (/tf and "
                  "/tf_static; tf2_ros when it is installed)", boolean, read_only=True),
    ParameterSpec("tf.cache_time", 10.0, "how long [s] transforms are kept for lookups "
                  "at past stamps", positive, read_only=True),
    ParameterSpec("tf.transform_tolerance", 0.1, "a target stamped up to this [s] outside "
                  "the buffered transforms uses the nearest one", non_negative),
    ParameterSpec("diagnostics.period", 1.0, "period [s] of the statuses on /diagnostics",
                  positive, read_only=True),
    ParameterSpec("diagnostics.hardware_id", "", "hardware_id of the statuses (empty: "
                  "the robot's name)", text),
    ParameterSpec("diagnostics.failure_ratio_warn", 0.5, "IK solver WARN when this "
                  "fraction of a period's requests fails", fraction),
    ParameterSpec("diagnostics.teleop_lag_warn", 0.05, "teleop WARN above this lag [s] "
                  "from target to published trajectory", positive),
    ParameterSpec("diagnostics.teleop_lag_error", 0.25, "teleop ERROR above this lag [s]",
                  positive),
    ParameterSpec("markers.enabled", False, "publish RViz markers of each answer on "
                  "~/markers", boolean),
    ParameterSpec("markers.scale", 0.1, "length [m] of the marker arrows", positive),
]

_TRAJECTORY_TEXT = {
    "sample_period": ("trajectory sample period [s]", period),
    "velocity_scaling": ("fraction of max_velocity to use", fraction),
    "acceleration_scaling": ("fraction of max_acceleration to use", fraction),
    "jerk_scaling": ("fraction of max_jerk to use", fraction),
    "points": ("joint motions as Ruckig's phase boundaries (exact, few points) or sampled "
               "every sample_period", points),
    "replan_lead": ("a new motion takes over this long [s] after it is planned; cover the "
                    "transport and one controller tick", positive),
    "max_replan_lead": ("above replan_lead: the lead grows to cover the delays measured "
                        "(p95 of stamp to publish plus the largest recent joint_states "
                        "stamp to receipt) plus a controller tick, up to this [s]; 0: a "
                        "fixed lead",
                        non_negative),
    "state_tolerance": ("plan from the end of the last motion while joint_states are this "
                        "close to it [rad or m], else from joint_states", positive),
    "cartesian": ("true: move the tip along a straight line (lerp + slerp)", boolean),
    "cartesian_step": ("largest translation between Cartesian waypoints [m]", positive),
    "cartesian_angle_step": ("largest rotation between Cartesian waypoints [rad]", positive),
    "cartesian_max_waypoints": ("refuse straight lines needing more waypoints",
                                count_up_to(100_000)),
    "max_joint_jump": ("largest joint change between Cartesian waypoints [rad or m]; a "
                       "bigger one is a branch jump and is refused", positive),
}
TRAJECTORY_PARAMETERS = [
    ParameterSpec(f"trajectory.{f.name}", f.default, *_TRAJECTORY_TEXT[f.name])
    for f in fields(PlanningSettings)]

_SOLVER_TEXT = {
    "tolerance": "position [m] and orientation [rad] error bound",
    "timeout": "wall-clock budget of a solve [s], restarts included",
    "epsilon": "eq. 41 threshold on G (default tolerance^2)",
    "residual": "orientation residual: rotvec (default) | xyz (eq. 7) | euler (eq. 5) | "
                "ypr (eq. 6)",
    "jacobian": "analytic (Appendix I) | numeric | broyden (eqs. 12-14)",
    "jacobian_refresh": "Broyden: recompute the true Jacobian every m iterations",
    "step_rule": "trust_region (Steps 3-6) | line_search (eqs. 27-30) | "
                 "levenberg_marquardt (Appendix II)",
    "inverse": "auto | generalized (Case 1, eqs. 15-17) | partitioned (Case 2, eqs. 18-26)",
    "objective": "M1 | M2 | M3 | paper (eqs. 45-48)",
    "limit_strategy": "shrink (Step 6) | clamp",
    "mode": "speed | distance | objective",
    "position_only": "ignore the orientation",
    "weights": "per-axis weights of r (x, y, z, rx, ry, rz)",
    "tolerances": "per-axis bounds on |r_i| in the end-effector frame",
    "dstep": "smallest trust radius DSTEP (eq. 40)",
    "dmax": "largest trust radius DMAX",
    "beta": "trust radius / lambda reduction factor (eq. 40)",
    "xi": "local-minimum test factor (eq. 34)",
    "nu0": "Levenberg-Marquardt nu(0) (Appendix II)",
    "nu_factor": "Levenberg-Marquardt nu growth factor (Appendix II)",
    "max_iterations": "iterations per attempt",
    "stall_window": "an attempt that has not halved G in this many iterations stops",
    "restarts": "restarts within the timeout",
    "restart_seeds": "table (the sampled poses nearest the target first) | random",
    "max_restarts": "restart limit (-1: as many as the timeout allows)",
    "random_seed": "seed of the restarts' random numbers",
    "seed_limit_tolerance": "seeds this close outside a limit are clipped",
    "avoid_collisions": "answer only solutions free of self- and world collision (the "
                        "robot's collision geometry; a robot without any solves unchecked, "
                        "with one warning)",
}
# The node's defaults where they differ from the core's: a node answers collision-free
# (MoveIt's compute_ik with avoid_collisions), the Python API leaves it to the caller.
_NODE_SOLVER_DEFAULTS = {"avoid_collisions": True}
# Settings with a None default are declared only when the file sets them: a ROS
# parameter has no null. `history` is a debugging aid of the core, not a node setting.
SOLVER_PARAMETERS = [
    ParameterSpec(f"solver.{f.name}", _NODE_SOLVER_DEFAULTS.get(f.name, f.default),
                  _SOLVER_TEXT.get(f.name, "solver setting (docs/solver.md: Options)"), anything)
    for f in fields(Settings) if f.default is not None and f.name != "history"]

SPECS = {s.name: s for s in NODE_PARAMETERS + INTERFACE_PARAMETERS + TRAJECTORY_PARAMETERS
         + SOLVER_PARAMETERS}
RUNTIME = {"use_sim_time"}   # rclpy's own, changeable


def robot_model_descriptor(name: str) -> ParameterDescriptor:
    return ParameterDescriptor(name=name, read_only=True, dynamic_typing=True,
                               description="robot model, read at start-up")


def check_update(name: str, value: Any) -> str | None:
    """Why a runtime change of ``name`` to ``value`` is refused, or None if it may be
    applied. Solver settings are further checked by building a Solver with them."""
    spec = SPECS.get(name)
    if spec is not None:
        error = spec.check(value)
        return f"{name}: {error}" if error else None
    if name.startswith("solver."):
        key = name[len("solver."):]
        return None if key in SETTING_NAMES else (
            f"{name}: unknown solver option; known: {', '.join(sorted(SETTING_NAMES))}")
    if name.startswith("trajectory."):
        return (f"{name}: unknown trajectory setting; known: "
                f"{', '.join(s.name for s in TRAJECTORY_PARAMETERS)}")
    if name in RUNTIME:
        return None
    return f"{name} is read at start-up (robot model); restart the node to change it"


def plain(value: Any) -> Any:
    """ROS parameter values as the core expects them (lists, not array.array)."""
    if isinstance(value, (tuple,)) or type(value).__name__ == "array":
        return list(value)
    return value


def solver_options(values: dict) -> dict:
    """The ``solver.*`` values as Solver options (lists as tuples, so they hash)."""
    return {k[len("solver."):]: (tuple(v) if isinstance(v, list) else v)
            for k, v in values.items()
            if k.startswith("solver.") and k[len("solver."):] in SETTING_NAMES}


def _cell(value: Any) -> str:
    if isinstance(value, bool):
        return "`true`" if value else "`false`"
    if isinstance(value, str):
        return f'`"{value}"`' if value == "" else f"`{value}`"
    if isinstance(value, (list, tuple)):
        return "`[" + ", ".join(str(v) for v in value) + "]`"
    return f"`{value:g}`" if isinstance(value, float) else f"`{value}`"


def markdown_table() -> str:
    """docs/node.md's parameter table, one row per declared parameter of this table
    (``python -m ros2_residual_ik.ros.parameters`` prints it)."""
    rows = ["| parameter | default | allowed | changeable at runtime | description |",
            "|---|---|---|---|---|"]
    for spec in NODE_PARAMETERS + INTERFACE_PARAMETERS + TRAJECTORY_PARAMETERS + \
            SOLVER_PARAMETERS:
        allowed = CONSTRAINTS.get(spec.check, "") or getattr(spec.check, "constraint", "") \
            or ("checked by the solver" if spec.name.startswith("solver.") else "")
        allowed = allowed.replace(" | ", " or ")
        rows.append(f"| `{spec.name}` | {_cell(spec.default)} | {allowed} | "
                    f"{'no (start-up)' if spec.read_only else 'yes'} | "
                    f"{spec.description.replace('|', '/')} |")
    return "\n".join(rows)


if __name__ == "__main__":
    print(markdown_table())
