# shellcheck shell=bash
# Environment of this project's venv and colcon install: `source scripts/env.sh`.
# DDS stays on this machine, on a domain of our own, with the large-data Fast DDS profile.
_repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$_repo/.venv/bin/activate"
export AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:-$VIRTUAL_ENV}"
if [ -f "$_repo/install/setup.bash" ]; then
  set +u  # colcon's setup.bash breaks under `set -u`
  # shellcheck disable=SC1091
  source "$_repo/install/setup.bash"
fi
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( (RANDOM % 90) + 10 ))}"
export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$_repo/config/fastdds_large_data_localhost.xml}"
export PYTHONUNBUFFERED=1
unset _repo
