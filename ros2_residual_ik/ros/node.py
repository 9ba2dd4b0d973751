"""The ``residual_ik`` node: inverse kinematics as a ROS 2 service and a teleop topic.

    ros2 run ros2_residual_ik residual_ik_node --ros-args --params-file config/seed_7dof.yaml
    python -m ros2_residual_ik.ros.node --ros-args --params-file config/seed_7dof.yaml

Interfaces (names relative to the node's namespace):
  service    solve_ik          ros2_residual_ik_interfaces/srv/SolveIK
  subscribes joint_states      sensor_msgs/JointState (merged by name, extra joints ignored)
  subscribes target_pose       geometry_msgs/PoseStamped (teleop: latest target wins)
  subscribes robot_description std_msgs/String, transient local (only for a URDF robot
                               without urdf_path / robot_description parameter)
  publishes  joint_trajectory  trajectory_msgs/JointTrajectory (for joint_trajectory_controller)
  publishes  ~/stats           std_msgs/String, JSON counters once a second
  publishes  /diagnostics      diagnostic_msgs/DiagnosticArray, the node's health
  publishes  ~/markers         visualization_msgs/MarkerArray (markers.enabled)
  subscribes /tf, /tf_static   tf2_msgs/TFMessage (tf.enabled; tf2_ros when installed)

Every SUCCESS, answered or published, first passes ``guard.check_answer``: FK of the joints
against the request's own pose, built independently of the solver's input path.

The node is glue: parameters come from ``parameters``, message conversions from
``conversions``, IK from ``Solver``, motion from ``plan_motion``, target frames from
``tf`` (the core's FrameBuffer), health from ``diagnostics`` and RViz markers from
``markers``.
"""
from __future__ import annotations

import json
import math
import os
import signal
import sys
import threading
import time
import warnings
from collections import deque
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from ..model.config import config_dirs, robot_from_parameters
from ..errors import ConfigError, IKError, InvalidOptionError, InvalidSeedError
from ..model.frames import FrameTransformError
from ..oracle import pose_errors
from ..model.urdf import URDFWarning
from ..motion.planning import CommandTimeline, plan_motion
from ..model.robot import Robot
from ..ik.solver import MODES, Solver, check_seed
from ..motion.trajectory import MotionState
from . import diagnostics, parameters
from .codes import CODE_NAMES, Codes, RequestError, SolveIK, request_error
from .conversions import (fixed_frames_from_parameters, joint_state_size_error,
                          joint_trajectory, matrix_from_pose, seed_from_joint_state, shorten,
                          stamp_seconds)
from .guard import AnswerRejected, check_answer, guard_frames
from .markers import answer_markers
from .service_queue import Job, ServiceQueue
from .tf import create_transforms

NODE_NAME = "residual_ik"
# Requests the executor takes off the DDS queue in one go (the others wait for the next).
TAKE_BURST = 64


def start_state(robot: Robot, q: np.ndarray, tolerance: float) -> np.ndarray:
    """The start of a solve and of its motion: the seed or joint state with each limited
    joint clipped into its limits when it is at most ``tolerance`` outside (encoder noise,
    as the solver treats a seed); further out raises InvalidSeedError. Continuous joints
    are left as they are, so that the motion starts where the joint is."""
    check_seed(robot, q, tolerance)
    return np.where(robot.limited, np.clip(q, robot.lower, robot.upper), q)


class JointStateCache:
    """The latest position (and velocity, when given) of every configured joint, merged
    from (possibly partial) JointState messages, with the time each joint was last heard
    of."""

    def __init__(self, joint_names):
        self.names = list(joint_names)
        self.index = {name: i for i, name in enumerate(self.names)}
        self.q = np.full(len(self.names), np.nan)
        self.dq = np.zeros(len(self.names))
        self.stamp = np.full(len(self.names), -np.inf)
        self.lock = threading.Lock()

    def reset(self) -> None:
        """Forget every joint's time (the clock changed): nothing is fresh until heard."""
        with self.lock:
            self.stamp[:] = -np.inf

    def update(self, names, positions, now, velocities=()) -> int:
        """Merge one message; the number of configured joints it carried, -1 if bad."""
        if len(names) != len(positions):
            return -1
        with_velocity = len(velocities) == len(names)
        hit = 0
        with self.lock:
            for k, (name, value) in enumerate(zip(names, positions)):
                i = self.index.get(name)
                if i is not None and math.isfinite(value):
                    self.q[i] = value
                    v = velocities[k] if with_velocity else 0.0
                    self.dq[i] = v if math.isfinite(v) else 0.0
                    self.stamp[i] = now
                    hit += 1
        return hit

    def snapshot(self, now):
        """(q, age of the oldest joint [s], names never received)."""
        q, _, age, missing = self.snapshot_with_velocity(now)
        return q, age, missing

    def snapshot_with_velocity(self, now):
        """(q, dq, age of the oldest joint [s], names never received)."""
        with self.lock:
            q, dq = self.q.copy(), self.dq.copy()
            oldest = float(np.min(self.stamp))
            missing = [self.names[i] for i in np.flatnonzero(~np.isfinite(self.stamp))]
        return q, dq, (now - oldest if not missing else math.inf), missing


class ResidualIKNode(Node):
    """Solves SolveIK requests and teleop targets with the residual-based IK core."""

    MANAGED = False     # ManagedResidualIKNode: configured and activated by a manager

    def __init__(self, config_dirs=(), **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        self._config_dirs = [Path(d) for d in config_dirs] + [
            Path(d) for d in _params_file_dirs(node_kwargs.get("cli_args") or [])]
        values = self._declare_parameters()
        for spec in (parameters.NODE_PARAMETERS + parameters.INTERFACE_PARAMETERS
                     + parameters.TRAJECTORY_PARAMETERS):
            error = spec.check(values[spec.name])
            if error:
                raise ConfigError(error, spec.name)
        self._values = values
        self._planning = parameters.planning_settings(values)
        self._solve_lock = threading.Lock()     # one solve at a time; guards the swap below
        self._solver: Solver | None = None
        self._state: JointStateCache | None = None
        self._stats = dict.fromkeys(("service_calls", "service_answered", "service_succeeded",
                                     "service_busy", "service_late",
                                     "service_in_node_max_ms", "guard_rejections",
                                     "targets_received", "targets_solved",
                                     "targets_superseded", "targets_stale", "targets_failed",
                                     "targets_unreachable", "targets_branch_jump",
                                     "targets_approximate", "trajectories_published",
                                     "joint_states_refused"), 0)
        self._stats_lock = threading.Lock()
        self._timeline = CommandTimeline()   # what the controller was last sent
        self.last_target_lag = None     # receive -> publish of the last teleop target [s]
        self._fixed_frames: dict = {}
        self._guard_frames: dict = {}   # the guard's own copy, built by the oracle
        self._configured = False
        self._transforms = None         # tf lookups (tf.enabled), made by _configure
        self._inputs: list = []         # what _configure creates, _cleanup destroys
        self._outputs: list = []        # what _activate creates, _deactivate destroys
        self._state_group = MutuallyExclusiveCallbackGroup()
        # The service callback only files a request; the workers solve and answer it.
        self._service_group = MutuallyExclusiveCallbackGroup()
        self._service = None
        self._service_queue = ServiceQueue(
            values["service.workers"], values["service.queue_size"],
            values["service.max_queue_wait"], self._serve_job, self._shed_job,
            name="residual_ik_service")
        self._worker_solvers = threading.local()   # each service worker's own Solver
        self._deferred = {}             # id(response) -> request, until its header is known
        self._in_service = 0            # solve_ik requests taken and not yet answered
        self._in_service_lock = threading.Lock()
        self._send_lock = threading.Lock()
        self._last_state_msg = None     # clock time [s] of the last joint_states message
        self._state_was_stale = False
        self.add_on_set_parameters_callback(self._on_set_parameters)
        # Health on /diagnostics, as diagnostic_updater publishes it; the answers of each
        # period are kept for it (error code, solve time).
        self._answers = deque(maxlen=100_000)
        self._answers_lock = threading.Lock()
        self._diagnostics = diagnostics.Reporter(self.get_fully_qualified_name())
        self._diagnostics_time = time.monotonic()
        self._outcome = None            # (target PoseStamped, q or None, code), not drawn
        # Teleop targets are solved on a worker thread of their own: the subscription only
        # files the latest target and wakes it, so a slow solve never holds up callbacks.
        self._pending = None            # (PoseStamped, receive time) of the latest target
        self._wake = threading.Condition()
        self._stopping = False
        self._worker = threading.Thread(target=self._teleop_work, name="residual_ik_teleop",
                                        daemon=True)     # started by the first _activate
        if not self.MANAGED:            # a managed node waits for configure and activate
            self._configure()
            self._activate()

    # -- phases (a managed node's lifecycle transitions; a plain node runs both at once) ---
    def _configure(self) -> None:
        """Load the robot and the solver (warmed up), open the inputs (joint_states,
        robot_description for a URDF robot without one, tf) and the publishers. Raises
        ConfigError."""
        values = self._values
        if values.get("kinematics") is None and values.get("robot_description"):
            values["kinematics"] = "urdf"
        is_urdf = values.get("kinematics") == "urdf"
        if not (is_urdf and not values.get("robot_description")
                and not values.get("urdf_path")):
            self._set_solver(self._build_solver(values))
        self._fixed_frames = fixed_frames_from_parameters(
            values.get("fixed_frames.names", []), values.get("fixed_frames.poses", []))
        self._guard_frames = guard_frames(values.get("fixed_frames.names", []),
                                          values.get("fixed_frames.poses", []))
        group = self._state_group
        self._inputs.append(self.create_subscription(
            JointState, "joint_states", self._on_joint_state, qos_profile_sensor_data,
            callback_group=group))
        if is_urdf:
            latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                                 reliability=ReliabilityPolicy.RELIABLE)
            self._inputs.append(self.create_subscription(
                String, "robot_description", self._on_robot_description, latched,
                callback_group=group))
        # Publishers live from configure to cleanup; while inactive nothing publishes.
        self._trajectory_pub = self.create_publisher(JointTrajectory, "joint_trajectory", 10)
        self._stats_pub = self.create_publisher(String, "~/stats", 10)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._markers_pub = self.create_publisher(MarkerArray, "~/markers", 10)
        self._inputs += [self._trajectory_pub, self._stats_pub, self._diagnostics_pub,
                         self._markers_pub]
        # Target frames: tf2_ros, or /tf + /tf_static into the core's FrameBuffer.
        if values["tf.enabled"]:
            self._transforms = create_transforms(self, values["tf.cache_time"], group)
        self._configured = True
        if self._solver is None:
            self.get_logger().info("waiting for the URDF on robot_description")

    def _activate(self) -> None:
        """Open the service and the teleop input, and start the periodic outputs."""
        if self._worker.ident is None:
            self._worker.start()
        group = self._state_group
        self._outputs += [
            self.create_timer(1.0, self._publish_stats, callback_group=group),
            self.create_timer(self._values["diagnostics.period"], self._publish_diagnostics,
                              callback_group=group),
            # RViz markers of the latest answer, drawn at most 20 times a second
            self.create_timer(0.05, self._publish_markers, callback_group=group),
            self.create_subscription(
                PoseStamped, "target_pose", self._on_target,
                QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT),
                callback_group=MutuallyExclusiveCallbackGroup()),
            self._create_service()]

    def _create_service(self):
        """solve_ik, with the queue depth of service.qos_depth. Every rclpy executor
        answers a request by calling the service's send_response with the request's header
        once the callback has returned; taking that call over gives the header, so that a
        worker answers the request itself when its solve is done, and the executor never
        waits on a solve."""
        self._service = self.create_service(
            SolveIK, "solve_ik", self._on_solve, callback_group=self._service_group,
            qos_profile=QoSProfile(depth=self._values["service.qos_depth"],
                                   history=HistoryPolicy.KEEP_LAST,
                                   reliability=ReliabilityPolicy.RELIABLE))
        self._send_response = self._service.send_response
        self._service.send_response = self._on_send_response
        return self._service

    def _deactivate(self) -> None:
        """Close what _activate opened and drop a pending teleop target; the robot, the
        solver and the joint state stay."""
        # the requests taken are answered before the service goes
        self._service_queue.shed_waiting("inactive")
        self._service_queue.wait_idle(self._values["max_request_timeout"] + 0.5)
        with self._solve_lock:          # a solve in flight publishes first
            for entity in self._outputs:
                self._destroy(entity)
            self._service = None
            self._outputs.clear()
            with self._wake:
                self._pending = None
            self._timeline.clear()

    def _cleanup(self) -> None:
        """Back to unconfigured: close the inputs and drop the robot and the state."""
        self._deactivate()
        with self._solve_lock:
            for entity in self._inputs:
                self._destroy(entity)
            self._inputs.clear()
            if self._transforms is not None:
                self._transforms.close()
                self._transforms = None
            self._solver, self._state = None, None
            self._configured = False

    def _destroy(self, entity) -> None:
        kind = type(entity).__name__
        {"Publisher": self.destroy_publisher, "Subscription": self.destroy_subscription,
         "Service": self.destroy_service, "Timer": self.destroy_timer}[kind](entity)

    @property
    def _robot(self) -> Robot | None:
        return self._solver.robot if self._solver is not None else None

    # -- configuration --------------------------------------------------------------------
    def _declare_parameters(self) -> dict:
        """Declare the table's parameters and the file's robot-model ones; their values."""
        for spec in parameters.SPECS.values():
            self.declare_parameter(spec.name, spec.default, spec.descriptor())
        for name, p in self._parameter_overrides.items():
            if not self.has_parameter(name):
                descriptor = (parameters.SPECS[name].descriptor() if name in parameters.SPECS
                              else parameters.robot_model_descriptor(name))
                if name.startswith("solver."):
                    descriptor.read_only = False
                self.declare_parameter(name, p.value, descriptor)
        names = self.list_parameters([], 0).names
        return {p.name: parameters.plain(p.value) for p in self.get_parameters(names)
                if p.value is not None}

    def _build_solver(self, values: dict) -> Solver:
        """The robot of ``values`` and a Solver with its ``solver.*`` settings, validated."""
        base_dir = "."
        rel = values.get("urdf_path")
        if rel and not os.path.isabs(rel):
            for d in self._config_dirs + [Path.cwd()] + config_dirs():
                if (d / rel).exists():
                    base_dir = str(d)
                    break
        # what a URDF lacks but IK does not need (a velocity of 0, no effort) is a warning
        # in the node's log, where ROS users look, not on stderr
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", URDFWarning)
            robot = robot_from_parameters(values, base_dir)
        for w in caught:
            if issubclass(w.category, URDFWarning):
                self.get_logger().warning(f"robot model: {w.message}")
            else:
                warnings.showwarning(w.message, w.category, w.filename, w.lineno)
        try:
            return Solver(robot, **parameters.solver_options(values))
        except (InvalidOptionError, TypeError) as exc:
            raise ConfigError(f"bad solver option: {exc}", "solver") from None

    def _set_solver(self, solver: Solver) -> None:
        # Load (or, on a machine's first run, compile) the solver kernels before serving,
        # so that the first request is not answered with a timeout.
        robot = solver.robot
        t0 = time.monotonic()
        self.get_logger().info(f"loading the solver kernels for {robot.name} "
                               "(the first run on a machine compiles them, about a minute)")
        solver.warmup()
        self.get_logger().info(f"solver ready in {time.monotonic() - t0:.1f} s")
        if self._robot is None or self._robot.joint_names != robot.joint_names:
            self._state = JointStateCache(robot.joint_names)
        self._timeline.clear()
        self._solver = solver
        self.get_logger().info(f"robot {robot.name}: {robot.n} joints {robot.joint_names}, "
                               f"{robot.base_frame} -> {robot.tip_frame}")

    def _on_robot_description(self, msg: String) -> None:
        values = dict(self._values, kinematics="urdf", robot_description=msg.data)
        try:
            solver = self._build_solver(values)
        except ConfigError as exc:
            self.get_logger().error(f"robot_description refused: {exc}")
            return
        with self._solve_lock:
            self._set_solver(solver)

    def _on_set_parameters(self, changes) -> SetParametersResult:
        values = dict(self._values)
        for p in changes:
            value = parameters.plain(p.value)
            error = parameters.check_update(p.name, value)
            if error:
                return SetParametersResult(successful=False, reason=error)
            values[p.name] = value
        self._service_queue.capacity = values["service.queue_size"]
        self._service_queue.max_wait = values["service.max_queue_wait"]
        if any(p.name == "use_sim_time" for p in changes) and self._state is not None:
            # joint times were taken on the other clock: none is fresh until heard again
            self._state.reset()
            self._last_state_msg = None
        if not self._configured:        # a managed node checks them when configured
            self._values = values
            self._planning = parameters.planning_settings(values)
            return SetParametersResult(successful=True)
        # A new Solver is the validation of the solver settings (and of a new URDF).
        try:
            if values.get("robot_description") != self._values.get("robot_description"):
                solver = self._build_solver(dict(values, kinematics="urdf"))
            elif self._solver is None:
                return SetParametersResult(successful=False,
                                           reason="no robot model yet to check the settings on")
            else:
                solver = Solver(self._solver.robot, **parameters.solver_options(values))
        except (ConfigError, InvalidOptionError, TypeError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=f"solver: {exc}")
        with self._solve_lock:
            self._values = values
            self._planning = parameters.planning_settings(values)
            if solver.robot is not self._robot:
                self._set_solver(solver)
            else:
                self._solver = solver
        return SetParametersResult(successful=True)

    # -- inputs ---------------------------------------------------------------------------
    def _now_seconds(self) -> float:
        """Seconds on the node's clock: simulated time (/clock) with use_sim_time, else
        monotonic time (immune to wall-clock steps). Joint-state staleness and target
        ages are measured on it."""
        clock = self.get_clock()
        if clock.ros_time_is_active:
            return clock.now().nanoseconds * 1e-9
        return time.monotonic()

    def _on_joint_state(self, msg: JointState) -> None:
        state = self._state
        if state is None:
            return
        too_long = joint_state_size_error(msg, self._values["limits.max_joint_state_length"])
        if too_long:
            self._count("joint_states_refused")
            self.get_logger().warning(f"joint_states message ignored: {too_long}",
                                      throttle_duration_sec=5.0)
            return
        now = self._now_seconds()
        if state.update(msg.name, msg.position, now, msg.velocity) < 0:
            self._count("joint_states_refused")
            self.get_logger().warning(
                f"joint_states message with {len(msg.name)} names and {len(msg.position)} "
                "positions ignored", throttle_duration_sec=5.0)
            return
        if self._state_was_stale:
            self._state_was_stale = False
            gap = "" if self._last_state_msg is None else \
                f" after {now - self._last_state_msg:.3f} s without"
            self.get_logger().info(f"joint_states are back{gap}; teleop resumes")
        self._last_state_msg = now

    def _watch_state(self) -> None:
        """Warn once when joint_states stop arriving for longer than joint_state_timeout
        (teleop then stops following targets until they are back)."""
        limit = self._values["joint_state_timeout"]
        last = self._last_state_msg
        if self._state_was_stale or limit <= 0 or last is None:
            return
        silent = self._now_seconds() - last
        if silent > limit:
            self._state_was_stale = True
            self.get_logger().warning(
                f"joint_states stale: no message for {silent:.3f} s (joint_state_timeout "
                f"{limit:g} s); teleop targets are not followed, and solve_ik needs a seed, "
                "until joint_states are back")

    def _current_state(self) -> np.ndarray:
        return self._measured_state().position

    def _measured_state(self) -> MotionState:
        q, dq, age, missing = self._state.snapshot_with_velocity(self._now_seconds())
        if missing:
            raise RequestError(Codes.INVALID_ROBOT_STATE,
                               f"no joint state yet for {missing} on joint_states; "
                               "publish joint_states or send a seed")
        limit = self._values["joint_state_timeout"]
        if limit > 0 and age > limit:
            raise RequestError(Codes.INVALID_ROBOT_STATE,
                               f"joint state is stale: {age:.3f} s old (joint_state_timeout "
                               f"{limit:g} s); publish joint_states or send a seed")
        solver = self._solver
        if solver is not None and solver.robot.n == q.size:
            try:   # encoder noise just outside a limit is clipped, as for a seed
                q = start_state(solver.robot, q, solver.settings.seed_limit_tolerance)
            except InvalidSeedError as exc:
                raise RequestError(Codes.INVALID_ROBOT_STATE,
                                   "joint_states: " + str(exc).replace("seed ", "joint state ",
                                                                       1)) from None
        return MotionState(q, dq, np.zeros_like(q))

    def _target(self, robot: Robot, msg: PoseStamped) -> tuple[np.ndarray, str]:
        """The target as a 4x4 in the base frame, and a note about its normalisation."""
        T, note, _ = self._target_in_base(robot, msg)
        return T, note

    def _target_in_base(self, robot: Robot,
                        msg: PoseStamped) -> tuple[np.ndarray, str, np.ndarray]:
        """(the target as a 4x4 in the base frame, a note about its normalisation, the
        pose of its frame in the base frame)."""
        self._check_frame_id(msg.header.frame_id)
        T, note = matrix_from_pose(msg.pose)
        base_from_frame = self._frame_pose(robot, msg)
        return base_from_frame @ T, note, base_from_frame

    def _frame_pose(self, robot: Robot, msg: PoseStamped) -> np.ndarray:
        """The pose in the base frame of the frame ``msg`` is given in."""
        frame = msg.header.frame_id.lstrip("/")
        if frame in ("", robot.base_frame):
            return np.eye(4)
        if frame in self._fixed_frames:
            return self._fixed_frames[frame]
        if self._transforms is None:
            known = [robot.base_frame] + sorted(self._fixed_frames)
            raise RequestError(Codes.FRAME_TRANSFORM_FAILURE,
                               f"target frame {shorten(frame)} is not the base frame or a "
                               f"fixed frame ({known}), and tf lookups are off (tf.enabled)")
        # The header stamp selects the time of the transform; 0 means the latest.
        try:
            return self._transforms.lookup(
                robot.base_frame, frame, stamp_seconds(msg.header.stamp),
                self._values["tf.transform_tolerance"])
        except FrameTransformError as exc:
            raise RequestError(Codes.FRAME_TRANSFORM_FAILURE, f"target frame "
                               f"{shorten(frame)}: {exc}") from None

    def _check_frame_id(self, frame_id: str) -> None:
        limit = self._values["limits.max_frame_id_length"]
        if len(frame_id) > limit:
            raise RequestError(Codes.FRAME_TRANSFORM_FAILURE,
                               f"target frame_id of {len(frame_id)} characters; at most "
                               f"{limit} (limits.max_frame_id_length)")

    # -- the last guard -------------------------------------------------------------------
    def _guard_frame(self, robot: Robot, msg: PoseStamped,
                     looked_up: np.ndarray | None) -> np.ndarray:
        """The pose in the base frame of the request's frame, for the guard: its own
        table for the base and the fixed frames; for a tf frame, the transform the request
        was solved with (tf is the source for those)."""
        frame = msg.header.frame_id.lstrip("/")
        if frame in ("", robot.base_frame):
            return np.eye(4)
        if frame in self._guard_frames:
            return self._guard_frames[frame]
        if looked_up is not None and frame not in self._fixed_frames:
            return looked_up
        raise AnswerRejected(f"frame {shorten(frame)} is unknown to the guard")

    def _verify(self, settings, robot: Robot, msg: PoseStamped, goal,
                frame_pose: np.ndarray | None, trajectory=None,
                bound: float | None = None) -> None:
        """The last check before a SUCCESS (answered or published), on both paths: the
        robot model is still the one solved for, and ``guard.check_answer`` holds for the
        request's own PoseStamped (within ``bound`` instead of the solver's tolerance for
        an approximate teleop goal). A mismatch is logged and raised as FAILURE."""
        if self._robot is not robot:
            raise RequestError(Codes.INVALID_ROBOT_STATE,
                               "the robot model was replaced while this request was being "
                               "solved (robot_description re-published); nothing was "
                               "published; send the request again")
        try:
            check_answer(robot, settings, msg.pose, self._guard_frame(robot, msg, frame_pose),
                         goal, None if trajectory is None else trajectory.positions, bound,
                         None if trajectory is None else trajectory.velocities,
                         None if trajectory is None else trajectory.accelerations)
        except AnswerRejected as exc:
            self._count("guard_rejections")
            self.get_logger().error(f"internal error caught by the last guard, answer "
                                    f"withheld: {exc}")
            raise RequestError(Codes.FAILURE, f"internal error: {exc}") from None

    # -- output ---------------------------------------------------------------------------
    def _now(self) -> int:
        """The node's clock [ns] (ROS time: follows /clock with use_sim_time)."""
        return self.get_clock().now().nanoseconds

    def _takeover(self, now: int) -> int:
        return now + int(round(self._planning.replan_lead * 1e9))

    def _reference_state(self, now: int, takeover: int,
                         seed: np.ndarray | None = None) -> MotionState:
        """Where the controller's command will be at ``takeover``: on the running
        trajectory, else at the end of the last one while joint_states agree with it,
        else the measured state (with its velocities when joint_states carry them), else
        a request's ``seed`` at rest."""
        if self._timeline.running(now):
            return self._timeline.state_at(takeover)
        try:
            measured = self._measured_state()
        except RequestError:
            if seed is None:
                raise
            return MotionState.at_rest(seed)
        end = self._timeline.state_at(takeover)
        if end is not None and np.max(np.abs(end.position - measured.position)) \
                <= self._planning.state_tolerance:
            return end
        return measured

    def _move(self, solver: Solver, target: np.ndarray, goal: np.ndarray, now: int,
              takeover: int, reference: MotionState, request_pose: PoseStamped,
              frame_pose: np.ndarray, bound: float | None = None, **options) -> tuple:
        """Plan from ``reference`` to ``goal`` and send it: the running trajectory until
        ``takeover``, then the new motion, stamped ``now``, once the last guard has passed
        it against ``request_pose`` (within ``bound`` for an approximate teleop goal, else
        the solver's tolerance). (plan, message)"""
        plan = plan_motion(solver, reference, target, self._planning, goal=goal, **options)
        traj = self._timeline.prefix(now, takeover, reference).then(plan.trajectory)
        self._verify(solver.with_options(**options).settings, solver.robot, request_pose,
                     plan.goal, frame_pose, traj, bound)
        msg = joint_trajectory(solver.robot.joint_names, traj, now)
        self._trajectory_pub.publish(msg)
        self._timeline.sent(now, traj)
        self._count("trajectories_published")
        return plan, msg

    def _count(self, key: str, k: int = 1) -> None:
        with self._stats_lock:
            self._stats[key] += k

    def stats(self) -> dict:
        with self._stats_lock:
            return dict(self._stats)

    def _publish_stats(self) -> None:
        self._watch_state()
        data = self.stats()
        if self.last_target_lag is not None:
            data["last_target_lag"] = self.last_target_lag
        self._stats_pub.publish(String(data=json.dumps(data)))

    # -- service --------------------------------------------------------------------------
    def _on_solve(self, request, response):
        """Take a request off the queue: it is handed to a service worker as soon as its
        header is known (``_on_send_response``), so the executor only files it."""
        self._count("service_calls")
        self._deferred[id(response)] = request
        return response

    def _on_send_response(self, response, header) -> None:
        """The executor's call to answer a request: queue it for a worker, which answers
        it, or answer it busy at once when the queue is full or the node stopping. Then
        take the requests already waiting in DDS too (up to TAKE_BURST), so that a burst
        costs the executor one wake-up, not one each."""
        request = self._deferred.pop(id(response), None)
        if request is None:          # not one of ours to defer
            self._reply(response, header)
            return
        self._file(request, response, header)
        for _ in range(TAKE_BURST):
            try:
                with self._service.handle:
                    request, header = self._service.handle.service_take_request(
                        SolveIK.Request)
            except Exception:        # the service is being destroyed
                return
            if header is None:
                return
            self._count("service_calls")
            self._file(request, SolveIK.Response(), header)

    def _file(self, request, response, header) -> None:
        with self._in_service_lock:
            self._in_service += 1
        job = Job((request, response, header))
        refused = self._service_queue.submit(job)
        if refused is not None:
            self._reply(self._busy(response, refused), header, job.arrival)

    def _reply(self, response, header, taken_at: float | None = None,
               budget: float = 0.0) -> None:
        """Send one answer; for a request taken at ``taken_at`` (monotonic), count it in
        the node's own latency figures (``service_late``: more than its ``budget`` + 50 ms
        from being taken off the DDS queue to being answered)."""
        try:
            with self._send_lock:
                self._send_response(response, header)
        except Exception as exc:  # the node is being destroyed: nobody to answer
            self.get_logger().warning(f"solve_ik answer not sent: {exc!r}")
        finally:
            if taken_at is not None:
                elapsed = time.monotonic() - taken_at
                with self._in_service_lock:
                    self._in_service -= 1
                with self._stats_lock:
                    self._stats["service_in_node_max_ms"] = max(
                        self._stats["service_in_node_max_ms"], round(elapsed * 1e3, 3))
                    if elapsed > budget + 0.05:
                        self._stats["service_late"] += 1

    def _serve_job(self, job: Job) -> None:
        request, response, header = job.payload
        response = self._serve(request, response)
        timeout = request.timeout if math.isfinite(request.timeout) else 0.0
        budget = timeout if timeout > 0 else \
            (self._solver.settings.timeout if self._solver is not None else 0.0)
        self._reply(response, header, job.arrival, min(budget, 1e3))
        self._answered(request.target, response)   # bookkeeping after the answer is out

    def _shed_job(self, job: Job, reason: str) -> None:
        request, response, header = job.payload
        self._reply(self._busy(response, reason), header, job.arrival)

    def _busy(self, response, reason: str):
        """A TIMED_OUT answer: the request was not solved."""
        queue = self._service_queue
        why = {"queue full": f"{queue.capacity} requests already waiting "
                             "(service.queue_size)",
               "waited": f"no free worker within {queue.max_wait * 1e3:g} ms "
                         "(service.max_queue_wait)",
               "shutdown": "the node is shutting down",
               "inactive": "the node is being deactivated"}[reason]
        response.success = False
        response.error_code = Codes.TIMED_OUT
        response.message = f"busy, not solved: {why}; send it again later"
        self._count("service_busy")
        self._count("service_answered")
        return response

    def _serve(self, request, response):
        t0 = time.perf_counter()
        try:
            try:
                self._answer(request, response)
            except IKError as exc:
                raise request_error(exc) from None
        except RequestError as exc:
            response.success = False
            response.error_code = exc.code
            response.message = str(exc)
        except Exception as exc:  # never take the node down over one request
            self.get_logger().error(f"solve_ik failed unexpectedly: {exc!r}")
            response.success = False
            response.error_code = Codes.FAILURE
            response.message = f"internal error: {exc!r}"
        if not response.success:
            response.trajectory = JointTrajectory()   # only a SUCCESS carries a motion
        if response.error_code == Codes.FAILURE:
            response.solution = JointState()          # nothing to use in an internal error
        response.solve_time = response.solve_time or (time.perf_counter() - t0)
        self._count("service_answered")
        if response.success:
            self._count("service_succeeded")
        return response

    def _worker_solver(self) -> Solver | None:
        """This service worker's own Solver with the node's current settings: each holds
        its own scratch arrays, so workers solve side by side."""
        base = self._solver
        local = self._worker_solvers
        if base is None:
            return None
        if getattr(local, "base", None) is not base:
            local.base, local.solver = base, Solver(base.robot, **base.options)
        return local.solver

    def _answer(self, request, response) -> None:
        solver = self._worker_solver()
        if solver is None:
            raise RequestError(Codes.FAILURE, "no robot model yet (waiting for "
                                              "robot_description)")
        robot = solver.robot
        values = self._values
        limit = values["max_request_timeout"]
        timeout = request.timeout
        if not math.isfinite(timeout) or timeout < 0 or timeout > limit:
            raise RequestError(Codes.INVALID_GOAL_CONSTRAINTS,
                               f"timeout {timeout!r} s is not in [0, {limit:g}] (0: default)")
        if request.mode and request.mode not in MODES:
            raise RequestError(Codes.INVALID_GOAL_CONSTRAINTS,
                               f"mode {shorten(request.mode)}; expected '' or one of "
                               f"{', '.join(MODES)}")
        options = {"mode": request.mode or None, "timeout": timeout or None,
                   "position_only": True if request.position_only else None}
        T, note, frame_pose = self._target_in_base(robot, request.target)
        too_long = joint_state_size_error(request.seed, values["limits.max_joint_state_length"])
        if too_long:
            raise RequestError(Codes.INVALID_ROBOT_STATE, f"seed too long: {too_long}")
        if len(request.seed.position) == 0 and len(request.seed.name) == 0:
            seed = self._current_state()
        else:
            seed = seed_from_joint_state(robot, request.seed)
        solver = solver.with_options(**options)
        seed = start_state(robot, seed, solver.settings.seed_limit_tolerance)
        result = solver.solve(T, seed)
        response.solution.header.stamp = self.get_clock().now().to_msg()
        response.solution.name = robot.joint_names
        response.solution.position = result.q.tolist()
        response.position_error = result.position_error
        response.orientation_error = result.orientation_error
        response.iterations = int(result.iterations)
        response.solve_time = result.elapsed
        if not result.success:
            raise RequestError(Codes.NO_IK_SOLUTION,
                               f"no IK solution ({result.status.value}): {result.message}; "
                               "the best effort is in solution")
        message = result.message + (f"; {note}" if note else "")
        if request.publish_trajectory:
            with self._solve_lock:
                now = self._now()
                takeover = self._takeover(now)
                plan, response.trajectory = self._move(
                    solver, T, result.q, now, takeover,
                    self._reference_state(now, takeover, seed), request.target, frame_pose,
                    **options)
            response.solution.position = plan.goal.tolist()
            message += f"; motion of {plan.trajectory.duration:.3f} s published"
        else:
            self._verify(solver.settings, robot, request.target, result.q, frame_pose)
        response.success = True
        response.error_code = Codes.SUCCESS
        response.message = message

    # -- teleop ---------------------------------------------------------------------------
    def _on_target(self, msg: PoseStamped) -> None:
        with self._wake:
            superseded = self._pending is not None
            self._pending = (msg, time.monotonic(), self._now_seconds())
            self._wake.notify()
        self._count("targets_received")
        if superseded:
            self._count("targets_superseded")
            self.get_logger().warning(
                "target_pose superseded by a newer one before it was solved (latest wins; "
                f"{self.stats()['targets_superseded']} so far)", throttle_duration_sec=5.0)

    def _take_target(self):
        """The latest target, waiting for one; None when the node is stopping."""
        with self._wake:
            while self._pending is None and not self._stopping:
                self._wake.wait(0.5)
            pending, self._pending = self._pending, None
        return None if self._stopping else pending

    def _teleop_work(self) -> None:
        """Solve the latest target (older ones were superseded) until the node stops."""
        while (pending := self._take_target()) is not None:
            msg, received, received_clock = pending
            limit = self._values["target_max_age"]
            age = self._now_seconds() - received_clock
            stamp = stamp_seconds(msg.header.stamp)
            if stamp is not None:
                age = max(age, self.get_clock().now().nanoseconds * 1e-9 - stamp)
            if age > limit:
                self._count("targets_stale")
                self.get_logger().warning(f"target_pose dropped: {age:.3f} s old "
                                          f"(target_max_age {limit:g} s)",
                                          throttle_duration_sec=1.0)
                continue
            try:
                try:
                    q, code = self._follow(msg, received)
                except IKError as exc:
                    raise request_error(exc) from None
                self._outcome = (msg, q, code)
            except RequestError as exc:
                self._outcome = (msg, None, exc.code)
                self._count("targets_failed")
                self.get_logger().warning(f"target_pose not followed: {exc}",
                                          throttle_duration_sec=1.0)
            except Exception as exc:
                self._count("targets_failed")
                self.get_logger().error(f"target_pose failed unexpectedly: {exc!r}",
                                        throttle_duration_sec=1.0)

    def _follow(self, msg: PoseStamped, received: float) -> tuple:
        """Move to a teleop target from the commanded state, blending into the running
        motion. A target without a solution keeps the last reachable goal; a solution on
        another branch (a jump above trajectory.max_joint_jump) is refused.
        (joints reached or tried, SolveIK code of the outcome)"""
        solver = self._solver
        if solver is None:
            raise RequestError(Codes.FAILURE, "no robot model yet")
        robot = solver.robot
        T, _, frame_pose = self._target_in_base(robot, msg)
        with self._solve_lock:
            now = self._now()
            self._measured_state()   # stale joint_states stop teleop, even mid-motion
            takeover = self._takeover(now)
            reference = self._reference_state(now, takeover)
            result = solver.solve(T, robot.wrap(reference.position))
            if not result.success and not self._approximate(result):
                self._count("targets_unreachable")
                self.get_logger().warning(
                    f"target_pose unreachable ({result.message}); keeping the last "
                    f"reachable goal", throttle_duration_sec=1.0)
                return result.q.tolist(), Codes.NO_IK_SOLUTION
            jump = np.abs(robot.joint_distance(reference.position, result.q))
            j = int(np.argmax(jump))
            if jump[j] > self._planning.max_joint_jump:
                self._count("targets_branch_jump")
                self.get_logger().warning(
                    f"target_pose refused: its solution moves {robot.joint_names[j]} by "
                    f"{jump[j]:.3g} (trajectory.max_joint_jump "
                    f"{self._planning.max_joint_jump:g}); another branch",
                    throttle_duration_sec=1.0)
                return result.q.tolist(), Codes.PLANNING_FAILED
            bound = None if result.success else self._values["teleop.approximate_max_error"]
            plan, _ = self._move(solver, T, result.q, now, takeover, reference, msg,
                                 frame_pose, bound)
        self.last_target_lag = time.monotonic() - received
        self._count("targets_solved")
        return plan.goal.tolist(), Codes.SUCCESS

    def _approximate(self, result) -> bool:
        bound = self._values["teleop.approximate_max_error"]
        ok = (self._values["teleop.approximate"] and result.position_error <= bound
              and result.orientation_error <= bound)
        if ok:
            self._count("targets_approximate")
        return ok

    # -- diagnostics and markers ----------------------------------------------------------
    def _answered(self, target: PoseStamped, response) -> None:
        with self._answers_lock:
            self._answers.append((int(response.error_code), float(response.solve_time)))
        q = list(response.solution.position) or None
        self._outcome = (target, q, int(response.error_code))

    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        with self._answers_lock:
            answers = list(self._answers)
            self._answers.clear()
        window = diagnostics.Window(now - self._diagnostics_time, answers)
        self._diagnostics_time = now
        robot = self._robot
        state = self._state
        if state is not None:
            _, age, missing = state.snapshot(now)
        else:
            age, missing = math.inf, []
        v = self._values
        thresholds = diagnostics.Thresholds(
            failure_ratio_warn=v["diagnostics.failure_ratio_warn"],
            teleop_lag_warn=v["diagnostics.teleop_lag_warn"],
            teleop_lag_error=v["diagnostics.teleop_lag_error"],
            joint_state_timeout=v["joint_state_timeout"])
        tf = self._transforms
        frames = {"tf": tf.backend if tf is not None else "off (tf.enabled false)",
                  "fixed frames": ", ".join(sorted(self._fixed_frames)),
                  "tf frames": len(tf.frames()) if tf is not None else 0,
                  "transform_tolerance [s]": v["tf.transform_tolerance"]}
        msg = self._diagnostics.report(
            stamp=self.get_clock().now().to_msg(),
            hardware_id=v["diagnostics.hardware_id"] or (robot.name if robot else ""),
            robot=robot, window=window, stats=self.stats(), joint_state=(age, missing),
            lag=self.last_target_lag, thresholds=thresholds, frames=frames)
        self._diagnostics_pub.publish(msg)

    def _publish_markers(self) -> None:
        outcome, self._outcome = self._outcome, None
        robot = self._robot
        if outcome is None or robot is None or not self._values["markers.enabled"]:
            return
        target_msg, q, code = outcome
        try:
            target, _ = self._target(robot, target_msg)
        except (RequestError, IKError):
            target = None
        reached = robot.fk(np.asarray(q, dtype=float)) \
            if q is not None and len(q) == robot.n else None
        label = CODE_NAMES.get(code, str(code))
        if target is not None and reached is not None:
            dp, dr = pose_errors(target, reached)
            label += f": {dp:.2g} m, {dr:.2g} rad"
        self._markers_pub.publish(answer_markers(
            robot.base_frame, self.get_clock().now().to_msg(), code, label, target, reached,
            self._values["markers.scale"]))

    def destroy_node(self):
        with self._wake:
            self._stopping = True
            self._wake.notify_all()
        if self._worker.is_alive() and self._worker is not threading.current_thread():
            self._worker.join(timeout=2.0)
        self._service_queue.close(timeout=0.0)
        return super().destroy_node()

    def drain(self, executor, timeout: float) -> bool:
        """Stop taking new work and answer what was taken: queued requests are answered
        busy (shutting down), the ones being solved finish (up to ``timeout`` s), and the
        executor is spun until every answer has been sent. True when none was left."""
        closer = threading.Thread(target=self._service_queue.close, args=(timeout,),
                                  daemon=True)
        closer.start()
        end = time.monotonic() + timeout + 1.0
        while (closer.is_alive() or self._in_service > 0) and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.02)   # new requests are answered busy
        for _ in range(5):
            executor.spin_once(timeout_sec=0.01)
        time.sleep(0.1)       # let DDS hand the last answers over before the node goes
        return self._in_service == 0



class ManagedResidualIKNode(ResidualIKNode, LifecycleNode):
    """The node as a managed (lifecycle) node, as Nav2's servers are. It starts
    unconfigured; ``configure`` loads the robot and warms the solver up and opens the
    inputs (joint_states, tf), ``activate`` opens solve_ik, target_pose and the periodic
    outputs, ``deactivate`` closes those again (teleop stops, the robot and the joint
    state stay), ``cleanup`` and ``shutdown`` drop the robot."""

    MANAGED = True

    def on_configure(self, state) -> TransitionCallbackReturn:
        try:
            self._configure()
        except IKError as exc:
            self.get_logger().error(f"configure failed: {exc}")
            self._cleanup()
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state) -> TransitionCallbackReturn:
        self._activate()
        return super().on_activate(state)

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        self._deactivate()
        return super().on_deactivate(state)

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        self._cleanup()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        self._cleanup()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state) -> TransitionCallbackReturn:
        self._cleanup()
        return TransitionCallbackReturn.SUCCESS


def _managed(args) -> bool:
    """``--lifecycle`` among the program's own arguments (before ``--ros-args``)."""
    args = list(args)
    own = args[:args.index("--ros-args")] if "--ros-args" in args else args
    return "--lifecycle" in own


def _params_file_dirs(args) -> list[str]:
    """Directories of the --params-file arguments, where relative urdf_path values live."""
    return [os.path.dirname(os.path.abspath(args[i + 1])) for i, a in enumerate(args)
            if a == "--params-file" and i + 1 < len(args)]


def main(args=None) -> int:
    try:
        # SIGINT and SIGTERM are the node's own (below): it answers what it has taken
        # before it stops, instead of rclpy shutting the context under a running solve.
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:
        print(f"[{NODE_NAME}] cannot initialise ROS: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()

    def request_stop(signum, frame):
        if stop.is_set():        # a second signal: stop waiting for solves in progress
            raise KeyboardInterrupt
        stop.set()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, request_stop)
    logger = rclpy.logging.get_logger(NODE_NAME)
    argv = args if args is not None else sys.argv
    kind = ManagedResidualIKNode if _managed(argv) else ResidualIKNode
    try:
        node = kind(config_dirs=_params_file_dirs(argv))
    except ConfigError as exc:
        logger.error(f"invalid configuration, not starting: {exc}")
        rclpy.try_shutdown()
        return 1
    except Exception as exc:  # bad parameter types and the like: name them, no traceback
        logger.error(f"cannot start: {type(exc).__name__}: {exc}")
        rclpy.try_shutdown()
        return 1
    # The executor and the solve threads hand the GIL to each other; Python's default
    # 5 ms switch interval would add up to that to each service round trip.
    sys.setswitchinterval(0.0002)
    # Solves run on worker threads (teleop and service), so one executor thread suffices;
    # it is faster than rclpy's MultiThreadedExecutor (bench/node_bench.py).
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    if kind.MANAGED:
        logger.info("managed node: waiting for the configure and activate transitions")
    try:
        # spin_once with a timeout, so that a signal is seen within 0.1 s
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        if stop.is_set():
            grace = node._values["max_request_timeout"] + 0.5
            logger.info(f"stopping: answering the requests taken (waiting up to {grace:g} s "
                        "for solves in progress)")
            if not node.drain(executor, grace):
                logger.warning("stopped with requests still being solved")
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    logger.info("stopped")
    return 0


if __name__ == "__main__":
    sys.exit(main())
