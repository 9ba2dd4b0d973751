"""Admission control for the solve_ik service: a bounded queue in front of the solver
workers, so that a request beyond capacity is answered "busy" quickly instead of waiting
without bound or being dropped.

A request is refused at once when ``capacity`` requests are already waiting. One that has
waited ``max_wait`` seconds while every worker was busy is taken off the queue and answered
busy by the queue's own reaper thread, so that no request waits longer than that, however
long the solves in progress take. (While a worker is free, a request is never shed: a late
wake-up of that worker is scheduling delay, not a lack of capacity.) Every submitted job
ends in exactly one of ``serve`` (on a worker) or ``shed`` (on the reaper or ``close``).
No ROS here.
"""
from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any


@dataclass
class Job:
    """One request: its payload and when it was taken off the DDS queue [monotonic s]."""

    payload: Any
    arrival: float = field(default_factory=time.monotonic)


class ServiceQueue:
    """``workers`` threads run ``serve(job)``; ``shed(job, reason)`` answers a job that
    is not served ("queue full" at submit, "waited" past ``max_wait``, "shutdown")."""

    def __init__(self, workers: int, capacity: int, max_wait: float,
                 serve: Callable[[Job], None], shed: Callable[[Job, str], None],
                 name: str = "service") -> None:
        if workers < 1 or capacity < 1 or not max_wait > 0:
            raise ValueError("workers and capacity must be >= 1 and max_wait > 0")
        self.capacity = capacity
        self.max_wait = max_wait
        self._serve = serve
        self._shed = shed
        self._queue: deque[Job] = deque()
        lock = threading.Lock()
        self._cond = threading.Condition(lock)         # workers wait on this one
        self._head = threading.Condition(lock)         # the reaper, for a new head
        self._busy = 0          # jobs being served
        self._workers = workers
        self._closed = False
        self._waiting_idle = 0  # wait_idle callers
        self._threads = [threading.Thread(target=self._work, name=f"{name}_worker_{k}",
                                          daemon=True) for k in range(workers)]
        self._threads.append(threading.Thread(target=self._reap, name=f"{name}_reaper",
                                              daemon=True))
        for t in self._threads:
            t.start()

    def submit(self, job: Job) -> str | None:
        """Queue ``job``; None, or the reason it was refused (then the caller answers it:
        ``shed`` is not called for a refused job)."""
        with self._cond:
            if self._closed:
                return "shutdown"
            if len(self._queue) >= self.capacity:
                return "queue full"
            self._queue.append(job)
            self._cond.notify()
            if len(self._queue) == 1:
                self._head.notify()     # the reaper sleeps until the head's deadline
        return None

    def pending(self) -> tuple[int, int]:
        """(waiting, being served)."""
        with self._cond:
            return len(self._queue), self._busy

    def shed_waiting(self, reason: str) -> None:
        """Answer every waiting job with ``shed(job, reason)``; new ones are still taken."""
        with self._cond:
            waiting = list(self._queue)
            self._queue.clear()
        for job in waiting:
            self._shed(job, reason)

    def wait_idle(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s until no job is being served; True when none is."""
        end = time.monotonic() + timeout
        with self._cond:
            self._waiting_idle += 1
            try:
                while self._busy and time.monotonic() < end:
                    self._cond.wait(max(0.0, end - time.monotonic()))
                return self._busy == 0
            finally:
                self._waiting_idle -= 1

    def close(self, timeout: float) -> bool:
        """Refuse new jobs, shed the waiting ones, and wait up to ``timeout`` s for the
        ones being served; True when none is left."""
        with self._cond:
            self._closed = True
            waiting = list(self._queue)
            self._queue.clear()
            self._cond.notify_all()
            self._head.notify_all()
        for job in waiting:
            self._shed(job, "shutdown")
        end = time.monotonic() + timeout
        with self._cond:
            while self._busy and time.monotonic() < end:
                self._cond.wait(max(0.0, end - time.monotonic()))
            return self._busy == 0

    def _take(self) -> Job | None:
        """The next job for a worker, waiting for one; None when closed."""
        with self._cond:
            while not self._queue and not self._closed:
                self._cond.wait()
            if self._closed:
                return None
            self._busy += 1
            job = self._queue.popleft()
            if self._queue and self._busy >= self._workers:
                self._head.notify()     # all busy now: the reaper times the new head
            return job

    def _work(self) -> None:
        while True:
            job = self._take()
            if job is None:
                return
            try:
                self._serve(job)
            finally:
                with self._cond:
                    self._busy -= 1
                    if self._closed or self._waiting_idle:
                        self._cond.notify_all()     # close() or wait_idle() waits
                    elif self._queue:
                        self._head.notify()         # a worker was freed: recheck the head

    def _reap(self) -> None:
        """Shed the jobs at the head of the queue once they have waited ``max_wait`` while
        every worker is busy (the queue is in arrival order, so the head expires first)."""
        while True:
            expired = []
            with self._cond:
                if self._closed:
                    return
                now = time.monotonic()
                all_busy = self._busy >= self._workers
                while all_busy and self._queue and \
                        now - self._queue[0].arrival > self.max_wait:
                    expired.append(self._queue.popleft())
                if not expired:
                    wait = None
                    if self._queue and all_busy:
                        wait = max(0.0, self._queue[0].arrival + self.max_wait - now) + 1e-4
                    elif self._queue:
                        wait = self.max_wait     # a free worker is about to take it
                    self._head.wait(wait)
                    continue
            for job in expired:
                self._shed(job, "waited")
