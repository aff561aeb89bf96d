"""The segmentation network and its confidence (needs torch).

SegNet / Bayesian SegNet, checkpoints, the MC-dropout and bootstrap sampler and the uncertainty
of Algorithm 1.
"""
