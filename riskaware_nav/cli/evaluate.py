"""``riskaware-nav evaluate``: the surprise factor of a bag, in one process."""

from __future__ import annotations

import argparse
from pathlib import Path

from riskaware_nav.evaluation.loop import (
    CI_UNITS,
    CONTROLS,
    METHODS,
    EvaluationConfig,
    EvaluationError,
    evaluate_bag,
    load_segmenter,
    settings,
)
from riskaware_nav.evaluation.metrics import SURPRISE_DEFINITIONS
from riskaware_nav.io.bags import IMAGE_TOPIC, LABEL_TOPIC, check_bag
from riskaware_nav.perception.uncertainty import MEASURES
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--checkpoints`` and ``--device`` (read by :func:`load_segmenter`)."""
    parser.add_argument(
        '--checkpoints',
        nargs='+',
        type=Path,
        metavar='CKPT',
        help='Bayesian SegNet, then bootstrap members (default: the shipped weights)',
    )
    parser.add_argument('--device', default='auto', help='auto, cpu or cuda[:n]')


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Add the ``evaluate`` options."""
    parser.add_argument('bag', type=Path, help='rosbag2 bag (folder, .db3 or .mcap)')
    parser.add_argument('--out', type=Path, required=True, help='output folder for the report')
    parser.add_argument(
        '--methods',
        nargs='+',
        default=['ground_truth', 'deterministic', 'dropout', 'bootstrap'],
        choices=METHODS,
        metavar='METHOD',
        help=f'from {", ".join(METHODS)}',
    )
    parser.add_argument('--risk-weights', nargs='+', type=float, default=[8.0], metavar='λ')
    parser.add_argument(
        '--samples', nargs='+', type=int, default=[5], metavar='T', help='dropout passes'
    )
    parser.add_argument(
        '--bootstraps', nargs='+', type=int, default=[5], metavar='K', help='bootstrap members'
    )
    parser.add_argument(
        '--measure', default='cost_std', choices=MEASURES, help='uncertainty measure V̂'
    )
    parser.add_argument(
        '--controls',
        nargs='*',
        default=[],
        choices=CONTROLS,
        metavar='CONTROL',
        help=f'controls of each risk-aware setting, from {", ".join(CONTROLS)}',
    )
    parser.add_argument(
        '--surprise',
        default='actual',
        choices=SURPRISE_DEFINITIONS,
        help="actual: |E−A|/A (the paper's), expected: |E−A|/E, log: |log(E/A)|",
    )
    parser.add_argument(
        '--ci-unit',
        default='frame',
        choices=CI_UNITS,
        help='bootstrap resampling unit: frames with their pairs, or single paths',
    )
    parser.add_argument('--pairs', type=int, default=10, help='start/goal pairs per frame')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument(
        '--unlabelled-cost',
        type=float,
        help=f"cost of unlabelled (255) ground-truth pixels (default: {AEROSCAPES_CLASSES[0]}'s)",
    )
    parser.add_argument(
        '--non-traversable',
        nargs='*',
        default=[],
        metavar='CLASS',
        help='class names or indices planned as impassable',
    )
    parser.add_argument('--image-topic', default=IMAGE_TOPIC)
    parser.add_argument('--label-topic', default=LABEL_TOPIC)
    add_model_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Evaluate the bag, write the report and print the summary table."""
    from riskaware_nav.report import summary_table, write_report

    config = EvaluationConfig(
        settings=tuple(
            settings(
                args.methods,
                args.risk_weights,
                args.samples,
                args.bootstraps,
                measure=args.measure,
                controls=args.controls,
            )
        ),
        pairs=args.pairs,
        seed=args.seed,
        unlabelled_cost=args.unlabelled_cost,
        non_traversable=tuple(_class_index(name) for name in args.non_traversable),
        image_topic=args.image_topic,
        label_topic=args.label_topic,
        surprise=args.surprise,
        ci_unit=args.ci_unit,
    )
    check_bag(args.bag, image_topic=args.image_topic, label_topic=args.label_topic)
    segmenter = None
    if any(s.method != 'ground_truth' for s in config.settings):
        segmenter = load_segmenter(args.checkpoints, args.device)
    evaluation = evaluate_bag(args.bag, segmenter, config)
    written = write_report(evaluation, args.out)
    print(summary_table(evaluation))
    print(f'report: {", ".join(str(p) for p in written)}')
    return 0


def _class_index(name: str) -> int:
    if name.isdigit() and int(name) < len(AEROSCAPES_CLASSES):
        return int(name)
    lowered = [c.lower() for c in AEROSCAPES_CLASSES]
    if name.lower() in lowered:
        return lowered.index(name.lower())
    msg = f'unknown class {name!r} (choose from {", ".join(AEROSCAPES_CLASSES)} or 0..11)'
    raise EvaluationError(msg)
