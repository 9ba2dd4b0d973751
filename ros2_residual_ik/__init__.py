"""ros2_residual_ik: the generalized inverse kinematics of Goldenberg, Benhabib & Fenton
(1985). The layers, each importing only those below it: ``errors`` <- ``model`` (the
robot) <- ``ik`` (the solver) <- ``motion`` (trajectories) <- ``ros`` (everything that
imports ROS); ``oracle`` is the independent check, and ``cli`` wires the command line.
Nothing outside ``ros`` imports ROS."""
from .errors import (
                     ConfigError,
                     EmptyChainError,
                     IKError,
                     InvalidOptionError,
                     InvalidSeedError,
                     InvalidTargetError,
)
from .ik.solver import IKResult, Solver, Status, solve, warmup
from .model.config import load_robot
from .model.robot import Joint, Robot
from .model.settings import Settings

__all__ = ["load_robot", "Robot", "Joint", "Solver", "solve", "warmup", "IKResult",
           "Settings", "Status", "IKError", "ConfigError", "EmptyChainError",
           "InvalidTargetError", "InvalidSeedError", "InvalidOptionError"]
