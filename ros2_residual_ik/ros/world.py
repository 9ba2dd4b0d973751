"""The world model's ROS side: obstacles from ~/obstacles (Obstacle messages) and the
~/apply_obstacles service, in any frame the target frames resolve, into the robot's
collision World (model/collision.py), where every solver's checker sees them. Obstacles
stay when a new robot model is installed."""
from __future__ import annotations

from ..errors import IKError
from ..model.collision import World
from .codes import INVALID_GOAL_CONSTRAINTS, RequestError, request_error
from .component import Component
from .interfaces import interfaces
from .shapes import obstacle_of_parts


class ObstacleWorld(Component):
    """Owns ~/obstacles and ~/apply_obstacles (configure to cleanup)."""

    def __init__(self, node, slot, frames, counters, callback_group=None):
        super().__init__(node)
        self._slot = slot
        self._frames = frames
        self._counters = counters
        self._group = callback_group
        msg, srv = interfaces()
        self._Obstacle, self._Apply = msg.Obstacle, srv.ApplyObstacles
        self.Obstacle = msg.Obstacle    # what other inputs (/collision_object) hand over

    def configure(self) -> None:
        self._keep(self._node.create_subscription(
            self._Obstacle, "~/obstacles", self._on_obstacle, 10,
            callback_group=self._group))
        self._keep(self._node.create_service(
            self._Apply, "~/apply_obstacles", self._on_apply, callback_group=self._group))

    def world(self) -> World | None:
        robot = self._slot.robot
        model = robot.collision if robot is not None else None
        return model.world if model is not None else None

    def adopt(self, solver) -> None:
        """Carry the obstacles over to a newly installed robot model."""
        old, model = self.world(), solver.robot.collision
        if old is None or model is None or model.world is old:
            return
        for item in old.obstacles():
            model.world.add(item)

    # -- messages -----------------------------------------------------------------------
    def _on_obstacle(self, msg) -> None:
        try:
            self.logger.info(self.apply([msg]))
        except RequestError as exc:
            self.logger.warning(f"obstacle {msg.id!r} not applied: {exc}",
                                throttle_duration_sec=1.0)

    def _on_apply(self, request, response):
        try:
            response.message = self.apply(list(request.obstacles))
            response.success = True
        except RequestError as exc:
            response.success = False
            response.message = f"nothing applied: {exc}"
        except Exception as exc:     # never take the node down over one request
            self.logger.error(f"apply_obstacles failed unexpectedly: {exc!r}")
            response.success = False
            response.message = f"internal error: {exc!r}"
        return response

    def apply(self, messages) -> str:
        """Apply Obstacle messages in order, all or none. Raises RequestError."""
        world = self.world()
        robot = self._slot.robot
        if world is None:
            raise RequestError(INVALID_GOAL_CONSTRAINTS,
                               "the robot has no collision model (no geometry, or "
                               "collision.enabled false): obstacles cannot be checked")
        known = {item.id for item in world.obstacles()}
        steps = []
        for msg in messages:
            steps.append(self._change(robot, msg, known))
        for step in steps:
            step(world)
        self._counters.count("obstacle_updates", len(messages))
        names = ", ".join(f"{m.id or '*'} ({_OPERATIONS.get(m.operation, '?')})"
                          for m in messages)
        return f"applied {len(messages)}: {names}; {len(world)} obstacles"

    def _change(self, robot, msg, known: set):
        """The change ``msg`` asks for, checked (frames resolved now), as a function of
        the World; ``known`` tracks the ids as the earlier changes leave them."""
        ops = self._Obstacle
        oid = msg.id
        if msg.operation == ops.REMOVE:
            if not oid:
                known.clear()
                return lambda world: world.clear()
            if oid not in known:
                raise RequestError(INVALID_GOAL_CONSTRAINTS, f"no obstacle {oid!r} to "
                                   f"remove (known: {', '.join(sorted(known)) or 'none'})")
            known.discard(oid)
            return lambda world: world.remove(oid)
        if not oid:
            raise RequestError(INVALID_GOAL_CONSTRAINTS, "an obstacle needs an id")
        try:
            frame_pose, _, _ = self._frames.target_in_base(robot, msg.pose)
        except IKError as exc:
            raise request_error(exc) from None
        if msg.operation == ops.MOVE:
            if oid not in known:
                raise RequestError(INVALID_GOAL_CONSTRAINTS, f"no obstacle {oid!r} to move "
                                   f"(known: {', '.join(sorted(known)) or 'none'})")
            return lambda world: world.move(oid, frame_pose)
        if msg.operation not in (ops.ADD, ops.APPEND):
            raise RequestError(INVALID_GOAL_CONSTRAINTS,
                               f"operation {msg.operation}; expected ADD=0, REMOVE=1, "
                               "MOVE=2 or APPEND=3")
        item = obstacle_of_parts(oid, frame_pose, msg.primitives, msg.primitive_poses,
                                 msg.meshes, msg.mesh_poses)
        known.add(oid)
        if msg.operation == ops.APPEND:
            return lambda world: world.append(item)
        return lambda world: world.add(item)


_OPERATIONS = {0: "add", 1: "remove", 2: "move", 3: "append"}
