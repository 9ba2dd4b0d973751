#!/usr/bin/env python3
"""Robustness benchmark of the residual_ik node over real DDS (issue 9): adversarial
requests, a service flood, a target_pose burst, and the exit codes.

    .venv/bin/python bench/robustness.py                 # the full run (about 5 min)
    .venv/bin/python bench/robustness.py --quick         # a short one (about 1 min)

One node process (`python -m ros2_residual_ik.ros.node`, config/panda.yaml plus a fixed
frame `table`) runs in a DDS domain of its own; its RSS is read from /proc every second
over the whole run. This process is its client.

1. Adversarial: --adversarial SolveIK requests, each with random defects in any field
   (NaN, inf, +-1e308, denormals, zero and huge quaternions, empty and huge strings and
   arrays, repeated and unknown joint names, bad timeouts and modes), --window in flight
   at a time, while garbage and valid messages go to joint_states and target_pose at
   --garbage-rate Hz each. Every answer is checked independently of the node
   (``answer_problems``): its code must be documented and allowed for the defects of its
   request (``allowed_codes``); a SUCCESS must reach the request's own pose by FK
   (``oracle.pose_matrix`` of the raw message, ``oracle.check_solution``) within the
   limits; every published joint_trajectory is checked point by point
   (``trajectory_problems``).
2. Flood: valid requests at --flood-rate per second for --flood-seconds, from
   --flood-clients client processes, without waiting for answers (they send and take
   answers through the client handle, without an rclpy executor). Each must be answered,
   by a solution or busy (TIMED_OUT), within its timeout + 50 ms of being sent; latency is
   from sending to the DDS reception of the answer. The node's ~/stats give the rate it
   took requests off the queue, its throughput and its own late answers (taken to
   answered). A second, shorter flood at --overload-rate shows the drop rate above the
   rate the node can take requests off the queue.
3. Stream: target_pose at --stream-rate Hz for --stream-seconds, joint_states at 100 Hz;
   trajectories received, superseded and stale targets, bad points.
4. Stop: SIGINT to the node above (exit code); then a second node gets a 2 s solve and
   SIGTERM while it runs: the request must still be answered and the exit code be 0.

Results: bench/results/robustness-<time>.json and .md (gitignored); progress on stderr.
The rules are the package's (ros2_residual_ik/ros/answer_contract.py), which the tests
hold the node to as well. The inputs are bench/adversarial.py's, the processes
bench/harness.py's, the phases bench/robustness_phases.py's.
"""
import argparse
import os
import signal
import sys
import time

if __package__ in (None, ""):          # run as a script: the repository root first
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from bench.adversarial import flood_requests  # noqa: E402
from bench.common import (
    RESULTS,
    load_average,
    local_dds,
    report_header,
    write_report,  # noqa: E402
)
from bench.harness import PANDA, TABLE_ARGS, NodeProcess, pose_stamped, rss_kib  # noqa: E402
from bench.robustness_phases import (  # noqa: E402
    adversarial_phase,
    client_for,
    flood_phase,
    flood_worker,
    progress,
    sigterm_phase,
    stream_phase,
)
from bench.robustness_report import markdown  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--adversarial", type=int, default=10_000)
    ap.add_argument("--window", type=int, default=4, help="adversarial requests in flight")
    ap.add_argument("--garbage-rate", type=float, default=200.0)
    ap.add_argument("--flood-rate", type=float, default=1000.0)
    ap.add_argument("--flood-seconds", type=float, default=60.0)
    ap.add_argument("--flood-clients", type=int, default=2)
    ap.add_argument("--overload-rate", type=float, default=3000.0,
                    help="a second, shorter flood above the node's take rate (0: none)")
    ap.add_argument("--overload-seconds", type=float, default=10.0)
    ap.add_argument("--stream-rate", type=float, default=1000.0)
    ap.add_argument("--stream-seconds", type=float, default=60.0)
    ap.add_argument("--quick", action="store_true",
                    help="2000 adversarial, 10 s floods and stream")
    ap.add_argument("--only", default="adversarial,flood,stream,stop",
                    help="phases to run (a comma list of adversarial, flood, stream, stop)")
    ap.add_argument("--node-param", action="append", default=[], metavar="NAME:=VALUE",
                    help="a parameter for the node under test, e.g. service.qos_depth:=50")
    ap.add_argument("--seed", type=int, default=9)
    ap.add_argument("--out", default=RESULTS)
    # a flood client process (started by the run itself)
    ap.add_argument("--flood-worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--domain", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--rate", type=float, help=argparse.SUPPRESS)
    ap.add_argument("--seconds", type=float, help=argparse.SUPPRESS)
    ap.add_argument("--start", type=float, help=argparse.SUPPRESS)
    ap.add_argument("--worker-out", dest="worker_out", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.flood_worker:
        args.out = args.worker_out
        return flood_worker(args)
    if args.quick:
        args.adversarial, args.flood_seconds, args.stream_seconds = 2000, 10.0, 10.0
        args.overload_seconds = 5.0
    os.makedirs(args.out, exist_ok=True)
    from ros2_residual_ik import load_robot
    robot = load_robot(PANDA)
    robot.fk(robot.mid)
    domain = 20 + os.getpid() % 150
    local_dds()
    report = report_header("robustness.py", argv, vars(args))
    phases = set(args.only.split(","))
    node = NodeProcess(domain, PANDA, (*TABLE_ARGS, *[x for p in args.node_param
                                                      for x in ("-p", p)]),
                       log=os.path.join(args.out, "node-robustness.log"), log_level="warn",
                       sample_rss=True)
    client = client_for(domain)
    rng = np.random.default_rng(args.seed)
    try:
        if not client.cli.wait_for_service(timeout_sec=120.0):
            raise RuntimeError("the node did not come up")
        progress("warm-up: 200 valid requests")
        for T, seed in flood_requests(robot, rng, 200):
            req = client.SolveIK.Request()
            req.target = pose_stamped(T)
            req.seed.position = [float(v) for v in seed]
            client.call(req, timeout=30.0)
        time.sleep(1.5)
        rss_start = (time.monotonic(), rss_kib(node.proc.pid))
        progress(f"adversarial: {args.adversarial} requests, garbage at {args.garbage_rate:g} "
                 "Hz on joint_states and target_pose")
        if "adversarial" in phases:
            report["adversarial"] = adversarial_phase(client, robot, args, rng)
        report["floods"] = []
        for rate, seconds, label in ((args.flood_rate, args.flood_seconds, "flood"),
                                     (args.overload_rate, args.overload_seconds, "overload")):
            if rate > 0 and seconds > 0 and "flood" in phases:
                progress(f"{label}: {rate:g} requests/s for {seconds:g} s from "
                         f"{args.flood_clients} client processes")
                report["floods"].append(flood_phase(client, node, domain, args, rate, seconds,
                                                    label))
                progress(f"  {report['floods'][-1]}")
        if "stream" in phases:
            progress(f"stream: target_pose at {args.stream_rate:g} Hz for "
                     f"{args.stream_seconds:g} s")
            report["stream"] = stream_phase(client, robot, args, rng)
        report["node_alive_after_all"] = node.alive()
        time.sleep(1.5)
        samples = [kib for t, kib in node.rss if t >= rss_start[0]]
        end_kib = samples[-1] if samples else rss_start[1]
        report["rss"] = {"start_mib": rss_start[1] / 1024, "end_mib": end_kib / 1024,
                         "peak_mib": max(samples or [rss_start[1]]) / 1024,
                         "growth_mib": (end_kib - rss_start[1]) / 1024,
                         "seconds": time.monotonic() - rss_start[0],
                         "series_mib": [round(k / 1024, 2) for _, k in node.rss]}
    finally:
        client.close()
        report["exit_sigint"] = node.stop(signal.SIGINT)
    if "stop" in phases:
        progress("SIGTERM during a solve, on a second node")
        report["sigterm"] = sigterm_phase(domain + 1, args, robot)
    report["load_end"] = load_average()
    text = markdown(report)
    base = write_report(args.out, "robustness", report, text, indent=1, default=str)
    print(text)
    progress(f"wrote {base}.json and {base}.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
