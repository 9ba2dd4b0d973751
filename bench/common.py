"""What the benchmarks share: the repository root, local-only DDS, percentiles, progress
lines, the joint range and the teleop circle, a run's header and its result files. No ROS
imports here."""
import datetime
import json
import os
import platform
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RESULTS = os.path.join(ROOT, "bench", "results")

RADIUS, TURN_HZ = 0.05, 0.25       # the teleop circle: 5 cm, one turn every 4 s


def local_dds(env=None, domain=None):
    """DDS discovery on this machine only, and in ``domain`` if given, set in ``env``
    (os.environ by default); returns ``env``."""
    env = os.environ if env is None else env
    if domain is not None:
        env["ROS_DOMAIN_ID"] = str(domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_LOCALHOST_ONLY", None)   # deprecated in Jazzy; the range above says it
    return env


def wait_for(predicate, timeout=10.0, period=0.01):
    """Poll ``predicate`` every ``period`` seconds until it holds or ``timeout`` passes;
    its last value."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(period)
    return predicate()


def percentiles(values, unit=""):
    """Count, median, p90, p99, max and mean of ``values``; with ``unit`` every key but n
    ends in it (``median_ms``). ``{"n": 0}`` for no values."""
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return {"n": 0}
    tail = f"_{unit}" if unit else ""
    return {"n": int(a.size), f"median{tail}": float(np.median(a)),
            f"p90{tail}": float(np.percentile(a, 90)),
            f"p99{tail}": float(np.percentile(a, 99)),
            f"max{tail}": float(np.max(a)), f"mean{tail}": float(np.mean(a))}


def progress(bench, text):
    print(f"[{bench} {time.strftime('%H:%M:%S')}] {text}", file=sys.stderr, flush=True)


def joint_range(robot):
    """(lower, upper) to draw joints from: the limits, (-pi, pi) for continuous joints."""
    return (np.where(robot.limited, robot.lower, -np.pi),
            np.where(robot.limited, robot.upper, np.pi))


def home(robot):
    """A pose away from singularities: 30 % of the way from the middle to the upper limits."""
    q = robot.mid + 0.3 * (np.where(robot.limited, robot.upper, np.pi) - robot.mid)
    return np.clip(q, robot.lower, robot.upper)


def circle(T0, t):
    """The teleop target ``t`` seconds into the circle that starts at ``T0``."""
    T = T0.copy()
    phase = 2 * np.pi * TURN_HZ * t
    T[:3, 3] += RADIUS * np.array([np.cos(phase) - 1.0, np.sin(phase), 0.0])
    return T


def circle_points(T0, t):
    """The circle's positions at the times ``t`` (array), as ``circle`` gives them."""
    phase = 2 * np.pi * TURN_HZ * np.asarray(t)
    return T0[:3, 3] + RADIUS * np.stack([np.cos(phase) - 1.0, np.sin(phase),
                                          np.zeros_like(phase)], axis=1)


def load_average():
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def report_header(script, argv, settings):
    """The start of a run's report: date, command, machine, settings, load average."""
    return {"date": datetime.datetime.now().isoformat(timespec="seconds"),
            "command": " ".join([f"bench/{script}"] + (argv or sys.argv[1:])),
            "machine": f"{platform.platform()}, {os.cpu_count()} CPUs, Python "
                       f"{platform.python_version()}",
            "settings": settings, "load_start": load_average()}


def write_report(out, name, report, text, **json_options):
    """``out``/<name>-<time>.json and .md; returns the path without the ending."""
    base = os.path.join(out, f"{name}-{time.strftime('%Y%m%d-%H%M%S')}")
    with open(base + ".json", "w") as f:
        json.dump(report, f, **json_options)
    with open(base + ".md", "w") as f:
        f.write(text)
    return base
