# Overlay for a UAV and a UGV on two hosts joined by a limited radio link, on top of
# riskaware_nav.yaml (a second --params-file; later files win):
#   ros2 run riskaware_nav segmentation_node --ros-args \
#     --params-file config/riskaware_nav.yaml --params-file config/link.yaml
# with FASTRTPS_DEFAULT_PROFILES_FILE=config/fastdds_link.xml on both hosts (the nodes set
# RMW_FASTRTPS_PUBLICATION_MODE=AUTO themselves; README, "Two robots over a radio link").
# Verified at 10 and 2 Mbit/s by test/nodes/test_link.py and bench/bench_link.py (BENCHMARKS.md).

segmentation_node:
  ros__parameters:
    # 120x160 cells (0.3 m at the default 0.1 m/pixel of a 360x480 image): the OccupancyGrid
    # is 19 KB and the compact map about 18 KB, 0.6 Mbit/s at 2 Hz together. At 180x240
    # (43 + 38 KB) the paced link of fastdds_link.xml took 0.4 s per frame (then 1.12 Mbit/s).
    map_size: [120, 160]
    compact_compression: zlib    # labels and quantised uncertainty, compressed
    # 4-bit class probabilities in the compact map (41-46 KB instead of 18 KB), for mapping_node
    # fusing on the UGV (map_source: compact, fusion: log_probability): with the grid 1.0
    # Mbit/s at 2 Hz, under the paced 1.6. Measured at 2 Hz (bench_link.py --no-outage, a load
    # of 5-9 on 2 cores): host A sent 0.65-0.84 Mbit/s, 14 of 17 processed frames gave a grid
    # and a plan at 2 Mbit/s (the pacer dropped 4), 18 of 18 at 10 (BENCHMARKS.md).
    compact_class_probabilities: true
    # A frame's grid and compact map go out once the last ones were acknowledged (the newest
    # frame next): frames faster than the link no longer replace maps in flight until a topic
    # starves (2 Hz at 0.5 Mbit/s: grid 0 % -> 54 %; at 4 Hz and 2 Mbit/s 79-96 % of both,
    # where the flow controller alone gives grid 74 %, plan 100 %: BENCHMARKS.md).
    link_pacing: true

planner_node:
  ros__parameters:
    map_source: compact   # only /risk_costmap/compact crosses the link for the planner
