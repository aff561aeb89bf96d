"""``riskaware-nav evaluate-flight``: fused-map accuracy, coverage and surprise of a flight bag."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from riskaware_nav.cli import add_option
from riskaware_nav.cli.evaluate import SEGMENTATION, add_model_arguments, segmenter_of
from riskaware_nav.evaluation import METHODS, Setting
from riskaware_nav.evaluation.flight import PLANNING_MEASURES
from riskaware_nav.maps.fusion import FUSION_RULES
from riskaware_nav.nodes.mapping_table import MAPPING_PARAMETERS
from riskaware_nav.nodes.tables import EVALUATOR_PARAMETERS

EVALUATOR = {spec.name: spec for spec in EVALUATOR_PARAMETERS}
MAPPING = {spec.name: spec for spec in MAPPING_PARAMETERS}


def _cells(text: str) -> float:
    """Parse a distance in cells: a finite number >= 0."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):
        msg = f'a distance must be a finite number of cells >= 0, got {text!r}'
        raise argparse.ArgumentTypeError(msg)
    return value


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
    add_option(parser, SEGMENTATION['risk_weight'], '--risk-weight')
    add_option(parser, SEGMENTATION['num_samples'], '--samples')
    add_option(parser, SEGMENTATION['num_bootstraps'], '--bootstraps')
    parser.add_argument('--rules', nargs='+', choices=FUSION_RULES, default=list(FUSION_RULES))
    add_option(
        parser, EVALUATOR['pairs']._replace(default=20, description='long start/goal pairs')
    )
    add_option(parser, EVALUATOR['seed'])
    add_option(parser, MAPPING['max_range']._replace(default=200.0), '--max-range')
    add_option(parser, MAPPING['view_weight'], '--view-weight')
    parser.add_argument(
        '--min-distance',
        type=_cells,
        default=None,
        help="least start-goal distance, cells (default: the longest frame footprint's diagonal)",
    )
    parser.add_argument(
        '--measure',
        choices=PLANNING_MEASURES,
        default='class_cost',
        help='log_probability: plan on C = L + λ·V̂ or on C = E_post[L] + λ·V̂',
    )
    add_model_arguments(parser)


def setting_of(args: argparse.Namespace, risk_weight: float) -> Setting:
    """The segmentation setting of ``--method``, ``--samples``, ``--bootstraps`` at λ."""
    uses = {'dropout': (1, 0), 'bootstrap': (0, 1), 'combined': (1, 1)}.get(args.method, (0, 0))
    weight = 0.0 if args.method in ('ground_truth', 'deterministic') else risk_weight
    return Setting(args.method, weight, args.samples * uses[0], args.bootstraps * uses[1])


def run(args: argparse.Namespace) -> int:
    """Evaluate, write the report files and print report.md (a warning for missing pairs)."""
    from riskaware_nav.evaluation import evaluate_flight
    from riskaware_nav.report import write_flight_report

    setting = setting_of(args, args.risk_weight)
    segmenter = None
    if args.method != 'ground_truth':
        segmenter = segmenter_of(args)
    evaluation = evaluate_flight(
        args.bag,
        segmenter,
        setting,
        rules=args.rules,
        pairs=args.pairs,
        seed=args.seed,
        max_range=args.max_range,
        view_weight=args.view_weight,
        min_distance=args.min_distance,
        measure=args.measure,
    )
    if evaluation.pairs < args.pairs:
        print(
            f'warning: only {evaluation.pairs} of {args.pairs} pairs are '
            f'{evaluation.min_distance:.0f} cells apart on the covered ground',
            file=sys.stderr,
        )
    written = write_flight_report(evaluation, args.out)
    print(written[1].read_text(), end='')
    return 0
