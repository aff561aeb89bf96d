#!/usr/bin/env bash
# The demo: replay the bundled in-domain bag through the node graph, print the surprise table.
set -eo pipefail
cd "$(dirname "$0")/.."
# shellcheck disable=SC1091
source scripts/env.sh
echo "demo: the evaluator is not built yet; the graph's executables are:"
ls install/riskaware_nav/lib/riskaware_nav/
