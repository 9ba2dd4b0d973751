# colcon reads this file from the directory it runs in. It lets a plain `colcon build`
# in the repository itself find both packages: colcon stops looking at the first
# package.xml, the root's, so the nested interface package is named as a base path.
# (In a ws/src workspace colcon reads ws/colcon_defaults.yaml instead: see docs/colcon.md.)
build:
  base-paths: [".", "ros2_residual_ik_interfaces"]
test:
  base-paths: [".", "ros2_residual_ik_interfaces"]
list:
  base-paths: [".", "ros2_residual_ik_interfaces"]
graph:
  base-paths: [".", "ros2_residual_ik_interfaces"]
info:
  base-paths: [".", "ros2_residual_ik_interfaces"]
