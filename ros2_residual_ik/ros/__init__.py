"""Everything of ros2_residual_ik that imports ROS: the node and its components, its
parameter table, the message conversions and the command-line client. The core (the
parent package) never imports from here, except the command line (cli.py)."""
import sys


def main(args=None) -> int:
    """The residual_ik_node program: the node, or one line on what is missing to run it."""
    from .interfaces import InterfacesMissing
    try:
        from .node import main as run_node
    except InterfacesMissing as exc:
        print(f"[residual_ik] cannot start: {exc}", file=sys.stderr)
        return 2
    return run_node(args)
