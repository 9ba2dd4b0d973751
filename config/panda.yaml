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
    collision:
      # Bounding capsules [x0, y0, z0, x1, y1, z1, radius] in each link's frame, from
      # scripts/fit_capsules.py --pieces 3 on the collision meshes of
      # panda_description/urdf/panda.urdf (example-robot-data; its link frames are these, within
      # 8e-16): up to 3 per URDF link (slabs along its PCA axis when that
      # holds it in less volume), each on a principal axis and holding every mesh
      # vertex; fingers open and closed. Keys: <link frame>.<URDF link>.
      capsules:
        panda_link0: [-0.0284, -0.0013, 0.0667, -0.0524, -0.0012, 0.0552, 0.1207]
        panda_joint1.panda_link1: [0.0002, -0.0827, -0.0053, -0.0009, -0.0392, 0.0043, 0.0683,
                                   -0.0017, -0.0131, -0.0497, -0.0003, -0.0352, -0.0891, 0.0772,
                                   -0.0014, 0.0073, -0.1465, -0.0014, 0.0073, -0.1465, 0.0774]
        panda_joint2.panda_link2: [-0.0007, -0.1476, -0.0069, -0.0007, -0.1476, -0.0069, 0.0776,
                                   0.0001, -0.0885, 0.0345, -0.0014, -0.0527, 0.0126, 0.0779,
                                   0.0001, -0.0039, 0.0799, -0.0014, 0.0036, 0.0399, 0.0694]
        panda_joint3.panda_link3: [0.0703, 0.0556, -0.0046, 0.0024, 0.0027, -0.0561, 0.0877]
        panda_joint4.panda_link4: [-0.0110, 0.0048, 0.0573, -0.0811, 0.0590, 0.0039, 0.0881]
        panda_joint5.panda_link5: [0.0008, 0.0667, -0.0116, 0.0004, 0.0684, -0.0182, 0.0786,
                                   -0.0007, 0.0396, -0.1284, 0.0000, 0.0311, -0.0980, 0.0838,
                                   -0.0023, 0.0049, -0.2056, -0.0023, 0.0049, -0.2056, 0.0825]
        panda_joint6.panda_link6: [0.0231, 0.0017, 0.0147, 0.0244, -0.0003, 0.0143, 0.0772,
                                   0.0772, -0.0272, 0.0024, 0.0702, 0.0388, 0.0043, 0.0603]
        panda_joint7.panda_link7: [-0.0011, -0.0013, 0.0820, 0.0291, 0.0295, 0.0835, 0.0533]
        panda_joint7.panda_hand: [0.0508, 0.0501, 0.1313, -0.0543, -0.0541, 0.1289, 0.0484]
        panda_joint7.panda_leftfinger: [0.0096, 0.0096, 0.1721, 0.0072, 0.0072, 0.2087, 0.0176,
                                        0.0379, 0.0379, 0.1721, 0.0355, 0.0355, 0.2087, 0.0176]
        panda_joint7.panda_rightfinger: [-0.0379, -0.0379, 0.1721, -0.0355, -0.0355, 0.2087, 0.0176,
                                         -0.0096, -0.0096, 0.1721, -0.0072, -0.0072, 0.2087, 0.0176]
      # the disable_collisions pairs of panda.srdf (example-robot-data)
      # between these links, two by two
      disabled_pairs: ["panda_hand", "panda_leftfinger", "panda_hand", "panda_link3",
                       "panda_hand", "panda_link4", "panda_hand", "panda_link5",
                       "panda_hand", "panda_link6", "panda_hand", "panda_link7",
                       "panda_hand", "panda_rightfinger", "panda_leftfinger", "panda_link3",
                       "panda_leftfinger", "panda_link4", "panda_leftfinger", "panda_link6",
                       "panda_leftfinger", "panda_link7", "panda_leftfinger", "panda_rightfinger",
                       "panda_link0", "panda_link1", "panda_link0", "panda_link2",
                       "panda_link0", "panda_link3", "panda_link0", "panda_link4",
                       "panda_link1", "panda_link2", "panda_link1", "panda_link3",
                       "panda_link1", "panda_link4", "panda_link2", "panda_link3",
                       "panda_link2", "panda_link4", "panda_link3", "panda_link4",
                       "panda_link3", "panda_link5", "panda_link3", "panda_link6",
                       "panda_link3", "panda_link7", "panda_link3", "panda_rightfinger",
                       "panda_link4", "panda_link5", "panda_link4", "panda_link6",
                       "panda_link4", "panda_link7", "panda_link4", "panda_rightfinger",
                       "panda_link5", "panda_link6", "panda_link5", "panda_link7",
                       "panda_link6", "panda_link7", "panda_link6", "panda_rightfinger",
                       "panda_link7", "panda_rightfinger"]
    solver:
      tolerance: 1.0e-5
      timeout: 0.005
      # residual: the solver's default, rotvec, is what the benchmark measures best;
      # residual: xyz is the paper's eq. 7 (docs/solver.md, Options).
      limit_strategy: shrink
