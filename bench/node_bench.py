#!/usr/bin/env python3
"""Benchmark of the residual_ik node over real DDS on loopback.

    .venv/bin/python bench/node_bench.py                       # 3 robots, 1000 calls, 30 s
    .venv/bin/python bench/node_bench.py --calls 200 --stream-seconds 5   # quick
    .venv/bin/python bench/node_bench.py --node-param service.take_thread:=false

For each robot the node runs as a subprocess (`python -m ros2_residual_ik.ros.node
--params-file config/<robot>.yaml`) in a DDS domain of its own, and this process is its
client:

1. Service round trip: --calls SolveIK calls, timed from call_async to the answer
   (request, solve, response, DDS both ways). Two target sets: "near" (the target is
   FK(q) and the seed q plus up to 0.1 rad per joint, as in tracking) and "random" (the
   target is FK(q), q uniform within the limits, seed the middle of the limits). With
   --trajectory, both again with publish_trajectory (the motion in the answer).
2. Topic stream: target_pose at --rate Hz for --stream-seconds along a 5 cm circle, header
   stamped at sending; joint_states are published at the same rate. Every
   joint_trajectory received is matched to the target it ends on (FK of its last point)
   to give the lag from sending the target to receiving its trajectory. The node's own
   counters (~/stats) give the superseded (dropped) and stale targets.

3. MoveIt's compute_ik against solve_ik (``--moveit-calls``, when moveit_msgs imports):
   the same "near" targets and seeds, the two services called alternately, so that both
   see the same machine load; the round trips' median and p99 of each.

Results: bench/results/node_bench-<time>.json and .md (gitignored); progress on stderr.
"""
import argparse
import os
import sys
import time

if __package__ in (None, ""):          # run as a script: the repository root first
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from bench.common import (  # noqa: E402
    RESULTS,
    ROOT,
    circle,
    home,
    joint_range,
    load_average,
    local_dds,
    percentiles,
    report_header,
    write_report,
)
from bench.common import progress as _progress  # noqa: E402
from bench.harness import BenchClient, NodeProcess, joint_state, pose_stamped  # noqa: E402
from ros2_residual_ik import load_robot  # noqa: E402

local_dds()
SEVEN_DOF = ["seed_7dof", "panda", "iiwa14"]


def progress(text):
    _progress("node_bench", text)


class Client(BenchClient):
    def __init__(self, domain, robot):
        from rcl_interfaces.srv import GetParameters
        super().__init__(domain, "node_bench", outputs=True)
        self.robot = robot
        self.param_cli = self.node.create_client(GetParameters, "residual_ik/get_parameters")

    def publish_state(self, q):
        self.js_pub.publish(joint_state(self.robot, q,
                                        stamp=self.node.get_clock().now().to_msg()))


def service_bench(client, robot, calls, rng, label, trajectory=False):
    rows = []
    lo, hi = joint_range(robot)
    for k in range(calls):
        q = rng.uniform(lo, hi)
        req = client.SolveIK.Request()
        req.target = pose_stamped(robot.fk(q))
        if label == "near":
            seed = np.clip(q + rng.uniform(-0.1, 0.1, robot.n), lo, hi)
        else:
            seed = robot.mid.copy()
        req.seed.name = robot.joint_names
        req.seed.position = [float(v) for v in seed]
        req.publish_trajectory = trajectory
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
    summary = percentiles(rt, "ms")
    summary["success_rate"] = float(np.mean([r[1] for r in rows]))
    summary["solve_time"] = percentiles([r[2] for r in rows], "ms")
    summary["overhead_median_ms"] = float(np.median(np.array(rt) - np.array(
        [r[2] for r in rows])))
    return summary


def moveit_bench(client, robot, calls, rng):
    """compute_ik and solve_ik, alternately, on the same near targets and seeds."""
    from moveit_msgs.srv import GetPositionIK
    ik_cli = client.node.create_client(GetPositionIK, "compute_ik")
    if not ik_cli.wait_for_service(timeout_sec=30.0):
        raise RuntimeError("compute_ik is not served")
    lo, hi = joint_range(robot)
    # the same work as solve_ik's default (the node checks collisions when the robot has
    # geometry); avoid_collisions without geometry would be refused
    avoid = robot.collision is not None
    times = {"solve_ik": [], "compute_ik": []}
    ok = {"solve_ik": 0, "compute_ik": 0}
    for k in range(calls):
        q = rng.uniform(lo, hi)
        seed = [float(v) for v in np.clip(q + rng.uniform(-0.1, 0.1, robot.n), lo, hi)]
        target = pose_stamped(robot.fk(q))
        solve = client.SolveIK.Request(target=target)
        solve.seed.name, solve.seed.position = robot.joint_names, seed
        moveit = GetPositionIK.Request()
        moveit.ik_request.group_name = robot.name
        moveit.ik_request.pose_stamped = target
        moveit.ik_request.avoid_collisions = avoid
        moveit.ik_request.robot_state.joint_state.name = robot.joint_names
        moveit.ik_request.robot_state.joint_state.position = seed
        order = (("solve_ik", solve, None), ("compute_ik", moveit, ik_cli))
        for name, request, cli in (order if k % 2 == 0 else order[::-1]):
            t0 = time.perf_counter()
            res = client.call(request, client=cli)
            times[name].append((time.perf_counter() - t0) * 1e3)
            if res is not None and (res.success if name == "solve_ik"
                                    else res.error_code.val == 1):
                ok[name] += 1
        if (k + 1) % max(1, calls // 4) == 0:
            progress(f"  {robot.name} compute_ik vs solve_ik: {k + 1}/{calls}, p99 "
                     f"{np.percentile(times['compute_ik'], 99):.2f} / "
                     f"{np.percentile(times['solve_ik'], 99):.2f} ms")
    out = {name: dict(percentiles(t, "ms"), success_rate=ok[name] / calls)
           for name, t in times.items()}
    out["p99_difference_ms"] = out["compute_ik"]["p99_ms"] - out["solve_ik"]["p99_ms"]
    out["median_difference_ms"] = out["compute_ik"]["median_ms"] - out["solve_ik"]["median_ms"]
    client.node.destroy_client(ik_cli)
    return out


def have_moveit_msgs() -> bool:
    try:
        import moveit_msgs.srv  # noqa: F401
    except ImportError:
        return False
    return True


def transport_baseline(client, calls):
    """Round trip of the node's own get_parameters service: the same executor and DDS
    path with (almost) no work in the callback."""
    from rcl_interfaces.srv import GetParameters
    client.param_cli.wait_for_service(timeout_sec=10.0)
    req = GetParameters.Request(names=["solver.tolerance"])
    times = []
    for _ in range(calls):
        t0 = time.perf_counter()
        client.call(req, client=client.param_cli)
        times.append((time.perf_counter() - t0) * 1e3)
    return percentiles(times, "ms")


def stream_bench(client, robot, seconds, rate):
    q_home = home(robot)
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
        T = circle(T0, k / rate)
        client.publish_state(q_home)
        msg = pose_stamped(T, stamp=client.node.get_clock().now().to_msg())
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
        trajectories = [(t, np.array(msg.points[-1].positions))
                        for t, msg in client.trajectories]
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
            "lag": percentiles(lags, "ms"),
            "lag_median_by_third_ms": [float(np.median(x)) for x in thirds if len(x)],
            "node_stats": stats}


def run_robot(name, args, domain):
    config = name if name.endswith(".yaml") else os.path.join(ROOT, "config", f"{name}.yaml")
    robot = load_robot(config)
    robot.fk(robot.mid)
    node = NodeProcess(domain, config, [x for p in args.node_param for x in ("-p", p)],
                       log=os.path.join(args.out, f"node-{robot.name}.log"), log_level="warn")
    client = Client(domain, robot).start()
    try:
        if not client.cli.wait_for_service(timeout_sec=120.0):
            raise RuntimeError(f"node for {name} did not come up; see {node.log_path}")
        rng = np.random.default_rng(args.seed)
        progress(f"{robot.name}: warm-up ({args.warmup} calls)")
        service_bench(client, robot, args.warmup, rng, "near")
        out = {"robot": robot.name, "n": robot.n, "config": os.path.relpath(config, ROOT)}
        progress(f"{robot.name}: transport baseline (get_parameters), {args.calls} calls")
        out["baseline_get_parameters"] = transport_baseline(client, args.calls)
        for label in service_sets(args):
            progress(f"{robot.name}: service, {args.calls} {label} targets")
            out[f"service_{label}"] = service_bench(
                client, robot, args.calls, rng, label.split("+")[0], "+" in label)
        if args.moveit_calls > 0 and have_moveit_msgs():
            progress(f"{robot.name}: compute_ik vs solve_ik, {args.moveit_calls} calls each")
            out["moveit"] = moveit_bench(client, robot, args.moveit_calls, rng)
        if args.stream_seconds > 0:
            progress(f"{robot.name}: topic stream {args.rate:g} Hz for "
                     f"{args.stream_seconds:g} s")
            out["stream"] = stream_bench(client, robot, args.stream_seconds, args.rate)
        return out
    finally:
        client.close()
        node.stop(timeout=10.0)


def service_sets(args):
    """The service's target sets: near and random, and with --trajectory each again with
    publish_trajectory (the answer carries the motion, which the node also publishes)."""
    sets = ["near", "random"]
    return sets + [f"{x}+trajectory" for x in sets] if args.trajectory else sets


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
        for label in [k[len("service_"):] for k in r if k.startswith("service_")]:
            s = r[f"service_{label}"]
            lines.append(f"| {r['robot']} | {label} | {s['n']} | {100 * s['success_rate']:.1f} % "
                         f"| {s['median_ms']:.2f} | {s['p90_ms']:.2f} | {s['p99_ms']:.2f} "
                         f"| {s['max_ms']:.2f} | {s['solve_time']['median_ms']:.2f} "
                         f"| {s['overhead_median_ms']:.2f} |")
    if any("moveit" in r for r in report["robots"]):
        lines += ["", "## compute_ik (MoveIt's GetPositionIK) against solve_ik, alternately",
                  "", "| robot | calls each | solve_ik median / p99 ms | compute_ik median / "
                  "p99 ms | p99 difference ms | success solve_ik / compute_ik |",
                  "|---|---|---|---|---|---|"]
        for r in report["robots"]:
            m = r.get("moveit")
            if not m:
                continue
            a, b = m["solve_ik"], m["compute_ik"]
            lines.append(f"| {r['robot']} | {a['n']} | {a['median_ms']:.2f} / {a['p99_ms']:.2f} "
                         f"| {b['median_ms']:.2f} / {b['p99_ms']:.2f} "
                         f"| {m['p99_difference_ms']:+.2f} | {100 * a['success_rate']:.1f} % / "
                         f"{100 * b['success_rate']:.1f} % |")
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
    ap.add_argument("--moveit-calls", type=int, default=1000,
                    help="compute_ik and solve_ik calls each (0: skip)")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--trajectory", action="store_true",
                    help="also the near and random sets with publish_trajectory")
    ap.add_argument("--node-param", action="append", default=[], metavar="NAME:=VALUE",
                    help="a parameter for the node under test, e.g. "
                         "service.take_thread:=false")
    ap.add_argument("--out", default=RESULTS)
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    base_domain = 20 + os.getpid() % 150
    report = dict(report_header("node_bench.py", argv, vars(args)), robots=[])
    for k, name in enumerate(n for n in args.robots.split(",") if n):
        report["robots"].append(run_robot(name, args, base_domain + k))
    report["load_end"] = load_average()
    text = markdown(report)
    base = write_report(args.out, "node_bench", report, text, indent=1)
    print(text)
    progress(f"wrote {base}.json and {base}.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
