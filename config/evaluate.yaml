# Overlay for an evaluation (evaluator_node replaying a bag into the graph), on top of
# riskaware_nav.yaml (a second --params-file; later files win). scripts/demo.sh (`make demo`)
# and the launch file's evaluate:=true both use it:
#   ros2 run riskaware_nav segmentation_node --ros-args \
#     --params-file config/riskaware_nav.yaml --params-file config/evaluate.yaml

segmentation_node:
  ros__parameters:
    # The evaluator publishes each frame reliably and waits for its map: lossless replay.
    image_reliability: reliable

planner_node:
  ros__parameters:
    # Exact A* on the full map, as `riskaware-nav evaluate` plans (in auto a compact map of the
    # same frame may come first; compact quantises V).
    map_source: full
