#!/bin/bash
# The ROS underlay, then the EHA-FDI workspace; then the command (default: the launch file).
set -e
source "/opt/ros/${ROS_DISTRO:-jazzy}/setup.bash"
source /ws/install/setup.bash
exec "$@"
