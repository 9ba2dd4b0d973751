"""Joint and Cartesian motion from IK answers: Ruckig-timed, jerk-limited trajectories
(trajectory), plan_motion and the timeline of what was last commanded (planning), and
the rules of ros2_controllers' joint_trajectory_controller (jtc_model). It imports
``ik``, ``model`` and ``errors``, never ``ros``."""
from .jtc_model import JointTrajectoryControllerModel, Message, TrajectoryRejected
from .planning import POINTS, CommandTimeline, PlanningError, PlanningSettings, plan_motion
from .trajectory import MotionLimits, MotionState, Trajectory, TrajectoryError

__all__ = ["plan_motion", "PlanningSettings", "PlanningError", "CommandTimeline", "POINTS",
           "Trajectory", "TrajectoryError", "MotionLimits", "MotionState",
           "JointTrajectoryControllerModel", "Message", "TrajectoryRejected"]
