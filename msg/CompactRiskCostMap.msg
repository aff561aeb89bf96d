# The risk-aware cost map in a link-sized form: C(p) = class_costs[labels(p)] + risk_weight * V(p).
#
# riskaware_nav/maps/compact.py documents the encoding. Both byte layers hold info.width * info.height
# cells in nav_msgs/OccupancyGrid order (index = j * info.width + i, grid row j = 0 is the
# image's bottom row), compressed as `compression` says. V is quantised: its cells are within
# uncertainty_step / 2 of the segmentation node's, so each cost is within
# risk_weight * uncertainty_step / 2 of /risk_costmap/full's; labels and class costs are exact.
# method, uncertainty_measure and the unit of V per measure are RiskCostMap's (see there):
# cost units (cost_std, max_prob, expected_cost, cvar), cost units squared (cost_variance),
# nats (entropy, mutual_information).

string METHOD_DETERMINISTIC="deterministic"  # one pass, dropout off
string METHOD_DROPOUT="dropout"              # MC dropout, T passes
string METHOD_BOOTSTRAP="bootstrap"          # K bootstrap ensemble members
string METHOD_COMBINED="combined"            # dropout and bootstrap, the larger V

string MEASURE_COST_STD="cost_std"                      # the paper's V; cost units
string MEASURE_COST_VARIANCE="cost_variance"            # cost units squared
string MEASURE_ENTROPY="entropy"                        # nats
string MEASURE_MUTUAL_INFORMATION="mutual_information"  # nats
string MEASURE_MAX_PROB="max_prob"                      # cost units
string MEASURE_EXPECTED_COST="expected_cost"            # cost units (V = 0)
string MEASURE_CVAR="cvar"                              # cost units

string COMPRESSION_ZLIB="zlib"  # each layer zlib-compressed (level 1)
string COMPRESSION_NONE="none"  # the layers' bytes as they are

std_msgs/Header header          # stamp of the source image; frame_id of the map
nav_msgs/MapMetaData info       # resolution (m/cell), width, height, origin

string method                   # a METHOD_* value
string uncertainty_measure      # a MEASURE_* value: the unit of V
uint16 num_samples              # stochastic outputs used: T, K or T + K (combined); 1 for
                                # deterministic
float32 risk_weight             # lambda in C = L + lambda * V
float32 cvar_alpha              # alpha of the cvar measure (the costliest alpha of p);
                                # 0 for every other measure

string[] class_names            # class index -> name
float32[] class_costs           # class index -> traversal cost L (+inf = not traversable)

string compression              # a COMPRESSION_* value: how labels and uncertainty are packed
uint8[] labels                  # predicted class index per cell
float32 uncertainty_step        # V per quantisation step, in V's unit (max V / 255 of this map;
                                # 0 = V is 0)
uint8[] uncertainty             # round(V / uncertainty_step) per cell, uint8, each row
                                # delta-coded: a cell holds its value minus its left neighbour's
                                # (the first cell of a row: its value), modulo 256
uint8[] class_probabilities     # round(15 * p(c)) per cell and class, 4 bits each (within 1/30
                                # of the mean softmax p(c)): one plane per class, each in cell
                                # order, two quanta a byte (the first in the low nibble),
                                # compressed as `compression` says (riskaware_nav/maps/compact.py);
                                # empty: not sent (segmentation_node sends them with
                                # compact_class_probabilities: 45 KB instead of 18 KB at
                                # 120x160; mapping_node's log_probability fusion reads them)

float32 inference_ms            # network and statistics time for this frame
