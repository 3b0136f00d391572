# Source this file (bash) to use the msbs workspace: `source scripts/env.sh`.
# Puts the virtualenv and the colcon install on the paths, and confines ROS 2 discovery to this
# host unless the caller has set otherwise (see README, "Opening the graph to other machines").
_msbs_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export VIRTUAL_ENV="$_msbs_root/.venv"
export PATH="$VIRTUAL_ENV/bin:$PATH"
export AMENT_PREFIX_PATH="$VIRTUAL_ENV" CMAKE_PREFIX_PATH="$VIRTUAL_ENV"
if [ -f "$_msbs_root/install/setup.bash" ]; then
    # shellcheck disable=SC1091
    source "$_msbs_root/install/setup.bash"
fi
# setup.bash replaces the prefix path: the venv prefix must stay on it (ROS 2 wheels live there).
export AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:+$AMENT_PREFIX_PATH:}$VIRTUAL_ENV"
export MSBS_INSTALL_BASE="${MSBS_INSTALL_BASE:-$_msbs_root/install}"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-${MSBS_ROS_DOMAIN_ID:-42}}"
unset _msbs_root
