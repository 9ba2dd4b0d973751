"""The phases of the robustness bench (bench/robustness.py): adversarial requests with
garbage on the topics, service floods from worker processes, a target_pose burst, and
SIGTERM during a solve. Each returns its part of the report."""
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections import Counter

import numpy as np

from bench.adversarial import RequestFactory, TopicGarbage, flood_requests
from bench.common import ROOT, circle, percentiles
from bench.common import progress as _progress
from bench.harness import (
    PANDA,
    TABLE,
    TABLE_ARGS,
    BenchClient,
    NodeProcess,
    joint_state,
    pose_stamped,
)
from ros2_residual_ik.oracle import check_solution
from ros2_residual_ik.ros.answer_contract import (
    DEFAULTS,
    Context,
    answer_problems,
    frames_for,
    trajectory_problems,
)
from ros2_residual_ik.ros.codes import TIMED_OUT
from ros2_residual_ik.ros.guard import ROUNDING

SCRIPT = os.path.join(ROOT, "bench", "robustness.py")


def progress(text):
    _progress("robustness", text)


def client_for(domain, name="robustness"):
    """This process's side, spinning: deep queues, so that nothing is lost on this side."""
    return BenchClient(domain, name, depth=100, outputs=True, deep_service_queue=True,
                       trajectory_depth=10_000).start()


def check_trajectories(robot, received):
    bad_points = 0
    examples = []
    for _, msg in received:
        problems = trajectory_problems(robot, msg)
        bad_points += len(problems)
        examples += problems[:2]
    return {"trajectories": len(received), "bad_points": bad_points,
            "points": int(sum(len(m.points) for _, m in received)),
            "examples": examples[:10]}


def adversarial_phase(client, robot, args, rng):
    from ros2_residual_ik_interfaces.srv import SolveIK
    ctx = Context(robot, frames_for(robot, ["table"], TABLE), state_fresh=True,
                  state_may_be_bad=True)
    factory = RequestFactory(ctx, rng, SolveIK.Request)
    garbage = TopicGarbage(client, robot, np.random.default_rng(args.seed + 1),
                           args.garbage_rate)
    client.take_trajectories()
    garbage.thread.start()
    codes, problems, facts_within = Counter(), [], 0
    false_success = undocumented = disallowed = unanswered = 0
    window = threading.Semaphore(args.window)
    lock = threading.Lock()
    pending = []
    t0 = time.monotonic()

    def record(request, future):
        nonlocal false_success, undocumented, disallowed, facts_within, unanswered
        response = future.result()
        found, facts = answer_problems(ctx, request, response)
        with lock:
            codes[facts["code"]] += 1
            facts_within += bool(facts.get("best_effort_within_tolerance"))
            false_success += any("FALSE SUCCESS" in p for p in found)
            undocumented += any("undocumented" in p for p in found)
            disallowed += any("not allowed" in p for p in found)
            if found and len(problems) < 30:
                problems.append(found[:3])
        window.release()

    for k in range(args.adversarial):
        window.acquire()
        request = factory.make()
        future = client.cli.call_async(request)
        future.add_done_callback(lambda f, r=request: record(r, f))
        pending.append(future)
        if (k + 1) % max(1, args.adversarial // 5) == 0:
            progress(f"  adversarial: {k + 1}/{args.adversarial} sent, codes {dict(codes)}")
    end = time.monotonic() + 30.0
    while time.monotonic() < end and not all(f.done() for f in pending):
        time.sleep(0.05)
    elapsed = time.monotonic() - t0
    unanswered = sum(not f.done() for f in pending)
    garbage.stop.set()
    garbage.thread.join(5.0)
    time.sleep(1.0)   # the last trajectories
    stats = client.fresh_stats()
    trajectories = check_trajectories(robot, client.take_trajectories())
    return {"requests": args.adversarial, "seconds": elapsed, "codes": dict(codes),
            "unanswered": unanswered, "false_successes": false_success,
            "undocumented_codes": undocumented, "disallowed_codes": disallowed,
            "best_efforts_within_tolerance": facts_within,
            "problems": problems, "topics_sent": dict(garbage.sent),
            "trajectories_checked": trajectories, "node_stats": stats}


def flood_worker(args):
    """One flood client (a process of its own): requests at --rate for --seconds from the
    wall-clock time --start; every answer's times and code to --out (JSON).

    It sends and takes answers through the client's handle, without an rclpy executor,
    so that little of its own time goes into the figures: a request's latency is from
    just before it is sent to the DDS reception time of its answer (both on this machine's
    clock); the node's reply time is the answer's DDS source time."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from ros2_residual_ik import load_robot
    from ros2_residual_ik_interfaces.srv import SolveIK
    robot = load_robot(PANDA)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=args.domain)
    node = rclpy.create_node(f"flood_{args.seed}", context=ctx)
    cli = node.create_client(SolveIK, "solve_ik", qos_profile=QoSProfile(
        depth=100_000, reliability=ReliabilityPolicy.RELIABLE))
    count = int(args.rate * args.seconds)
    messages = []
    for T, seed in flood_requests(robot, np.random.default_rng(args.seed), count):
        req = SolveIK.Request()
        req.target = pose_stamped(T)
        req.seed.name = robot.joint_names
        req.seed.position = [float(v) for v in seed]
        messages.append(req)
    if not cli.wait_for_service(timeout_sec=60.0):
        raise SystemExit("no service")
    sent = np.zeros(count, dtype=np.int64)
    source = np.zeros(count, dtype=np.int64)
    received = np.zeros(count, dtype=np.int64)
    codes = np.zeros(count, dtype=np.int64)
    index = {}
    lock = threading.Lock()
    stop = threading.Event()

    def receive():
        while not stop.is_set():
            with lock:
                header, response = cli.handle.take_response(SolveIK.Response)
            if header is None:
                time.sleep(0.0005)
                continue
            k = index.get(header.request_id.sequence_number)
            if k is not None:
                source[k], received[k] = header.source_timestamp, header.received_timestamp
                codes[k] = response.error_code
    receiver = threading.Thread(target=receive, daemon=True)
    receiver.start()
    while time.time() < args.start:
        time.sleep(0.001)
    cpu0 = time.process_time()
    t0 = time.monotonic()
    for k, req in enumerate(messages):
        wait = t0 + k / args.rate - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        with lock:
            sent[k] = time.time_ns()
            index[cli.handle.send_request(req)] = k
    send_seconds = time.monotonic() - t0
    cpu = time.process_time() - cpu0
    end = time.monotonic() + 3.0
    while time.monotonic() < end and np.any(received == 0):
        time.sleep(0.05)
    stop.set()
    receiver.join(2.0)
    answered = received > 0
    with open(args.out, "w") as f:
        json.dump({"sent": (sent * 1e-9).tolist(),
                   "answered": np.where(answered, received * 1e-9, np.nan).tolist(),
                   "replied": np.where(answered, source * 1e-9, np.nan).tolist(),
                   "codes": codes.tolist(), "send_seconds": send_seconds,
                   "cpu_seconds": cpu}, f)
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)
    return 0


def flood_phase(client, node, domain, args, rate, seconds, label):
    """--flood-clients worker processes at ``rate`` in total for ``seconds``."""
    workers, outs = [], []
    start = time.time() + 8.0   # they load the robot and discover the service first
    stats0 = client.fresh_stats()
    for k in range(args.flood_clients):
        out = os.path.join(args.out, f"flood-{label}-{k}.json")
        outs.append(out)
        workers.append(subprocess.Popen(
            [sys.executable, SCRIPT, "--flood-worker", "--domain",
             str(domain), "--rate", str(rate / args.flood_clients), "--seconds", str(seconds),
             "--start", str(start), "--seed", str(100 + k), "--worker-out", out],
            cwd=ROOT))
    while time.time() < start:
        time.sleep(0.01)
    cpu0, load0 = node.cpu_seconds(), os.getloadavg()[0]
    time.sleep(seconds)
    node_cpu = (node.cpu_seconds() - cpu0) / seconds
    load1 = os.getloadavg()[0]
    for w in workers:
        w.wait(timeout=seconds + 120)
    stats1 = client.fresh_stats()
    sent, lat, reply, codes, send_seconds, client_cpu = [], [], [], [], [], 0.0
    for out in outs:
        with open(out) as f:
            data = json.load(f)
        s, a, rp, c = (np.array(data[k], dtype=float) for k in ("sent", "answered",
                                                                 "replied", "codes"))
        sent.append(s)
        lat.append(a - s)
        reply.append(rp - s)
        codes.append(c)
        send_seconds.append(data["send_seconds"])
        client_cpu += data["cpu_seconds"] / seconds
    sent, lat, codes = np.concatenate(sent), np.concatenate(lat), np.concatenate(codes)
    reply = np.concatenate(reply)
    ok = ~np.isnan(lat)
    timeout = DEFAULTS.timeout  # every flood request uses the default solver.timeout
    late = int(np.sum(lat[ok] > timeout + 0.05))
    taken = stats1.get("service_calls", 0) - stats0.get("service_calls", 0)
    busy = stats1.get("service_busy", 0) - stats0.get("service_busy", 0)
    solved = stats1.get("service_succeeded", 0) - stats0.get("service_succeeded", 0)
    node_late = stats1.get("service_late", 0) - stats0.get("service_late", 0)
    code_counts = Counter(int(c) for c in codes[ok])
    return {"rate_requested": rate, "seconds": seconds, "clients": args.flood_clients,
            "sent": int(sent.size), "send_seconds_max": float(max(send_seconds)),
            "answered": int(ok.sum()), "unanswered": int((~ok).sum()),
            "drop_rate": float((~ok).sum() / max(1, sent.size)),
            "answered_late": late, "codes": {str(k): v for k, v in code_counts.items()},
            "latency_all": percentiles(lat[ok] * 1e3, "ms"),
            "node_reply_after_send": percentiles(reply[ok] * 1e3, "ms"),
            "latency_busy": percentiles(lat[ok & (codes == TIMED_OUT)] * 1e3, "ms"),
            "latency_solved": percentiles(lat[ok & (codes != TIMED_OUT)] * 1e3, "ms"),
            "node_taken": taken, "node_taken_per_s": taken / seconds,
            "node_busy": busy, "node_solved": solved, "node_late": node_late,
            "node_in_node_max_ms_so_far": stats1.get("service_in_node_max_ms"),
            "node_throughput_per_s": (taken - busy) / seconds,
            "node_cpu_cores": node_cpu, "clients_cpu_cores": client_cpu,
            "load_average_1min": [load0, load1]}


def stream_phase(client, robot, args, rng):
    """target_pose at --stream-rate Hz for --stream-seconds (joint_states at 100 Hz)."""
    client.take_trajectories()
    stats0 = client.fresh_stats()
    q_home = np.clip(robot.mid + 0.2, robot.lower, robot.upper)
    T0 = robot.fk(q_home)
    count = int(args.stream_rate * args.stream_seconds)
    every = max(1, int(args.stream_rate / 100))
    t0 = time.monotonic()
    last_T = T0
    for k in range(count):
        wait = t0 + k / args.stream_rate - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        if k % every == 0:
            client.js_pub.publish(joint_state(robot, q_home))
        last_T = circle(T0, k / args.stream_rate)
        client.target_pub.publish(pose_stamped(last_T, stamp=client.node.get_clock()
                                               .now().to_msg()))
    send_seconds = time.monotonic() - t0
    for _ in range(20):   # the state stays fresh while the last targets are solved
        client.js_pub.publish(joint_state(robot, q_home))
        time.sleep(0.05)
    stats1 = client.fresh_stats()
    received = client.take_trajectories()
    delta = {k: stats1.get(k, 0) - stats0.get(k, 0) for k in
             ("targets_received", "targets_solved", "targets_superseded", "targets_stale",
              "targets_failed", "guard_rejections")}
    last_ok = False
    if received:
        q = np.array(received[-1][1].points[-1].positions)
        tol = DEFAULTS.tolerance + ROUNDING
        last_ok = check_solution(robot, last_T, q, tol, tol).ok
    return {"rate_hz": args.stream_rate, "seconds": args.stream_seconds, "sent": count,
            "send_seconds": send_seconds, "node": delta,
            "accounted": delta["targets_received"] == sum(
                delta[k] for k in ("targets_solved", "targets_superseded", "targets_stale",
                                   "targets_failed")),
            "last_trajectory_reaches_last_target": bool(last_ok),
            "trajectories_checked": check_trajectories(robot, received)}


def sigterm_phase(domain, args, robot):
    """A second node: SIGTERM while it solves an 8 s request, with two more waiting in its
    queue (service.max_queue_wait raised so that they wait): all three must be answered."""
    from ros2_residual_ik_interfaces.srv import SolveIK
    node = NodeProcess(domain, PANDA, (*TABLE_ARGS, "-p", "service.max_queue_wait:=20.0"),
                       log=os.path.join(args.out, "node-sigterm.log"), log_level="warn")
    client = client_for(domain, name="sigterm_client")

    def wait_taken(n):
        end = time.monotonic() + 20.0
        while client.fresh_stats(3.0).get("service_calls", 0) < n and \
                time.monotonic() < end:
            pass
    try:
        if not client.cli.wait_for_service(timeout_sec=120.0):
            raise RuntimeError("the node did not come up")
        far = robot.fk(robot.mid)
        far[:3, 3] = [5.0, 0.0, 0.0]
        futures = []
        for k in range(3):
            req = SolveIK.Request()
            req.target = pose_stamped(far if k == 0 else robot.fk(robot.mid))
            req.seed.position = [float(v) for v in robot.mid]
            req.timeout = 8.0 if k == 0 else 0.0
            futures.append(client.cli.call_async(req))
            if k in (0, 2):
                wait_taken(k + 1)
        solving = not futures[0].done()
        code = node.stop(signal.SIGTERM)
        end = time.monotonic() + 5.0
        while time.monotonic() < end and not all(f.done() for f in futures):
            time.sleep(0.05)
        answers = [f.result().error_code if f.done() else None for f in futures]
    finally:
        client.close()
        if node.alive():
            node.stop(signal.SIGKILL)
    return {"signal_during_solve": solving, "exit_code": code, "answers": answers,
            "all_answered": all(a is not None for a in answers)}
