"""The compact map's size and the planning error it introduces, on the bundled bags.

Every frame of each bag is segmented with the shipped weights (dropout T=5 and bootstrap K=5,
λ = 8, cost_std), at the image's 360×480 and at link.yaml's 120×160. The map is encoded as
the segmentation node does (riskaware_nav.maps.compact, zlib) and decoded; exact A* (the project
planner) then plans the same random start/goal pairs on the float32 C and on the decoded C'.
The planning error of a pair is the relative excess of the C'-path's cost, measured on the
exact C, over the optimum: (C(path') − C(path*)) / C(path*), ≥ 0 up to the planner's ties.

Prints per bag, method and size: bytes of the compact map (median), of the full RiskCostMap
and the OccupancyGrid; the largest per-cell |C' − C| against the bound λ·step/2; the mean and
largest planning error, and how many pairs got a path of another cost.

Run: scripts/with_env.sh python bench/bench_compact.py [--pairs 10]
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import numpy as np

from riskaware_nav.io.bags import read_frames
from riskaware_nav.maps.compact import compact_cost, cost_error_bound, decode_layers, encode_layers
from riskaware_nav.maps.costmap import risk_aware_cost
from riskaware_nav.perception.checkpoint import (
    DROPOUT_CHECKPOINT,
    default_weights_dir,
    shipped_bootstrap_checkpoints,
)
from riskaware_nav.perception.sampler import Segmenter
from riskaware_nav.planning.planner import plan
from riskaware_nav.semantics.classes import DEFAULT_CLASS_COSTS

BAGS = Path(__file__).resolve().parents[1] / 'bags'
RISK_WEIGHT = 8.0
METHODS = {'dropout T=5': ('dropout', 5, 5), 'bootstrap K=5': ('bootstrap', 5, 5)}
SIZES = ((360, 480), (120, 160))


def path_cost(cost: np.ndarray, path: np.ndarray) -> float:
    """The float64 sum of the costs of the cells a path enters."""
    return float(cost[path[1:, 0], path[1:, 1]].astype(np.float64).sum())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--pairs', type=int, default=10, help='start/goal pairs per frame')
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args()
    segmenter = Segmenter.from_checkpoints(
        str(default_weights_dir() / DROPOUT_CHECKPOINT),
        [str(p) for p in shipped_bootstrap_checkpoints()],
        device='cpu',
    )
    print(
        f'{"bag":<22}{"method":<15}{"size":<9}{"frames":>7}{"compact B":>11}{"full B":>10}'
        f'{"grid B":>9}{"max|dC|":>9}{"bound":>8}{"pairs":>7}{"changed":>8}'
        f'{"mean err":>10}{"max err":>10}'
    )
    for bag in sorted(p for p in BAGS.iterdir() if p.is_dir()):
        frames = [f for f in read_frames(bag) if f.image is not None]
        for label, (method, samples, members) in METHODS.items():
            for height, width in SIZES:
                rng = np.random.default_rng(args.seed)
                sizes, deltas, bounds, errors = [], [], [], []
                for frame in frames:
                    seg = segmenter.segment(
                        frame.image,
                        method=method,
                        num_samples=samples,
                        num_bootstraps=members,
                        output_size=(height, width),
                    )
                    exact = risk_aware_cost(seg.class_cost, seg.uncertainty, RISK_WEIGHT)
                    layers = encode_layers(seg.labels, seg.uncertainty, 'zlib')
                    sizes.append(len(layers.labels) + len(layers.uncertainty))
                    labels, uncertainty = decode_layers(layers, height, width)
                    decoded = compact_cost(labels, uncertainty, DEFAULT_CLASS_COSTS, RISK_WEIGHT)
                    deltas.append(float(np.abs(decoded - exact).max()))
                    bounds.append(cost_error_bound(layers.uncertainty_step, RISK_WEIGHT))
                    for _ in range(args.pairs):
                        start, goal = (
                            (int(rng.integers(height)), int(rng.integers(width))) for _ in range(2)
                        )
                        best = path_cost(exact, plan(exact, start, goal).path)
                        found = path_cost(exact, plan(decoded, start, goal).path)
                        errors.append((found - best) / best if best > 0 else 0.0)
                full = 4 * 3 * height * width + height * width  # three float32 layers + labels
                changed = sum(abs(e) > 1e-12 for e in errors)
                print(
                    f'{bag.name:<22}{label:<15}{f"{height}×{width}":<9}{len(frames):>7}'
                    f'{statistics.median(sizes):>11,.0f}{full:>10,}{height * width:>9,}'
                    f'{max(deltas):>9.4f}{max(bounds):>8.4f}{len(errors):>7}{changed:>8}'
                    f'{statistics.mean(errors):>10.2e}{max(errors):>10.2e}'
                )
    return 0


if __name__ == '__main__':
    sys.exit(main())
