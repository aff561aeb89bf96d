"""``riskaware-nav shift-bag``: a bag's scenes through another sensor and light (a mild shift)."""

from __future__ import annotations

import argparse
from pathlib import Path

from riskaware_nav.cli import SEED, add_option
from riskaware_nav.io.bags import STORAGES, check_bag
from riskaware_nav.synthesis.shift import shift_bag


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Add the ``shift-bag`` options."""
    parser.add_argument('bag', type=Path, help='source rosbag2 bag with images and labels')
    parser.add_argument('--out', type=Path, required=True, help='new bag folder')
    add_option(parser, SEED._replace(description='seed of the per-image shifts'))
    parser.add_argument('--storage', default='mcap', choices=STORAGES)


def run(args: argparse.Namespace) -> int:
    """Write the shifted bag and say how many frames it holds."""
    check_bag(args.bag)
    count = shift_bag(args.bag, args.out, seed=args.seed, storage=args.storage)
    print(f'{args.out}: {count} frames (sensor and lighting shifted, labels unchanged)')
    return 0
