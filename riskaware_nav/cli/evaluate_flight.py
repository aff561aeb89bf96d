"""``riskaware-nav evaluate-flight``: fused-map accuracy, coverage and surprise of a flight bag."""

from __future__ import annotations

import argparse
from pathlib import Path

from riskaware_nav.cli.evaluate import add_model_arguments
from riskaware_nav.evaluation import METHODS, Setting
from riskaware_nav.maps.fusion import FUSION_RULES
from riskaware_nav.perception.loading import load_segmenter


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Add the ``evaluate-flight`` options."""
    parser.add_argument('bag', type=Path, help='flight bag (riskaware-nav synth-flight)')
    parser.add_argument(
        '--out',
        type=Path,
        required=True,
        help='output folder for report.json, report.md, paths.csv and plots',
    )
    parser.add_argument('--method', choices=METHODS, default='dropout')
    parser.add_argument('--risk-weight', type=float, default=8.0, metavar='λ')
    parser.add_argument('--samples', type=int, default=5, metavar='T', help='dropout passes')
    parser.add_argument('--bootstraps', type=int, default=5, metavar='K', help='members')
    parser.add_argument('--rules', nargs='+', choices=FUSION_RULES, default=list(FUSION_RULES))
    parser.add_argument('--pairs', type=int, default=20, help='long start/goal pairs')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--max-range', type=float, default=200.0, help='projection range, m')
    add_model_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Evaluate, write the report files and print report.md."""
    from riskaware_nav.evaluation import evaluate_flight
    from riskaware_nav.report import write_flight_report

    uses = {'dropout': (1, 0), 'bootstrap': (0, 1), 'combined': (1, 1)}.get(args.method, (0, 0))
    weight = 0.0 if args.method in ('ground_truth', 'deterministic') else args.risk_weight
    setting = Setting(args.method, weight, args.samples * uses[0], args.bootstraps * uses[1])
    segmenter = None
    if args.method != 'ground_truth':
        segmenter = load_segmenter(args.checkpoints, args.device)
    evaluation = evaluate_flight(
        args.bag,
        segmenter,
        setting,
        rules=args.rules,
        pairs=args.pairs,
        seed=args.seed,
        max_range=args.max_range,
    )
    written = write_flight_report(evaluation, args.out)
    print(written[1].read_text(), end='')
    return 0
