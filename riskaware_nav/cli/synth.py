"""``riskaware-nav synth``: synthetic aerial scenes in the Aeroscapes layout."""

from __future__ import annotations

import argparse
from pathlib import Path

from riskaware_nav.cli import MAX_IMAGE_SIDE, SEED, add_option, image_size
from riskaware_nav.nodes.parameter_spec import Rule, Spec, Value
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES
from riskaware_nav.synthesis.synth import DOMAINS, write_dataset

MAX_COUNT = 1_000_000
"""Most images of a data set."""


def _at_most(high: int) -> Rule:
    """The rule of a number that must not exceed ``high``."""

    def rule(value: Value) -> str | None:
        return None if isinstance(value, int) and value <= high else f'must be at most {high}'

    return rule


OPTIONS = {
    spec.name: spec
    for spec in (
        # at least 1: write_dataset's own check, in its words
        Spec(
            'count',
            'int',
            500,
            'number of images',
            rule=_at_most(MAX_COUNT),
            rule_text=f'at least 1, at most {MAX_COUNT}',
        ),
        SEED._replace(description='dataset seed'),
        Spec('first', 'int', 0, 'index of the first scene', low=0, high=2**31 - 1),
        Spec('val_fraction', 'float', 0.2, 'share of ids in val.txt', low=0.0, high=1.0),
    )
}
"""The numeric options, with their allowed values."""


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``riskaware-nav synth``."""
    parser.add_argument('--out', type=Path, required=True, help='dataset folder to write')
    add_option(parser, OPTIONS['count'])
    add_option(parser, OPTIONS['seed'])
    parser.add_argument(
        '--domain',
        choices=DOMAINS,
        default='aeroscapes',
        help='aeroscapes (all 12 classes) or shifted (Kentland-like, 4 classes)',
    )
    parser.add_argument(
        '--size',
        type=image_size,
        default=(360, 480),
        help=f'image size HxW, each in [1, {MAX_IMAGE_SIDE}] pixels (default 360x480)',
    )
    add_option(parser, OPTIONS['first'])
    add_option(parser, OPTIONS['val_fraction'])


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
