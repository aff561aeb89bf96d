#!/usr/bin/env bash
# Run a command inside the project's environment (venv, colcon install, loopback DDS).
set -eo pipefail
# shellcheck disable=SC1091
source "$(dirname "$0")/env.sh"
exec "$@"
