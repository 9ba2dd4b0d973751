# The seven-joint, two-elbow robot of Goldenberg, Benhabib & Fenton (1985), Section V.
# Link lengths a = (0, 1, 1, 1, 0, 0, 0) are the paper's. Twists, distances and joint zero
# offsets are not printed; the model below (standard DH, d = 0) reproduces the printed
# theta(0) -> T7(0) pair of eqs. 42-43 to 3 decimals (see docs/paper-notes.md).
# Limits, velocities and accelerations are Table I's. Lengths are in the paper's units.
/**/residual_ik:   # the residual_ik node in any namespace
  ros__parameters:
    robot_name: seed_7dof
    base_frame: base_link
    tip_frame: tool0
    kinematics: dh
    joint_names: [joint1, joint2, joint3, joint4, joint5, joint6, joint7]
    joint_types: [revolute, revolute, revolute, revolute, revolute, revolute, revolute]
    dh_a: [0.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0]
    dh_alpha: [-1.5707963267948966, 0.0, 0.0, 0.0, -1.5707963267948966, 1.5707963267948966, 0.0]
    dh_d: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    dh_theta: [0.0, -1.5707963267948966, 0.0, 0.0, 0.0, 1.5707963267948966, 0.0]
    lower_limits: [-3.141592653589793, -3.141592653589793, -3.141592653589793, -3.141592653589793, -3.141592653589793, -3.141592653589793, -3.141592653589793]
    upper_limits: [3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793]
    max_velocity: [2.0, 2.0, 2.0, 2.0, 10.0, 10.0, 10.0]
    max_acceleration: [10.0, 10.0, 10.0, 10.0, 25.0, 25.0, 25.0]
    solver:
      tolerance: 1.0e-5
      timeout: 0.005
      # residual: the solver's default, rotvec, is what the benchmark measures best;
      # residual: xyz is the paper's eq. 7 (docs/solver.md, Options).
      limit_strategy: shrink
