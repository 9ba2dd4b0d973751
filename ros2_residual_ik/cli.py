"""``residual-ik``: offline IK (no ROS needed), the paper's example, and a
client for the running node (``call``, ``send-target``)."""
import argparse
import json
import os
import sys

import numpy as np

from .ik import paper
from .model.config import find_robot_config, load_robot
from .errors import IKError
from .model.parsing import parse_numbers, parse_pose
from .ros import client
from .ik.solver import MODES, Solver
from .model.transforms import pose_to_matrix

EXIT_OK = 0
EXIT_NO_SOLUTION = 1
EXIT_BAD_INPUT = 2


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
        for name, value in zip(robot.joint_names, result.q):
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


def build_parser():
    parser = argparse.ArgumentParser(prog="residual-ik", description=__doc__)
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

    client.add_client_commands(sub)
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (IKError, client.ClientError, ValueError) as exc:
        print(f"residual-ik {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
