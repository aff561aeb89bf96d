# The risk-aware cost map in a link-sized form: C(p) = class_costs[labels(p)] + risk_weight * V(p).
#
# riskaware_nav/maps/compact.py documents the encoding. Both byte layers hold info.width * info.height
# cells in nav_msgs/OccupancyGrid order (index = j * info.width + i, grid row j = 0 is the
# image's bottom row), compressed as `compression` says. V is quantised: its cells are within
# uncertainty_step / 2 of the segmentation node's, so each cost is within
# risk_weight * uncertainty_step / 2 of /risk_costmap/full's; labels and class costs are exact.

std_msgs/Header header          # stamp of the source image; frame_id of the map
nav_msgs/MapMetaData info       # resolution (m/cell), width, height, origin

string method                   # deterministic | dropout | bootstrap | combined | ground_truth
string uncertainty_measure      # cost_std (the paper's) | entropy | mutual_information | cost_variance
uint16 num_samples              # T: stochastic passes or ensemble members used
float32 risk_weight             # lambda in C = L + lambda * V

string[] class_names            # class index -> name
float32[] class_costs           # class index -> traversal cost L (+inf = not traversable)

string compression              # zlib | none: how labels and uncertainty are packed
uint8[] labels                  # predicted class index per cell
float32 uncertainty_step        # V per quantisation step (max V / 255 of this map; 0 = V is 0)
uint8[] uncertainty             # round(V / uncertainty_step) per cell, uint8, each row
                                # delta-coded: a cell holds its value minus its left neighbour's
                                # (the first cell of a row: its value), modulo 256

float32 inference_ms            # network and statistics time for this frame
