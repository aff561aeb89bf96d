# A risk-aware traversal cost map: C(p) = L(p) + risk_weight * V(p) for every cell p.
#
# All per-cell arrays have info.width * info.height entries, row-major in
# nav_msgs/OccupancyGrid order: index = j * info.width + i, where grid row j = 0 is the
# image's bottom row. Pixel (row r, col c) of an H x W image is cell (i = c, j = H - 1 - r).
#
# The unit of V depends on uncertainty_measure (riskaware_nav/perception/uncertainty.py), and
# risk_weight's is cost units per unit of V:
#   cost_std            cost units: mean over classes c of the std over the T (or K) outputs of
#                       class_costs[c] * p(c)
#   cost_variance       cost units squared: the same with the variance
#   entropy             nats: entropy of the mean softmax output, 0 .. ln(number of classes)
#   mutual_information  nats: that entropy minus the mean entropy of the outputs (BALD), >= 0
#   max_prob            cost units: L(p) * (1 - the largest mean softmax probability)
#   expected_cost       cost units: V = 0, and class_cost is E_p[L] = sum_c p(c) class_costs[c]
#                       under the mean softmax p (C = E_p[L] whatever risk_weight)
#   cvar                cost units: V = CVaR_alpha(L) - E_p[L] >= 0, class_cost E_p[L], so that
#                       risk_weight 1 plans on CVaR_alpha, the mean of the costliest alpha of p
#   none                V = 0 (the evaluator's ground-truth maps)
# method combined: V is the larger of the dropout and the bootstrap V, in the same unit.
# mapping_node's bayesian fusion mixes V with L as a cost spread (V^2 + L^2 terms): its fused V
# is in cost units when the frames' measure is. Its log_probability fusion ignores the frames'
# V and reads class_probabilities: its fused V is the std of the class cost under the fused
# class posterior, in cost units whatever the measure.

string METHOD_DETERMINISTIC="deterministic"  # one pass, dropout off
string METHOD_DROPOUT="dropout"              # MC dropout, T passes
string METHOD_BOOTSTRAP="bootstrap"          # K bootstrap ensemble members
string METHOD_COMBINED="combined"            # dropout and bootstrap, the larger V
string METHOD_GROUND_TRUTH="ground_truth"    # the bag's labels (evaluation/ground_truth_map)

string MEASURE_COST_STD="cost_std"                      # the paper's V
string MEASURE_COST_VARIANCE="cost_variance"
string MEASURE_ENTROPY="entropy"
string MEASURE_MUTUAL_INFORMATION="mutual_information"
string MEASURE_MAX_PROB="max_prob"
string MEASURE_EXPECTED_COST="expected_cost"
string MEASURE_CVAR="cvar"
string MEASURE_NONE="none"

std_msgs/Header header          # stamp of the source image; frame_id of the map
nav_msgs/MapMetaData info       # resolution (m/cell), width, height, origin

string method                   # a METHOD_* value
string uncertainty_measure      # a MEASURE_* value: the unit of V (above)
uint16 num_samples              # stochastic outputs used: T, K or T + K (combined); 1 for
                                # deterministic, 0 for ground_truth
float32 risk_weight             # lambda in C = L + lambda * V
float32 cvar_alpha              # alpha of the cvar measure (the costliest alpha of p);
                                # 0 for every other measure

float32[] class_cost            # L(p): cost of the predicted class (cost units)
float32[] uncertainty           # V(p): uncertainty of the cell's cost, in uncertainty_measure's unit
float32[] cost                  # C(p) = L(p) + lambda * V(p); +inf = not traversable
uint8[] labels                  # predicted class index per cell

string[] class_names            # class index -> name
float32[] class_costs           # class index -> traversal cost (+inf = not traversable)
uint8[] class_probabilities     # round(255 * p(c)) per cell and class, cell by cell in the
                                # layers' order, the classes of a cell together (index =
                                # (j * info.width + i) * len(class_costs) + c); p(c) is the
                                # mean softmax output, each within 1/510 of it (for mapping_node's
                                # log_probability fusion); empty in a fused map

float32 inference_ms            # network and statistics time for this frame
