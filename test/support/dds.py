"""The DDS environment of a test session: a domain of its own (from the process id) and
discovery on this machine only, so that parallel runs do not cross-talk. conftest.py's
session fixture ``dds_domain`` calls ``isolate`` once, before any rclpy context exists."""
import os

from bench.common import local_dds


def isolate(pid=None) -> int:
    """Set the session's domain and loopback-only discovery in os.environ; the domain."""
    domain = 10 + (os.getpid() if pid is None else pid) % 200
    local_dds(os.environ, domain)
    return domain
