"""The solve_ik admission queue, without ROS: every job ends in exactly one of serve or
shed; a full queue refuses at once; a job that cannot start within max_wait is shed while
the workers are still busy; close sheds the waiting ones and waits for the running ones.
Waits are on conditions, never fixed sleeps before a count."""
import threading
import time

import pytest

from ros2_residual_ik.ros.service_queue import Job, ServiceQueue


class Recorder:
    def __init__(self, hold=None):
        self.lock = threading.Condition()
        self.served, self.shed = [], []
        self.hold = hold          # an Event the serve waits on (a long solve)
        self.started = threading.Semaphore(0)

    def serve(self, job):
        self.started.release()
        if self.hold is not None:
            assert self.hold.wait(10.0)
        with self.lock:
            self.served.append(job.payload)
            self.lock.notify_all()

    def drop(self, job, reason):
        with self.lock:
            self.shed.append((job.payload, reason))
            self.lock.notify_all()

    def wait_total(self, n, timeout=10.0):
        with self.lock:
            return self.lock.wait_for(lambda: len(self.served) + len(self.shed) >= n, timeout)


def test_every_job_is_served_once_in_order():
    rec = Recorder()
    q = ServiceQueue(1, capacity=1000, max_wait=30.0, serve=rec.serve, shed=rec.drop)
    for k in range(200):
        assert q.submit(Job(k)) is None
    assert rec.wait_total(200)
    assert rec.served == list(range(200)) and rec.shed == []
    assert q.close(1.0)


def test_full_queue_refuses_at_once_and_a_waiting_job_is_shed_while_workers_are_busy():
    hold = threading.Event()
    rec = Recorder(hold)
    q = ServiceQueue(1, capacity=3, max_wait=0.05, serve=rec.serve, shed=rec.drop)
    assert q.submit(Job("running")) is None
    assert rec.started.acquire(timeout=5.0)          # the worker is now held
    for k in range(3):
        assert q.submit(Job(k)) is None
    assert q.submit(Job("one too many")) == "queue full"
    # the worker is still held: the reaper sheds the three waiting jobs after max_wait
    assert rec.wait_total(3)
    assert sorted(p for p, _ in rec.shed) == [0, 1, 2]
    assert all(reason == "waited" for _, reason in rec.shed)
    assert rec.served == []
    hold.set()
    assert rec.wait_total(4)
    assert rec.served == ["running"]
    assert q.close(1.0)


def test_a_job_shed_by_the_reaper_waited_about_max_wait():
    hold = threading.Event()
    rec = Recorder(hold)
    q = ServiceQueue(1, capacity=10, max_wait=0.1, serve=rec.serve, shed=rec.drop)
    q.submit(Job("running"))
    assert rec.started.acquire(timeout=5.0)
    job = Job("waiting")
    q.submit(job)
    assert rec.wait_total(1)
    waited = time.monotonic() - job.arrival
    assert waited >= 0.1               # never shed before max_wait (no upper bound asserted)
    hold.set()
    q.close(1.0)


def test_close_sheds_the_waiting_and_waits_for_the_running():
    hold = threading.Event()
    rec = Recorder(hold)
    q = ServiceQueue(2, capacity=10, max_wait=30.0, serve=rec.serve, shed=rec.drop)
    q.submit(Job("a"))
    q.submit(Job("b"))
    assert rec.started.acquire(timeout=5.0) and rec.started.acquire(timeout=5.0)
    q.submit(Job("c"))
    assert not q.close(0.05)        # a and b are still running
    assert rec.shed == [("c", "shutdown")]
    assert q.submit(Job("d")) == "shutdown"
    hold.set()
    assert rec.wait_total(3)
    assert sorted(rec.served) == ["a", "b"]
    assert q.close(1.0)


def test_two_workers_serve_side_by_side():
    hold = threading.Event()
    rec = Recorder(hold)
    q = ServiceQueue(2, capacity=10, max_wait=30.0, serve=rec.serve, shed=rec.drop)
    q.submit(Job(1))
    q.submit(Job(2))
    # both start although neither has finished
    assert rec.started.acquire(timeout=5.0) and rec.started.acquire(timeout=5.0)
    assert q.pending() == (0, 2)
    hold.set()
    assert rec.wait_total(2)
    q.close(1.0)


@pytest.mark.parametrize("workers, capacity, max_wait", [(0, 1, 1.0), (1, 0, 1.0),
                                                         (1, 1, 0.0)])
def test_bad_settings_are_refused(workers, capacity, max_wait):
    with pytest.raises(ValueError):
        ServiceQueue(workers, capacity, max_wait, serve=print, shed=print)


def test_shed_waiting_answers_the_waiting_and_wait_idle_waits_for_the_running():
    hold = threading.Event()
    rec = Recorder(hold)
    q = ServiceQueue(1, capacity=10, max_wait=30.0, serve=rec.serve, shed=rec.drop)
    q.submit(Job("running"))
    assert rec.started.acquire(timeout=5.0)
    q.submit(Job("waiting"))
    q.shed_waiting("inactive")
    assert rec.shed == [("waiting", "inactive")]
    assert not q.wait_idle(0.05)
    hold.set()
    assert q.wait_idle(5.0)
    assert rec.served == ["running"]
    assert q.submit(Job("later")) is None          # still open
    assert rec.wait_total(3)
    q.close(1.0)
