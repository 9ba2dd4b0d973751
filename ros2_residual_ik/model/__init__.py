"""The robot model, the lowest layer above ``errors``: a serial chain of joints with its
limits (``Robot``, ``Joint``), forward kinematics and the Appendix I Jacobian
(kinematics), robot files and URDFs (config, urdf), the solver settings a robot file may
give (settings), pose math (transforms), a tf2-style frame buffer (frames) and the command
line's text (parsing). It imports nothing from ``ik``, ``motion`` or ``ros``."""
from .config import (
                     config_dirs,
                     find_robot_config,
                     load_robot,
                     read_parameter_file,
                     robot_from_parameters,
)
from .frames import FrameBuffer, FrameTransformError
from .parsing import ParseError, parse_joint_names, parse_numbers, parse_pose
from .robot import Joint, Robot
from .settings import SETTING_NAMES, Settings
from .transforms import (
                     matrix_to_pose,
                     matrix_to_quaternion,
                     normalize_quaternion,
                     pose_to_matrix,
                     quaternion_to_matrix,
                     slerp,
)
from .urdf import URDFWarning, read_chain, robot_to_urdf

__all__ = ["Robot", "Joint", "Settings", "SETTING_NAMES", "load_robot", "find_robot_config",
           "config_dirs", "read_parameter_file", "robot_from_parameters", "read_chain",
           "robot_to_urdf", "URDFWarning", "FrameBuffer", "FrameTransformError",
           "pose_to_matrix", "matrix_to_pose", "matrix_to_quaternion",
           "quaternion_to_matrix", "normalize_quaternion", "slerp", "parse_numbers",
           "parse_pose", "parse_joint_names", "ParseError"]
