"""The commands of ``residual-ik`` that talk to a running residual_ik node (the program and
its one parser are ``ros2_residual_ik.cli``):

``call``
    Call the node's ``solve_ik`` service (ros2_residual_ik_interfaces/srv/SolveIK) once and
    print the response. It stands in for ``ros2 service call`` where the ros2 CLI is missing.
``send-target``
    Publish geometry_msgs/PoseStamped targets (teleoperation input) once or as a stream.
``teleop-circle``
    Stream targets along a circle around the tip's current pose and report how closely
    ``joint_states`` follow, and, when the mock controller runs, its figures (trajectories
    rejected, largest commanded |v|, |a|, |jerk| against the limits).

``run_call``, ``run_send_target`` and ``run_teleop_circle`` take the parsed arguments and
return an exit code; user errors are raised as ``ClientError`` (message and exit code).
The text parsers (``ros2_residual_ik.model.parsing``) need no ROS; rclpy, the message packages
and ``codes`` (the error codes, read from the interface package) are imported only when a
command runs, so a missing ROS is a one-line error.

Exit codes (the whole program's): 0 success; 1 the node answered but found no solution; 2
bad input; 3 ROS packages missing; 4 service or joint_states not available; 5 no response
in time; 130 interrupted.
"""
import json
import math
import os
import sys
import time
from pathlib import Path

from ..errors import ConfigError
from ..ik import paper
from ..model.config import find_robot_config, load_robot
from ..model.parsing import parse_joint_names, parse_numbers, parse_pose
from ..model.transforms import matrix_to_pose

EXIT_OK = 0
EXIT_NO_SOLUTION = 1
EXIT_BAD_INPUT = 2
EXIT_ROS_MISSING = 3
EXIT_UNAVAILABLE = 4
EXIT_NO_RESPONSE = 5
EXIT_INTERRUPTED = 130

DEFAULT_SERVICE = "/solve_ik"
DEFAULT_TOPIC = "target_pose"
DEFAULT_CONFIG = "seed_7dof.yaml"
DEFAULT_CONTROLLER_REPORT = "/mock_joint_trajectory_controller/report"


class ClientError(Exception):
    """An error to report in one line and exit with ``code`` (never a traceback)."""

    def __init__(self, message, code=EXIT_BAD_INPUT):
        super().__init__(message)
        self.code = code


# --------------------------------------------------------------------------------------
# The paper's example
# --------------------------------------------------------------------------------------

def find_config(path=None):
    """The robot parameter file: ``path`` if given, else the shipped seed_7dof.yaml."""
    if path and not Path(path).is_file():
        raise ClientError(f"--config: no such file: {path}")
    try:
        return find_robot_config(path or DEFAULT_CONFIG)
    except ConfigError as exc:
        raise ClientError(f"{exc}; pass --config PATH") from None


def paper_example(config=None):
    """Target pose, seed and joint names of the paper's example on the seed_7dof robot.

    Returns a dict with ``position``, ``quaternion`` (x, y, z, w), ``seed``, ``joint_names``
    and ``frame`` (the robot's base frame).
    """
    robot = load_robot(str(find_config(config)))
    if robot.n != len(paper.THETA_1):
        raise ClientError(f"--paper-example needs the 7-joint seed_7dof robot; "
                          f"{robot.name} has {robot.n} joints")
    position, quaternion = matrix_to_pose(robot.fk(paper.THETA_1))
    return {"position": position.tolist(), "quaternion": quaternion.tolist(),
            "seed": paper.THETA_0.tolist(),
            "joint_names": list(robot.joint_names), "frame": robot.base_frame}


# --------------------------------------------------------------------------------------
# Argument handling of call and send-target
# --------------------------------------------------------------------------------------

def build_call_request(args):
    """The request fields of ``call`` as a plain dict (validated; no ROS needed)."""
    if args.timeout is not None and not math.isfinite(args.timeout):
        raise ClientError("--timeout must be a finite number of seconds")
    if args.wait < 0:
        raise ClientError("--wait must not be negative")
    example = None
    if args.paper_example:
        if args.target is not None:
            raise ClientError("--paper-example and --target exclude each other")
        example = paper_example(args.config)
        position, quaternion = example["position"], example["quaternion"]
    elif args.target is None:
        raise ClientError("give --target \"x y z qx qy qz qw\" or --paper-example")
    else:
        position, quaternion = parse_pose(args.target, args.position_only)

    names = parse_joint_names(args.joint_names)
    if args.seed is not None:
        seed = parse_numbers(args.seed, "--seed")
    elif example is not None:
        seed = example["seed"]
        names = names or example["joint_names"]
    else:
        seed = []
    if names and len(names) != len(seed):
        raise ClientError(f"--joint-names has {len(names)} names but the seed has "
                          f"{len(seed)} positions")
    frame = args.frame if args.frame is not None else (
        example["frame"] if example else "base_link")
    return {
        "frame": frame,
        "position": list(position),
        "quaternion": list(quaternion),
        "seed_names": names,
        "seed": list(seed),
        "timeout": float(args.timeout) if args.timeout is not None else 0.0,
        "mode": args.mode or "",
        "position_only": bool(args.position_only),
        "publish_trajectory": not args.no_publish,
    }


def send_plan(args):
    """``(count, rate)`` of ``send-target``: count None means until interrupted."""
    if args.rate is not None and not (math.isfinite(args.rate) and args.rate > 0):
        raise ClientError("--rate must be a positive number of messages per second")
    if args.count is not None and args.duration is not None:
        raise ClientError("--count and --duration exclude each other")
    if args.count is not None:
        if args.count < 1:
            raise ClientError("--count must be at least 1")
        return args.count, args.rate or 10.0
    if args.duration is not None:
        if not (math.isfinite(args.duration) and args.duration > 0):
            raise ClientError("--duration must be a positive number of seconds")
        if args.rate is None:
            raise ClientError("--duration needs --rate HZ")
        return max(1, int(math.floor(args.duration * args.rate + 1e-9))), args.rate
    if args.rate is not None:
        return None, args.rate
    return 1, 10.0


# --------------------------------------------------------------------------------------
# ROS part
# --------------------------------------------------------------------------------------

def _import_ros(need_interfaces):
    try:
        import rclpy  # noqa: F401
        from geometry_msgs.msg import PoseStamped  # noqa: F401
    except ImportError as exc:
        raise ClientError(f"rclpy or the ROS message packages are missing ({exc}); run "
                          "scripts/setup_env.sh, or source a ROS 2 Jazzy install",
                          EXIT_ROS_MISSING) from None
    if need_interfaces:
        try:
            from ros2_residual_ik_interfaces.srv import SolveIK  # noqa: F401
        except ImportError as exc:
            raise ClientError(f"ros2_residual_ik_interfaces is not installed ({exc}); run "
                              "scripts/setup_env.sh, or colcon build and source "
                              "install/setup.bash", EXIT_ROS_MISSING) from None


def _make_request(fields):
    from ros2_residual_ik_interfaces.srv import SolveIK

    from .conversions import pose_stamped
    req = SolveIK.Request()
    req.target = pose_stamped(fields["frame"], fields["position"], fields["quaternion"])
    req.seed.name = list(fields["seed_names"])
    req.seed.position = [float(v) for v in fields["seed"]]
    req.timeout = fields["timeout"]
    req.mode = fields["mode"]
    req.position_only = fields["position_only"]
    req.publish_trajectory = fields["publish_trajectory"]
    return req


def response_to_dict(resp):
    """A JSON-ready dict of a SolveIK response; the code's name is from ``codes``."""
    from .codes import code_name
    traj = resp.trajectory
    return {
        "success": bool(resp.success),
        "error_code": int(resp.error_code),
        "error_name": code_name(resp.error_code),
        "message": resp.message,
        "solution": {"name": list(resp.solution.name),
                     "position": [float(v) for v in resp.solution.position]},
        "position_error": float(resp.position_error),
        "orientation_error": float(resp.orientation_error),
        "iterations": int(resp.iterations),
        "solve_time": float(resp.solve_time),
        "trajectory": trajectory_to_dict(traj),
    }


def format_response(d, max_points=12):
    """Readable text of ``response_to_dict``'s result."""
    lines = [
        f"success:           {'yes' if d['success'] else 'no'}",
        f"error code:        {d['error_name']} ({d['error_code']})",
    ]
    if d["message"]:
        lines.append(f"message:           {d['message']}")
    names, pos = d["solution"]["name"], d["solution"]["position"]
    if pos:
        lines.append("solution:")
        width = max((len(n) for n in names), default=0)
        for i, v in enumerate(pos):
            name = names[i] if i < len(names) else f"[{i}]"
            lines.append(f"  {name:<{width}}  {v: .6f}")
    lines += [
        f"position error:    {d['position_error']:.3e}",
        f"orientation error: {d['orientation_error']:.3e} rad",
        f"iterations:        {d['iterations']}",
        f"solve time:        {d['solve_time'] * 1e3:.3f} ms",
    ]
    lines += format_trajectory(d["trajectory"], max_points)
    echo = d.get("published_trajectory")
    if echo:
        if echo["message"] is None:
            lines.append(f"published on {echo['topic']}: nothing received")
        else:
            lines += format_trajectory(echo["message"], max_points,
                                       f"published on {echo['topic']}:")
    return "\n".join(lines)


class _Ros:
    """rclpy init/shutdown around one node, with its own context."""

    def __init__(self, name):
        import rclpy

        self.rclpy = rclpy
        self.context = rclpy.context.Context()
        rclpy.init(args=[], context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        from rclpy.executors import SingleThreadedExecutor

        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_for(self, seconds):
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            self.executor.spin_once(timeout_sec=min(left, 0.05))

    def close(self):
        try:
            self.executor.shutdown()
            self.node.destroy_node()
        finally:
            if self.context.ok():
                self.rclpy.shutdown(context=self.context)


def trajectory_to_dict(traj):
    from .conversions import seconds_from_duration
    return {"joint_names": list(traj.joint_names),
            "points": [{"time_from_start": seconds_from_duration(p.time_from_start),
                        "positions": [float(v) for v in p.positions],
                        "velocities": [float(v) for v in p.velocities]}
                       for p in traj.points]}


def format_trajectory(traj, max_points=12, label="trajectory:"):
    """Lines of a trajectory dict (``trajectory_to_dict``): a summary and some points."""
    points = traj["points"]
    if not points:
        return [f"{label:<18} none"]
    lines = [f"{label:<18} {len(points)} points over {points[-1]['time_from_start']:.3f} s"]
    shown = list(range(len(points)))
    if len(points) > max_points:
        half = max(1, max_points // 2)
        shown = shown[:half] + [None] + shown[-half:]
    for i in shown:
        if i is None:
            lines.append("  ...")
            continue
        p = points[i]
        q = " ".join(f"{v: .4f}" for v in p["positions"])
        lines.append(f"  t={p['time_from_start']:8.4f}  [{q}]")
    return lines


def _drop_request(client, future):
    """Forget an unanswered request, so that closing the node reports nothing about it."""
    try:
        client.remove_pending_request(future)
    except Exception:  # older rclpy, or already gone
        pass
    future.cancel()



#: While waiting for the service longer than this, say so every PROGRESS_PERIOD seconds: a
#: node on a machine's first run compiles its kernels (about a minute) before it serves.
PROGRESS_PERIOD = 10.0


def wait_for_service(client, service: str, wait: float) -> bool:
    """client.wait_for_service(wait), with a progress line on stderr every
    PROGRESS_PERIOD seconds."""
    start = time.monotonic()
    while True:
        left = wait - (time.monotonic() - start)
        if left <= 0:
            return client.service_is_ready()
        if client.wait_for_service(timeout_sec=min(PROGRESS_PERIOD, left)):
            return True
        waited = time.monotonic() - start
        if waited < wait:
            print(f"waiting for {service}: {waited:.0f} s of {wait:g} s (a node starting "
                  "on a machine for the first time compiles its kernels first, about a "
                  "minute)", file=sys.stderr, flush=True)

def await_response(ros, future, service: str, budget: float):
    """The response of ``future`` (a service call), spinning ``ros`` up to ``budget`` s;
    ClientError EXIT_NO_RESPONSE when none came or the call failed."""
    ros.executor.spin_until_future_complete(future, timeout_sec=budget)
    if not future.done():
        raise ClientError(f"no response from {service} within {budget:g} s",
                          EXIT_NO_RESPONSE)
    resp = future.result()
    if resp is None:
        raise ClientError(f"the call to {service} failed: {future.exception()}",
                          EXIT_NO_RESPONSE)
    return resp


def run_call(args):
    fields = build_call_request(args)
    _import_ros(need_interfaces=True)
    from ros2_residual_ik_interfaces.srv import SolveIK

    ros = _Ros(f"residual_ik_call_{os.getpid()}")
    published = []
    client = future = None
    try:
        client = ros.node.create_client(SolveIK, args.service)
        sub = None
        if args.echo_trajectory:
            from trajectory_msgs.msg import JointTrajectory

            sub = ros.node.create_subscription(JointTrajectory, args.echo_trajectory,
                                               published.append, 10)
        if not wait_for_service(client, args.service, args.wait):
            raise ClientError(f"service {args.service} is not available after {args.wait:g} s "
                              "(is residual_ik_node running?)", EXIT_UNAVAILABLE)
        if sub is not None:  # be connected before the node publishes
            end = time.monotonic() + max(args.wait, 2.0)
            while sub.get_publisher_count() == 0 and time.monotonic() < end:
                ros.spin_for(0.05)
            # Discovery is not symmetric: this side may see the publisher before the
            # publisher sees this subscription, and a message sent then is lost.
            ros.spin_for(0.3)
        future = client.call_async(_make_request(fields))
        budget = args.response_timeout + max(fields["timeout"], 0.0)
        resp = await_response(ros, future, args.service, budget)
        echo_topic = None
        if sub is not None and resp.success and fields["publish_trajectory"]:
            end = time.monotonic() + 3.0
            while not published and time.monotonic() < end:
                ros.spin_for(0.05)
            echo_topic = sub.topic_name
    finally:
        if future is not None and not future.done():
            _drop_request(client, future)
        ros.close()
    d = response_to_dict(resp)
    if echo_topic:
        d["published_trajectory"] = {
            "topic": echo_topic,
            "message": trajectory_to_dict(published[-1]) if published else None}
    if args.json:
        print(json.dumps(d, indent=2))
    else:
        print(format_response(d, args.points))
    return EXIT_OK if d["success"] else EXIT_NO_SOLUTION


def run_send_target(args):
    if args.target is None:
        raise ClientError("give --target \"x y z qx qy qz qw\"")
    if args.frame is None:
        args.frame = "base_link"
    position, quaternion = parse_pose(args.target, args.position_only)
    count, rate = send_plan(args)
    if args.wait < 0:
        raise ClientError("--wait must not be negative")
    _import_ros(need_interfaces=False)
    from geometry_msgs.msg import PoseStamped

    from .conversions import pose_stamped

    ros = _Ros(f"residual_ik_send_target_{os.getpid()}")
    tty = sys.stdout.isatty()
    sent = 0
    try:
        pub = ros.node.create_publisher(PoseStamped, args.topic, 10)
        topic = pub.topic_name
        end = time.monotonic() + args.wait
        while pub.get_subscription_count() == 0 and time.monotonic() < end:
            ros.spin_for(0.05)
        if pub.get_subscription_count() == 0:
            print(f"[send-target] no subscriber on {topic} after {args.wait:g} s; "
                  "publishing anyway", file=sys.stderr)
        what = " ".join(f"{v:g}" for v in (*position, *quaternion))
        total = "∞" if count is None else str(count)
        period = 1.0 / rate
        next_time = time.monotonic()
        last_print = 0.0
        try:
            while count is None or sent < count:
                msg = pose_stamped(args.frame, position, quaternion,
                                    ros.node.get_clock().now().to_msg())
                pub.publish(msg)
                sent += 1
                now = time.monotonic()
                if tty or now - last_print >= 1.0 or sent == count:
                    line = f"[send-target] {sent}/{total} to {topic} ({args.frame}: {what})"
                    print(("\r" + line) if tty else line, end="" if tty else "\n", flush=True)
                    last_print = now
                if count is not None and sent >= count:
                    break
                next_time += period
                ros.spin_for(max(0.0, next_time - time.monotonic()))
        except KeyboardInterrupt:
            if tty:
                print()
            print(f"[send-target] stopped after {sent} messages", file=sys.stderr)
            return EXIT_INTERRUPTED
        if tty:
            print()
        ros.spin_for(0.2)  # let the last message leave before the node goes away
    finally:
        ros.close()
    return EXIT_OK


def run_teleop_circle(args):
    for name in ("radius", "turn_hz", "rate", "duration"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0):
            raise ClientError(f"--{name.replace('_', '-')} must be a positive number")
    robot = load_robot(str(find_config(args.config)))
    _import_ros(need_interfaces=False)
    import numpy as np
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from .conversions import pose_stamped_from_matrix
    ros = _Ros(f"residual_ik_teleop_circle_{os.getpid()}")
    states = []          # (monotonic time, q, dq)
    reports = []         # the mock controller's ~/report, parsed
    index = {n: i for i, n in enumerate(robot.joint_names)}

    def on_state(msg):
        if all(n in msg.name for n in robot.joint_names):
            order = [list(msg.name).index(n) for n in index]
            q = np.array(msg.position)[order]
            dq = np.array(msg.velocity)[order] if len(msg.velocity) == len(msg.name) \
                else np.zeros(robot.n)
            states.append((time.monotonic(), q, dq))
    try:
        ros.node.create_subscription(JointState, "joint_states", on_state, 50)
        if args.controller_report:
            ros.node.create_subscription(
                String, args.controller_report, lambda m: reports.append(json.loads(m.data)),
                QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL))
        pub = ros.node.create_publisher(PoseStamped, args.topic, 10)
        end = time.monotonic() + args.wait
        while not states and time.monotonic() < end:
            ros.spin_for(0.05)
        if not states:
            raise ClientError(f"no joint_states within {args.wait:g} s (is the mock "
                              "controller or the robot running?)", EXIT_UNAVAILABLE)
        T0 = robot.fk(states[-1][1])
        before = reports[-1] if reports else None
        sent = []        # (monotonic time, target position)
        start = time.monotonic()
        count = int(args.duration * args.rate)
        print(f"[teleop-circle] {count} targets at {args.rate:g} Hz on {pub.topic_name}: "
              f"a {args.radius * 100:g} cm circle at {args.turn_hz:g} turns/s "
              f"({2 * math.pi * args.radius * args.turn_hz * 100:.1f} cm/s)")
        for k in range(count):
            ros.spin_for(max(0.0, start + k / args.rate - time.monotonic()))
            phase = 2 * math.pi * args.turn_hz * k / args.rate
            T = T0.copy()
            T[:3, 3] += args.radius * np.array([math.cos(phase) - 1.0, math.sin(phase), 0.0])
            pub.publish(pose_stamped_from_matrix(T, robot.base_frame,
                                                 ros.node.get_clock().now().to_msg()))
            sent.append((time.monotonic(), T[:3, 3].copy()))
        ros.spin_for(0.5)
        end = time.monotonic() + 3.0      # the controller's report once the arm is at rest
        while reports and reports[-1]["moving"] and time.monotonic() < end:
            ros.spin_for(0.1)
    finally:
        ros.close()
    steady = [s for s in states if start + 1.0 <= s[0] <= sent[-1][0]]
    if not steady:
        raise ClientError("joint_states stopped during the stream", EXIT_NO_RESPONSE)
    sent_t = np.array([s[0] for s in sent])
    errors = []
    for t, q, _ in steady:
        i = int(np.searchsorted(sent_t, t, side="right")) - 1
        errors.append(np.linalg.norm(robot.fk(q)[:3, 3] - sent[max(i, 0)][1]))
    errors = np.array(errors) * 1e3
    v = max(float(np.max(np.abs(dq) / robot.max_velocity)) for _, _, dq in steady)
    print(f"[teleop-circle] tracking (joint_states tip to the latest target, after the "
          f"first second): median {np.median(errors):.2f} mm, max {np.max(errors):.2f} mm; "
          f"largest |v| on joint_states {v:.3f} x the limit")
    if reports:
        print(controller_report_line(reports[-1], before))
    return EXIT_OK


def controller_report_line(report, before=None):
    """The mock controller's figures: trajectories received and rejected during the circle
    (since ``before``, its earlier report), the largest commanded |v|, |a|, |jerk| since it
    started, and its delivery delay."""
    got = report["received"] - (before["received"] if before else 0)
    rejected = report["rejected"] - (before["rejected"] if before else 0)
    v, a, j = report["peaks_overall"]
    lo, hi = report.get("delivery_delay", [0.0, 0.0])
    delay = "" if hi == 0 else (f"; delivery delay {lo * 1e3:g} ms" if lo == hi
                                else f"; delivery delay uniform {lo * 1e3:g}-{hi * 1e3:g} ms")
    return (f"[teleop-circle] mock controller: {got} trajectories received during the circle, "
            f"{rejected} rejected ({report['rejected']} since it started); largest commanded "
            f"|v| {v:.3f}, |a| {a:.3f}, |jerk| {j:.3f} x the limits since it started{delay}")
