#!/usr/bin/env bash
# The demo: the bundled in-domain bag replayed through the node graph (segmentation, planner and
# evaluator as separate processes, DDS on loopback), then the surprise-factor table.
# DEMO_BAG, DEMO_OUT and DEMO_PAIRS override the bag, the output folder and the pairs per frame.
set -eo pipefail
cd "$(dirname "$0")/.."
# shellcheck disable=SC1091
source scripts/env.sh
bag="${DEMO_BAG:-bags/aeroscapes_synth_val}"
out="${DEMO_OUT:-out/demo}"
pairs="${DEMO_PAIRS:-10}"
params=config/riskaware_nav.yaml
overlay=config/evaluate.yaml  # the evaluation's overrides, as the launch file's evaluate:=true
lib="$(python -c 'from ament_index_python.packages import get_package_prefix as p; print(p("riskaware_nav"))')/lib/riskaware_nav"

pids=()
cleanup() {  # SIGTERM: background jobs of a script ignore SIGINT
  for pid in "${pids[@]}"; do kill -TERM "$pid" 2>/dev/null || true; done
  for _ in $(seq 50); do
    alive=0
    for pid in "${pids[@]}"; do kill -0 "$pid" 2>/dev/null && alive=1; done
    [ "$alive" = 0 ] && break
    sleep 0.2
  done
  for pid in "${pids[@]}"; do kill -KILL "$pid" 2>/dev/null || true; done
  wait "${pids[@]}" 2>/dev/null || true
}
trap cleanup EXIT
mkdir -p "$out"
echo "demo: ROS_DOMAIN_ID=$ROS_DOMAIN_ID, DDS on loopback, Fast DDS profile $(basename "$FASTRTPS_DEFAULT_PROFILES_FILE")"
"$lib/segmentation_node" --ros-args --params-file "$params" --params-file "$overlay" \
  >"$out/segmentation_node.log" 2>&1 &
pids+=($!)
"$lib/planner_node" --ros-args --params-file "$params" --params-file "$overlay" \
  >"$out/planner_node.log" 2>&1 &
pids+=($!)
echo "demo: replaying $bag through segmentation_node and planner_node (logs in $out/)"
"$lib/evaluator_node" --ros-args --params-file "$params" \
  -p bag:="$bag" -p output_dir:="$out" -p pairs:="$pairs" 2> >(tee "$out/evaluator_node.log" >&2)
