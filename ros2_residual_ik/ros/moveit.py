"""MoveIt's IK and FK services, as move_group serves them: ``compute_ik``
(moveit_msgs/srv/GetPositionIK) and ``compute_fk`` (moveit_msgs/srv/GetPositionFK), in
the node's namespace. docs/moveit.md has every field, beside move_group's behaviour.

compute_ik is an endpoint of SolveService's queue: its requests wait in the same bounded
queue, are answered busy (TIMED_OUT) by the same rules, and are solved by the same workers
on the same solve path (``SolveService.solve``), last guard included. compute_fk is
answered on the executor thread: it is forward kinematics only.

moveit_msgs is a ROS package (vendor/moveit_msgs on pip installs). Without it the node
serves everything else and says, once, why these two services are missing.
"""
from __future__ import annotations

import math
import threading
import time

import numpy as np

from ..errors import IKError
from ..model import links as L
from ..model.links import LinkTable
from .codes import (
    FAILURE,
    FRAME_TRANSFORM_FAILURE,
    INVALID_GOAL_CONSTRAINTS,
    INVALID_ROBOT_STATE,
    SUCCESS,
    RequestError,
    request_error,
)
from .component import Component
from .conversions import (
    joint_state_size_error,
    matrix_from_pose,
    name_list,
    pose_stamped_from_matrix,
    shorten,
)
from .solve_service import SolveCall

SOURCE = "residual_ik"


def moveit_types():
    """(GetPositionIK, GetPositionFK, MoveItErrorCodes, RobotState), or the ImportError."""
    from moveit_msgs.msg import MoveItErrorCodes, RobotState
    from moveit_msgs.srv import GetPositionFK, GetPositionIK
    return GetPositionIK, GetPositionFK, MoveItErrorCodes, RobotState


class MoveItServices(Component):
    """compute_ik and compute_fk (activate to deactivate)."""

    def __init__(self, node, clock, settings, slot, frames, commander, solve_service,
                 counters, callback_group, health=None):
        super().__init__(node)
        self._health = health
        self._times: dict = {}          # id(response) -> its solve time, until answered
        self._times_lock = threading.Lock()
        self._clock = clock
        self._settings = settings
        self._slot = slot
        self._frames = frames
        self._commander = commander
        self._solve = solve_service
        self._counters = counters
        self._group = callback_group
        self._tables: dict = {}         # robot -> LinkTable (the last robot only)
        self._ik = None
        self._fk = None
        self.missing: str | None = None     # why the services are not served

    def activate(self) -> None:
        if not self._settings().moveit.enabled:
            return
        try:
            GetPositionIK, GetPositionFK, Codes, RobotState = moveit_types()
        except ImportError as exc:
            self.missing = (f"moveit_msgs does not import ({exc}); compute_ik and compute_fk "
                            "are not served. On a pip install `make setup` builds it from "
                            "vendor/moveit_msgs; on a ROS install: apt install "
                            "ros-jazzy-moveit-msgs")
            self.logger.warning(self.missing)
            return
        self.GetPositionIK, self.Codes, self.RobotState = GetPositionIK, Codes, RobotState
        qos = self._solve.service_qos()
        # on solve_ik's queue and workers, and taken as its requests are (take_thread)
        self._ik = self._solve.take_service(
            GetPositionIK, "compute_ik", lambda request, header, response=None:
            self._solve.admit(self, request, header, response), self._group)
        self._keep(self._ik.service, active=True)
        self._fk = self._keep(self._node.create_service(
            GetPositionFK, "compute_fk", self._on_fk, callback_group=self._group,
            qos_profile=qos), active=True)

    def deactivate(self) -> None:
        if self._ik is not None:
            self._solve.release(self._ik)
        super().deactivate()
        self._ik = self._fk = None

    def table(self, robot) -> LinkTable:
        table = self._tables.get(robot)
        if table is None:
            table = LinkTable(robot)
            self._tables = {robot: table}
        return table

    # -- compute_ik as an endpoint of the solve queue ----------------------------------------
    def response(self):
        return self.GetPositionIK.Response()

    def send(self, response, header) -> None:
        self._ik.send(response, header)

    def busy(self, response, message: str):
        response.error_code.val = self.Codes.TIMED_OUT
        response.error_code.message = message
        response.error_code.source = SOURCE
        return response

    def budget(self, request) -> float:
        t = request.ik_request.timeout
        seconds = t.sec + t.nanosec * 1e-9
        solver = self._slot.solver
        return seconds if seconds > 0 else \
            (solver.settings.timeout if solver is not None else 0.0)

    def answered(self, request, response) -> None:
        """After the answer is out: counted on /diagnostics beside solve_ik's, and drawn
        on ~/markers (the SolveIK codes are MoveIt's values)."""
        with self._times_lock:
            elapsed = self._times.pop(id(response), 0.0)
        robot = self._slot.robot
        if self._health is None or robot is None:
            return
        js = response.solution.joint_state
        by_name = dict(zip(js.name, js.position, strict=False))
        q = [by_name[n] for n in robot.joint_names] \
            if all(n in by_name for n in robot.joint_names) else None
        self._health.record(request.ik_request.pose_stamped, response.error_code.val,
                            elapsed, q)

    def serve(self, request, response):
        """Fill ``response`` for ``request``; never raises."""
        t0 = time.perf_counter()
        try:
            try:
                self._answer(request.ik_request, response)
            except IKError as exc:
                raise request_error(exc) from None
        except RequestError as exc:
            response.solution = self.RobotState()
            response.error_code.val = exc.code
            response.error_code.message = str(exc)
        except Exception as exc:  # never take the node down over one request
            self.logger.error(f"compute_ik failed unexpectedly: {exc!r}")
            response.solution = self.RobotState()
            response.error_code.val = FAILURE
            response.error_code.message = f"internal error: {exc!r}"
        response.error_code.source = SOURCE
        self._counters.count("service_answered")
        if response.error_code.val == SUCCESS:
            self._counters.count("service_succeeded")
        with self._times_lock:
            if len(self._times) > 10_000:      # answers never sent (a shutdown)
                self._times.clear()
            self._times[id(response)] = time.perf_counter() - t0
        return response

    def _answer(self, ik, response) -> None:
        Codes = self.Codes
        solver = self._slot.worker_solver()
        if solver is None:
            raise RequestError(FAILURE, "no robot model yet (waiting for robot_description)")
        robot = solver.robot
        settings = self._settings()
        group = settings.moveit.group_name or robot.name
        if ik.group_name != group:
            raise RequestError(Codes.INVALID_GROUP_NAME,
                               f"group_name {shorten(ik.group_name)}; this node serves the "
                               f"group {group!r} (parameter moveit.group_name)")
        pose, link = self._tip_request(ik, robot)
        table = self.table(robot)
        if link not in table:
            raise RequestError(Codes.INVALID_LINK_NAME,
                               f"ik_link_name {shorten(link)} is not a link of {robot.name}; "
                               f"links on the tip: {self._tip_links(table)}")
        offset = table.tip_offset(link)
        if offset is None:
            raise RequestError(Codes.INVALID_LINK_NAME,
                               f"ik_link_name {link!r} does not move rigidly with the tip "
                               f"{robot.tip_frame!r}; links on the tip: "
                               f"{self._tip_links(table)}")
        timeout = self._timeout(ik.timeout, settings.max_request_timeout)
        if ik.avoid_collisions and robot.collision is None:
            raise RequestError(Codes.COLLISION_CHECKING_UNAVAILABLE,
                               f"avoid_collisions is set, and {robot.name} has no collision "
                               "model; set avoid_collisions false for an answer that is not "
                               "checked for collisions")
        if ik.robot_state.attached_collision_objects and ik.avoid_collisions:
            raise RequestError(INVALID_ROBOT_STATE,
                               "robot_state.attached_collision_objects are not supported")
        limits, check = self._constraints(ik.constraints, robot, table)
        others: list = []

        def seed(robot):
            q, rest = self.state(robot, ik.robot_state, "robot_state")
            others.extend(rest)
            return q

        # move_group checks collisions only when asked to (pymoveit2 always asks)
        out = self._solve.solve(solver, SolveCall(
            pose, seed, timeout, link_offset=None if link == robot.tip_frame else offset,
            limits=limits, check=check, avoid_collisions=bool(ik.avoid_collisions)))
        if out.failure is not None:
            raise out.failure
        js = response.solution.joint_state
        js.header.stamp = self._clock.stamp()
        js.name = table.joint_names + [name for name, _ in others]
        js.position = out.q.tolist() + [value for _, value in others]
        response.error_code.val = SUCCESS
        response.error_code.message = out.message

    def _tip_request(self, ik, robot):
        """(the PoseStamped, the link it is for): ik_link_name and pose_stamped, or the
        single entry of ik_link_names and pose_stamped_vector."""
        Codes = self.Codes
        if len(ik.ik_link_names) > 1 or len(ik.pose_stamped_vector) > 1:
            raise RequestError(Codes.INVALID_LINK_NAME,
                               f"{len(ik.ik_link_names)} ik_link_names and "
                               f"{len(ik.pose_stamped_vector)} pose_stamped_vector entries: "
                               "this node solves one tip; give ik_link_name and "
                               "pose_stamped (or one entry in each list)")
        if ik.pose_stamped_vector:
            link = ik.ik_link_names[0] if ik.ik_link_names else ik.ik_link_name
            return ik.pose_stamped_vector[0], link or robot.tip_frame
        if ik.ik_link_names and ik.ik_link_name and ik.ik_link_names[0] != ik.ik_link_name:
            raise RequestError(Codes.INVALID_LINK_NAME,
                               f"ik_link_name {shorten(ik.ik_link_name)} and ik_link_names "
                               f"[{shorten(ik.ik_link_names[0])}] differ")
        link = ik.ik_link_name or (ik.ik_link_names[0] if ik.ik_link_names else "")
        return ik.pose_stamped, link or robot.tip_frame

    @staticmethod
    def _tip_links(table: LinkTable) -> str:
        return name_list([n for n in table.names() if table.tip_offset(n) is not None], 8)

    @staticmethod
    def _timeout(duration, limit: float) -> float:
        """The whole Duration in seconds, sub-second part included (0: the default)."""
        if duration.sec < 0 or not 0 <= duration.nanosec < 1_000_000_000:
            raise RequestError(INVALID_GOAL_CONSTRAINTS,
                               f"timeout sec={duration.sec} nanosec={duration.nanosec} is not "
                               "a duration >= 0")
        seconds = duration.sec + duration.nanosec * 1e-9
        if seconds > limit:
            raise RequestError(INVALID_GOAL_CONSTRAINTS,
                               f"timeout {seconds:g} s is above max_request_timeout "
                               f"({limit:g} s)")
        return seconds

    # -- robot states -------------------------------------------------------------------------
    def state(self, robot, robot_state, what: str):
        """(q of the chain, [(name, position)] of the message's other joints) from a
        RobotState: its joint_state by name; the chain joints it leaves out (all of them
        when it is empty, or is_diff) come from joint_states, as move_group takes the
        current state."""
        js = robot_state.joint_state
        too_long = joint_state_size_error(js, self._settings().limits.max_joint_state_length)
        if too_long:
            raise RequestError(INVALID_ROBOT_STATE, f"{what} too long: {too_long}")
        names, positions = list(js.name), list(js.position)
        if positions and not names:
            raise RequestError(INVALID_ROBOT_STATE,
                               f"{what}.joint_state has positions but no names")
        if len(names) != len(positions):
            raise RequestError(INVALID_ROBOT_STATE,
                               f"{what}.joint_state has {len(names)} names and "
                               f"{len(positions)} positions")
        if len(set(names)) != len(names):
            raise RequestError(INVALID_ROBOT_STATE, f"{what}.joint_state names a joint twice")
        if not all(math.isfinite(v) for v in positions):
            raise RequestError(INVALID_ROBOT_STATE, f"{what}.joint_state holds NaN or inf")
        index = self.table(robot).joint_index
        given = {n: v for n, v in zip(names, positions, strict=True) if n in index}
        others = [(n, v) for n, v in zip(names, positions, strict=True) if n not in index]
        if len(given) == robot.n:
            q = np.empty(robot.n)
            for n, v in given.items():
                q[index[n]] = v
            return q, others
        try:
            q = self._commander.measured_state().position.copy()
        except RequestError as exc:
            missing = [n for n in robot.joint_names if n not in given]
            raise RequestError(INVALID_ROBOT_STATE,
                               f"{what} lacks {name_list(missing)} and the current state "
                               f"cannot fill them: {exc}") from None
        for n, v in given.items():
            q[index[n]] = v
        return q, others

    # -- constraints --------------------------------------------------------------------------
    def _constraints(self, constraints, robot, table):
        """(narrowed limits or None, the check of the answer or None)."""
        if constraints.visibility_constraints:
            raise RequestError(INVALID_GOAL_CONSTRAINTS,
                               f"{len(constraints.visibility_constraints)} visibility "
                               "constraints: not supported by this node")
        limits = None
        if constraints.joint_constraints:
            lower, upper = robot.lower.copy(), robot.upper.copy()
            index = {name: i for i, name in enumerate(robot.joint_names)}
            for c in constraints.joint_constraints:
                i = index.get(c.joint_name)
                if i is None:
                    raise RequestError(INVALID_GOAL_CONSTRAINTS,
                                       f"joint constraint on {shorten(c.joint_name)}, which is "
                                       f"not a joint of the chain {robot.joint_names}")
                values = (c.position, c.tolerance_above, c.tolerance_below)
                if not all(math.isfinite(v) for v in values) or c.tolerance_above < 0 \
                        or c.tolerance_below < 0:
                    raise RequestError(INVALID_GOAL_CONSTRAINTS,
                                       f"joint constraint on {c.joint_name}: position "
                                       f"{c.position!r}, tolerances {c.tolerance_above!r} "
                                       f"above, {c.tolerance_below!r} below must be finite, "
                                       "the tolerances >= 0")
                lower[i] = max(lower[i], c.position - c.tolerance_below)
                upper[i] = min(upper[i], c.position + c.tolerance_above)
                if lower[i] > upper[i]:
                    raise RequestError(INVALID_GOAL_CONSTRAINTS,
                                       f"joint constraint on {c.joint_name} "
                                       f"[{c.position - c.tolerance_below:.6g}, "
                                       f"{c.position + c.tolerance_above:.6g}] leaves nothing "
                                       f"of its limits [{robot.lower[i]:.6g}, "
                                       f"{robot.upper[i]:.6g}]")
            limits = (lower, upper)
        checks = [self._position_check(k, c, robot, table)
                  for k, c in enumerate(constraints.position_constraints)]
        checks += [self._orientation_check(k, c, robot, table)
                   for k, c in enumerate(constraints.orientation_constraints)]
        if not checks:
            return limits, None

        def check(robot, q):
            frames = robot.fk(q, all_frames=True)
            for one in checks:
                one(frames)
        return limits, check

    def _constraint_frame(self, robot, c, what: str) -> np.ndarray:
        try:
            return self._frames.frame_pose(robot, c)
        except RequestError as exc:
            raise RequestError(FRAME_TRANSFORM_FAILURE, f"{what}: {exc}") from None

    def _known_link(self, table, name: str, what: str) -> None:
        if name not in table:
            raise RequestError(INVALID_GOAL_CONSTRAINTS,
                               f"{what} names the link {shorten(name)}, which is not a link "
                               f"of the robot ({name_list(table.names(), 8)})")

    def _position_check(self, k, c, robot, table):
        what = f"position constraint {k}"
        self._known_link(table, c.link_name, what)
        region = c.constraint_region
        if region.meshes:
            raise RequestError(INVALID_GOAL_CONSTRAINTS,
                               f"{what}: mesh regions are not supported (use primitives)")
        if not region.primitives or len(region.primitives) != len(region.primitive_poses):
            raise RequestError(INVALID_GOAL_CONSTRAINTS,
                               f"{what}: {len(region.primitives)} primitives and "
                               f"{len(region.primitive_poses)} primitive_poses; give at least "
                               "one primitive and one pose for each")
        base_from_frame = self._constraint_frame(robot, c, what)
        shapes = []
        for primitive, pose in zip(region.primitives, region.primitive_poses, strict=True):
            error = L.primitive_error(primitive.type, primitive.dimensions)
            if error:
                raise RequestError(INVALID_GOAL_CONSTRAINTS, f"{what}: {error}")
            try:
                T, _ = matrix_from_pose(pose)
            except IKError as exc:
                raise RequestError(INVALID_GOAL_CONSTRAINTS, f"{what}: {exc}") from None
            shapes.append((primitive.type, list(primitive.dimensions), base_from_frame @ T))
        offset = np.array([c.target_point_offset.x, c.target_point_offset.y,
                           c.target_point_offset.z, 1.0])
        if not np.all(np.isfinite(offset)):
            raise RequestError(INVALID_GOAL_CONSTRAINTS,
                               f"{what}: target_point_offset holds NaN or inf")
        link = c.link_name

        def check(frames):
            point = (table.pose(link, frames) @ offset)[:3]
            if not any(L.inside_primitive(kind, dims, T, point) for kind, dims, T in shapes):
                raise RequestError(self.Codes.GOAL_CONSTRAINTS_VIOLATED,
                                   f"{what}: the solution puts {link}'s point at "
                                   f"{np.round(point, 6).tolist()} (base frame), outside its "
                                   "region")
        return check

    def _orientation_check(self, k, c, robot, table):
        what = f"orientation constraint {k}"
        self._known_link(table, c.link_name, what)
        tolerances = np.array([c.absolute_x_axis_tolerance, c.absolute_y_axis_tolerance,
                               c.absolute_z_axis_tolerance])
        if not np.all(np.isfinite(tolerances)) or np.any(tolerances < 0):
            raise RequestError(INVALID_GOAL_CONSTRAINTS,
                               f"{what}: axis tolerances {tolerances.tolist()} must be finite "
                               "and >= 0")
        if c.parameterization not in (L.XYZ_EULER_ANGLES, L.ROTATION_VECTOR):
            raise RequestError(INVALID_GOAL_CONSTRAINTS,
                               f"{what}: parameterization {c.parameterization}; expected "
                               "XYZ_EULER_ANGLES (0) or ROTATION_VECTOR (1)")
        base_from_frame = self._constraint_frame(robot, c, what)
        try:
            from geometry_msgs.msg import Pose
            T, _ = matrix_from_pose(Pose(orientation=c.orientation))
        except IKError as exc:
            raise RequestError(INVALID_GOAL_CONSTRAINTS, f"{what}: {exc}") from None
        R_target = base_from_frame[:3, :3] @ T[:3, :3]
        link, kind = c.link_name, c.parameterization

        def check(frames):
            errors = L.orientation_errors(R_target, table.pose(link, frames)[:3, :3], kind)
            if np.any(np.abs(errors) > tolerances + 1e-12):
                raise RequestError(self.Codes.GOAL_CONSTRAINTS_VIOLATED,
                                   f"{what}: {link}'s orientation is off by "
                                   f"{np.round(errors, 6).tolist()} rad, tolerances "
                                   f"{tolerances.tolist()}")
        return check

    # -- compute_fk ---------------------------------------------------------------------------
    def _on_fk(self, request, response):
        try:
            try:
                self._answer_fk(request, response)
            except IKError as exc:
                raise request_error(exc) from None
        except RequestError as exc:
            response.pose_stamped, response.fk_link_names = [], []
            response.error_code.val = exc.code
            response.error_code.message = str(exc)
        except Exception as exc:
            self.logger.error(f"compute_fk failed unexpectedly: {exc!r}")
            response.pose_stamped, response.fk_link_names = [], []
            response.error_code.val = FAILURE
            response.error_code.message = f"internal error: {exc!r}"
        response.error_code.source = SOURCE
        return response

    def _answer_fk(self, request, response) -> None:
        solver = self._slot.solver
        if solver is None:
            raise RequestError(FAILURE, "no robot model yet (waiting for robot_description)")
        robot = solver.robot
        table = self.table(robot)
        limit = self._settings().limits.max_joint_state_length
        names = list(request.fk_link_names)
        if len(names) > limit:
            raise RequestError(self.Codes.INVALID_LINK_NAME,
                               f"{len(names)} fk_link_names; at most {limit} "
                               "(limits.max_joint_state_length)")
        unknown = [n for n in names if n not in table]
        if unknown:
            raise RequestError(self.Codes.INVALID_LINK_NAME,
                               f"fk_link_names {name_list([shorten(n) for n in unknown])} "
                               f"are not links of {robot.name} "
                               f"({name_list(table.names(), 12)})")
        frame_limit = self._settings().limits.max_frame_id_length
        if len(request.header.frame_id) > frame_limit:
            raise RequestError(FRAME_TRANSFORM_FAILURE,
                               f"header.frame_id of {len(request.header.frame_id)} characters; "
                               f"at most {frame_limit} (limits.max_frame_id_length)")
        base_from_frame = self._frames.frame_pose(robot, request)
        q, _ = self.state(robot, request.robot_state, "robot_state")
        frames = robot.fk(q, all_frames=True)
        frame_from_base = np.linalg.inv(base_from_frame)
        frame = request.header.frame_id.lstrip("/") or robot.base_frame
        stamp = self._clock.stamp()
        response.pose_stamped = [pose_stamped_from_matrix(frame_from_base @ table.pose(n, frames),
                                                          frame, stamp) for n in names]
        response.fk_link_names = names
        response.error_code.val = SUCCESS
        response.error_code.message = ""
