# Source me (bash): the workspace environment for running heli rig processes.
# Sets loopback-only DDS discovery and a domain id (keeps one you already set).
_heli_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$_heli_root/.venv/bin/activate"
set +u
# shellcheck disable=SC1091
source "$_heli_root/install/setup.bash"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
# the publishing thread sends (heli_msgs_py.dds.PUBLICATION_MODE); keeps one you already set
export RMW_FASTRTPS_PUBLICATION_MODE="${RMW_FASTRTPS_PUBLICATION_MODE:-SYNCHRONOUS}"
if [ -z "${ROS_DOMAIN_ID:-}" ]; then
  ROS_DOMAIN_ID="$(python -m heli_msgs_py.dds)"
  export ROS_DOMAIN_ID
fi
unset _heli_root
