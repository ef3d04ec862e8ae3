# Source me: the fivebar environment (venv, workspace overlay, localhost-only DDS).
# Respects ROS_AUTOMATIC_DISCOVERY_RANGE when the user set it.
_fivebar_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
export VIRTUAL_ENV="$_fivebar_root/.venv"
export PATH="$VIRTUAL_ENV/bin:$PATH"
# shellcheck disable=SC1091
set +u
source "$_fivebar_root/install/setup.bash"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export PYTHONUNBUFFERED=1
unset _fivebar_root
