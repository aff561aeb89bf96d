#!/usr/bin/env bash
# Lint, type-check and test; exits non-zero on any failure, including "no tests ran".
set -eo pipefail
cd "$(dirname "$0")/.."
# shellcheck disable=SC1091
source scripts/env.sh
echo "ROS_DOMAIN_ID=$ROS_DOMAIN_ID ROS_AUTOMATIC_DISCOVERY_RANGE=$ROS_AUTOMATIC_DISCOVERY_RANGE"
ruff check .
ruff format --check .
lint-imports --no-cache  # the layering contract ([importlinter] in setup.cfg)
mypy riskaware_nav
python -m pytest "$@"
