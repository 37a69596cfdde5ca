# Source me (bash): the workspace environment for running heli rig processes.
# Sets loopback-only DDS discovery and a domain id (keeps one you already set).
_heli_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# Activate the venv unless it is already the active one: activating again restores the PATH it
# saved at its first activation, which drops what was added since (a ROS underlay's bin/ sourced
# in between: `ros2: command not found`).
if [ "${VIRTUAL_ENV:-}" != "$_heli_root/.venv" ] || [[ ":$PATH:" != *":$_heli_root/.venv/bin:"* ]]; then
  # shellcheck disable=SC1091
  source "$_heli_root/.venv/bin/activate"
fi
set +u
# shellcheck disable=SC1091
source "$_heli_root/install/setup.bash"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
# the publishing thread sends (heli_msgs_py.dds.PUBLICATION_MODE); keeps one you already set
export RMW_FASTRTPS_PUBLICATION_MODE="${RMW_FASTRTPS_PUBLICATION_MODE:-SYNCHRONOUS}"
# Fast DDS writer timings ROS QoS does not set (heli_msgs_py.dds.profiles_file); keeps one you already set
export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$_heli_root/src/heli_msgs_py/config/fastdds_profiles.xml}"
if [ -z "${ROS_DOMAIN_ID:-}" ]; then
  ROS_DOMAIN_ID="$(python -m heli_msgs_py.dds)"
  export ROS_DOMAIN_ID
fi
unset _heli_root
