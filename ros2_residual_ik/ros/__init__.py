"""Everything of ros2_residual_ik that imports ROS: the node, its parameter table, the
message conversions and the command-line client. The core (the parent package) never
imports from here."""
