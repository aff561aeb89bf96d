"""``riskaware-nav synth``: synthetic aerial scenes in the Aeroscapes layout."""

from __future__ import annotations

import argparse
from pathlib import Path

from riskaware_nav.cli import image_size
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES
from riskaware_nav.synthesis.synth import DOMAINS, write_dataset


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``riskaware-nav synth``."""
    parser.add_argument('--out', type=Path, required=True, help='dataset folder to write')
    parser.add_argument('--count', type=int, default=500, help='number of images (default 500)')
    parser.add_argument('--seed', type=int, default=0, help='dataset seed (default 0)')
    parser.add_argument(
        '--domain',
        choices=DOMAINS,
        default='aeroscapes',
        help='aeroscapes (all 12 classes) or shifted (Kentland-like, 4 classes)',
    )
    parser.add_argument(
        '--size', type=image_size, default=(360, 480), help='image size HxW (default 360x480)'
    )
    parser.add_argument(
        '--first', type=int, default=0, help='index of the first scene (default 0)'
    )
    parser.add_argument(
        '--val-fraction', type=float, default=0.2, help='share of ids in val.txt (default 0.2)'
    )


def run(args: argparse.Namespace) -> int:
    """Write the dataset and print its split sizes and class frequencies."""
    summary = write_dataset(
        args.out, args.count, args.seed, args.domain, args.size, args.val_fraction, args.first
    )
    print(
        f'wrote {len(summary.train_ids)} trn + {len(summary.val_ids)} val images to {summary.root}'
    )
    for name, share in zip(AEROSCAPES_CLASSES, summary.class_frequency, strict=True):
        print(f'  {name:<13}{100 * share:6.2f}%')
    return 0
