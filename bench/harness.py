"""The benches' processes: the node under test as a subprocess (``NodeProcess``, the one
launcher of `python -m ros2_residual_ik.ros.node`) and this process's rclpy side
(``BenchClient``). rclpy is imported when a client is made, not with this module."""
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time

from bench.common import ROOT, local_dds

PANDA = os.path.join(ROOT, "config", "panda.yaml")
TABLE = [0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]       # fixed frame `table`: x y z qx qy qz qw
TABLE_ARGS = ("-p", "fixed_frames.names:=[table]", "-p", f"fixed_frames.poses:={TABLE}")


def rss_kib(pid):
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


class NodeProcess:
    """The node as a subprocess with ``params_file`` and ``extra`` ROS arguments, in DDS
    domain ``domain`` on this machine only. Its output goes to the file ``log``, or without
    one is kept (``output``, once it has stopped); with ``sample_rss`` its RSS is read from
    /proc once a second (``rss``: (monotonic time, KiB))."""

    def __init__(self, domain, params_file, extra=(), log=None, log_level=None,
                 sample_rss=False):
        args = [sys.executable, "-m", "ros2_residual_ik.ros.node", "--ros-args",
                "--params-file", str(params_file), *extra]
        if log_level:
            args += ["--log-level", f"residual_ik:={log_level}"]
        self.log_path = log
        self._log = open(log, "w") if log else None
        self.proc = subprocess.Popen(args, cwd=ROOT, env=local_dds(dict(os.environ), domain),
                                     stdout=self._log or subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True)
        self.output = ""
        self.code = None
        self.rss = []
        self._stop = threading.Event()
        if sample_rss:
            threading.Thread(target=self._sample, daemon=True).start()

    def _sample(self):
        while not self._stop.is_set() and self.proc.poll() is None:
            kib = rss_kib(self.proc.pid)
            if kib is not None:
                self.rss.append((time.monotonic(), kib))
            self._stop.wait(1.0)

    def alive(self):
        return self.proc.poll() is None

    def cpu_seconds(self):
        """User + system CPU time the node has used [s] (all its threads)."""
        try:
            with open(f"/proc/{self.proc.pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        except OSError:
            return math.nan

    def send_signal(self, sig):
        if self.proc.poll() is None:
            self.proc.send_signal(sig)

    def wait(self, timeout=30.0):
        """The exit code once it has ended, or None if it had to be killed after
        ``timeout`` seconds."""
        self._stop.set()
        if self.proc.returncode is None:
            try:
                out, _ = self.proc.communicate(timeout=timeout)
                self.code = self.proc.returncode
            except subprocess.TimeoutExpired:
                self.proc.kill()
                out, _ = self.proc.communicate()
            self.output += out or ""
        if self._log:
            self._log.close()
        return self.code

    def stop(self, sig=signal.SIGINT, timeout=30.0):
        """Send ``sig`` (the node shuts down cleanly on SIGINT and SIGTERM) and wait."""
        self.send_signal(sig)
        return self.wait(timeout)


class BenchClient:
    """This process's side: an rclpy node in DDS domain ``domain`` with a SolveIK client and
    publishers of joint_states and target_pose; with ``outputs`` it also keeps every
    joint_trajectory (receive time, message) and the node's latest ~/stats.

    It spins on a thread of its own (``start``): spin_until_future_complete per call made
    rclpy's executor slower with every call (5 ms to 170 ms median over 1000 calls)."""

    def __init__(self, domain, name, depth=10, outputs=False, deep_service_queue=False,
                 trajectory_depth=100):
        import rclpy
        from geometry_msgs.msg import PoseStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String
        from trajectory_msgs.msg import JointTrajectory

        from ros2_residual_ik_interfaces.srv import SolveIK
        self.rclpy, self.SolveIK = rclpy, SolveIK
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        # a deep response queue: no answer may be lost on this side of the link
        qos = {"qos_profile": QoSProfile(depth=100_000, reliability=ReliabilityPolicy.RELIABLE)
               } if deep_service_queue else {}
        self.cli = self.node.create_client(SolveIK, "solve_ik", **qos)
        self.js_pub = self.node.create_publisher(JointState, "joint_states", depth)
        self.target_pub = self.node.create_publisher(PoseStamped, "target_pose", depth)
        self.lock = threading.Lock()
        self.trajectories = []
        self.stats = {}
        self.stats_count = 0
        self.thread = None
        if outputs:
            self.node.create_subscription(JointTrajectory, "joint_trajectory", self._on_traj,
                                          trajectory_depth)
            self.node.create_subscription(String, "residual_ik/stats", self._on_stats, 10)

    def _on_traj(self, msg):
        with self.lock:
            self.trajectories.append((time.monotonic(), msg))

    def _on_stats(self, msg):
        with self.lock:
            self.stats = json.loads(msg.data)
            self.stats_count += 1

    def start(self):
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()
        return self

    def fresh_stats(self, timeout=5.0):
        """The node's counters from a ~/stats message published after this call."""
        with self.lock:
            seen = self.stats_count
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            with self.lock:
                if self.stats_count >= seen + 2:
                    return dict(self.stats)
            time.sleep(0.05)
        with self.lock:
            return dict(self.stats)

    def take_trajectories(self):
        with self.lock:
            out, self.trajectories = self.trajectories, []
        return out

    def call(self, request, timeout=10.0, client=None):
        """The answer of ``client`` (the SolveIK client by default), or None if none came
        within ``timeout``."""
        done = threading.Event()
        future = (client or self.cli).call_async(request)
        future.add_done_callback(lambda _: done.set())
        done.wait(timeout)
        return future.result() if future.done() else None

    def close(self):
        self.executor.shutdown()
        if self.thread is not None:
            self.thread.join(5.0)
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.ctx)


def joint_state(robot, q, names=None, stamp=None):
    from sensor_msgs.msg import JointState
    msg = JointState()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.name = list(names if names is not None else robot.joint_names)
    msg.position = [float(v) for v in q]
    return msg


def pose_stamped(T, frame="", stamp=None):
    from ros2_residual_ik.ros.conversions import pose_stamped_from_matrix
    return pose_stamped_from_matrix(T, frame, stamp)
