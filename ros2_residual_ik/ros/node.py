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

The node is glue: parameters come from ``parameters``, message conversions from
``conversions``, IK from ``Solver`` and motion from ``plan_motion``.
"""
from __future__ import annotations

import json
import math
import os
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from ros2_residual_ik_interfaces.srv import SolveIK

from ..config import config_dirs, robot_from_parameters
from ..errors import (ConfigError, IKError, InvalidOptionError, InvalidSeedError,
                      InvalidTargetError)
from ..planning import PlanningError, plan_motion
from ..robot import Robot
from ..solver import MODES, Solver
from . import parameters
from .conversions import (fixed_frames_from_parameters, joint_trajectory, matrix_from_pose,
                          seed_from_joint_state, stamp_seconds)

NODE_NAME = "residual_ik"
Codes = SolveIK.Response

# One mapping from the core's named errors to SolveIK error codes.
ERROR_CODES = {InvalidTargetError: Codes.INVALID_GOAL_CONSTRAINTS,
               InvalidOptionError: Codes.INVALID_GOAL_CONSTRAINTS,
               InvalidSeedError: Codes.INVALID_ROBOT_STATE,
               PlanningError: Codes.PLANNING_FAILED}


class RequestError(Exception):
    """A request the node refuses, with the SolveIK error code to answer."""

    def __init__(self, code: int, message: str):
        super().__init__(message)
        self.code = code


def request_error(exc: IKError) -> RequestError:
    for kind, code in ERROR_CODES.items():
        if isinstance(exc, kind):
            return RequestError(code, str(exc))
    return RequestError(Codes.FAILURE, str(exc))


class JointStateCache:
    """The latest position of every configured joint, merged from (possibly partial)
    JointState messages, with the time each joint was last heard of."""

    def __init__(self, joint_names):
        self.names = list(joint_names)
        self.index = {name: i for i, name in enumerate(self.names)}
        self.q = np.full(len(self.names), np.nan)
        self.stamp = np.full(len(self.names), -np.inf)
        self.lock = threading.Lock()

    def update(self, names, positions, now) -> int:
        """Merge one message; the number of configured joints it carried, -1 if bad."""
        if len(names) != len(positions):
            return -1
        hit = 0
        with self.lock:
            for name, value in zip(names, positions):
                i = self.index.get(name)
                if i is not None and math.isfinite(value):
                    self.q[i] = value
                    self.stamp[i] = now
                    hit += 1
        return hit

    def snapshot(self, now):
        """(q, age of the oldest joint [s], names never received)."""
        with self.lock:
            q = self.q.copy()
            oldest = float(np.min(self.stamp))
            missing = [self.names[i] for i in np.flatnonzero(~np.isfinite(self.stamp))]
        return q, (now - oldest if not missing else math.inf), missing


class ResidualIKNode(Node):
    """Solves SolveIK requests and teleop targets with the residual-based IK core."""

    def __init__(self, config_dirs=(), **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        self._config_dirs = [Path(d) for d in config_dirs] + [
            Path(d) for d in _params_file_dirs(node_kwargs.get("cli_args") or [])]
        values = self._declare_parameters()
        for spec in parameters.NODE_PARAMETERS + parameters.TRAJECTORY_PARAMETERS:
            error = spec.check(values[spec.name])
            if error:
                raise ConfigError(error, spec.name)
        self._values = values
        self._planning = parameters.planning_settings(values)
        self._solve_lock = threading.Lock()     # one solve at a time; guards the swap below
        self._solver: Solver | None = None
        self._state: JointStateCache | None = None
        self._stats = dict.fromkeys(("service_calls", "targets_received", "targets_solved",
                                     "targets_superseded", "targets_stale", "targets_failed",
                                     "trajectories_published"), 0)
        self._stats_lock = threading.Lock()
        self._last_goal = None          # end of the last published trajectory
        self._motion_end = -math.inf    # monotonic time that trajectory ends
        self.last_target_lag = None     # receive -> publish of the last teleop target [s]

        if values.get("kinematics") is None and values.get("robot_description"):
            values["kinematics"] = "urdf"
        is_urdf = values.get("kinematics") == "urdf"
        if not (is_urdf and not values.get("robot_description")
                and not values.get("urdf_path")):
            self._set_solver(self._build_solver(values))
        self._fixed_frames = fixed_frames_from_parameters(
            values.get("fixed_frames.names", []), values.get("fixed_frames.poses", []))

        state_group = MutuallyExclusiveCallbackGroup()
        # Reentrant: requests are taken while one is being solved (the service worker
        # orders them); a busy exclusive group made rclpy's executor spin on it.
        service_group = ReentrantCallbackGroup()
        self.create_subscription(JointState, "joint_states", self._on_joint_state,
                                 qos_profile_sensor_data, callback_group=state_group)
        self.create_subscription(PoseStamped, "target_pose", self._on_target,
                                 QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT),
                                 callback_group=MutuallyExclusiveCallbackGroup())
        self._trajectory_pub = self.create_publisher(JointTrajectory, "joint_trajectory", 10)
        self._stats_pub = self.create_publisher(String, "~/stats", 10)
        self.create_timer(1.0, self._publish_stats, callback_group=state_group)
        self._service_worker = ThreadPoolExecutor(max_workers=1,
                                                  thread_name_prefix="residual_ik_service")
        self.create_service(SolveIK, "solve_ik", self._on_solve, callback_group=service_group)
        if is_urdf:
            latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                                 reliability=ReliabilityPolicy.RELIABLE)
            self.create_subscription(String, "robot_description", self._on_robot_description,
                                     latched, callback_group=state_group)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        # Teleop targets are solved on a worker thread of their own: the subscription only
        # files the latest target and wakes it, so a slow solve never holds up callbacks.
        self._pending = None            # (PoseStamped, receive time) of the latest target
        self._wake = threading.Condition()
        self._stopping = False
        self._worker = threading.Thread(target=self._teleop_work, name="residual_ik_teleop",
                                        daemon=True)
        self._worker.start()
        if self._solver is None:
            self.get_logger().info("waiting for the URDF on robot_description")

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
        robot = robot_from_parameters(values, base_dir)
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
                               "(the first run on a machine compiles them, ~30 s)")
        solver.warmup()
        self.get_logger().info(f"solver ready in {time.monotonic() - t0:.1f} s")
        if self._robot is None or self._robot.joint_names != robot.joint_names:
            self._state = JointStateCache(robot.joint_names)
        self._last_goal = None
        self._motion_end = -math.inf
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
    def _on_joint_state(self, msg: JointState) -> None:
        state = self._state
        if state is not None and state.update(msg.name, msg.position, time.monotonic()) < 0:
            self.get_logger().warning(
                f"joint_states message with {len(msg.name)} names and {len(msg.position)} "
                "positions ignored", throttle_duration_sec=5.0)

    def _current_state(self) -> np.ndarray:
        q, age, missing = self._state.snapshot(time.monotonic())
        if missing:
            raise RequestError(Codes.INVALID_ROBOT_STATE,
                               f"no joint state yet for {missing} on joint_states; "
                               "publish joint_states or send a seed")
        limit = self._values["joint_state_timeout"]
        if limit > 0 and age > limit:
            raise RequestError(Codes.INVALID_ROBOT_STATE,
                               f"joint state is stale: {age:.3f} s old (joint_state_timeout "
                               f"{limit:g} s); publish joint_states or send a seed")
        return q

    def _target(self, robot: Robot, msg: PoseStamped) -> tuple[np.ndarray, str]:
        """The target as a 4x4 in the base frame, and a note about its normalisation."""
        T, note = matrix_from_pose(msg.pose)
        frame = msg.header.frame_id.lstrip("/")
        if frame in ("", robot.base_frame):
            return T, note
        if frame in self._fixed_frames:
            return self._fixed_frames[frame] @ T, note
        known = [robot.base_frame] + sorted(self._fixed_frames)
        raise RequestError(Codes.FRAME_TRANSFORM_FAILURE,
                           f"target frame {frame!r} is not the base frame; known frames: "
                           f"{known} (no tf2 lookups)")

    # -- output ---------------------------------------------------------------------------
    def _publish(self, robot: Robot, traj) -> JointTrajectory:
        msg = joint_trajectory(robot.joint_names, traj, self._planning.sample_period)
        self._trajectory_pub.publish(msg)
        self._last_goal = traj.positions[-1].copy()
        self._motion_end = time.monotonic() + traj.duration
        self._count("trajectories_published")
        return msg

    def _count(self, key: str, k: int = 1) -> None:
        with self._stats_lock:
            self._stats[key] += k

    def stats(self) -> dict:
        with self._stats_lock:
            return dict(self._stats)

    def _publish_stats(self) -> None:
        data = self.stats()
        if self.last_target_lag is not None:
            data["last_target_lag"] = self.last_target_lag
        self._stats_pub.publish(String(data=json.dumps(data)))

    # -- service --------------------------------------------------------------------------
    async def _on_solve(self, request, response):
        """Hand the request to the service worker thread and wait for it without holding
        the executor, so that a long solve never delays the other callbacks."""
        done = Future(executor=self.executor)
        done.add_done_callback(lambda _: None)  # its scheduling wakes the executor

        def work():
            try:
                done.set_result(self._serve(request, response))
            except BaseException as exc:  # _serve answers every error; keep the waiter
                done.set_exception(exc)
        self._service_worker.submit(work)
        return await done

    def _serve(self, request, response):
        self._count("service_calls")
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
        response.solve_time = response.solve_time or (time.perf_counter() - t0)
        self.get_logger().debug(
            f"solve_ik: code {response.error_code} in {response.solve_time * 1e3:.2f} ms, "
            f"{response.iterations} it: {response.message}")
        return response

    def _answer(self, request, response) -> None:
        solver = self._solver
        if solver is None:
            raise RequestError(Codes.FAILURE, "no robot model yet (waiting for "
                                              "robot_description)")
        robot = solver.robot
        limit = self._values["max_request_timeout"]
        timeout = request.timeout
        if not math.isfinite(timeout) or timeout < 0 or timeout > limit:
            raise RequestError(Codes.INVALID_GOAL_CONSTRAINTS,
                               f"timeout {timeout!r} s is not in [0, {limit:g}] (0: default)")
        if request.mode and request.mode not in MODES:
            raise RequestError(Codes.INVALID_GOAL_CONSTRAINTS,
                               f"mode {request.mode!r}; expected '' or one of "
                               f"{', '.join(MODES)}")
        options = {"mode": request.mode or None, "timeout": timeout or None,
                   "position_only": True if request.position_only else None}
        T, note = self._target(robot, request.target)
        if len(request.seed.position) == 0 and len(request.seed.name) == 0:
            seed = self._current_state()
        else:
            seed = seed_from_joint_state(robot, request.seed)
        with self._solve_lock:
            result = solver.solve(T, seed, **options)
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
                plan = plan_motion(solver, seed, T, self._planning, goal=result.q, **options)
                response.trajectory = self._publish(robot, plan.trajectory)
            response.solution.position = plan.goal.tolist()
            message += f"; trajectory of {plan.trajectory.duration:.3f} s published"
        response.success = True
        response.error_code = Codes.SUCCESS
        response.message = message

    # -- teleop ---------------------------------------------------------------------------
    def _on_target(self, msg: PoseStamped) -> None:
        with self._wake:
            superseded = self._pending is not None
            self._pending = (msg, time.monotonic())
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
            msg, received = pending
            limit = self._values["target_max_age"]
            age = time.monotonic() - received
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
                    self._follow(msg, received)
                except IKError as exc:
                    raise request_error(exc) from None
            except RequestError as exc:
                self._count("targets_failed")
                self.get_logger().warning(f"target_pose not followed: {exc}",
                                          throttle_duration_sec=1.0)
            except Exception as exc:
                self._count("targets_failed")
                self.get_logger().error(f"target_pose failed unexpectedly: {exc!r}",
                                        throttle_duration_sec=1.0)

    def _follow(self, msg: PoseStamped, received: float) -> None:
        solver = self._solver
        if solver is None:
            raise RequestError(Codes.FAILURE, "no robot model yet")
        robot = solver.robot
        T, _ = self._target(robot, msg)
        with self._solve_lock:
            moving = self._last_goal is not None and time.monotonic() < self._motion_end
            start = self._last_goal if moving else self._current_state()
            result = solver.solve(T, start)
            if not result.success:
                raise RequestError(Codes.NO_IK_SOLUTION,
                                   f"no IK solution ({result.status.value}): "
                                   f"{result.message}")
            plan = plan_motion(solver, start, T, self._planning, goal=result.q)
            self._publish(robot, plan.trajectory)
        self.last_target_lag = time.monotonic() - received
        self._count("targets_solved")

    def destroy_node(self):
        with self._wake:
            self._stopping = True
            self._wake.notify_all()
        if self._worker.is_alive() and self._worker is not threading.current_thread():
            self._worker.join(timeout=2.0)
        self._service_worker.shutdown(wait=False, cancel_futures=True)
        return super().destroy_node()


def _params_file_dirs(args) -> list[str]:
    """Directories of the --params-file arguments, where relative urdf_path values live."""
    return [os.path.dirname(os.path.abspath(args[i + 1])) for i, a in enumerate(args)
            if a == "--params-file" and i + 1 < len(args)]


def main(args=None) -> int:
    try:
        rclpy.init(args=args)
    except Exception as exc:
        print(f"[{NODE_NAME}] cannot initialise ROS: {exc}", file=sys.stderr)
        return 2
    logger = rclpy.logging.get_logger(NODE_NAME)
    try:
        node = ResidualIKNode(config_dirs=_params_file_dirs(args or sys.argv))
    except ConfigError as exc:
        logger.error(f"invalid configuration, not starting: {exc}")
        rclpy.try_shutdown()
        return 1
    except Exception as exc:  # bad parameter types and the like: name them, no traceback
        logger.error(f"cannot start: {type(exc).__name__}: {exc}")
        rclpy.try_shutdown()
        return 1
    # The executor and the two solve threads hand the GIL to each other; Python's default
    # 5 ms switch interval would add up to that to each service round trip.
    sys.setswitchinterval(0.0002)
    # Solves run on worker threads (teleop and service), so one executor thread suffices;
    # it is faster than rclpy's MultiThreadedExecutor (bench/node_bench.py).
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
