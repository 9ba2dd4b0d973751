"""MoveIt's ``/collision_object`` topic (moveit_msgs/CollisionObject) into the world model:
a planning-scene publisher (pymoveit2's ``add_collision_box``, MoveIt's
PlanningSceneInterface, RViz's scene tools) populates this node as it does move_group.

Each message becomes one change of ObstacleWorld (ros/world.py), with its checks: ADD,
REMOVE (an empty id removes all), APPEND and MOVE, primitives and meshes with their poses
relative to the object's ``pose``, ``header.frame_id`` through the node's frames at the
stamp. What the world cannot hold is refused with a warning naming it: planes (use a
thin box), an unknown operation. ``type`` and the subframes are not needed to check
collisions and are not read.
"""
from __future__ import annotations

from geometry_msgs.msg import PoseStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .codes import INVALID_GOAL_CONSTRAINTS, RequestError
from .component import Component

TOPIC = "/collision_object"
# as move_group's subscription: reliable, keep the last 100 (volatile: a publisher's
# latched scene is the planning scene service's job)
QOS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                 reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.VOLATILE)


class CollisionObjectInput(Component):
    """Owns the /collision_object subscription (configure to cleanup)."""

    def __init__(self, node, settings, world, callback_group=None):
        super().__init__(node)
        self._settings = settings
        self._world = world
        self._group = callback_group
        self.applied = 0
        self.refused = 0

    def configure(self) -> None:
        if not self._settings().moveit.enabled:
            return
        try:
            from moveit_msgs.msg import CollisionObject
        except ImportError:
            return          # MoveItServices says why, once
        self._CollisionObject = CollisionObject
        self._keep(self._node.create_subscription(
            CollisionObject, TOPIC, self._on_object, QOS, callback_group=self._group))

    def _on_object(self, msg) -> None:
        try:
            text = self._world.apply([self.obstacle(msg)])
        except RequestError as exc:
            self.refused += 1
            self.logger.warning(f"collision_object {msg.id!r} not applied: {exc}",
                                throttle_duration_sec=1.0)
            return
        except Exception as exc:    # never take the node down over one message
            self.refused += 1
            self.logger.error(f"collision_object {msg.id!r} failed unexpectedly: {exc!r}")
            return
        self.applied += 1
        self.logger.info(f"collision_object: {text}")

    def obstacle(self, msg):
        """The world's Obstacle message for a CollisionObject. Raises RequestError."""
        Obstacle = self._world.Obstacle
        C = self._CollisionObject
        operations = {C.ADD: Obstacle.ADD, C.REMOVE: Obstacle.REMOVE,
                      C.APPEND: Obstacle.APPEND, C.MOVE: Obstacle.MOVE}
        operation = operations.get(msg.operation)
        if operation is None:
            raise RequestError(INVALID_GOAL_CONSTRAINTS,
                               f"operation {msg.operation}; expected ADD=0, REMOVE=1, "
                               "APPEND=2 or MOVE=3")
        if msg.planes and operation in (Obstacle.ADD, Obstacle.APPEND):
            raise RequestError(INVALID_GOAL_CONSTRAINTS,
                               f"{len(msg.planes)} planes: planes are not supported "
                               "(use a thin box)")
        out = Obstacle(id=msg.id, operation=operation,
                       pose=PoseStamped(header=msg.header, pose=msg.pose))
        if operation in (Obstacle.ADD, Obstacle.APPEND):
            out.primitives, out.primitive_poses = list(msg.primitives), list(msg.primitive_poses)
            out.meshes, out.mesh_poses = list(msg.meshes), list(msg.mesh_poses)
        return out
