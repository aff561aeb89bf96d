# Parameters of the riskaware_nav graph (Nav2 layout: node name, then ros__parameters).
# ros2 run riskaware_nav <node> --ros-args --params-file config/riskaware_nav.yaml

# segmentation_node: aerial image -> risk-aware cost map C(p) = L(p) + risk_weight * V(p).
segmentation_node:
  ros__parameters:
    method: dropout              # deterministic | dropout | bootstrap | combined (run-time)
    num_samples: 5               # T, MC-dropout passes (1..100, run-time)
    num_bootstraps: 5            # K, bootstrap members used (1..number loaded, <= 50; run-time)
    risk_weight: 8.0             # lambda (0..1e6; 0 = risk-neutral; the paper uses 8; run-time)
    uncertainty_measure: cost_std  # cost_std (the paper's) | entropy | mutual_information | cost_variance | max_prob
                                   # | expected_cost (C = E_p[L], cost units) | cvar (C = E_p[L] + lambda (CVaR_alpha - E_p[L]))
    cvar_alpha: 0.1              # alpha of cvar: the costliest share of each cell's class probability (0.001..1; run-time)
    # Traversal cost L per class, Aeroscapes order: Background, Person, Bike, Car, Drone, Boat,
    # Animal, Obstacle, Construction, Vegetation, Road, Sky (the paper's Table I; each 0.001..1e6,
    # > 0 because A* needs positive costs; run-time).
    class_costs: [20.0, 140.0, 130.0, 90.0, 7.0, 80.0, 120.0, 100.0, 110.0, 5.0, 1.0, 150.0]
    # Classes never to drive through (cost +inf, OccupancyGrid 100), e.g. [Person, Car, Animal].
    # Empty by default: the paper's finite costs. (run-time)
    # non_traversable: [Person, Car]
    dropout_checkpoint: ''       # Bayesian SegNet checkpoint; '' = the shipped weights (start-up)
    # bootstrap_checkpoints: []  # SegNet ensemble members (at most 50); unset = all 10 shipped
    #                            # ones are loaded, num_bootstraps picks the first K (start-up)
    device: auto                 # auto (CUDA when present) | cpu | cuda | cuda:N (start-up)
    precision: float32           # float32 | float16 | bfloat16 (autocast, for CUDA) (start-up)
    max_batch: 0                 # passes per batch; 0 = per-device default (CPU: 5, CUDA: 16)
    seed: 0                      # dropout masks are reseeded per frame: same frame, same map
                                 # (start-up: ros2 param set is refused as read-only)
    frame_id: map                # frame of the published maps
    resolution: 0.1              # metres per image pixel (ground sample distance, > 0)
    origin: [0.0, 0.0]           # map-frame (x, y) of the image's bottom-left corner
    map_size: [0, 0]             # [height, width] of the map, each 1..4096; [0, 0] = the image's
    altitude: 0.0                # > 0 with CameraInfo (nadir camera): resolution = altitude / fx
    occupancy_max_cost: 250.0    # cost C published as 99 in /risk_costmap (value = 99 * C / this)
    image_reliability: best_effort  # best_effort (sensor-data QoS) | reliable (replay) (start-up)
    link_pacing: false           # true: /risk_costmap and /compact wait until the last ones were
                                 # acknowledged, newest frame next (link.yaml; start-up)
    max_image_pixels: 16777216   # bigger frames (w x h, from the PNG/JPEG header) are skipped
    max_inference_time: 5.0      # s; a longer inference: /diagnostics WARN (done), ERROR (running)
    compact_compression: zlib    # zlib | none: the layers of /risk_costmap/compact (run-time)
    class_probabilities: false   # true: /risk_costmap/full carries the mean softmax (uint8 per
                                 # class), which mapping_node's log_probability fusion needs
    compact_class_probabilities: false  # true: /risk_costmap/compact carries it too, 4 bits per
                                 # class (within 1/30), for mapping_node on the far side of a
                                 # link (map_source: compact): 18 -> 45 KB at 120x160 (run-time)
    diagnostics_window: 10.0     # s, 2..86400: a bad input or error keeps /diagnostics WARN this
                                 # long (the counts in it stay cumulative)
    diagnostics_period: 1.0      # s, 0.05..1: the time between two /diagnostics (start-up only)
    autostart: true              # configure and activate at start-up; false: stay unconfigured
                                 # for a lifecycle manager (lifecycle_msgs services; start-up)

planner_node:
  ros__parameters:
    map_source: compact   # compact (/risk_costmap/compact: exact labels, V quantised, what
                          # crosses a radio link) | full (/risk_costmap/full, 2.2 MB at 360x480:
                          # one host, exact C) | grid (any OccupancyGrid on /risk_costmap) |
                          # auto (all three: the newest map, unless it is a less precise copy of
                          # the current frame: full > compact > grid). Start-up only: only the
                          # topics it needs are subscribed, so compact never pulls the full map
                          # from another host.
    use_intra_process_comms: true  # full or auto in one process with segmentation_node
                          # (riskaware-nav graph): its C is handed over in the process, not
                          # serialized and sent over DDS (start-up)
    connectivity: 8       # 4 | 8 neighbours
    diagonal: uniform     # uniform (a diagonal step costs the cell's cost, as in the paper) | sqrt2
    allow_unknown: false  # plan through OccupancyGrid -1 cells (at unknown_cost) instead of not at all
    unknown_cost: 50.0    # cost of an unknown cell when allow_unknown is true (0.001..1e6)
    # start: [0.0, 0.0]   # map-frame start (x, y) until a /initialpose arrives
    autostart: true       # configure and activate at start-up; false: a lifecycle manager does
    start_source: initialpose  # initialpose (only /initialpose) | pose (also PoseStamped on
                          # ugv/pose) | odometry (also nav_msgs/Odometry on ugv/odom): the UGV's
                          # pose as the start, best-effort or reliable publishers, in the map's
                          # frame (other frames, NaN and off-map poses are refused). Start-up only
    max_planning_time: 5.0  # s, 0.001..3600: a longer search is stopped (action: TIMEOUT)
    diagnostics_window: 10.0  # s, 2..86400: a failed plan or refused start keeps /diagnostics
                          # WARN this long (the counts in it stay cumulative)
    diagnostics_period: 1.0   # s, 0.05..1: the time between two /diagnostics (start-up only)

# mapping_node: per-frame maps (/risk_costmap/full) placed by the camera's pose and fused into one
# persistent map of an area: /fused/risk_costmap (OccupancyGrid), /fused/risk_costmap/full.
# Plan on it with the planner remapped: -r risk_costmap/full:=fused/risk_costmap/full
mapping_node:
  ros__parameters:
    map_source: full             # full: risk_costmap/full (one host) | compact:
                                 # risk_costmap/compact (the link-sized map: run it on the UGV;
                                 # log_probability needs segmentation_node's
                                 # compact_class_probabilities) (start-up)
    sources: ['']                # namespaces of the UAVs fused into one map, e.g. [uav1, uav2]:
                                 # uav1/risk_costmap/<map_source>, uav1/uav/camera/pose (or
                                 # uav1/uav/odom), uav1/uav/camera/camera_info, each UAV its own
                                 # poses and camera; '' = the node's own topics (start-up, 1..16)
    fusion: bayesian             # latest | min_uncertainty (lowest V wins) | bayesian |
                                 # log_probability (class posterior from the frames' class
                                 # probabilities; README "Fusion") (start-up)
    view_weight: 1.0             # log_probability: tempering tau of each view, 0.001..1
                                 # (start-up); < 1 for correlated views of one network; it
                                 # scales V, not the fused class (not yet tuned)
    view_geometry: false         # log_probability: weight each view by its pixels' ground
                                 # sampling distance, obliqueness and distance from the image
                                 # centre (README "Fusion"; start-up)
    rolling_window: false        # true: the area_size window follows the UAV, recentred on it
                                 # once it is 1/8 of the window off centre (area_origin unused;
                                 # cells that leave are dropped; start-up)
    area_origin: [0.0, 0.0]      # map-frame (x, y) of the area's lower-left corner, m, |x|, |y| <= 1e7 (start-up)
    area_size: [100.0, 100.0]    # [width, height] of the area, each 0.001..1e5 m (start-up)
    resolution: 0.2              # metres per fused cell, 0.001..1000 (start-up); area_size /
                                 # resolution: at most 50 000 000 cells (9 bytes a cell for latest
                                 # and min_uncertainty, 73 for bayesian, 57 for log_probability:
                                 # at most 3.65 GB)
    frame_id: map                # frame of the poses and of the fused maps (not empty)
    pose_source: pose            # pose: PoseStamped of the optical frame on uav/camera/pose |
                                 # odometry: nav_msgs/Odometry on uav/odom + the mount below (start-up)
    mount_translation: [0.0, 0.0, 0.0]  # optical frame in the odometry's child frame, each -1000..1000 m
    mount_rotation: [0.70710678, -0.70710678, 0.0, 0.0]  # its rotation [x, y, z, w], a unit quaternion;
                                 # default: nadir camera of a FLU body, image top towards the nose
    pose_tolerance: 0.05         # s between a frame's stamp and the nearest pose, 0..60
    max_speed: 30.0              # m/s, 0.001..1e4; a pose farther from the last one is a jump (rejected)
    max_range: 150.0             # m, 0.001..1e5; ground farther from the point below the camera is dropped
    publish_rate: 1.0            # Hz, 0.001..100, fused maps (only when a frame was fused)
    unknown_cost: -1.0           # cost of never-seen cells in /fused/risk_costmap/full; < 0 = +inf, else >= 0.001
    occupancy_max_cost: 250.0    # cost C published as 99 in /fused/risk_costmap, 1e-6..1e6
    diagnostics_window: 10.0     # s, 2..86400: a skipped frame keeps /diagnostics WARN this long
    diagnostics_period: 1.0      # s, 0.05..1: the time between two /diagnostics (start-up only)
    autostart: true              # configure and activate at start-up; false: stay unconfigured
                                 # for a lifecycle manager (lifecycle_msgs services; start-up)

# evaluator_node: replays a bag into the graph (lossless: one frame at a time, matched by stamp,
# every map checked against the requested settings) and writes the report of
# `riskaware-nav evaluate` for the same bag and seed (the same evaluation loop). Every parameter is
# read once at start-up (read-only); a value outside its range stops the node with one line.
evaluator_node:
  ros__parameters:
    bag: ''                     # rosbag2 bag to replay (required), e.g. bags/aeroscapes_synth_val
    image_topic: /uav/camera/image_raw  # the bag's image topic (Image or CompressedImage)
    label_topic: /uav/camera/labels     # the bag's ground-truth labels (mono8 class indices)
    output_dir: evaluation      # report.json, report.md, paths.csv and plots go here
    methods: [ground_truth, deterministic, max_prob, dropout, bootstrap]  # also: combined (>= 1)
    controls: [placebo, constant, oracle]  # per risk-aware setting; also: kappa0 (lambda = 0 rows)
    risk_weights: [8.0]         # lambda values swept for the risk-aware methods (each 0..1e6)
    samples: [5]                # T values swept (dropout, combined; each 1..100)
    bootstraps: [5]             # K values swept (bootstrap, combined; each 1..50)
    measure: cost_std           # uncertainty measure set on the segmentation node (see above)
    cvar_alpha: 0.1             # alpha of the cvar measure, set on the segmentation node (see above)
    # class costs (each 0.001..1e6) and impassable classes of the evaluation, set on the
    # segmentation node too
    class_costs: [20.0, 140.0, 130.0, 90.0, 7.0, 80.0, 120.0, 100.0, 110.0, 5.0, 1.0, 150.0]
    # non_traversable: [Person, Car]
    surprise: actual            # actual: |E-A|/A (the paper's) | expected: |E-A|/E | log: |log(E/A)|
    ci_unit: frame              # bootstrap CIs resample frames with their pairs | path
    pairs: 10                   # start/goal pairs per frame, 1..1000 (the same for every method)
    seed: 0                     # seed of the pairs (0..2^31-1)
    unlabelled_cost: -1.0       # cost of unlabelled (255) ground truth (0.001..1e6); < 0: Background's
    result_timeout: 30.0        # s (0.1..3600) to wait for a frame's cost map (then it is resent)
                                # or for a plan
    max_resends: 2              # resends (0..100) before the frame is reported skipped (timeout)
    segmentation_node: segmentation_node  # whose parameters the sweep sets (relative name)
    frame_id: map               # frame of the ground-truth maps (on evaluation/ground_truth_map)
    shutdown_when_done: true    # exit after writing the report
