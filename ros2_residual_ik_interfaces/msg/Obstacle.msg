# One object of the residual_ik node's world model: answers and published motions are
# kept out of it (collision checking, docs/collisions.md). Sent on ~/obstacles or in the
# ~/apply_obstacles service.

uint8 ADD=0       # add it, replacing an obstacle of the same id
uint8 REMOVE=1    # remove it (its shapes are not read); an empty id removes every obstacle
uint8 MOVE=2      # move it to pose (its shapes are not read)
uint8 APPEND=3    # add these shapes to the obstacle of this id (or add it)

# Names the obstacle in answers ("obstacle:<id>") and in later messages.
string id
uint8 operation

# The obstacle's frame. header.frame_id as for a SolveIK target: the robot's base frame
# (or empty), a fixed frame, or with tf.enabled any tf frame, looked up at header.stamp
# (0: the latest) when the message arrives; the obstacle then stays put in the base frame.
geometry_msgs/PoseStamped pose

# Shapes in the obstacle's frame, each with its pose there: SolidPrimitive BOX, SPHERE,
# CYLINDER or CONE; meshes are checked as their convex hulls.
shape_msgs/SolidPrimitive[] primitives
geometry_msgs/Pose[] primitive_poses
shape_msgs/Mesh[] meshes
geometry_msgs/Pose[] mesh_poses
