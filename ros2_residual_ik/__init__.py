"""ros2_residual_ik: the generalized inverse kinematics of Goldenberg, Benhabib & Fenton
(1985). The solver core in this package imports nothing from ROS; only the ``ros``
subpackage does."""
from .config import load_robot
from .errors import (ConfigError, EmptyChainError, IKError, InvalidOptionError,
                     InvalidSeedError, InvalidTargetError)
from .robot import Joint, Robot
from .settings import Settings
from .solver import IKResult, Solver, Status, solve, warmup

__all__ = ["load_robot", "Robot", "Joint", "Solver", "solve", "warmup", "IKResult",
           "Settings", "Status", "IKError", "ConfigError", "EmptyChainError",
           "InvalidTargetError", "InvalidSeedError", "InvalidOptionError"]
