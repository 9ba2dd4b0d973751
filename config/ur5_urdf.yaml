# Universal Robots UR5 from a URDF: config/urdf/ur5.urdf, written from UR's published DH
# table (see the comment in that file and in ur5.yaml for the sources). The chain
# base_link -> tool0 folds the fixed joints base_link -> base_link_inertia (pi about z) and
# wrist_3_link -> flange -> tool0 (identity overall) into the joint origins and the tip.
# Its FK equals config/ur5.yaml exactly (that file expresses the same base_link frame via
# base_rpy), which test/test_urdf.py checks.
# Joint limits and velocities are read from the URDF. URDF has no acceleration limit and UR
# publishes none: 10 rad/s^2, as in ur5.yaml (our choice, see there).
/**/residual_ik:   # the residual_ik node in any namespace
  ros__parameters:
    robot_name: ur5_urdf
    base_frame: base_link
    tip_frame: tool0
    kinematics: urdf
    urdf_path: urdf/ur5.urdf
    joint_names: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
    max_acceleration: [10.0, 10.0, 10.0, 10.0, 10.0, 10.0]
    solver:
      tolerance: 1.0e-5
      timeout: 0.005
      # residual: the solver's default, rotvec, is what the benchmark measures best;
      # residual: xyz is the paper's eq. 7 (docs/solver.md, Options).
      limit_strategy: shrink
