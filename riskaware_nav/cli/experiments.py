"""``riskaware-nav experiments``: the paper's results section on the bundled bags."""

from __future__ import annotations

import argparse
from pathlib import Path

from riskaware_nav.cli import add_option
from riskaware_nav.cli.evaluate import add_model_arguments
from riskaware_nav.cli.evaluate_flight import EVALUATOR
from riskaware_nav.evaluation import (
    BUNDLED_BAGS,
    DEFAULT_PAIRS,
    EvaluationConfig,
    EvaluationError,
    choose_risk_weights,
    experiment_settings,
)
from riskaware_nav.io.bags import check_bag
from riskaware_nav.perception.loading import load_segmenter
from riskaware_nav.report import summary_table
from riskaware_nav.report.experiments import run_experiments


def _default_bags() -> list[Path]:
    for root in (Path.cwd() / 'bags', Path(__file__).resolve().parents[1] / 'bags'):
        if all((root / name).is_dir() for name in BUNDLED_BAGS):
            return [root / name for name in BUNDLED_BAGS]
    msg = f'the bundled bags ({", ".join(BUNDLED_BAGS)}) are not in ./bags/; give --bags'
    raise EvaluationError(msg)


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Add the ``experiments`` options."""
    parser.add_argument('--out', type=Path, required=True, help='output folder')
    parser.add_argument('--bags', nargs='+', type=Path, help='bags (default: the bundled ones)')
    add_option(parser, EVALUATOR['pairs']._replace(default=DEFAULT_PAIRS))
    add_option(parser, EVALUATOR['seed'])
    parser.add_argument(
        '--in-domain',
        type=int,
        default=1,
        metavar='N',
        help='the first N bags are of one domain: per-bag and pooled rows (default 1)',
    )
    add_model_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Run the experiments and print the Table I of each bag."""
    bags = args.bags or _default_bags()
    if not 1 <= args.in_domain <= len(bags):
        msg = f'--in-domain must be in 1..{len(bags)} (the bags), got {args.in_domain}'
        raise EvaluationError(msg)
    for bag in bags:
        check_bag(bag)
    segmenter = load_segmenter(args.checkpoints, args.device, calibrated=not args.uncalibrated)
    config = EvaluationConfig(
        settings=experiment_settings(segmenter.num_bootstrap_models),
        pairs=args.pairs,
        seed=args.seed,
    )
    evaluations = run_experiments(bags, segmenter, args.out, config, in_domain=args.in_domain)
    for evaluation in evaluations:
        print(f'{evaluation.bag.name}:')
        print(summary_table(evaluation))
    for choice in choose_risk_weights(evaluations[0]):
        print(
            f'λ chosen on the validation frames of {evaluations[0].bag.name} by actual cost: '
            f'{choice.setting.label()}'
        )
    print(f'report: {args.out / "report.md"}')
    return 0
