"""``riskaware-nav experiments``: the paper's results section on the bundled bags.

By default three in-domain bags (the bundled one and two generated of seeds
:data:`IN_DOMAIN_SEEDS`), the mild-shift and the shifted bag are scored, after λ and α were
chosen on a generated validation bag (seed :data:`~riskaware_nav.evaluation.VALIDATION_SEED`).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from riskaware_nav.cli import add_option
from riskaware_nav.cli.evaluate import add_model_arguments, segmenter_of
from riskaware_nav.cli.evaluate_flight import EVALUATOR
from riskaware_nav.cli.make_bag import aeroscapes_frames
from riskaware_nav.evaluation import (
    BUNDLED_BAGS,
    DEFAULT_PAIRS,
    VALIDATION_FRAMES,
    VALIDATION_SEED,
    EvaluationConfig,
    EvaluationError,
    experiment_settings,
)
from riskaware_nav.io.bags import check_bag, write_bag
from riskaware_nav.report import summary_table
from riskaware_nav.report.experiments import run_experiments
from riskaware_nav.synthesis import write_dataset

IN_DOMAIN_SEEDS = (9001, 9002)
"""The seeds of the generated in-domain bags scored beside the bundled one."""


def _default_bags() -> list[Path]:
    for root in (Path.cwd() / 'bags', Path(__file__).resolve().parents[1] / 'bags'):
        if all((root / name).is_dir() for name in BUNDLED_BAGS):
            return [root / name for name in BUNDLED_BAGS]
    msg = f'the bundled bags ({", ".join(BUNDLED_BAGS)}) are not in ./bags/; give --bags'
    raise EvaluationError(msg)


def in_domain_bag(seed: int, out: Path, frames: int = 20) -> Path:
    """Write the in-domain bag of ``seed`` as the bundled one was made (bags/README.md).

    ``synth --count 2·frames --seed S --val-fraction 0.5``, then its val split as a 180×240
    mcap bag; an existing bag folder is reused.
    """
    bag = out / f'aeroscapes_synth_seed{seed}'
    if not (bag / 'metadata.yaml').is_file():
        with tempfile.TemporaryDirectory() as scenes:
            write_dataset(Path(scenes), 2 * frames, seed=seed, val_fraction=0.5)
            write_bag(
                bag, aeroscapes_frames(Path(scenes), 'val', None, (180, 240)), storage='mcap'
            )
    return bag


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
    parser.add_argument(
        '--in-domain-seeds',
        nargs='*',
        type=int,
        default=list(IN_DOMAIN_SEEDS),
        metavar='SEED',
        help='also generate an in-domain bag of each seed (20 frames, in OUT/bags/), '
        'evaluated after the first bag and pooled with it (sets --in-domain; default '
        f'{" ".join(map(str, IN_DOMAIN_SEEDS))}; none: give the option alone)',
    )
    parser.add_argument(
        '--validation-seed',
        type=int,
        default=VALIDATION_SEED,
        metavar='SEED',
        help=f'the seed of the validation bag ({VALIDATION_FRAMES} frames, in OUT/bags/) '
        f'on which λ and α are chosen; never scored (default {VALIDATION_SEED})',
    )
    add_model_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Run the experiments and print the Table I of each bag."""
    bags = args.bags or _default_bags()
    if args.validation_seed in args.in_domain_seeds:
        msg = f'--validation-seed {args.validation_seed} is an in-domain seed too: it is scored'
        raise EvaluationError(msg)
    for bag in bags:  # the given bags and the weights first: generating takes a while
        check_bag(bag)
    segmenter = segmenter_of(args)
    if args.in_domain_seeds:
        made = [in_domain_bag(seed, args.out / 'bags') for seed in args.in_domain_seeds]
        bags = [bags[0], *made, *bags[1:]]
        args.in_domain = 1 + len(made)
    if not 1 <= args.in_domain <= len(bags):
        msg = f'--in-domain must be in 1..{len(bags)} (the bags), got {args.in_domain}'
        raise EvaluationError(msg)
    validation = in_domain_bag(args.validation_seed, args.out / 'bags', VALIDATION_FRAMES)
    config = EvaluationConfig(
        settings=experiment_settings(segmenter.num_bootstrap_models),
        pairs=args.pairs,
        seed=args.seed,
    )
    evaluations = run_experiments(
        bags, segmenter, args.out, config, in_domain=args.in_domain, validation=validation
    )
    for evaluation in evaluations:
        print(f'{evaluation.bag.name}:')
        print(summary_table(evaluation))
    print(f'report: {args.out / "report.md"}, the answer per domain: {args.out / "report.json"}')
    return 0
