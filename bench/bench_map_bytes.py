"""Bytes of the per-frame maps with and without class probabilities, on the bundled flight.

Segments frames of ``bags/flight_synth`` (the shipped weights, MC dropout T = 5) at 360×480
and at config/link.yaml's 120×160, and prints the mean serialized size of RiskCostMap and of
CompactRiskCostMap (zlib), each without and with ``class_probabilities``, and the largest
quantisation error of the probabilities that crossed (uint8: 1/510; 4 bits: 1/30).

Run: nice -n 10 scripts/with_env.sh python bench/bench_map_bytes.py [--frames 5]
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import numpy as np
from std_msgs.msg import Header

from riskaware_nav.io.bags import read_frames
from riskaware_nav.maps.compact import decode_probabilities
from riskaware_nav.maps.grid import MapGeometry
from riskaware_nav.nodes.cdr import (
    compact_risk_costmap_cdr,
    read_compact_risk_costmap,
    read_risk_costmap,
    risk_costmap_cdr,
)
from riskaware_nav.perception.loading import load_segmenter
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES, DEFAULT_CLASS_COSTS

BAG = Path(__file__).resolve().parents[1] / 'bags' / 'flight_synth'


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--frames', type=int, default=5, help='frames of the flight, spread')
    args = parser.parse_args()
    segmenter = load_segmenter(None, 'cpu')
    frames = [f for f in read_frames(BAG) if f.image is not None]
    frames = frames[:: max(1, len(frames) // args.frames)][: args.frames]
    for size in ((360, 480), (120, 160)):
        sizes: dict[str, list[int]] = {}
        errors = {'full': 0.0, 'compact': 0.0}
        for frame in frames:
            assert frame.image is not None
            seg = segmenter.segment(frame.image, method='dropout', num_samples=5, output_size=size)
            geometry = MapGeometry(*size, 0.1, 0.0, 0.0)
            about = {
                'method': 'dropout',
                'measure': 'cost_std',
                'num_samples': 5,
                'risk_weight': 8.0,
                'labels': seg.labels,
                'uncertainty': seg.uncertainty,
                'class_names': AEROSCAPES_CLASSES,
                'class_costs': DEFAULT_CLASS_COSTS,
                'inference_ms': seg.inference_ms,
            }
            for probabilities in (None, seg.class_probabilities):
                tag = '' if probabilities is None else ' + probabilities'
                full = risk_costmap_cdr(
                    Header(),
                    geometry,
                    class_cost=seg.class_cost,
                    cost=seg.class_cost + 8 * seg.uncertainty,
                    class_probabilities=probabilities,
                    **about,
                )
                compact = compact_risk_costmap_cdr(
                    Header(),
                    geometry,
                    compression='zlib',
                    class_probabilities=probabilities,
                    **about,
                )
                sizes.setdefault('RiskCostMap' + tag, []).append(len(full))
                sizes.setdefault('CompactRiskCostMap (zlib)' + tag, []).append(len(compact))
            p = seg.class_probabilities
            quanta = np.asarray(read_risk_costmap(full).class_probabilities).reshape(p.shape)
            errors['full'] = max(errors['full'], float(np.abs(quanta[::-1] / 255 - p).max()))
            packed = read_compact_risk_costmap(compact).class_probabilities
            quanta = decode_probabilities(packed, 'zlib', *p.shape)[::-1]
            errors['compact'] = max(errors['compact'], float(np.abs(quanta / 15 - p).max()))
        print(f'{size[0]}×{size[1]}, {len(frames)} frames, 12 classes: mean bytes')
        for name, values in sizes.items():
            print(f'  {name:42s} {statistics.mean(values) / 1e3:9.1f} KB')
        print(
            f'  largest |p quantised - p|: {errors["full"]:.5f} (uint8, bound {1 / 510:.5f}), '
            f'{errors["compact"]:.4f} (4 bits, bound {1 / 30:.4f})'
        )


if __name__ == '__main__':
    main()
