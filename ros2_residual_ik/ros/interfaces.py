"""The interface package this node serves (SolveIK.srv), imported with a message that
says how to build it when it is missing."""
from __future__ import annotations

import importlib

INTERFACE_PACKAGE = "ros2_residual_ik_interfaces"


class InterfacesMissing(ModuleNotFoundError):
    """The interface package is not built, or its workspace is not sourced."""


def solve_ik_type():
    """The SolveIK service type; InterfacesMissing when the package is not installed."""
    try:
        return importlib.import_module(f"{INTERFACE_PACKAGE}.srv").SolveIK
    except ModuleNotFoundError as exc:
        if exc.name is None or not exc.name.startswith(INTERFACE_PACKAGE):
            raise
        raise InterfacesMissing(
            f"the interface package {INTERFACE_PACKAGE} (SolveIK.srv) is not installed. "
            "In a colcon workspace, build it beside this package and source the result:\n"
            f"  colcon build --packages-select {INTERFACE_PACKAGE} ros2_residual_ik\n"
            "  source install/setup.bash\n"
            "From this repository, `make setup` builds it into .venv.",
            name=INTERFACE_PACKAGE) from None


def interfaces():
    """The interface package's (msg, srv) modules (solve_ik_type's check first)."""
    solve_ik_type()
    return (importlib.import_module(f"{INTERFACE_PACKAGE}.msg"),
            importlib.import_module(f"{INTERFACE_PACKAGE}.srv"))
