"""SolveIK's error codes, read from the interface package: the one place the node, the
client, the markers, the benches and the tests take them from.

The values are moveit_msgs/MoveItErrorCodes', declared once, in ``SolveIK.srv``. Importing
this module without a built ``ros2_residual_ik_interfaces`` raises
``interfaces.InterfacesMissing``, which says how to build it.
"""
from __future__ import annotations

from ..errors import IKError, InvalidOptionError, InvalidSeedError, InvalidTargetError
from ..motion.planning import PlanningError
from .interfaces import solve_ik_type

SolveIK = solve_ik_type()
Codes = SolveIK.Response

# name -> value and value -> name of every constant SolveIK.srv declares.
CODES = {name: getattr(Codes, name) for name in dir(Codes)
         if name.isupper() and isinstance(getattr(Codes, name), int)}
CODE_NAMES = {value: name for name, value in CODES.items()}

SUCCESS = Codes.SUCCESS
FAILURE = Codes.FAILURE
PLANNING_FAILED = Codes.PLANNING_FAILED
TIMED_OUT = Codes.TIMED_OUT
INVALID_GOAL_CONSTRAINTS = Codes.INVALID_GOAL_CONSTRAINTS
INVALID_ROBOT_STATE = Codes.INVALID_ROBOT_STATE
FRAME_TRANSFORM_FAILURE = Codes.FRAME_TRANSFORM_FAILURE
NO_IK_SOLUTION = Codes.NO_IK_SOLUTION
GOAL_IN_COLLISION = Codes.GOAL_IN_COLLISION
INVALID_MOTION_PLAN = Codes.INVALID_MOTION_PLAN
COLLISION_CHECKING_UNAVAILABLE = Codes.COLLISION_CHECKING_UNAVAILABLE

# The codes a SolveIK answer may carry (docs/node.md, Error codes). TIMED_OUT means
# "busy": the request was not solved because the node was at capacity, or is stopping.
DOCUMENTED_CODES = (SUCCESS, NO_IK_SOLUTION, INVALID_GOAL_CONSTRAINTS,
                    FRAME_TRANSFORM_FAILURE, INVALID_ROBOT_STATE, PLANNING_FAILED,
                    GOAL_IN_COLLISION, INVALID_MOTION_PLAN, COLLISION_CHECKING_UNAVAILABLE,
                    TIMED_OUT, FAILURE)

# The core's named errors, as SolveIK codes; any other IKError is FAILURE.
ERROR_CODES = {InvalidTargetError: INVALID_GOAL_CONSTRAINTS,
               InvalidOptionError: INVALID_GOAL_CONSTRAINTS,
               InvalidSeedError: INVALID_ROBOT_STATE,
               PlanningError: PLANNING_FAILED}


def code_name(code: int) -> str:
    """The constant's name for ``code``, or UNKNOWN."""
    return CODE_NAMES.get(int(code), "UNKNOWN")


class RequestError(Exception):
    """A request the node refuses, with the SolveIK error code to answer."""

    def __init__(self, code: int, message: str):
        super().__init__(message)
        self.code = code


def request_error(exc: IKError) -> RequestError:
    """The RequestError to answer for one of the core's errors."""
    for kind, code in ERROR_CODES.items():
        if isinstance(exc, kind):
            return RequestError(code, str(exc))
    return RequestError(FAILURE, str(exc))
