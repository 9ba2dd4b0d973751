# KUKA LBR iiwa 14 R820, standard DH with all a_i = 0 and link lengths from KUKA's
# specification: d1 = 0.36 (base to shoulder), d3 = 0.42, d5 = 0.40, d7 = 0.126 m (to the
# media flange). Twists (-pi/2, pi/2, pi/2, -pi/2, -pi/2, pi/2, 0) put the joint axes of the
# straight, upright zero pose along +z, +y, +z, -y, +z, +y, +z of the base frame, as on the
# real robot (and in KUKA's URDF descriptions).
# Joint ranges +-170, 120, 170, 120, 170, 120, 175 deg and maximum axis speeds 85, 85, 100,
# 75, 130, 135, 135 deg/s are KUKA's data sheet values (LBR iiwa brochure, axis data table,
# as recorded in Drake's manipulation/models/iiwa_description/README.md).
# KUKA publishes no acceleration limit: the values used are the averaged measured limits of
# C. Larsen, "Including a Collaborative Robot in Digital Twin Manufacturing Systems",
# Chalmers MSc thesis 2019, Table 4 (8.57, 8.57, 8.74, 11.36, 12.23, 15.72, 15.72 rad/s^2,
# the figures Drake adopted).
/**/residual_ik:   # the residual_ik node in any namespace
  ros__parameters:
    robot_name: iiwa14
    base_frame: iiwa_link_0
    tip_frame: iiwa_link_ee
    kinematics: dh
    joint_names: [iiwa_joint_1, iiwa_joint_2, iiwa_joint_3, iiwa_joint_4, iiwa_joint_5, iiwa_joint_6, iiwa_joint_7]
    joint_types: [revolute, revolute, revolute, revolute, revolute, revolute, revolute]
    dh_a: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    dh_alpha: [-1.5707963267948966, 1.5707963267948966, 1.5707963267948966, -1.5707963267948966, -1.5707963267948966, 1.5707963267948966, 0.0]
    dh_d: [0.36, 0.0, 0.42, 0.0, 0.4, 0.0, 0.126]
    dh_theta: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    lower_limits: [-2.9670597283903604, -2.0943951023931953, -2.9670597283903604, -2.0943951023931953, -2.9670597283903604, -2.0943951023931953, -3.0543261909900767]
    upper_limits: [2.9670597283903604, 2.0943951023931953, 2.9670597283903604, 2.0943951023931953, 2.9670597283903604, 2.0943951023931953, 3.0543261909900767]
    max_velocity: [1.4835298641951802, 1.4835298641951802, 1.7453292519943295, 1.3089969389957472, 2.2689280275926285, 2.356194490192345, 2.356194490192345]
    max_acceleration: [8.57, 8.57, 8.74, 11.36, 12.23, 15.72, 15.72]
    solver:
      tolerance: 1.0e-5
      timeout: 0.005
      # residual: the solver's default, rotvec, is what the benchmark measures best;
      # residual: xyz is the paper's eq. 7 (docs/solver.md, Options).
      limit_strategy: shrink
