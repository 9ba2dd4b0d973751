"""Compile the solver's kernels into numba's on-disk cache ahead of the first start.

numba compiles a kernel on its first call and keeps the machine code in ``__pycache__``
beside the source (or below NUMBA_CACHE_DIR); a process that finds it there loads it in
about a second instead of compiling for a minute. ``python -m ros2_residual_ik.ik.precompile``
makes the calls the node's start and a solve in every mode make, so that what they need
is in the cache of the tree it runs from: scripts/setup_env.sh runs it for the source
tree (``make run``, ``make test``), and setup.py's install step (``colcon build``) for an
install tree.
A kernel already cached is only loaded. Progress (the kernel being compiled, the time so
far) is printed every ``--every`` seconds.
"""
import argparse
import sys
import threading
import time

PARTS = ("node", "modes")


def _listen(state):
    """Keep in ``state`` the kernels numba is compiling, outermost first (``stack``), and
    how many compiles have started (``compiled``)."""
    from numba.core import event

    class Compiles(event.Listener):
        def on_start(self, ev):
            func = ev.data["dispatcher"].py_func
            state["stack"].append(f"{func.__module__.rsplit('.', 1)[-1]}.{func.__name__}")
            state["compiled"] += 1

        def on_end(self, ev):
            state["stack"].pop()

    listener = Compiles()
    event.register("numba:compile", listener)
    return listener


def _node_start(robot):
    """What the node's start loads: the Solver of its robot file, warmed up."""
    from .solver import Solver
    Solver(robot).warmup()


def _modes(robot):
    """A solve in each mode and with the options that take other compiled paths."""
    from .solver import Solver
    T = robot.fk(robot.mid)
    q = robot.mid
    robot.fk(q, all_frames=True)
    robot.jacobian(q)
    robot.jacobian(q, frame="base")
    for options in ({"mode": "distance", "max_restarts": 1},
                    {"mode": "objective", "objective": "paper", "max_restarts": 1},
                    {"history": True}, {"position_only": True},
                    {"tolerances": (1e-4,) * 6}, {"restart_seeds": "random"}):
        Solver(robot, timeout=5.0, **options).solve(T, seed=q)


def compile_kernels(parts=PARTS, robot_file="seed_7dof", every=10.0, out=sys.stdout):
    """Compile (or load) the kernels of ``parts``; returns {part: seconds}. Prints a line
    per part and, while one takes long, every ``every`` seconds."""
    from ..model.config import find_robot_config, load_robot
    state = {"stack": [], "compiled": 0, "done": False}
    _listen(state)
    t0 = time.monotonic()

    def heartbeat():
        while not state["done"]:
            time.sleep(every)
            stack = list(state["stack"])
            if not state["done"] and stack:
                path = stack if len(stack) <= 3 else stack[:2] + ["…", stack[-1]]
                print(f"  compiling… {time.monotonic() - t0:.0f} s, {state['compiled']} "
                      f"functions so far ({' > '.join(path)})", file=out, flush=True)

    threading.Thread(target=heartbeat, daemon=True).start()
    robot = load_robot(find_robot_config(robot_file))
    times = {}
    try:
        for part in parts:
            start, before = time.monotonic(), state["compiled"]
            (_node_start if part == "node" else _modes)(robot)
            times[part] = time.monotonic() - start
            how = "compiled" if state["compiled"] > before else "loaded from numba's cache"
            print(f"  {part}: {how} in {times[part]:.1f} s", file=out, flush=True)
    finally:
        state["done"] = True
    return times


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--parts", default=",".join(PARTS),
                        help="node (what the node's start loads), modes (every solve mode)")
    parser.add_argument("--robot", default="seed_7dof", help="robot file (name or path)")
    parser.add_argument("--every", type=float, default=10.0,
                        help="seconds between progress lines")
    args = parser.parse_args(argv)
    parts = [p for p in args.parts.split(",") if p]
    for p in parts:
        if p not in PARTS:
            parser.error(f"unknown part {p!r}; expected {', '.join(PARTS)}")
    t0 = time.monotonic()
    compile_kernels(parts, args.robot, args.every)
    print(f"  solver kernels ready in {time.monotonic() - t0:.1f} s", flush=True)


if __name__ == "__main__":
    main()
