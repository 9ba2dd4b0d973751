# Unimation PUMA 560, standard DH, as in Peter Corke's Robotics Toolbox model
# (roboticstoolbox-python, models/DH/Puma560.py; kinematics from Corke & Armstrong-Helouvry,
# "A search for consensus among model parameters reported for the PUMA 560 robot",
# ICRA 1994, with d1 = 0.672 m from the mounting surface to the shoulder axis and
# d3 = 0.15005 m). Joint limits are the toolbox's, taken from Wang & Chen, IEEE Trans.
# Robotics and Automation 7(4), 1991: [-160,160], [-45,225], [-225,45], [-110,170],
# [-100,100], [-266,266] degrees.
# Velocity and acceleration limits are NOT in these sources and Unimation's figures are not
# at hand: the values below are our choice (about 1 rad/s and 2 rad/s^2 on the arm joints,
# twice that on the lighter wrist joints), plausible for the arm but not manufacturer data.
# Lengths in metres, angles in radians.
/**/residual_ik:   # the residual_ik node in any namespace
  ros__parameters:
    robot_name: puma560
    base_frame: base_link
    tip_frame: tool0
    kinematics: dh
    joint_names: [joint1, joint2, joint3, joint4, joint5, joint6]
    joint_types: [revolute, revolute, revolute, revolute, revolute, revolute]
    dh_a: [0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0]
    dh_alpha: [1.5707963267948966, 0.0, -1.5707963267948966, 1.5707963267948966, -1.5707963267948966, 0.0]
    dh_d: [0.672, 0.0, 0.15005, 0.4318, 0.0, 0.0]
    dh_theta: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    lower_limits: [-2.792526803190927, -0.7853981633974483, -3.9269908169872414, -1.9198621771937625, -1.7453292519943295, -4.642575810304916]
    upper_limits: [2.792526803190927, 3.9269908169872414, 0.7853981633974483, 2.9670597283903604, 1.7453292519943295, 4.642575810304916]
    max_velocity: [1.0, 1.0, 1.0, 2.0, 2.0, 2.0]
    max_acceleration: [2.0, 2.0, 2.0, 4.0, 4.0, 4.0]
    solver:
      tolerance: 1.0e-5
      timeout: 0.005
      # residual: the solver's default, rotvec, is what the benchmark measures best;
      # residual: xyz is the paper's eq. 7 (docs/solver.md, Options).
      limit_strategy: shrink
