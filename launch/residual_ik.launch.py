"""Start the residual_ik node with a robot parameter file.

    ros2 launch ros2_residual_ik residual_ik.launch.py config:=/path/to/robot.yaml \
        [namespace:=left] [lifecycle:=true] [rviz:=true]

`config` defaults to the package's seed_7dof.yaml. Its top key is `/**/residual_ik`
(the node in any namespace), `/**` or the node's full name, e.g. `/left/residual_ik`.
With `namespace:=left` the service, topics and parameters move under /left; /tf,
/tf_static and /diagnostics stay global, as tf2 and diagnostic_updater have them. With
`lifecycle:=true` the node is a managed node that waits for the configure and activate
transitions (from a lifecycle manager, or `ros2 lifecycle set`). `rviz:=true` also starts
RViz with config/residual_ik.rviz.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    share = get_package_share_directory("ros2_residual_ik")
    config = LaunchConfiguration("config")
    namespace = LaunchConfiguration("namespace")
    lifecycle = LaunchConfiguration("lifecycle")

    def ik_node(condition, arguments):
        return Node(package="ros2_residual_ik", executable="residual_ik_node",
                    name="residual_ik", namespace=namespace, parameters=[config],
                    arguments=arguments, output="screen", condition=condition)

    return LaunchDescription([
        DeclareLaunchArgument("config",
                              default_value=os.path.join(share, "config", "seed_7dof.yaml"),
                              description="ROS 2 parameter file describing the robot"),
        DeclareLaunchArgument("namespace", default_value="",
                              description="namespace of the node and its topics"),
        DeclareLaunchArgument("lifecycle", default_value="false",
                              description="true: a managed (lifecycle) node"),
        DeclareLaunchArgument("rviz", default_value="false",
                              description="true: also start RViz with the markers"),
        ik_node(UnlessCondition(lifecycle), []),
        ik_node(IfCondition(lifecycle), ["--lifecycle"]),
        Node(package="rviz2", executable="rviz2", name="rviz2", output="screen",
             arguments=["-d", os.path.join(share, "config", "residual_ik.rviz")],
             condition=IfCondition(LaunchConfiguration("rviz"))),
    ])
