"""The surprise-factor evaluation (no torch: segmenters are passed in).

Settings, start/goal pairs, the per-frame loop, summaries with confidence intervals, the
fused-map flight evaluation and the experiments.
"""
