"""Robots the tests build from parameters (not shipped as robot files)."""
import numpy as np

from ros2_residual_ik.model.config import robot_from_parameters


def eight_dof():
    """A DH arm with eight revolute joints: n - 6 = 2 free joints for Case 2."""
    a = [0.0, 0.5, 0.4, 0.3, 0.0, 0.0, 0.0, 0.0]
    params = {"joint_names": [f"j{i}" for i in range(8)], "dh_a": a,
              "dh_alpha": [-np.pi / 2, 0, 0, 0, -np.pi / 2, np.pi / 2, -np.pi / 2, 0],
              "dh_d": [0.3, 0, 0, 0, 0.1, 0, 0.1, 0.1],
              "lower_limits": [-2.5] * 8, "upper_limits": [2.5] * 8,
              "max_velocity": [1.0] * 8, "max_acceleration": [2.0] * 8}
    return robot_from_parameters(params)
