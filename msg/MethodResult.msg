# Surprise factor of one method and setting over the evaluated frames of a bag.

string method                   # ground_truth | deterministic | dropout | bootstrap | combined
float32 risk_weight             # lambda
uint16 num_samples              # T (dropout passes) or K (bootstrap members)
float64 mean_expected_cost      # mean over paths of sum L(p) along the path
float64 mean_actual_cost        # mean over paths of sum of ground-truth class costs along the path
float64 mean_surprise           # mean over paths of |expected - actual| / actual
float64 ci95_low                # 95% bootstrap confidence interval of mean_surprise
float64 ci95_high
uint32 paths                    # start/goal pairs planned
uint32 failed_paths             # pairs for which no path was found
float32 inference_ms            # mean per-frame inference time
