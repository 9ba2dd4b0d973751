# Franka Emika Panda, modified (Craig) DH exactly as in Franka's documentation
# ("Robot and interface specifications", frankaemika.github.io/docs/control_parameters.html):
#   joint  a [m]     d [m]  alpha [rad]
#   1      0         0.333  0
#   2      0         0      -pi/2
#   3      0         0.316  pi/2
#   4      0.0825    0      pi/2
#   5      -0.0825   0.384  -pi/2
#   6      0         0      pi/2
#   7      0.088     0      pi/2
#   flange 0         0.107  0        (tool_xyz below; tip_frame is the flange, panda_link8)
# Joint position, velocity and acceleration limits are the same page's "Limits for Panda":
# q_max = (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973) rad, q_min = -q_max
# except joint 4 (-3.0718) and joint 6 (-0.0175); dq_max = 2.1750 rad/s (joints 1-4),
# 2.6100 rad/s (5-7); ddq_max = (15, 7.5, 10, 12.5, 15, 20, 20) rad/s^2.
/**/residual_ik:   # the residual_ik node in any namespace
  ros__parameters:
    robot_name: panda
    base_frame: panda_link0
    tip_frame: panda_link8
    kinematics: modified_dh
    joint_names: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]
    joint_types: [revolute, revolute, revolute, revolute, revolute, revolute, revolute]
    dh_a: [0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088]
    dh_alpha: [0.0, -1.5707963267948966, 1.5707963267948966, 1.5707963267948966, -1.5707963267948966, 1.5707963267948966, 1.5707963267948966]
    dh_d: [0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0]
    dh_theta: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    tool_xyz: [0.0, 0.0, 0.107]
    tool_rpy: [0.0, 0.0, 0.0]
    lower_limits: [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
    upper_limits: [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
    max_velocity: [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]
    max_acceleration: [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]
    # Franka's "Robot and interface specifications", next to the limits above [rad/s^3].
    max_jerk: [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0]
    solver:
      tolerance: 1.0e-5
      timeout: 0.005
      # residual: the solver's default, rotvec, is what the benchmark measures best;
      # residual: xyz is the paper's eq. 7 (docs/solver.md, Options).
      limit_strategy: shrink
