"""``riskaware-nav flight-experiments``: the fused-map table over a set of flights."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from riskaware_nav.cli import add_option
from riskaware_nav.cli.evaluate import SEGMENTATION, add_model_arguments, segmenter_of
from riskaware_nav.cli.evaluate_flight import EVALUATOR
from riskaware_nav.evaluation import METHODS, Setting


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Add the ``flight-experiments`` options."""
    parser.add_argument(
        '--out', type=Path, required=True, help='folder for flight_set.json and flight_set.md'
    )
    parser.add_argument(
        '--flights',
        type=Path,
        default=None,
        help='folder the generated flight bags are kept in (default OUT/flights)',
    )
    parser.add_argument('--method', choices=METHODS, default='dropout')
    add_option(parser, SEGMENTATION['num_samples'], '--samples')
    add_option(parser, SEGMENTATION['num_bootstraps'], '--bootstraps')
    add_option(
        parser, EVALUATOR['pairs']._replace(default=20, description='long start/goal pairs')
    )
    add_option(parser, EVALUATOR['seed'])
    add_model_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Make the flights, choose τ and λ on the held-out ones, score the rest, write the report."""
    from riskaware_nav.cli.evaluate_flight import setting_of
    from riskaware_nav.evaluation import machine
    from riskaware_nav.evaluation.flight_set import run_flight_set
    from riskaware_nav.report.flight_set import write_flight_set_report

    setting: Setting = setting_of(args, 0.0)
    segmenter = None
    if args.method != 'ground_truth':
        segmenter = segmenter_of(args)
    folder = args.flights or args.out / 'flights'
    folder.mkdir(parents=True, exist_ok=True)
    start = time.monotonic()
    result = run_flight_set(
        segmenter,
        setting,
        folder,
        pairs=args.pairs,
        seed=args.seed,
        progress=lambda text: print(text, file=sys.stderr, flush=True),
    )
    for warning in result.warnings:
        print(f'warning: {warning}', file=sys.stderr)
    run = {**machine(), 'minutes': f'{(time.monotonic() - start) / 60:.1f}'}
    written = write_flight_set_report(result, args.out, run)
    print(written[1].read_text(), end='')
    return 0
