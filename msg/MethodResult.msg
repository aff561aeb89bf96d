# Surprise factor of one evaluated setting over the evaluated frames of a bag.
#
# A setting (riskaware_nav/evaluation/settings.py) is a method with its lambda, T, K and
# measure, or a control of a stochastic method's setting: the method's segmentation planned with
# another V. The kappa0 control is its method's row with risk_weight 0 (no control).

string METHOD_GROUND_TRUTH="ground_truth"    # planned on the bag's labels
string METHOD_DETERMINISTIC="deterministic"  # risk-neutral: one pass, lambda 0
string METHOD_MAX_PROB="max_prob"            # one pass, V = L * (1 - max softmax)
string METHOD_DROPOUT="dropout"              # MC dropout, T passes
string METHOD_BOOTSTRAP="bootstrap"          # K bootstrap ensemble members
string METHOD_COMBINED="combined"            # dropout and bootstrap, the larger V

string CONTROL_NONE=""               # the method's own V
string CONTROL_PLACEBO="placebo"     # the V of the next evaluated frame
string CONTROL_CONSTANT="constant"   # the frame's mean V in every cell
string CONTROL_ORACLE="oracle"       # V = |L - L_gt| (cost units, whatever the measure)

# The unit of V per measure is RiskCostMap's: cost units (cost_std, max_prob, expected_cost,
# cvar), cost units squared (cost_variance), nats (entropy, mutual_information); none: no V
# (ground_truth).
string MEASURE_COST_STD="cost_std"
string MEASURE_COST_VARIANCE="cost_variance"
string MEASURE_ENTROPY="entropy"
string MEASURE_MUTUAL_INFORMATION="mutual_information"
string MEASURE_MAX_PROB="max_prob"
string MEASURE_EXPECTED_COST="expected_cost"
string MEASURE_CVAR="cvar"
string MEASURE_NONE="none"

string method                   # a METHOD_* value: whose segmentation the paths are planned on
string control                  # a CONTROL_* value
string uncertainty_measure      # a MEASURE_* value (V plays no part where risk_weight is 0)
float32 risk_weight             # lambda, cost units per unit of V
uint16 num_samples              # T: MC-dropout passes (dropout, combined; else 0)
uint16 num_bootstraps           # K: bootstrap ensemble members (bootstrap, combined; else 0)
float64 mean_expected_cost      # mean over paths of sum L(p) along the path
float64 mean_actual_cost        # mean over paths of sum of ground-truth class costs along the path
float64 mean_surprise           # mean over paths of |expected - actual| / actual
float64 ci95_low                # 95% bootstrap confidence interval of mean_surprise
float64 ci95_high
uint32 paths                    # start/goal pairs planned
uint32 failed_paths             # pairs for which no path was found
float32 inference_ms            # median per-frame inference time (0 if unknown)
