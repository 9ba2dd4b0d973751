"""The node's Solver: built from the parameters, warmed up before it serves, swapped under
the solve lock, and copied per service worker. For a URDF robot without one, it waits
for the URDF on robot_description."""
from __future__ import annotations

import os
import threading
import time
import warnings
from pathlib import Path

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from ..errors import ConfigError, InvalidOptionError
from ..ik.solver import Solver
from ..model.config import config_dirs, robot_from_parameters
from ..model.robot import Robot
from ..model.urdf import URDFWarning
from . import parameters
from .component import Component


class SolverSlot(Component):
    """Holds the Solver. ``lock`` serialises a solve-and-publish with a swap; every
    callback of ``on_install`` runs (under the lock) when a new Solver goes in."""

    def __init__(self, node, values, config_dirs_=(), callback_group=None):
        super().__init__(node)
        self._values = values              # () -> the node's parameter values
        self.lock = threading.Lock()
        self.solver: Solver | None = None
        self.on_install: list = []
        self._config_dirs = [Path(d) for d in config_dirs_]
        self._group = callback_group
        self._worker = threading.local()   # each service worker's own Solver
        self._urdf = None                  # the last robot_description and SRDF received
        self._srdf = None
        self._warned_no_geometry = None    # the robot the no-geometry warning was for

    @property
    def robot(self) -> Robot | None:
        solver = self.solver
        return solver.robot if solver is not None else None

    def configure(self) -> None:
        """Build the robot and the Solver of the parameters, or, for a URDF robot without
        robot_description / urdf_path, subscribe to robot_description and wait."""
        values = self._values()
        if values.get("kinematics") == "urdf":
            latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                                 reliability=ReliabilityPolicy.RELIABLE)
            self._keep(self._node.create_subscription(
                String, "robot_description", self._on_robot_description, latched,
                callback_group=self._group))
            self._keep(self._node.create_subscription(
                String, "robot_description_semantic", self._on_robot_description_semantic,
                latched, callback_group=self._group))
            if not values.get("robot_description") and not values.get("urdf_path"):
                self.logger.info("waiting for the URDF on robot_description")
                return
        self.install(self.build(values))

    def cleanup(self) -> None:
        super().cleanup()
        with self.lock:
            self.solver = None

    def build(self, values: dict) -> Solver:
        """The robot of ``values`` and a Solver with its ``solver.*`` settings, validated.
        Raises ConfigError."""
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
                self.logger.warning(f"robot model: {w.message}")
            else:
                warnings.showwarning(w.message, w.category, w.filename, w.lineno)
        return self.with_options(robot, values)

    def with_options(self, robot: Robot, values: dict) -> Solver:
        """A Solver for ``robot`` with the ``solver.*`` settings of ``values``. Without
        collision geometry, solver.avoid_collisions is dropped with one warning."""
        options = parameters.solver_options(values)
        if options.get("avoid_collisions"):
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                model = robot.collision
            for w in caught:
                self.logger.warning(f"collision model: {w.message}")
            if model is None:
                options["avoid_collisions"] = False
                if not caught and self._warned_no_geometry is not robot:
                    self._warned_no_geometry = robot     # (a warning above said why)
                    self.logger.warning(f"{robot.name} has no collision geometry: answers "
                                        "and motions are not checked for collisions")
        try:
            return Solver(robot, **options)
        except (InvalidOptionError, TypeError) as exc:
            raise ConfigError(f"bad solver option: {exc}", "solver") from None

    def install(self, solver: Solver) -> None:
        """Warm ``solver`` up (on a machine's first run this compiles the kernels), then
        put it in. Call under ``lock`` when the node is serving."""
        robot = solver.robot
        t0 = time.monotonic()
        self.logger.info(f"loading the solver kernels for {robot.name} (from numba's cache, "
                         "about a second; where neither the set-up nor python -m "
                         "ros2_residual_ik.ik.precompile ran, compiled, over a minute)")
        solver.warmup()
        self.logger.info(f"solver ready in {time.monotonic() - t0:.1f} s")
        for callback in self.on_install:
            callback(solver)
        self.solver = solver
        self.logger.info(f"robot {robot.name}: {robot.n} joints {robot.joint_names}, "
                         f"{robot.base_frame} -> {robot.tip_frame}")

    def swap(self, solver: Solver) -> None:
        """Put in a checked Solver (new settings, or a new robot). Call under ``lock``."""
        if solver.robot is not self.robot:
            self.install(solver)
        else:
            self.solver = solver

    def worker_solver(self) -> Solver | None:
        """This thread's own Solver with the current settings: each holds its own scratch
        arrays, so service workers solve side by side."""
        base = self.solver
        local = self._worker
        if base is None:
            return None
        if getattr(local, "base", None) is not base:
            local.base, local.solver = base, Solver(base.robot, **base.options)
        return local.solver

    def _on_robot_description(self, msg: String) -> None:
        self._urdf = msg.data
        self._rebuild("robot_description")

    def _on_robot_description_semantic(self, msg: String) -> None:
        """The SRDF (as move_group's launch files publish it): its disabled collision
        pairs are left out of the collision checks from now on."""
        self._srdf = msg.data
        if self.solver is None and not self._urdf \
                and not self._values().get("robot_description") \
                and not self._values().get("urdf_path"):
            return        # the URDF comes later, and the SRDF with it
        self._rebuild("robot_description_semantic")

    def _rebuild(self, what: str) -> None:
        values = dict(self._values(), kinematics="urdf")
        if self._urdf:
            values["robot_description"] = self._urdf
        if self._srdf:
            values["robot_description_semantic"] = self._srdf
        try:
            solver = self.build(values)
        except ConfigError as exc:
            self.logger.error(f"{what} refused: {exc}")
            return
        with self.lock:
            self.install(solver)
        model = solver.robot.collision
        if what == "robot_description_semantic" and model is not None:
            self.logger.info(f"SRDF applied: {len(model.geometry.collisionPairs)} "
                             "collision pairs checked")
