# Universal Robots UR5 (CB3, "serie 3"), standard DH from UR's published table
# ("Parameters for calculations of kinematics and dynamics", UR support article 45257, and
# the CB3 manual appendix): d1 = 0.089159, a2 = -0.425, a3 = -0.39225, d4 = 0.10915,
# d5 = 0.09465, d6 = 0.0823 m; alpha = (pi/2, 0, 0, pi/2, -pi/2, 0); theta offsets 0.
# Joint ranges +-360 deg (+-2 pi) on every joint and 180 deg/s (pi rad/s) on every joint,
# from the UR5 technical specification.
# UR publishes no joint acceleration limit: we use 10 rad/s^2 on every joint, a round value
# of the same order as the documented limits of the Panda and the iiwa in this directory.
# base_frame is ROS's base_link (REP 103, x forward). UR's DH base frame (ROS link "base")
# is base_link turned by pi about z, hence base_rpy; tool0 is the DH frame 6 (tool flange),
# so this file gives exactly the same FK as config/urdf/ur5.urdf via ur5_urdf.yaml.
/**/residual_ik:   # the residual_ik node in any namespace
  ros__parameters:
    robot_name: ur5
    base_frame: base_link
    tip_frame: tool0
    kinematics: dh
    joint_names: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
    joint_types: [revolute, revolute, revolute, revolute, revolute, revolute]
    dh_a: [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0]
    dh_alpha: [1.5707963267948966, 0.0, 0.0, 1.5707963267948966, -1.5707963267948966, 0.0]
    dh_d: [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823]
    dh_theta: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    base_xyz: [0.0, 0.0, 0.0]
    base_rpy: [0.0, 0.0, 3.141592653589793]
    lower_limits: [-6.283185307179586, -6.283185307179586, -6.283185307179586, -6.283185307179586, -6.283185307179586, -6.283185307179586]
    upper_limits: [6.283185307179586, 6.283185307179586, 6.283185307179586, 6.283185307179586, 6.283185307179586, 6.283185307179586]
    max_velocity: [3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793]
    max_acceleration: [10.0, 10.0, 10.0, 10.0, 10.0, 10.0]
    solver:
      tolerance: 1.0e-5
      timeout: 0.005
      # residual: the solver's default, rotvec, is what the benchmark measures best;
      # residual: xyz is the paper's eq. 7 (docs/solver.md, Options).
      limit_strategy: shrink
