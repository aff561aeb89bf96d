#!/usr/bin/env bash
# colcon-build this package into install/ (messages, nodes, core library).
set -eo pipefail
cd "$(dirname "$0")/.."
# shellcheck disable=SC1091
source .venv/bin/activate
export AMENT_PREFIX_PATH="$VIRTUAL_ENV"  # the ROS wheels make the venv the ROS prefix
colcon --log-base log build --base-paths . --build-base build --install-base install \
  --symlink-install --event-handlers console_cohesion- summary-
