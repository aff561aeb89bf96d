# A risk-aware traversal cost map: C(p) = L(p) + risk_weight * V(p) for every cell p.
#
# All per-cell arrays have info.width * info.height entries, row-major in
# nav_msgs/OccupancyGrid order: index = j * info.width + i, where grid row j = 0 is the
# image's bottom row. Pixel (row r, col c) of an H x W image is cell (i = c, j = H - 1 - r).

std_msgs/Header header          # stamp of the source image; frame_id of the map
nav_msgs/MapMetaData info       # resolution (m/cell), width, height, origin

string method                   # deterministic | dropout | bootstrap | combined | ground_truth
string uncertainty_measure      # cost_std (the paper's) | entropy | mutual_information | cost_variance
uint16 num_samples              # T: stochastic passes or ensemble members used
float32 risk_weight             # lambda in C = L + lambda * V

float32[] class_cost            # L(p): cost of the predicted class
float32[] uncertainty           # V(p): uncertainty of the cell's cost
float32[] cost                  # C(p) = L(p) + lambda * V(p); +inf = not traversable
uint8[] labels                  # predicted class index per cell

string[] class_names            # class index -> name
float32[] class_costs           # class index -> traversal cost (+inf = not traversable)

float32 inference_ms            # network and statistics time for this frame
