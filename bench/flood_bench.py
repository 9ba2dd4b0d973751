#!/usr/bin/env python3
"""Flood benchmark of solve_ik (issue 20): the take rate, the drop rate and the answer
latency of the node under a flood, with the take thread (``service.take_thread:=true``)
and with the executor taking the requests (the default), in the same run.

    .venv/bin/python bench/flood_bench.py                          # 1,000 and 3,000 req/s, 10 s
    .venv/bin/python bench/flood_bench.py --rates 1000 --seconds 60 --variants take
    .venv/bin/python bench/flood_bench.py --node-param service.qos_depth:=50

For every rate, each variant in turn gets a node of its own (config/panda.yaml plus a
fixed frame, as bench/robustness.py's) in a DDS domain of its own, 50 warm-up calls, then
valid requests at the rate for --seconds from --clients client processes that do not
wait for answers (bench/robustness_phases.py's ``flood_worker``: they send and take
answers through the client handle, no executor). Variants alternate within a rate, so
that both see about the same machine load; the ratios are of the same run.

Per run: requests sent, answered, never answered (the drop rate: lost in DDS before the
node took them), answered later than the timeout + 50 ms after sending, the node's take
rate (``service_calls`` of ~/stats over the flood), solved and busy answers, latency from
sending to the DDS reception of the answer (median and p99; all, busy and solved), the
node's CPU and the load average.

Results: bench/results/flood-<time>.json and .md (gitignored); progress on stderr.
"""
import argparse
import math
import os
import sys
import time
from types import SimpleNamespace

if __package__ in (None, ""):          # run as a script: the repository root first
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from bench.adversarial import flood_requests  # noqa: E402
from bench.common import RESULTS, load_average, local_dds, report_header, write_report  # noqa: E402
from bench.common import progress as _progress  # noqa: E402
from bench.harness import PANDA, TABLE_ARGS, NodeProcess, pose_stamped  # noqa: E402
from bench.robustness_phases import client_for, flood_phase  # noqa: E402

VARIANTS = {"take": ("-p", "service.take_thread:=true"),
            "executor": ("-p", "service.take_thread:=false")}


def progress(text):
    _progress("flood_bench", text)


def one_run(args, variant, rate, domain, robot):
    extra = (*TABLE_ARGS, *VARIANTS[variant], *[x for p in args.node_param for x in ("-p", p)])
    node = NodeProcess(domain, PANDA, extra,
                       log=os.path.join(args.out, f"node-flood-{variant}-{rate:g}.log"),
                       log_level="warn")
    client = client_for(domain, name="flood_bench")
    try:
        if not client.cli.wait_for_service(timeout_sec=120.0):
            raise RuntimeError(f"the node did not come up; see {node.log_path}")
        rng = np.random.default_rng(args.seed)
        for T, seed in flood_requests(robot, rng, 50):
            req = client.SolveIK.Request()
            req.target = pose_stamped(T)
            req.seed.position = [float(v) for v in seed]
            client.call(req, timeout=30.0)
        time.sleep(1.5)                 # a ~/stats message before the flood
        phase_args = SimpleNamespace(flood_clients=args.clients, out=args.out)
        out = flood_phase(client, node, domain, phase_args, rate, args.seconds,
                          f"{variant}-{rate:g}")
    finally:
        client.close()
        code = node.stop()
    out.update(variant=variant, exit_code=code,
               every_answered_in_time=out["unanswered"] == 0 and out["answered_late"] == 0)
    return out


def ratio(a, b):
    return a / b if b else math.nan


def markdown(report):
    lines = [f"# Flood benchmark ({report['date']})", "",
             f"Command: `{report['command']}`  ", f"Machine: {report['machine']}  ",
             f"Load average at start / end: {report['load_start']} / {report['load_end']}", "",
             "| variant | rate req/s x s | sent | taken /s | never answered (drop rate) "
             "| late (> timeout + 50 ms) | solved / busy | latency median / p99 ms "
             "| busy median / p99 ms | solved median / p99 ms | node CPU cores "
             "| load (1 min) |",
             "|---|---|---:|---:|---:|---:|---|---|---|---|---:|---|"]
    for r in report["runs"]:
        a, b, s = r["latency_all"], r["latency_busy"], r["latency_solved"]
        lines.append(
            f"| {r['variant']} | {r['rate_requested']:g} x {r['seconds']:g} | {r['sent']} "
            f"| {r['node_taken_per_s']:.0f} | {r['unanswered']} ({100 * r['drop_rate']:.2f} %) "
            f"| {r['answered_late']} | {r['node_solved']} / {r['node_busy']} "
            f"| {a.get('median_ms', math.nan):.1f} / {a.get('p99_ms', math.nan):.1f} "
            f"| {b.get('median_ms', math.nan):.1f} / {b.get('p99_ms', math.nan):.1f} "
            f"| {s.get('median_ms', math.nan):.1f} / {s.get('p99_ms', math.nan):.1f} "
            f"| {r['node_cpu_cores']:.2f} "
            f"| {r['load_average_1min'][0]:.1f}–{r['load_average_1min'][1]:.1f} |")
    if report["ratios"]:
        lines += ["", "Same-run ratios, take thread / executor:", "",
                  "| rate | take rate | drop rate | latency median | latency p99 |",
                  "|---|---:|---:|---:|---:|"]
        for q in report["ratios"]:
            lines.append(f"| {q['rate']:g} | {q['take_rate']:.2f}× | {q['drop_rate']:.2f}× "
                         f"| {q['latency_median']:.2f}× | {q['latency_p99']:.2f}× |")
    lines.append("")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rates", default="1000,3000", help="request rates [req/s], comma list")
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--clients", type=int, default=2, help="flood client processes")
    ap.add_argument("--variants", default="take,executor",
                    help=f"comma list of {', '.join(VARIANTS)}")
    ap.add_argument("--node-param", action="append", default=[], metavar="NAME:=VALUE",
                    help="a parameter for every node under test, e.g. service.qos_depth:=50")
    ap.add_argument("--seed", type=int, default=9)
    ap.add_argument("--out", default=RESULTS)
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    from ros2_residual_ik import load_robot
    robot = load_robot(PANDA)
    robot.fk(robot.mid)
    local_dds()
    report = dict(report_header("flood_bench.py", argv, vars(args)), runs=[], ratios=[])
    domain = 20 + os.getpid() % 150
    variants = [v for v in args.variants.split(",") if v]
    for k, rate in enumerate(float(r) for r in args.rates.split(",") if r):
        order = variants if k % 2 == 0 else variants[::-1]
        by_variant = {}
        for variant in order:
            domain += 1
            progress(f"{variant}: {rate:g} req/s for {args.seconds:g} s")
            run = one_run(args, variant, rate, domain, robot)
            progress(f"  taken {run['node_taken_per_s']:.0f}/s, drop "
                     f"{100 * run['drop_rate']:.2f} %, late {run['answered_late']}, p99 "
                     f"{run['latency_all'].get('p99_ms', math.nan):.1f} ms")
            report["runs"].append(run)
            by_variant[variant] = run
        if {"take", "executor"} <= by_variant.keys():
            t, e = by_variant["take"], by_variant["executor"]
            report["ratios"].append({
                "rate": rate,
                "take_rate": ratio(t["node_taken_per_s"], e["node_taken_per_s"]),
                "drop_rate": ratio(t["drop_rate"], e["drop_rate"]),
                "latency_median": ratio(t["latency_all"].get("median_ms", math.nan),
                                        e["latency_all"].get("median_ms", math.nan)),
                "latency_p99": ratio(t["latency_all"].get("p99_ms", math.nan),
                                     e["latency_all"].get("p99_ms", math.nan))})
    report["load_end"] = load_average()
    text = markdown(report)
    base = write_report(args.out, "flood", report, text, indent=1, default=str)
    print(text)
    progress(f"wrote {base}.json and {base}.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
