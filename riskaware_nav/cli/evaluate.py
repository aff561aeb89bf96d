"""``riskaware-nav evaluate``: the surprise factor of a bag, in one process.

The evaluation's options are evaluator_node's parameters (one table,
:data:`~riskaware_nav.nodes.tables.EVALUATOR_PARAMETERS`), with dashes for underscores, the same
defaults and the same one-line refusal of a value outside the table.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from riskaware_nav.cli import add_option
from riskaware_nav.evaluation import CONFIG_PARAMETERS, EvaluationConfig, evaluate_bag
from riskaware_nav.io.bags import check_bag
from riskaware_nav.nodes.parameter_spec import ParameterError, check
from riskaware_nav.nodes.tables import EVALUATOR_PARAMETERS, SEGMENTATION_PARAMETERS
from riskaware_nav.perception.loading import load_segmenter
from riskaware_nav.perception.sampler import Segmenter
from riskaware_nav.report import summary_table, write_report
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES

OPTIONS = tuple(spec for spec in EVALUATOR_PARAMETERS if spec.name in CONFIG_PARAMETERS)
"""The table's parameters that are options of ``evaluate``."""
SEGMENTATION = {spec.name: spec for spec in SEGMENTATION_PARAMETERS}


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--checkpoints``, ``--device``, ``--uncalibrated`` (read by :func:`segmenter_of`)."""
    parser.add_argument(
        '--checkpoints',
        nargs='+',
        type=Path,
        metavar='CKPT',
        help='Bayesian SegNet, then bootstrap members (default: the shipped weights)',
    )
    add_option(parser, SEGMENTATION['device'])
    parser.add_argument(
        '--uncalibrated',
        action='store_true',
        help="ignore the models' fitted temperatures (softmax of the raw logits, T = 1)",
    )


def segmenter_of(args: argparse.Namespace) -> Segmenter:
    """The segmenter the options of :func:`add_model_arguments` name."""
    return load_segmenter(args.checkpoints, args.device, calibrated=not args.uncalibrated)


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Add the ``evaluate`` options."""
    parser.add_argument('bag', type=Path, help='rosbag2 bag (folder, .db3 or .mcap)')
    parser.add_argument('--out', type=Path, required=True, help='output folder for the report')
    for spec in OPTIONS:  # non_traversable is checked once its names are resolved (config_of)
        named = spec.name == 'non_traversable'
        classes = f' (any case), or class indices 0..{len(AEROSCAPES_CLASSES) - 1}'
        add_option(parser, spec, checked=not named, allowed=classes if named else '')
    add_model_arguments(parser)


def config_of(args: argparse.Namespace) -> EvaluationConfig:
    """The evaluation config of the options, each checked against its parameter's table.

    Raises:
        ParameterError: a value the table refuses (one line naming the option and its range).
    """
    values = {spec.name: getattr(args, spec.name) for spec in OPTIONS}
    values['non_traversable'] = [_class_name(name) for name in values['non_traversable']]
    for spec in OPTIONS:
        if (reason := check(spec, values[spec.name])) is not None:
            raise ParameterError(f'--{reason.replace(spec.name, spec.name.replace("_", "-"), 1)}')
    return EvaluationConfig.from_parameters(values)


def run(args: argparse.Namespace) -> int:
    """Evaluate the bag, write the report and print the summary table."""
    config = config_of(args)
    check_bag(args.bag, image_topic=config.image_topic, label_topic=config.label_topic)
    segmenter = None
    if any(s.method != 'ground_truth' for s in config.settings):
        segmenter = segmenter_of(args)
    evaluation = evaluate_bag(args.bag, segmenter, config)
    written = write_report(evaluation, args.out)
    print(summary_table(evaluation))
    print(f'report: {", ".join(str(p) for p in written)}')
    return 0


def _class_name(name: str) -> str:
    """A class given by name (any case) or index as its table name; unknown ones unchanged."""
    if name.isdigit() and int(name) < len(AEROSCAPES_CLASSES):
        return AEROSCAPES_CLASSES[int(name)]
    lowered = [c.lower() for c in AEROSCAPES_CLASSES]
    return AEROSCAPES_CLASSES[lowered.index(name.lower())] if name.lower() in lowered else name
