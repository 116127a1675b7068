"""Two actuators side by side, each with its own node set in its own namespace."""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource


def generate_launch_description():
    one = os.path.join(get_package_share_directory("ehafdi_monitor"), "launch", "eha_fdi.launch.py")
    return LaunchDescription([
        IncludeLaunchDescription(PythonLaunchDescriptionSource(one),
                                 launch_arguments={"namespace": namespace}.items())
        for namespace in ("left_aileron", "right_aileron")
    ])
