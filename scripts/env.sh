# Source this file (bash) to use the msbs workspace: `source scripts/env.sh`.
# Puts the virtualenv and the colcon install in front of the paths the shell already has (a ROS 2
# install sourced before stays on them), and confines ROS 2 discovery to this host unless the
# caller has set otherwise (README, "Network exposure and ROS domains"). Sourcing it twice
# gives the same paths. The ROS domain is left as the caller has it (unset: domain 0).
_msbs_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# _msbs_prepend VAR DIR: put DIR in front of the colon-separated VAR unless it is on it already
# (then VAR stays as it is, so a second source changes nothing).
_msbs_prepend() {
    case ":${!1}:" in
        *":$2:"*) ;;
        *) export "$1=$2${!1:+:${!1}}" ;;
    esac
}
export VIRTUAL_ENV="$_msbs_root/.venv"
_msbs_prepend PATH "$VIRTUAL_ENV/bin"
_msbs_prepend AMENT_PREFIX_PATH "$VIRTUAL_ENV"
_msbs_prepend CMAKE_PREFIX_PATH "$VIRTUAL_ENV"
if [ -f "$_msbs_root/install/local_setup.bash" ]; then
    # local_setup (not setup.bash): adds this workspace's packages in front, once each, and
    # leaves whatever the caller had sourced before on the paths
    # shellcheck disable=SC1091
    source "$_msbs_root/install/local_setup.bash"
fi
export MSBS_INSTALL_BASE="${MSBS_INSTALL_BASE:-$_msbs_root/install}"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
unset -f _msbs_prepend
unset _msbs_root
