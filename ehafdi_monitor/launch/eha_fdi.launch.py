"""Simulator, feature and monitor nodes of one actuator, in namespace `eha` by default."""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    default_params = os.path.join(get_package_share_directory("ehafdi_monitor"), "config", "eha_fdi.yaml")
    namespace = LaunchConfiguration("namespace")
    params = LaunchConfiguration("params_file")
    nodes = [Node(package=package, executable=executable, namespace=namespace, parameters=[params],
                  output="screen")
             for package, executable in (("ehafdi_sim", "simulator_node"),
                                         ("ehafdi_monitor", "feature_node"),
                                         ("ehafdi_monitor", "monitor_node"))]
    return LaunchDescription([
        DeclareLaunchArgument("namespace", default_value="eha", description="actuator namespace"),
        DeclareLaunchArgument("params_file", default_value=default_params, description="parameters YAML"),
        *nodes,
    ])
