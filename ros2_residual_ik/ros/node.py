"""The ``residual_ik`` node: inverse kinematics as a ROS 2 service and a teleop topic.

    ros2 run ros2_residual_ik residual_ik_node --ros-args --params-file config/seed_7dof.yaml
    python -m ros2_residual_ik.ros.node --ros-args --params-file config/seed_7dof.yaml

Interfaces (names relative to the node's namespace; docs/node.md has the details):
  service    solve_ik          ros2_residual_ik_interfaces/srv/SolveIK   SolveService
  service    compute_ik        moveit_msgs/srv/GetPositionIK (same queue) MoveItServices
  service    compute_fk        moveit_msgs/srv/GetPositionFK             MoveItServices
  subscribes joint_states      sensor_msgs/JointState                    JointStateMonitor
  subscribes target_pose       geometry_msgs/PoseStamped (latest wins)   TeleopFollower
  subscribes robot_description std_msgs/String, transient local          SolverSlot
  subscribes robot_description_semantic  (the SRDF), the same            SolverSlot
  subscribes ~/obstacles       ros2_residual_ik_interfaces/msg/Obstacle  ObstacleWorld
  service    ~/apply_obstacles ros2_residual_ik_interfaces/srv/ApplyObstacles
  subscribes /collision_object moveit_msgs/CollisionObject               CollisionObjectInput
  publishes  joint_trajectory  trajectory_msgs/JointTrajectory           MotionCommander
  publishes  ~/stats, /diagnostics, ~/markers                            Health
  subscribes /tf, /tf_static   tf2_msgs/TFMessage (tf.enabled)           TargetFrames

The node class only wires: it declares the parameters, builds the components, runs their
lifecycle phases and dispatches parameter changes. Every SUCCESS, answered or published,
first passes the AnswerGuard.
"""
from __future__ import annotations

import gc
import os
import signal
import sys
import threading
from pathlib import Path

import rclpy
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from ..errors import ConfigError, IKError, InvalidOptionError
from . import parameters
from .collision_objects import CollisionObjectInput
from .guard import AnswerGuard
from .health import Counters, Health
from .joint_states import JointStateMonitor
from .motion_commander import MotionCommander
from .moveit import MoveItServices
from .node_clock import NodeClock
from .settings import node_settings, unknown_parameters
from .solve_service import SolveService
from .solver_slot import SolverSlot
from .target_frames import TargetFrames
from .teleop import TeleopFollower
from .world import ObstacleWorld

NODE_NAME = "residual_ik"


class ResidualIKNode(Node):
    """Solves SolveIK requests and teleop targets with the residual-based IK core."""

    MANAGED = False     # ManagedResidualIKNode: configured and activated by a manager

    def __init__(self, config_dirs=(), **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        dirs = [Path(d) for d in config_dirs] + [
            Path(d) for d in _params_file_dirs(node_kwargs.get("cli_args") or [])]
        values = self._declare_parameters()
        for name, match in unknown_parameters(self._parameter_overrides).items():
            hint = f"; did you mean {match!r}?" if match else ""
            self.get_logger().warning(f"unknown parameter {name!r} is ignored{hint}")
        for spec in (parameters.NODE_PARAMETERS + parameters.INTERFACE_PARAMETERS
                     + parameters.TRAJECTORY_PARAMETERS):
            error = spec.check(values[spec.name])
            if error:
                raise ConfigError(error, spec.name)
        if values.get("kinematics") is None and values.get("robot_description"):
            values["kinematics"] = "urdf"
        self._values = values
        self.settings = node_settings(values)
        self._configured = False
        settings = lambda: self.settings    # noqa: E731  (components read the current ones)
        state_group = MutuallyExclusiveCallbackGroup()
        self.clock = NodeClock(self.get_clock())
        self.counters = Counters()
        self.slot = SolverSlot(self, lambda: self._values, dirs, state_group)
        self.joint_states = JointStateMonitor(self, self.clock, settings, self.counters,
                                              state_group)
        self.frames = TargetFrames(self, settings, state_group)
        self.guard = AnswerGuard(settings, self.slot, self.frames, self.counters,
                                 self.get_logger())
        self.commander = MotionCommander(self, self.clock, settings, self.slot,
                                         self.joint_states, self.guard, self.counters)
        self.health = Health(self, self.clock, settings, self.counters, self.slot,
                             self.joint_states, self.frames, state_group)
        self.health.publish_delay = self.commander.publish_delay
        self.health.lead_source = self.commander.lead
        # the service callback only files a request; the workers solve and answer it
        self.service = SolveService(self, self.clock, settings, self.slot, self.frames,
                                    self.commander, self.guard, self.health,
                                    MutuallyExclusiveCallbackGroup())
        # MoveIt's compute_ik (on the service queue and workers above) and compute_fk
        self.moveit = MoveItServices(self, self.clock, settings, self.slot, self.frames,
                                     self.commander, self.service, self.counters,
                                     MutuallyExclusiveCallbackGroup(), self.health)
        self.teleop = TeleopFollower(self, self.clock, settings, self.slot, self.frames,
                                     self.commander, self.health)
        self.world = ObstacleWorld(self, self.slot, self.frames, self.counters, state_group)
        self.collision_objects = CollisionObjectInput(self, settings, self.world, state_group)
        self.slot.on_install += [lambda solver: self.joint_states.set_joints(
            solver.robot.joint_names), self.commander.clear, self.world.adopt]
        # configured in this order, activated in it, and closed in the reverse
        self._inputs = [self.slot, self.joint_states, self.frames, self.guard,
                        self.commander, self.health, self.world, self.collision_objects]
        self._outputs = [self.health, self.service, self.moveit, self.teleop]
        self.add_on_set_parameters_callback(self._on_set_parameters)
        if not self.MANAGED:            # a managed node waits for configure and activate
            self._configure()
            self._activate()

    @property
    def robot(self):
        return self.slot.robot

    # -- phases (a managed node's lifecycle transitions; a plain node runs both at once) ---
    def _configure(self) -> None:
        """Load the robot and the warmed-up solver, open joint_states, robot_description
        (a URDF robot), tf and the publishers. Raises ConfigError."""
        for component in self._inputs:
            component.configure()
        self._configured = True

    def _activate(self) -> None:
        """Open solve_ik and target_pose and start the periodic outputs."""
        for component in self._outputs:
            component.activate()

    def _deactivate(self) -> None:
        """Close what _activate opened; the robot, the solver and the joint state stay."""
        for component in reversed(self._outputs):
            component.deactivate()
        self.commander.clear()

    def _cleanup(self) -> None:
        """Back to unconfigured: close the inputs and drop the robot and the state."""
        self._deactivate()
        for component in reversed(self._inputs):
            component.cleanup()
        self.joint_states.forget()
        self._configured = False

    def destroy_node(self):
        self.teleop.stop()
        self.service.stop()
        return super().destroy_node()

    def drain(self, executor, timeout: float) -> bool:
        """Answer every request taken before stopping (SolveService.drain)."""
        return self.service.drain(executor, timeout)

    # -- parameters -----------------------------------------------------------------------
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

    def _on_set_parameters(self, changes) -> SetParametersResult:
        values = dict(self._values)
        for p in changes:
            value = parameters.plain(p.value)
            error = parameters.check_update(p.name, value)
            if error:
                return SetParametersResult(successful=False, reason=error)
            values[p.name] = value
        settings = node_settings(values)
        self.service.update(settings)
        if any(p.name == "use_sim_time" for p in changes):
            self.joint_states.clock_changed()
        if not self._configured:        # a managed node checks them when configured
            self._values, self.settings = values, settings
            return SetParametersResult(successful=True)
        # A new Solver is the validation of the solver settings (and of a new URDF).
        try:
            if any(values.get(k) != self._values.get(k)
                   for k in ("robot_description", "robot_description_semantic")):
                solver = self.slot.build(dict(values, kinematics="urdf"))
            elif self.slot.solver is None:
                return SetParametersResult(successful=False,
                                           reason="no robot model yet to check the settings on")
            else:
                solver = self.slot.with_options(self.slot.robot, values)
        except (ConfigError, InvalidOptionError, TypeError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=f"solver: {exc}")
        with self.slot.lock:
            self._values, self.settings = values, settings
            self.slot.swap(solver)
        return SetParametersResult(successful=True)


class ManagedResidualIKNode(ResidualIKNode, LifecycleNode):
    """The node as a managed (lifecycle) node, as Nav2's servers are. It starts
    unconfigured; ``configure`` loads the robot, warms the solver up and opens the inputs
    (joint_states, tf), ``activate`` opens solve_ik, target_pose and the periodic outputs,
    ``deactivate`` closes those again (teleop stops, the robot and the joint state stay),
    ``cleanup`` and ``shutdown`` drop the robot."""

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
    # What the node has built by now (the robot, the solver, numba's kernels, rclpy) lives
    # as long as the process: kept out of the cyclic collector, whose full collections
    # under a flood otherwise scan it all with the GIL held (51-109 ms stalls measured,
    # in which nothing is taken off DDS: bench/flood_bench.py).
    gc.collect()
    gc.freeze()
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
            grace = node.settings.max_request_timeout + 0.5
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
