#!/usr/bin/env python3
"""Teleop benchmark: the node's joint_trajectory stream executed by the mock
joint_trajectory_controller (Jazzy's rules, 500 Hz) in both of its bridge modes.

    .venv/bin/python bench/teleop_bench.py                      # panda + seed_7dof, 20 s runs
    .venv/bin/python bench/teleop_bench.py --seconds 8 --calls 200      # quicker
    .venv/bin/python bench/teleop_bench.py --load 1             # with one busy process

For each robot the IK node runs as a subprocess (its defaults, config/<robot>.yaml) in a DDS
domain of its own. This process runs the mock controller (ros2_residual_ik.ros.mock_controller,
which publishes joint_states at 100 Hz from its command) and streams target_pose along a
5 cm circle at 0.25 Hz (8 cm/s at the tip) at 50 and 100 Hz. Per run it reports, over the
steady part (from 1 s after the first target to the last):
- max |velocity|, |acceleration| and |jerk| commanded by the controller, as ratios to the
  robot's limits (jerk: the change of commanded acceleration per control tick);
- stop-and-go ticks: tip speed under 20 % of its median while the target moves steadily;
- tracking: distance from the commanded tip to the latest target (median, max), and the lag
  that best aligns the tip with the target path;
- points per JointTrajectory message.
Then the service round trip (SolveIK with a trajectory) beside the transport baseline
(the node's get_parameters), interleaved call by call, median and p99.

Results: bench/results/teleop_bench-<time>.json, .md and .png (gitignored).
"""
import argparse
import multiprocessing
import os
import sys
import threading
import time

if __package__ in (None, ""):          # run as a script: the repository root first
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from bench.common import (  # noqa: E402
    RESULTS,
    circle,
    circle_points,
    home,
    joint_range,
    load_average,
    local_dds,
    percentiles,
    report_header,
    write_report,
)
from bench.common import progress as _progress  # noqa: E402
from bench.harness import BenchClient, NodeProcess, pose_stamped  # noqa: E402
from ros2_residual_ik import load_robot  # noqa: E402
from ros2_residual_ik.model.config import find_robot_config  # noqa: E402

local_dds()


def progress(text):
    _progress("teleop_bench", text)


def burn(stop):
    while not stop.is_set():
        pass


class Bench(BenchClient):
    def __init__(self, domain, robot):
        from rcl_interfaces.srv import GetParameters
        from trajectory_msgs.msg import JointTrajectory
        super().__init__(domain, "teleop_bench")
        self.robot = robot
        self.param_cli = self.node.create_client(GetParameters, "residual_ik/get_parameters")
        self.points = []
        self.node.create_subscription(JointTrajectory, "joint_trajectory",
                                      self._on_trajectory, 100)
        self.start()

    def _on_trajectory(self, msg):
        with self.lock:
            self.points.append(len(msg.points))

    def now(self):
        return self.node.get_clock().now().nanoseconds


def start_controller(bench, robot_file, q0, from_desired, seconds):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from ros2_residual_ik.ros.mock_controller import MockJointTrajectoryController
    controller = MockJointTrajectoryController(context=bench.ctx, parameter_overrides=[
        Parameter("robot_file", value=robot_file),
        Parameter("initial_positions", value=[float(x) for x in q0]),
        Parameter("interpolate_from_desired_state", value=bool(from_desired)),
        Parameter("history_length", value=int(600 * (seconds + 5)))])
    executor = SingleThreadedExecutor(context=bench.ctx)
    executor.add_node(controller)
    threading.Thread(target=executor.spin, daemon=True).start()
    return controller, executor


def stream(bench, robot, controller, rate, seconds):
    q0 = home(robot)
    T0 = robot.fk(q0)
    with bench.lock:
        bench.points.clear()
    sent = []
    t0 = time.monotonic()
    count = int(seconds * rate)
    for k in range(count):
        wait = t0 + k / rate - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        t = k / rate
        T = circle(T0, t)
        stamp = bench.now()
        msg = pose_stamped(T, "", bench.node.get_clock().now().to_msg())
        bench.target_pub.publish(msg)
        sent.append((stamp, T[:3, 3].copy()))
    time.sleep(1.0)
    history = list(controller.history)
    with bench.lock:
        points = list(bench.points)
    out = analyse(robot, T0, sent, history, points)
    out["delay_ms"] = percentiles(np.array(controller.delays) * 1e-6)
    return out


def analyse(robot, T0, sent, history, points):
    ts = np.array([h[0] for h in history], dtype=np.int64)
    P = np.array([h[1] for h in history])
    V = np.array([h[2] for h in history])
    A = np.array([h[3] for h in history])
    first, last = sent[0][0], sent[-1][0]
    steady = (ts >= first + 1_000_000_000) & (ts <= last)
    dt = np.diff(ts) * 1e-9
    jerk = np.abs(np.diff(A, axis=0)) / dt[:, None]
    steady_j = steady[1:] & steady[:-1]
    tips = np.array([robot.fk(q)[:3, 3] for q in P[steady]])
    t_tips = ts[steady]
    speed = np.linalg.norm(np.diff(tips, axis=0), axis=1) / (np.diff(t_tips) * 1e-9)
    med_speed = float(np.median(speed))
    # tracking against the latest target sent at or before each tick
    sent_t = np.array([s[0] for s in sent], dtype=np.int64)
    sent_p = np.array([s[1] for s in sent])
    idx = np.searchsorted(sent_t, t_tips, side="right") - 1
    err = np.linalg.norm(tips - sent_p[np.clip(idx, 0, None)], axis=1)
    # lag: the delay of the target path that best matches the tip
    rel = (t_tips[::10] - first) * 1e-9
    lags = np.arange(0.0, 0.2, 0.001)
    med = [np.median(np.linalg.norm(tips[::10] - circle_points(T0, rel - lag), axis=1))
           for lag in lags]
    return {
        "ticks": int(np.sum(steady)),
        "control_period_ms": percentiles(dt * 1e3),
        "max_velocity_ratio": float(np.max(np.abs(V[steady]) / robot.max_velocity)),
        "max_acceleration_ratio": float(np.max(np.abs(A[steady]) / robot.max_acceleration)),
        "max_jerk_ratio": float(np.max(jerk[steady_j] / robot.max_jerk)),
        "stop_and_go_ticks": int(np.sum(speed < 0.2 * med_speed)),
        "tip_speed_median_m_s": med_speed,
        "tracking_mm": percentiles(err * 1e3),
        "lag_ms": float(lags[int(np.argmin(med))] * 1e3),
        "points_per_message": percentiles(points),
        "messages": len(points),
        "series": {"t": ((ts - first) * 1e-9).tolist(), "v": (V / robot.max_velocity).tolist(),
                   "a": (A / robot.max_acceleration).tolist()},
    }


def service_round_trips(bench, robot, calls, rng):
    """SolveIK calls with publish_trajectory (near targets, as in tracking) interleaved
    with get_parameters calls to the same node."""
    from rcl_interfaces.srv import GetParameters
    lo, hi = joint_range(robot)
    q0 = home(robot)
    solve, base = [], []
    get = GetParameters.Request(names=["solver.tolerance"])
    for k in range(calls):
        q = np.clip(q0 + rng.uniform(-0.05, 0.05, robot.n), lo, hi)
        req = bench.SolveIK.Request()
        req.target = pose_stamped(robot.fk(q))
        req.seed.name = robot.joint_names
        req.seed.position = [float(v) for v in q0]
        req.publish_trajectory = True
        t = time.perf_counter()
        res = bench.call(req)
        solve.append((time.perf_counter() - t) * 1e3)
        if res is None or not res.success:
            progress(f"  call {k}: {res.message if res else 'no answer'}")
        t = time.perf_counter()
        bench.call(get, client=bench.param_cli)
        base.append((time.perf_counter() - t) * 1e3)
    return {"solve_ik_with_trajectory_ms": percentiles(solve),
            "get_parameters_ms": percentiles(base)}


def run_robot(name, args, domain):
    config = str(find_robot_config(name))
    robot = load_robot(config)
    overrides = [a for kv in args.param for a in ("-p", kv)]
    node = NodeProcess(domain, config, overrides,
                       log=os.path.join(args.out, f"teleop-node-{robot.name}.log"),
                       log_level="error")
    bench = Bench(domain, robot)
    out = {"robot": robot.name, "runs": []}
    try:
        if not bench.cli.wait_for_service(timeout_sec=180.0):
            raise RuntimeError(f"the node for {name} did not come up; see {node.log_path}")
        for rate in args.rates:
            for from_desired in (False, True):
                mode = "desired" if from_desired else "measured"
                controller, executor = start_controller(bench, config, home(robot),
                                                        from_desired, args.seconds)
                time.sleep(1.0)   # joint_states reach the node; the last motion ends
                progress(f"{robot.name}: {rate:g} Hz, bridge from the {mode} state, "
                         f"{args.seconds:g} s")
                run = stream(bench, robot, controller, rate, args.seconds)
                run.update(rate_hz=rate, bridge=mode, rejected=controller.rejected)
                out["runs"].append(run)
                progress(f"  v {run['max_velocity_ratio']:.3f} a "
                         f"{run['max_acceleration_ratio']:.3f} j {run['max_jerk_ratio']:.3f} "
                         f"x limit, stop-and-go {run['stop_and_go_ticks']}, tracking median "
                         f"{run['tracking_mm']['median']:.2f} max {run['tracking_mm']['max']:.2f}"
                         f" mm, lag {run['lag_ms']:.0f} ms")
                executor.shutdown()
                controller.destroy_node()
        controller, executor = start_controller(bench, config, home(robot), False, 1.0)
        time.sleep(1.0)
        progress(f"{robot.name}: {args.calls} service calls beside get_parameters")
        out["service"] = service_round_trips(bench, robot, args.calls,
                                             np.random.default_rng(args.seed))
        executor.shutdown()
        controller.destroy_node()
        return out
    finally:
        bench.close()
        node.stop(timeout=10.0)


def markdown(report):
    lines = [f"# Teleop benchmark ({report['date']})", "", f"Command: `{report['command']}`  ",
             f"Machine: {report['machine']}  ",
             f"Load average at start / end: {report['load_start']} / {report['load_end']}"
             + (f" (plus {report['settings']['load']} busy processes)"
                if report["settings"]["load"] else ""),
             "", "| robot | rate | bridge | max v/limit | max a/limit | max jerk/limit "
             "| stop-and-go ticks | tracking median / max mm | lag ms | points/msg median "
             "(max) | stamp-to-controller delay median / p99 / max ms | rejected |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in report["robots"]:
        for run in r["runs"]:
            lines.append(
                f"| {r['robot']} | {run['rate_hz']:g} Hz | {run['bridge']} "
                f"| {run['max_velocity_ratio']:.3f} | {run['max_acceleration_ratio']:.3f} "
                f"| {run['max_jerk_ratio']:.3f} | {run['stop_and_go_ticks']} of {run['ticks']} "
                f"| {run['tracking_mm']['median']:.2f} / {run['tracking_mm']['max']:.2f} "
                f"| {run['lag_ms']:.0f} | {run['points_per_message']['median']:.0f} "
                f"({run['points_per_message']['max']:.0f}) | {run['delay_ms']['median']:.1f} / "
                f"{run['delay_ms']['p99']:.1f} / {run['delay_ms']['max']:.1f} "
                f"| {run['rejected']} |")
    lines += ["", "| robot | SolveIK with trajectory median / p99 ms "
              "| get_parameters (transport) median / p99 ms | p99 difference ms |",
              "|---|---|---|---|"]
    for r in report["robots"]:
        s, b = r["service"]["solve_ik_with_trajectory_ms"], r["service"]["get_parameters_ms"]
        lines.append(f"| {r['robot']} | {s['median']:.2f} / {s['p99']:.2f} "
                     f"| {b['median']:.2f} / {b['p99']:.2f} | {s['p99'] - b['p99']:+.2f} |")
    return "\n".join(lines) + "\n"


def plot(report, path):
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        progress("matplotlib missing: no plot (pip install matplotlib)")
        return
    r = report["robots"][0]
    run = r["runs"][0]
    t = np.array(run["series"]["t"])
    v = np.abs(np.array(run["series"]["v"]))
    a = np.abs(np.array(run["series"]["a"]))
    keep = (t >= 1.0) & (t <= 9.0)
    fig, ax = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    ax[0].plot(t[keep], v[keep], lw=0.7)
    ax[0].axhline(1.0, color="k", ls="--", lw=1)
    ax[0].set_ylabel("|v| / limit")
    ax[1].plot(t[keep], a[keep], lw=0.7)
    ax[1].axhline(1.0, color="k", ls="--", lw=1)
    ax[1].set_ylabel("|a| / limit")
    ax[1].set_xlabel("s since the first target")
    ax[0].set_title(f"{r['robot']}: commanded by the mock controller, {run['rate_hz']:g} Hz "
                    f"teleop, bridge from the {run['bridge']} state (each joint a line)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    progress(f"wrote {path}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robots", default="panda,seed_7dof")
    ap.add_argument("--rates", default="50,100")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--calls", type=int, default=500)
    ap.add_argument("--load", type=int, default=0, help="busy processes during the run")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--param", action="append", default=[], metavar="NAME:=VALUE",
                    help="a node parameter to override, e.g. trajectory.replan_lead:=0.03")
    ap.add_argument("--out", default=RESULTS)
    args = ap.parse_args(argv)
    args.rates = [float(x) for x in args.rates.split(",")]
    os.makedirs(args.out, exist_ok=True)
    stop = multiprocessing.Event()
    burners = [multiprocessing.Process(target=burn, args=(stop,), daemon=True)
               for _ in range(args.load)]
    for b in burners:
        b.start()
    report = dict(report_header("teleop_bench.py", argv, dict(vars(args))), robots=[])
    try:
        base = 40 + os.getpid() % 150
        for k, name in enumerate(n for n in args.robots.split(",") if n):
            report["robots"].append(run_robot(name, args, base + k))
    finally:
        stop.set()
    report["load_end"] = load_average()
    text = markdown(report)
    path = write_report(args.out, "teleop_bench", report, text)
    plot(report, path + ".png")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
