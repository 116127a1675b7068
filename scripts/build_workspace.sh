#!/usr/bin/env bash
# The one colcon build of the workspace, run the same way natively and in the container.
#   natively:   the ROS underlay is the active venv (ROS 2 from PyPI wheels), made by setup_env.sh
#   container:  the ROS underlay is /opt/ros/$ROS_DISTRO (sourced here if not yet)
# usage: build_workspace.sh [WORKSPACE]   (default: <repo>/ros2_ws; WORKSPACE/src holds the packages)
# Extra colcon build arguments can be given in COLCON_BUILD_EXTRA (e.g. "--packages-select ehafdi_msgs").
set -euo pipefail

die() { echo "build_workspace: $*" >&2; exit 1; }

ws="${1:-$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)/ros2_ws}"
[ -d "$ws/src" ] || die "no package folder $ws/src"

if [ -n "${VIRTUAL_ENV:-}" ] && [ -d "$VIRTUAL_ENV/share/ament_index" ]; then
    # The venv is the only underlay; drop anything a sourced overlay left behind so the
    # workspace is not also seen as its own underlay.
    export AMENT_PREFIX_PATH="$VIRTUAL_ENV" CMAKE_PREFIX_PATH="$VIRTUAL_ENV"
    unset COLCON_PREFIX_PATH
elif [ -z "${AMENT_PREFIX_PATH:-}" ]; then
    setup="/opt/ros/${ROS_DISTRO:-jazzy}/setup.bash"
    [ -f "$setup" ] || die "no ROS underlay found: run scripts/setup_env.sh (it makes .venv and builds), \
or activate that venv (source .venv/bin/activate), or source /opt/ros/jazzy/setup.bash"
    set +u  # the ROS setup scripts read unset variables
    # shellcheck disable=SC1090
    source "$setup"
    set -u
fi

command -v colcon >/dev/null || die "colcon not found: run scripts/setup_env.sh (venv) or apt-get install python3-colcon-common-extensions (container)"
python="$(command -v python3)"

cd "$ws"
# shellcheck disable=SC2086
colcon build --symlink-install \
    --event-handlers desktop_notification- \
    ${COLCON_BUILD_EXTRA:-} \
    --cmake-args -DPython3_EXECUTABLE="$python" -DBUILD_TESTING=OFF \
    || die "colcon build failed in $ws: the error is above, the full logs are in $ws/log/latest_build/"

# numba's cache now, so that a node's first start does not spend 20 s compiling
(
    set +u  # the ROS setup scripts read unset variables
    # shellcheck disable=SC1091
    source "$ws/install/setup.bash"
    "$python" -m ehafdi_monitor.tools.compile_kernels
) || die "the compiled kernels could not be built: the error is above"
