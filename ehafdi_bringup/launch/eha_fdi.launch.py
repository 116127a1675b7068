"""Simulator, feature and monitor nodes of one actuator, in namespace `eha` by default.

command_profile:=gentle|active flies that preset of ordinary operation (ehafdi_bringup.flight) and
diagnoses it in flight from operational windows; step_tests:=false stops the step tests."""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from ehafdi_bringup.flight import FLIGHT_PROFILES, flight_parameters

NODES = (("ehafdi_sim", "simulator_node"), ("ehafdi_monitor", "feature_node"), ("ehafdi_monitor", "monitor_node"))


def default_params_file() -> str:
    return os.path.join(get_package_share_directory("ehafdi_bringup"), "config", "eha_fdi.yaml")


def actuator_nodes(namespace, params_file, flight: dict | None = None) -> list:
    """The node set of one actuator; two_actuators.launch.py builds its two from here too.
    flight: per node, the parameters of a command profile (flight_parameters), after the file."""
    return [Node(package=package, executable=executable, namespace=namespace,
                 parameters=[params_file, *([(flight or {}).get(executable)] if (flight or {}).get(executable) else [])],
                 output="screen")
            for package, executable in NODES]


def _nodes(context):
    profile = LaunchConfiguration("command_profile").perform(context)
    step_tests = LaunchConfiguration("step_tests").perform(context).lower() not in ("false", "0", "no")
    return actuator_nodes(LaunchConfiguration("namespace"), LaunchConfiguration("params_file"),
                          flight_parameters(profile, step_tests))


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("namespace", default_value="eha", description="actuator namespace"),
        DeclareLaunchArgument("params_file", default_value=default_params_file(), description="parameters YAML"),
        DeclareLaunchArgument("command_profile", default_value="steps", choices=list(FLIGHT_PROFILES),
                              description="the command flown: steps (step tests only), or the gentle or active "
                                          "preset of ordinary operation, diagnosed in flight"),
        DeclareLaunchArgument("step_tests", default_value="true", choices=["true", "false"],
                              description="step tests alongside the command profile"),
        OpaqueFunction(function=_nodes),
    ])
