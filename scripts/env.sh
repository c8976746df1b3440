# Source this file (bash) to use the built workspace: the venv, the ROS prefix inside it and
# ros_ws/install. scripts/setup must have run first.
_cosam_repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
export VIRTUAL_ENV="$_cosam_repo/.venv"
export PATH="$VIRTUAL_ENV/bin:$PATH"
export PYTHONNOUSERSITE=1
# The PyPI ROS wheels form an install prefix inside the venv; ament finds packages through it.
export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export RMW_IMPLEMENTATION=${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}
# colcon's scripts read unset variables: relax `set -u` while sourcing them.
_cosam_u=$([[ $- == *u* ]] && echo 1 || true)
set +u
# shellcheck disable=SC1091
source "$_cosam_repo/ros_ws/install/local_setup.bash"
[ -n "$_cosam_u" ] && set -u
unset _cosam_u
export PATH="$_cosam_repo/scripts:$PATH"
# Fast DDS's participant profile of the graph (cosam_ros/config/fastdds_profiles.xml: why),
# unless another one is set (this checkout's replaces another checkout's).
_cosam_profile=share/cosam_ros/config/fastdds_profiles.xml
case "${FASTRTPS_DEFAULT_PROFILES_FILE:-}" in
  '' | */"$_cosam_profile")
    _cosam_profile="$_cosam_repo/ros_ws/install/cosam_ros/$_cosam_profile"
    export FASTRTPS_DEFAULT_PROFILES_FILE="$_cosam_profile" ;;
esac
unset _cosam_profile
unset _cosam_repo
