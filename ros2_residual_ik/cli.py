"""residual-ik: the command line of ros2_residual_ik, one program with one parser.

Its commands, offline (no ROS needed):
  solve          solve one IK problem
  paper-example  reproduce the paper's Section V example
With a running residual_ik node (ros/client.py; rclpy is imported only when one runs):
  call           call the node's solve_ik service once and print the answer
  send-target    publish PoseStamped teleop targets once or as a stream
  teleop-circle  stream targets along a circle around the tip, report the tracking
  compute-ik     call MoveIt's compute_ik (GetPositionIK) once (ros/moveit_client.py)
  compute-fk     call MoveIt's compute_fk (GetPositionFK) once

Exit codes: 0 success; 1 no solution; 2 bad input; 3 ROS packages missing; 4 service or
joint_states not available; 5 no response in time; 130 interrupted.
"""
import argparse
import json
import os
import sys

import numpy as np

from .errors import IKError
from .ik import paper
from .ik.solver import MODES, Solver
from .model.config import find_robot_config, load_robot
from .model.parsing import parse_numbers, parse_pose
from .model.transforms import pose_to_matrix
from .ros import client, moveit_client
from .ros.client import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_NO_SOLUTION, EXIT_OK, ClientError


def _options(pairs):
    out = {}
    for kv in pairs or []:
        key, sep, value = kv.partition("=")
        if not sep:
            raise ValueError(f"--option needs KEY=VALUE, got {kv!r}")
        try:
            out[key] = json.loads(value)
        except ValueError:
            out[key] = value
    return out


def _result_dict(robot, result):
    return {"success": bool(result.success), "status": result.status.value,
            "joint_names": robot.joint_names, "positions": [float(x) for x in result.q],
            "iterations": int(result.iterations), "restarts": int(result.restarts),
            "position_error": result.position_error,
            "orientation_error": result.orientation_error,
            "solve_time_ms": result.elapsed * 1e3,
            "objective": result.objective, "message": result.message}


def cmd_solve(args):
    # a path is read as given; a bare name ('panda', 'panda.yaml') may be a shipped file
    robot = load_robot(args.robot if os.path.dirname(args.robot) else
                       find_robot_config(args.robot))
    target = pose_to_matrix(*parse_pose(args.target, args.position_only))
    seed = parse_numbers(args.seed, "--seed") if args.seed else None
    options = _options(args.option)
    for name in ("mode", "timeout", "tolerance"):
        if getattr(args, name) is not None:
            options[name] = getattr(args, name)
    if args.position_only:
        options["position_only"] = True
    solver = Solver(robot, **options)
    solver.warmup()   # load the compiled kernels before the timed solve
    result = solver.solve(target, seed=seed)
    d = _result_dict(robot, result)
    if args.json:
        print(json.dumps(d))
    else:
        print(f"{'solved' if result.success else 'NOT solved'} ({d['status']}): "
              f"{result.message}")
        for name, value in zip(robot.joint_names, result.q, strict=False):
            print(f"  {name:>16s} = {value: .6f}")
        print(f"  position error {result.position_error:.3e} m, orientation error "
              f"{result.orientation_error:.3e} rad, {result.iterations} iterations, "
              f"{result.restarts} restarts, {d['solve_time_ms']:.3f} ms")
    return EXIT_OK if result.success else EXIT_NO_SOLUTION


def cmd_paper_example(args):
    robot = load_robot(find_robot_config(args.robot or "seed_7dof"))
    out = paper.run(robot)
    res = out["result"]
    if args.json:
        print(json.dumps({"iterations": out["iterations"],
                          "paper_iterations": out["paper_iterations"],
                          "G_final": out["G_final"], "status": res.status.value,
                          "positions": res.q.tolist(), "paper_theta_1": paper.THETA_1.tolist(),
                          "objective": out["objective"],
                          "objective_pseudoinverse": out["objective_pseudoinverse"],
                          "within_limits": out["within_limits"]}))
        return EXIT_OK if res.success else EXIT_NO_SOLUTION
    np.set_printoptions(precision=4, suppress=True)
    print("Goldenberg, Benhabib & Fenton (1985), Section V, on", robot.source)
    print(f"  FK(theta(0)) vs the printed T7(0) (eq. 43): max difference "
          f"{out['fk_theta0_max_error_vs_printed_T7_0']:.1e}")
    print("  target: FK(theta(1)) (the printed T7(1) has two position typos)")
    print("  objective eq. 45, Case 2 partitioned Jacobian, trust region, eq. 7 residual")
    print(f"  {res.status.value}: G = {out['G_final']:.2e} after {out['iterations']} "
          f"iterations (paper: {out['paper_iterations']})")
    print(f"  theta      = {res.q}")
    print(f"  paper (49) = {paper.THETA_1}")
    print(f"  Z = {out['objective']:.4f} (pseudoinverse solution: "
          f"{out['objective_pseudoinverse']:.4f}; paper's theta(1): "
          f"{out['objective_paper_theta1']:.4f}); within limits: {out['within_limits']}")
    for k, h in enumerate(res.history):
        print(f"    k={k:2d}  G={h['G']:.3e}  step={h['step'] or '-'}")
    return EXIT_OK if res.success else EXIT_NO_SOLUTION


def _add_target_args(p):
    p.add_argument("--target", metavar='"x y z qx qy qz qw"',
                   help="target pose: position and quaternion (ROS order x y z w)")
    p.add_argument("--frame", default=None,
                   help="frame of the target: the base frame, a fixed frame or any tf "
                        "frame (default base_link)")
    p.add_argument("--position-only", action="store_true",
                   help="ignore the orientation (then --target may be just \"x y z\")")


def _add_ros_commands(sub):
    p = sub.add_parser(
        "call", help="call the node's solve_ik service once and print the answer",
        description="Call the residual_ik node's SolveIK service (like `ros2 service call`).")
    _add_target_args(p)
    p.add_argument("--seed", metavar='"q1 ... qn"',
                   help="initial joint positions (default: the node's current state)")
    p.add_argument("--joint-names", nargs="+", metavar="NAME",
                   help="names of the --seed positions (default: the robot's order)")
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="solver time budget in seconds (default 0 = the node's default)")
    p.add_argument("--mode", choices=MODES, default=None,
                   help="objective for the redundancy (default: the node's)")
    p.add_argument("--no-publish", action="store_true",
                   help="do not ask the node to publish the trajectory")
    p.add_argument("--service", default=client.DEFAULT_SERVICE,
                   help=f"service name (default {client.DEFAULT_SERVICE})")
    p.add_argument("--wait", type=float, default=5.0, metavar="S",
                   help="seconds to wait for the service to appear (default 5)")
    p.add_argument("--response-timeout", type=float, default=30.0, metavar="S",
                   help="seconds to wait for the answer, on top of --timeout (default 30)")
    p.add_argument("--echo-trajectory", metavar="TOPIC", default=None,
                   help="also listen on TOPIC (e.g. /joint_trajectory) and print the "
                        "trajectory the node publishes")
    p.add_argument("--json", action="store_true", help="print the response as JSON")
    p.add_argument("--points", type=int, default=12, metavar="N",
                   help="trajectory points to print at most (default 12)")
    p.add_argument("--paper-example", action="store_true",
                   help="use the paper's example: target FK(theta(1)) of seed_7dof, "
                        "seed theta(0)")
    p.add_argument("--config", default=None, metavar="YAML",
                   help="robot parameter file for --paper-example "
                        f"(default {client.DEFAULT_CONFIG})")
    p.set_defaults(func=client.run_call)

    p = sub.add_parser(
        "send-target", help="publish PoseStamped teleop targets once or as a stream",
        description="Publish geometry_msgs/PoseStamped targets for the node.")
    _add_target_args(p)
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="messages per second; alone: stream until Ctrl-C")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="with --rate: stream for S seconds")
    p.add_argument("--count", type=int, default=None, metavar="N",
                   help="publish N messages (at --rate, default 10 Hz)")
    p.add_argument("--topic", default=client.DEFAULT_TOPIC,
                   help=f"topic (default {client.DEFAULT_TOPIC})")
    p.add_argument("--wait", type=float, default=2.0, metavar="S",
                   help="seconds to wait for a subscriber before publishing (default 2)")
    p.set_defaults(func=client.run_send_target)

    p = sub.add_parser(
        "teleop-circle", help="stream target_pose along a circle around the current tip "
                              "and report how closely joint_states follow",
        description="Teleop as a test: a circle in the base frame's x-y plane, starting at "
                    "the tip's current pose (from joint_states), streamed at --rate.")
    p.add_argument("--config", default=None, metavar="YAML",
                   help=f"the robot file of the node (default {client.DEFAULT_CONFIG})")
    p.add_argument("--radius", type=float, default=0.05, help="[m] (default 0.05)")
    p.add_argument("--turn-hz", type=float, default=0.25,
                   help="turns per second (default 0.25: 8 cm/s at 5 cm)")
    p.add_argument("--rate", type=float, default=50.0, help="targets per second")
    p.add_argument("--duration", type=float, default=5.0, metavar="S")
    p.add_argument("--topic", default=client.DEFAULT_TOPIC)
    p.add_argument("--wait", type=float, default=10.0, metavar="S",
                   help="seconds to wait for joint_states (default 10)")
    p.add_argument("--controller-report", default=client.DEFAULT_CONTROLLER_REPORT,
                   metavar="TOPIC",
                   help="the mock controller's report topic, printed after the circle when "
                        "it is there ('' for none; default "
                        f"{client.DEFAULT_CONTROLLER_REPORT})")
    p.set_defaults(func=client.run_teleop_circle)


def build_parser():
    doc = __doc__.split("\n\n")
    parser = argparse.ArgumentParser(prog="residual-ik", description=doc[0],
                                     epilog=doc[-1].strip())
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("solve", help="solve one IK problem offline (no ROS needed)")
    p.add_argument("--robot", required=True,
                   help="robot parameter file, or a shipped robot's name (panda, ur5, ...)")
    p.add_argument("--target", required=True, metavar='"x y z qx qy qz qw"',
                   help="target pose in the base frame")
    p.add_argument("--seed", metavar='"q1 ... qn"', help="initial joint values")
    p.add_argument("--timeout", type=float, help="wall-clock budget [s]")
    p.add_argument("--tolerance", type=float, help="position [m] / orientation [rad] bound")
    p.add_argument("--mode", choices=MODES)
    p.add_argument("--position-only", action="store_true")
    p.add_argument("--option", action="append", metavar="KEY=VALUE",
                   help="any solver setting, e.g. residual=rotvec (repeatable)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_solve)

    p = sub.add_parser("paper-example", help="reproduce the paper's Section V example")
    p.add_argument("--robot", help="default: config/seed_7dof.yaml")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_paper_example)

    _add_ros_commands(sub)
    moveit_client.add_commands(sub)
    return parser


def _error(command, exc):
    """The one line on stderr of a user error."""
    text = " ".join(line.strip() for line in str(exc).splitlines() if line.strip())
    print(f"residual-ik {command}: error: {text}", file=sys.stderr)


def main(argv=None):
    """Run one command; user errors are one line on stderr and an exit code, never a
    traceback (argparse's own errors exit 2 with its usage line)."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ClientError as exc:
        _error(args.command, exc)
        return exc.code
    except (IKError, ValueError) as exc:   # bad text, robot file, solver option
        _error(args.command, exc)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"residual-ik {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:   # e.g. `residual-ik call ... | head`: stop quietly
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except OSError:
            pass
        return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
