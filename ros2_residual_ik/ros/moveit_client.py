"""``residual-ik compute-ik`` and ``compute-fk``: MoveIt's GetPositionIK and GetPositionFK
called once, as ``ros2 service call /compute_ik moveit_msgs/srv/GetPositionIK ...`` would,
against this node or move_group alike. The program and its parser are
``ros2_residual_ik.cli``; rclpy and moveit_msgs are imported only when a command runs.
Exit codes as ``client``: 0 SUCCESS, 1 another MoveIt code, 2 bad input, 3 ROS or
moveit_msgs missing, 4 service not available, 5 no response in time."""
import json
import math
import os

from ..model.parsing import parse_joint_names, parse_numbers, parse_pose
from .client import (
    EXIT_NO_SOLUTION,
    EXIT_OK,
    EXIT_ROS_MISSING,
    EXIT_UNAVAILABLE,
    ClientError,
    _drop_request,
    _import_ros,
    _Ros,
    await_response,
    wait_for_service,
)

DEFAULT_IK_SERVICE = "/compute_ik"
DEFAULT_FK_SERVICE = "/compute_fk"


def _import_moveit():
    _import_ros(need_interfaces=False)
    try:
        import moveit_msgs.srv  # noqa: F401
    except ImportError as exc:
        raise ClientError(f"moveit_msgs is not installed ({exc}); run scripts/setup_env.sh "
                          "(it builds vendor/moveit_msgs), or install ros-jazzy-moveit-msgs",
                          EXIT_ROS_MISSING) from None


def _seed(args):
    names = parse_joint_names(args.joint_names) or []
    seed = parse_numbers(args.seed, "--seed") if args.seed is not None else []
    if seed and not names:
        raise ClientError("--seed needs --joint-names: a RobotState names its joints")
    if len(names) != len(seed):
        raise ClientError(f"--joint-names has {len(names)} names but --seed has "
                          f"{len(seed)} positions")
    return names, [float(v) for v in seed]


def duration_fields(seconds: float) -> tuple[int, int]:
    """(sec, nanosec) of a timeout in seconds, the sub-second part kept."""
    if not math.isfinite(seconds) or seconds < 0:
        raise ClientError("--timeout must be a finite number of seconds >= 0")
    ns = int(round(seconds * 1e9))
    return ns // 1_000_000_000, ns % 1_000_000_000


def build_ik_fields(args) -> dict:
    """compute-ik's request as a plain dict (validated; no ROS needed)."""
    if args.target is None:
        raise ClientError('give --target "x y z qx qy qz qw"')
    position, quaternion = parse_pose(args.target, False)
    names, seed = _seed(args)
    constraints = []
    for text in args.joint_constraint or []:
        parts = text.split()
        if len(parts) != 4:
            raise ClientError(f'--joint-constraint needs "NAME POSITION ABOVE BELOW", got '
                              f"{text!r}")
        values = parse_numbers(" ".join(parts[1:]), "--joint-constraint")
        constraints.append({"joint_name": parts[0], "position": values[0],
                            "tolerance_above": values[1], "tolerance_below": values[2]})
    if args.wait < 0:
        raise ClientError("--wait must not be negative")
    return {"group_name": args.group, "frame": args.frame, "position": list(position),
            "quaternion": list(quaternion), "link": args.link or "", "seed_names": names,
            "seed": seed, "timeout": duration_fields(args.timeout),
            "avoid_collisions": bool(args.avoid_collisions),
            "joint_constraints": constraints}


def make_ik_request(fields):
    from builtin_interfaces.msg import Duration
    from moveit_msgs.msg import JointConstraint
    from moveit_msgs.srv import GetPositionIK

    from .conversions import pose_stamped
    req = GetPositionIK.Request()
    r = req.ik_request
    r.group_name = fields["group_name"]
    r.pose_stamped = pose_stamped(fields["frame"], fields["position"], fields["quaternion"])
    r.ik_link_name = fields["link"]
    r.robot_state.joint_state.name = list(fields["seed_names"])
    r.robot_state.joint_state.position = list(fields["seed"])
    r.timeout = Duration(sec=fields["timeout"][0], nanosec=fields["timeout"][1])
    r.avoid_collisions = fields["avoid_collisions"]
    r.constraints.joint_constraints = [JointConstraint(weight=1.0, **c)
                                       for c in fields["joint_constraints"]]
    return req


def error_dict(code) -> dict:
    from moveit_msgs.msg import MoveItErrorCodes
    names = {getattr(MoveItErrorCodes, n): n for n in dir(MoveItErrorCodes)
             if n.isupper() and isinstance(getattr(MoveItErrorCodes, n), int)}
    return {"val": int(code.val), "name": names.get(int(code.val), "UNKNOWN"),
            "message": code.message, "source": code.source}


def ik_response_dict(resp) -> dict:
    js = resp.solution.joint_state
    return {"error_code": error_dict(resp.error_code),
            "solution": {"name": list(js.name), "position": [float(v) for v in js.position]}}


def fk_response_dict(resp) -> dict:
    poses = []
    for name, ps in zip(resp.fk_link_names, resp.pose_stamped, strict=False):
        p, o = ps.pose.position, ps.pose.orientation
        poses.append({"link": name, "frame": ps.header.frame_id,
                      "position": [p.x, p.y, p.z], "quaternion": [o.x, o.y, o.z, o.w]})
    return {"error_code": error_dict(resp.error_code), "poses": poses}


def format_dict(d) -> str:
    e = d["error_code"]
    lines = [f"error code: {e['name']} ({e['val']})"]
    if e["message"]:
        lines.append(f"message:    {e['message']}")
    if "solution" in d and d["solution"]["name"]:
        width = max(len(n) for n in d["solution"]["name"])
        lines.append("solution:")
        lines += [f"  {n:<{width}}  {v: .6f}" for n, v in
                  zip(d["solution"]["name"], d["solution"]["position"], strict=True)]
    for pose in d.get("poses", []):
        xyz = " ".join(f"{v: .6f}" for v in pose["position"])
        quat = " ".join(f"{v: .6f}" for v in pose["quaternion"])
        lines.append(f"{pose['link']} in {pose['frame']}: [{xyz}] [{quat}]")
    return "\n".join(lines)


def _call(service_type, service, request, wait, budget):
    ros = _Ros(f"residual_ik_moveit_call_{os.getpid()}")
    client = future = None
    try:
        client = ros.node.create_client(service_type, service)
        if not wait_for_service(client, service, wait):
            raise ClientError(f"service {service} is not available after {wait:g} s "
                              "(is residual_ik_node or move_group running?)", EXIT_UNAVAILABLE)
        future = client.call_async(request)
        return await_response(ros, future, service, budget)
    finally:
        if future is not None and not future.done():
            _drop_request(client, future)
        ros.close()


def _print(args, d) -> int:
    print(json.dumps(d, indent=2) if args.json else format_dict(d))
    from moveit_msgs.msg import MoveItErrorCodes
    return EXIT_OK if d["error_code"]["val"] == MoveItErrorCodes.SUCCESS else EXIT_NO_SOLUTION


def run_compute_ik(args) -> int:
    fields = build_ik_fields(args)
    _import_moveit()
    from moveit_msgs.srv import GetPositionIK
    budget = args.response_timeout + fields["timeout"][0] + fields["timeout"][1] * 1e-9
    resp = _call(GetPositionIK, args.service, make_ik_request(fields), args.wait, budget)
    return _print(args, ik_response_dict(resp))


def run_compute_fk(args) -> int:
    if not args.links:
        raise ClientError("give --links LINK [LINK ...]")
    names, seed = _seed(args)
    if args.wait < 0:
        raise ClientError("--wait must not be negative")
    _import_moveit()
    from moveit_msgs.srv import GetPositionFK
    req = GetPositionFK.Request()
    req.header.frame_id = args.frame
    req.fk_link_names = list(args.links)
    req.robot_state.joint_state.name = names
    req.robot_state.joint_state.position = seed
    resp = _call(GetPositionFK, args.service, req, args.wait, args.response_timeout)
    return _print(args, fk_response_dict(resp))


def add_commands(sub) -> None:
    """compute-ik and compute-fk on the program's parser."""
    for name in ("compute-ik", "compute-fk"):
        ik = name == "compute-ik"
        p = sub.add_parser(
            name, help=f"call MoveIt's {'compute_ik' if ik else 'compute_fk'} "
                       f"(moveit_msgs/srv/{'GetPositionIK' if ik else 'GetPositionFK'}) once",
            description="Call this node's (or move_group's) MoveIt service once and print "
                        "the answer.")
        if ik:
            p.add_argument("--target", metavar='"x y z qx qy qz qw"',
                           help="the pose of --link (default: the tip)")
            p.add_argument("--frame", default="base_link",
                           help="frame of the target (a fixed or tf frame; default base_link)")
            p.add_argument("--group", required=True,
                           help="group_name: the node's moveit.group_name (default its "
                                "robot_name)")
            p.add_argument("--link", default="",
                           help="ik_link_name: the tip or a link rigidly on it")
            p.add_argument("--timeout", type=float, default=0.0, metavar="S",
                           help="seconds, sub-second included (default 0: the node's)")
            p.add_argument("--avoid-collisions", action="store_true",
                           help="ask for a collision-free answer")
            p.add_argument("--joint-constraint", action="append", metavar='"NAME POS A B"',
                           help="a JointConstraint: position, tolerance above and below "
                                "(repeatable)")
        else:
            p.add_argument("--links", nargs="+", metavar="LINK",
                           help="fk_link_names: links of the chain")
            p.add_argument("--frame", default="",
                           help="header.frame_id of the answers (default: the base frame)")
        p.add_argument("--seed", metavar='"q1 ... qn"',
                       help="robot_state joint positions (default: the node's current state)")
        p.add_argument("--joint-names", nargs="+", metavar="NAME",
                       help="names of the --seed positions")
        p.add_argument("--service", default=DEFAULT_IK_SERVICE if ik else DEFAULT_FK_SERVICE)
        p.add_argument("--wait", type=float, default=5.0, metavar="S",
                       help="seconds to wait for the service (default 5)")
        p.add_argument("--response-timeout", type=float, default=30.0, metavar="S",
                       help="seconds to wait for the answer, on top of --timeout")
        p.add_argument("--json", action="store_true", help="print the answer as JSON")
        p.set_defaults(func=run_compute_ik if ik else run_compute_fk)
