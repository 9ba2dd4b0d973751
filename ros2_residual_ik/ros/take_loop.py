"""Services whose requests are taken off DDS by a thread of their own, not the executor's.

An rclpy executor takes a service's requests only when it wakes up, and every wake-up
rebuilds its wait set from every entity of the node, in Python, while it also runs the
node's timers and subscriptions. Under a flood the requests it has not taken yet wait in
the service's DDS queue (``service.qos_depth`` deep), and those beyond it are lost, unseen
by the node (issue 20: 6.9 % of a 1,000 req/s flood, at a take rate of 931/s).

A ``TakeLoop`` owns one thread that waits on its services alone (one rcl wait set: the
services and a guard condition) and, whenever one is ready, takes every request waiting
in it and hands each to that service's ``on_request(request, header)`` at once: the
callback files it in the ServiceQueue, or answers it busy when that is full. A
request's answer is sent later, from any thread, by ``TakenService.send``.

The services are the node's own (``node.create_service``: they are listed, introspected
and destroyed as any other), in a callback group that lets no executor run them, so that
the executor neither waits on nor takes them.
"""
from __future__ import annotations

import threading
from collections.abc import Callable
from contextlib import ExitStack

from rclpy.callback_groups import CallbackGroup
from rclpy.exceptions import InvalidHandle
from rclpy.guard_condition import GuardCondition
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.qos import QoSProfile

# Requests taken from one service before the loop looks at the others (and at close)
BURST = 256
# The longest the thread sleeps without looking at the context (it is woken at once
# when a service is added, removed or the loop closed)
IDLE_WAIT_NS = 500_000_000


class NotByExecutor(CallbackGroup):
    """A callback group no executor runs: its services are waited on and taken
    elsewhere (by a TakeLoop)."""

    def can_execute(self, entity) -> bool:
        return False

    def beginning_execution(self, entity) -> bool:
        return False

    def ending_execution(self, entity) -> None:
        pass


class TakenService:
    """One service of a TakeLoop: ``service`` is the rclpy Service, ``send(response,
    header)`` answers a request (thread-safe), ``close()`` takes it off the loop (the
    owner then destroys ``service``)."""

    def __init__(self, loop: TakeLoop, service, on_request: Callable):
        self._loop = loop
        self.service = service
        self._on_request = on_request
        self._request_type = service.srv_type.Request
        self._send_lock = threading.Lock()
        self.taken = 0              # requests taken so far

    def send(self, response, header) -> None:
        with self._send_lock:
            self.service.send_response(response, header)

    def close(self) -> None:
        self._loop.remove(self)

    def take_waiting(self, logger) -> None:
        """Take the requests waiting in DDS (up to BURST: a service still ready makes
        the next wait return at once) and hand each on."""
        handle = self.service.handle
        for _ in range(BURST):
            with handle:
                request, header = handle.service_take_request(self._request_type)
            if header is None:
                return
            self.taken += 1
            try:
                self._on_request(request, header)
            except Exception as exc:  # noqa: BLE001 - one bad request must not end the loop
                logger.error(f"{self.service.srv_name}: request not filed: {exc!r}")


class TakeLoop:
    """A thread that takes the requests of its services as soon as DDS has them."""

    def __init__(self, node, name: str = "take_loop"):
        self._node = node
        self._context = node.context
        self._group = NotByExecutor()
        self._lock = threading.Lock()
        self._services: list[TakenService] = []
        self._changed = True
        self._closed = False            # the thread is to end
        self._stopped = False           # close() has run
        self._wake = GuardCondition(None, None, context=self._context)
        self._context.on_shutdown(self._on_shutdown)
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def create_service(self, srv_type, name: str, qos: QoSProfile,
                       on_request: Callable) -> TakenService:
        """A service of the node whose requests this loop takes, each handed to
        ``on_request(request, header)`` on the loop's thread."""
        service = self._node.create_service(srv_type, name, _never_called,
                                            qos_profile=qos, callback_group=self._group)
        taken = TakenService(self, service, on_request)
        with self._lock:
            self._services.append(taken)
            self._changed = True
        self._wake.trigger()
        return taken

    def remove(self, taken: TakenService) -> None:
        with self._lock:
            if taken in self._services:
                self._services.remove(taken)
                self._changed = True
        self._wake_up()

    def close(self, timeout: float = 2.0) -> None:
        """Stop the thread (its services stay the node's to destroy)."""
        with self._lock:
            if self._stopped:
                return
            self._closed = self._stopped = True
        self._wake_up()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout)
        try:
            self._wake.destroy()
        except InvalidHandle:
            pass

    def _on_shutdown(self) -> None:
        """The context shuts down (its lock held): stop the thread without waiting for
        it, which may be about to ask the context whether it is still ok."""
        with self._lock:
            self._closed = True
        self._wake_up()

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def _wake_up(self) -> None:
        try:
            self._wake.trigger()
        except (InvalidHandle, RuntimeError):   # closed already, or the context is gone
            pass

    def _run(self) -> None:
        logger = self._node.get_logger()
        wait_set = None
        services: list[TakenService] = []
        while True:
            with self._lock:
                if self._closed:
                    return
                if self._changed:
                    services, self._changed = list(self._services), False
                    wait_set = None
            try:
                wait_set = self._wait_and_take(wait_set, services, logger)
            except InvalidHandle:       # a service or the context went: look again
                wait_set = None
                self._forget_destroyed(services)
            except Exception as exc:  # noqa: BLE001
                wait_set = None
                if self._context.ok():
                    logger.error(f"take loop: {exc!r}")
            if wait_set is None and not self._context.ok():
                return

    def _forget_destroyed(self, services) -> None:
        """Take the services destroyed without ``close`` off the loop."""
        for taken in services:
            try:
                with taken.service.handle:
                    pass
            except InvalidHandle:
                self.remove(taken)

    def _wait_and_take(self, wait_set, services, logger):
        """Wait and take the requests of every ready service, again and again, until the
        loop is closed or its services change (None: the context is gone); the wait
        set, to be used again."""
        with ExitStack() as entered:
            for taken in services:
                entered.enter_context(taken.service.handle)
            entered.enter_context(self._wake.handle)
            entered.enter_context(self._context.handle)
            if wait_set is None:
                wait_set = _rclpy.WaitSet(0, 1, 0, 0, len(services), 0,
                                          self._context.handle)
            while True:
                wait_set.clear_entities()
                for taken in services:
                    wait_set.add_service(taken.service.handle)
                wait_set.add_guard_condition(self._wake.handle)
                wait_set.wait(IDLE_WAIT_NS)
                ready = wait_set.get_ready_entities("service")
                for taken in services:
                    if taken.service.handle.pointer in ready:
                        taken.take_waiting(logger)
                with self._lock:
                    if self._closed or self._changed:
                        return wait_set
                if not ready and not self._context.ok():
                    return None


def _never_called(request, response):
    raise RuntimeError("a TakeLoop service's callback is not run by an executor")
