"""The base of the node's components: each owns the ROS entities it creates. Those made
while configuring live until ``cleanup``, those made while activating until
``deactivate`` (a plain node runs configure and activate at once)."""
from __future__ import annotations

from rclpy.node import Node


class Component:
    """Owns publishers, subscriptions, services and timers of ``node``."""

    def __init__(self, node: Node):
        self._node = node
        self._configured: list = []
        self._active: list = []

    @property
    def logger(self):
        return self._node.get_logger()

    def configure(self) -> None:
        """Create the inputs and publishers (a lifecycle node's configure)."""

    def activate(self) -> None:
        """Open the outputs: services, timers, command inputs (a lifecycle activate)."""

    def deactivate(self) -> None:
        self._destroy(self._active)

    def cleanup(self) -> None:
        self.deactivate()
        self._destroy(self._configured)

    def _keep(self, entity, active: bool = False):
        (self._active if active else self._configured).append(entity)
        return entity

    def _destroy(self, entities: list) -> None:
        node = self._node
        destroy = {"Publisher": node.destroy_publisher,
                   "Subscription": node.destroy_subscription,
                   "Service": node.destroy_service, "Timer": node.destroy_timer}
        while entities:
            entity = entities.pop()
            destroy[type(entity).__name__](entity)
