"""Training SegNets (needs torch).

The Aeroscapes-layout dataset, the training loop, distributed data parallel and encoder weights.
"""
