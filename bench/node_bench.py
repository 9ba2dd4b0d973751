#!/usr/bin/env python3
"""Benchmark of the residual_ik node over real DDS on loopback.

    .venv/bin/python bench/node_bench.py                       # 3 robots, 1000 calls, 30 s
    .venv/bin/python bench/node_bench.py --calls 200 --stream-seconds 5   # quick

For each robot the node runs as a subprocess (`python -m ros2_residual_ik.ros.node
--params-file config/<robot>.yaml`) in a DDS domain of its own, and this process is its
client:

1. Service round trip: --calls SolveIK calls, timed from call_async to the answer
   (request, solve, response, DDS both ways). Two target sets: "near" (the target is
   FK(q) and the seed q plus up to 0.1 rad per joint, as in tracking) and "random" (the
   target is FK(q), q uniform within the limits, seed the middle of the limits).
2. Topic stream: target_pose at --rate Hz for --stream-seconds along a 5 cm circle, header
   stamped at sending; joint_states are published at the same rate. Every
   joint_trajectory received is matched to the target it ends on (FK of its last point)
   to give the lag from sending the target to receiving its trajectory. The node's own
   counters (~/stats) give the superseded (dropped) and stale targets.

Results: bench/results/node_bench-<time>.json and .md (gitignored); progress on stderr.
"""
import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
import threading
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from geometry_msgs.msg import PoseStamped  # noqa: E402
from rcl_interfaces.srv import GetParameters  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from ros2_residual_ik import load_robot  # noqa: E402
from ros2_residual_ik.ros.conversions import pose_stamped_from_matrix  # noqa: E402
from ros2_residual_ik_interfaces.srv import SolveIK  # noqa: E402

SEVEN_DOF = ["seed_7dof", "panda", "iiwa14"]


def progress(text):
    print(f"[node_bench {time.strftime('%H:%M:%S')}] {text}", file=sys.stderr, flush=True)


def pose_msg(T, stamp=None):
    return pose_stamped_from_matrix(T, "", stamp)


def percentiles(values_ms):
    a = np.asarray(values_ms, dtype=float)
    if a.size == 0:
        return {}
    return {"n": int(a.size), "median_ms": float(np.median(a)),
            "p90_ms": float(np.percentile(a, 90)), "p99_ms": float(np.percentile(a, 99)),
            "max_ms": float(np.max(a)), "mean_ms": float(np.mean(a))}


class Client:
    def __init__(self, domain, robot):
        self.robot = robot
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = rclpy.create_node("node_bench", context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.cli = self.node.create_client(SolveIK, "solve_ik")
        self.param_cli = self.node.create_client(GetParameters, "residual_ik/get_parameters")
        self.js_pub = self.node.create_publisher(JointState, "joint_states", 10)
        self.target_pub = self.node.create_publisher(PoseStamped, "target_pose", 10)
        self.lock = threading.Lock()
        self.trajectories = []   # (receive time, last point positions)
        self.stats = {}
        self.node.create_subscription(JointTrajectory, "joint_trajectory", self._on_traj, 100)
        self.node.create_subscription(String, "residual_ik/stats", self._on_stats, 10)

    def _on_traj(self, msg):
        t = time.monotonic()
        with self.lock:
            self.trajectories.append((t, np.array(msg.points[-1].positions)))

    def _on_stats(self, msg):
        with self.lock:
            self.stats = json.loads(msg.data)

    def start(self):
        """Spin on a thread of its own. (spin_until_future_complete per call made
        rclpy's executor slower with every call: 5 ms to 170 ms median over 1000 calls.)"""
        self.spinner = threading.Thread(target=self.executor.spin, daemon=True)
        self.spinner.start()

    def call(self, request, timeout=10.0, client=None):
        done = threading.Event()
        future = (client or self.cli).call_async(request)
        future.add_done_callback(lambda _: done.set())
        done.wait(timeout)
        return future.result()

    def publish_state(self, q):
        msg = JointState()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.name = self.robot.joint_names
        msg.position = [float(v) for v in q]
        self.js_pub.publish(msg)

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def service_bench(client, robot, calls, rng, label):
    rows = []
    lo = np.where(robot.limited, robot.lower, -np.pi)
    hi = np.where(robot.limited, robot.upper, np.pi)
    for k in range(calls):
        q = rng.uniform(lo, hi)
        req = SolveIK.Request()
        req.target = pose_msg(robot.fk(q))
        if label == "near":
            seed = np.clip(q + rng.uniform(-0.1, 0.1, robot.n), lo, hi)
        else:
            seed = robot.mid.copy()
        req.seed.name = robot.joint_names
        req.seed.position = [float(v) for v in seed]
        t0 = time.perf_counter()
        res = client.call(req)
        dt = time.perf_counter() - t0
        rows.append((dt * 1e3, bool(res is not None and res.success),
                     res.solve_time * 1e3 if res is not None else float("nan")))
        if (k + 1) % max(1, calls // 4) == 0:
            done = np.array([r[0] for r in rows])
            progress(f"  {robot.name} {label}: {k + 1}/{calls} calls, median "
                     f"{np.median(done):.2f} ms, p99 {np.percentile(done, 99):.2f} ms")
    rt = [r[0] for r in rows]
    summary = percentiles(rt)
    summary["success_rate"] = float(np.mean([r[1] for r in rows]))
    summary["solve_time"] = percentiles([r[2] for r in rows])
    summary["overhead_median_ms"] = float(np.median(np.array(rt) - np.array(
        [r[2] for r in rows])))
    return summary


def transport_baseline(client, calls):
    """Round trip of the node's own get_parameters service: the same executor and DDS
    path with (almost) no work in the callback."""
    client.param_cli.wait_for_service(timeout_sec=10.0)
    req = GetParameters.Request(names=["solver.tolerance"])
    times = []
    for _ in range(calls):
        t0 = time.perf_counter()
        client.call(req, client=client.param_cli)
        times.append((time.perf_counter() - t0) * 1e3)
    return percentiles(times)


def stream_bench(client, robot, seconds, rate):
    q_home = robot.mid + 0.3 * (np.where(robot.limited, robot.upper, np.pi) - robot.mid)
    q_home = np.clip(q_home, robot.lower, robot.upper)
    T0 = robot.fk(q_home)
    period = 1.0 / rate
    count = int(seconds * rate)
    sent = []  # (send time, target position)
    for _ in range(20):  # let the node know the state before the first target
        client.publish_state(q_home)
        time.sleep(0.01)
    with client.lock:
        client.trajectories.clear()
    start = time.monotonic()
    next_report = start + 5.0
    for k in range(count):
        deadline = start + k * period
        wait = deadline - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        phase = 2 * np.pi * k / (rate * 4.0)  # one turn every 4 s
        T = T0.copy()
        T[:3, 3] += 0.05 * np.array([np.cos(phase) - 1.0, np.sin(phase), 0.0])
        client.publish_state(q_home)
        msg = pose_msg(T, client.node.get_clock().now().to_msg())
        t = time.monotonic()
        client.target_pub.publish(msg)
        sent.append((t, T[:3, 3].copy()))
        if t >= next_report:
            with client.lock:
                got = len(client.trajectories)
            progress(f"  {robot.name} stream: {k + 1}/{count} targets sent, {got} "
                     "trajectories received")
            next_report += 5.0
    time.sleep(1.5)  # the last trajectories and a stats message
    with client.lock:
        trajectories = list(client.trajectories)
        stats = dict(client.stats)
    # Match every trajectory to the target its last point reaches.
    sent_t = np.array([s[0] for s in sent])
    sent_p = np.array([s[1] for s in sent])
    lags, lag_index, unmatched = [], [], 0
    for t, q in trajectories:
        p = robot.fk(q)[:3, 3]
        # The circle repeats: the latest target sent before t that this pose reaches.
        d = np.linalg.norm(sent_p - p, axis=1)
        hits = np.flatnonzero((d <= 1e-4) & (sent_t <= t))
        if hits.size == 0:
            unmatched += 1
            continue
        i = int(hits[-1])
        lags.append((t - sent_t[i]) * 1e3)
        lag_index.append(i)
    thirds = np.array_split(np.array(lags), 3) if lags else []
    return {"targets_sent": count, "rate_hz": rate, "seconds": seconds,
            "trajectories_received": len(trajectories), "unmatched": unmatched,
            "distinct_targets_followed": len(set(lag_index)),
            "lag": percentiles(lags),
            "lag_median_by_third_ms": [float(np.median(x)) for x in thirds if len(x)],
            "node_stats": stats}


def run_robot(name, args, domain):
    config = name if name.endswith(".yaml") else os.path.join(ROOT, "config", f"{name}.yaml")
    robot = load_robot(config)
    robot.fk(robot.mid)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    log = open(os.path.join(args.out, f"node-{robot.name}.log"), "w")
    proc = subprocess.Popen([sys.executable, "-m", "ros2_residual_ik.ros.node", "--ros-args",
                             "--params-file", config, "--log-level", "residual_ik:=warn"],
                            cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
    client = Client(domain, robot)
    client.start()
    try:
        if not client.cli.wait_for_service(timeout_sec=120.0):
            raise RuntimeError(f"node for {name} did not come up; see {log.name}")
        rng = np.random.default_rng(args.seed)
        progress(f"{robot.name}: warm-up ({args.warmup} calls)")
        service_bench(client, robot, args.warmup, rng, "near")
        out = {"robot": robot.name, "n": robot.n, "config": os.path.relpath(config, ROOT)}
        progress(f"{robot.name}: transport baseline (get_parameters), {args.calls} calls")
        out["baseline_get_parameters"] = transport_baseline(client, args.calls)
        for label in ("near", "random"):
            progress(f"{robot.name}: service, {args.calls} {label} targets")
            out[f"service_{label}"] = service_bench(client, robot, args.calls, rng, label)
        if args.stream_seconds > 0:
            progress(f"{robot.name}: topic stream {args.rate:g} Hz for "
                     f"{args.stream_seconds:g} s")
            out["stream"] = stream_bench(client, robot, args.stream_seconds, args.rate)
        return out
    finally:
        client.close()
        proc.send_signal(2)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
        log.close()


def markdown(report):
    lines = [f"# Node benchmark ({report['date']})", "",
             f"Command: `{report['command']}`  ", f"Machine: {report['machine']}  ",
             f"Load average at start / end: {report['load_start']} / {report['load_end']}", "",
             "## Service round trip (call_async to answer, over DDS)", "",
             "| robot | targets | calls | success | median ms | p90 ms | p99 ms | max ms "
             "| solve median ms | overhead median ms |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in report["robots"]:
        b = r["baseline_get_parameters"]
        lines.append(f"| {r['robot']} | get_parameters (transport baseline) | {b['n']} | - "
                     f"| {b['median_ms']:.2f} | {b['p90_ms']:.2f} | {b['p99_ms']:.2f} "
                     f"| {b['max_ms']:.2f} | - | - |")
        for label in ("near", "random"):
            s = r[f"service_{label}"]
            lines.append(f"| {r['robot']} | {label} | {s['n']} | {100 * s['success_rate']:.1f} % "
                         f"| {s['median_ms']:.2f} | {s['p90_ms']:.2f} | {s['p99_ms']:.2f} "
                         f"| {s['max_ms']:.2f} | {s['solve_time']['median_ms']:.2f} "
                         f"| {s['overhead_median_ms']:.2f} |")
    if any("stream" in r for r in report["robots"]):
        lines += ["", "## Topic stream (target_pose -> joint_trajectory)", "",
                  "| robot | rate | sent | trajectories | followed | lag median ms "
                  "| lag p99 ms | lag max ms | lag median by third ms | superseded | stale "
                  "| failed |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in report["robots"]:
            s = r.get("stream")
            if not s:
                continue
            st, lag = s["node_stats"], s["lag"]
            lines.append(
                f"| {r['robot']} | {s['rate_hz']:g} Hz x {s['seconds']:g} s "
                f"| {s['targets_sent']} | {s['trajectories_received']} "
                f"| {s['distinct_targets_followed']} | {lag.get('median_ms', float('nan')):.2f} "
                f"| {lag.get('p99_ms', float('nan')):.2f} | {lag.get('max_ms', float('nan')):.2f} "
                f"| {' / '.join(f'{x:.2f}' for x in s['lag_median_by_third_ms'])} "
                f"| {st.get('targets_superseded', '?')} | {st.get('targets_stale', '?')} "
                f"| {st.get('targets_failed', '?')} |")
    lines.append("")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robots", default=",".join(SEVEN_DOF))
    ap.add_argument("--calls", type=int, default=1000)
    ap.add_argument("--warmup", type=int, default=50)
    ap.add_argument("--stream-seconds", type=float, default=30.0)
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--out", default=os.path.join(ROOT, "bench", "results"))
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    base_domain = 20 + os.getpid() % 150
    report = {"date": datetime.datetime.now().isoformat(timespec="seconds"),
              "command": " ".join(["bench/node_bench.py"] + (argv or sys.argv[1:])),
              "machine": f"{platform.platform()}, {os.cpu_count()} CPUs, Python "
                         f"{platform.python_version()}",
              "settings": vars(args), "robots": [],
              "load_start": " ".join(f"{x:.2f}" for x in os.getloadavg())}
    for k, name in enumerate(n for n in args.robots.split(",") if n):
        report["robots"].append(run_robot(name, args, base_domain + k))
    report["load_end"] = " ".join(f"{x:.2f}" for x in os.getloadavg())
    stamp = time.strftime("%Y%m%d-%H%M%S")
    base = os.path.join(args.out, f"node_bench-{stamp}")
    with open(base + ".json", "w") as f:
        json.dump(report, f, indent=1)
    text = markdown(report)
    with open(base + ".md", "w") as f:
        f.write(text)
    print(text)
    progress(f"wrote {base}.json and {base}.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
