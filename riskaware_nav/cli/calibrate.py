"""``riskaware-nav calibrate``: fit each checkpoint's temperature on validation frames.

One temperature per model file, fitted on the validation ids of a data set (the split
``train`` validates on: ``--split``, ``--seed``) and written into the checkpoint's metadata,
which the segmenter applies. Prints each model's T and its validation NLL and ECE before and
after; with ``--out``, the ECE of each method (deterministic, dropout, bootstrap) before and
after, as JSON and a reliability diagram.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

from riskaware_nav.cli import CliError, add_option
from riskaware_nav.cli.evaluate import SEGMENTATION
from riskaware_nav.perception import DROPOUT_CHECKPOINT, Segmenter, default_weights_dir
from riskaware_nav.perception.checkpoint import shipped_bootstrap_checkpoints
from riskaware_nav.report import reliability_figure
from riskaware_nav.training import (
    SPLITS,
    calibrate_checkpoint,
    dataset_split,
    method_calibration,
)

if TYPE_CHECKING:
    from riskaware_nav.evaluation import Calibration

METHODS = (('deterministic', 1, 1), ('dropout', 5, 1), ('bootstrap', 1, 5))
"""The methods whose reliability ``--out`` measures: (method, T, K)."""


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Add the ``calibrate`` options."""
    parser.add_argument(
        '--data', type=Path, required=True, help='Aeroscapes-layout data set folder'
    )
    parser.add_argument(
        '--split',
        choices=SPLITS,
        default='dataset',
        help="the validation ids: dataset's val.txt, or paper: those of train --split paper",
    )
    parser.add_argument('--seed', type=int, default=0, help='seed of --split paper and pixels')
    parser.add_argument(
        '--checkpoints',
        nargs='+',
        type=Path,
        metavar='CKPT',
        help='Bayesian SegNet, then bootstrap members (default: the shipped weights)',
    )
    parser.add_argument(
        '--pixels', type=int, default=2000, help='labelled pixels drawn per frame (default 2000)'
    )
    parser.add_argument('--limit', type=int, help='use only the first LIMIT validation ids')
    parser.add_argument(
        '--out', type=Path, help='folder for the per-method ECE (JSON) and reliability diagrams'
    )
    parser.add_argument(
        '--dry-run', action='store_true', help='fit and print, but write no checkpoint'
    )
    add_option(parser, SEGMENTATION['device'])


def run(args: argparse.Namespace) -> int:
    """Fit and store the temperatures; print them with the validation figures."""
    if args.pixels < 1 or (args.limit is not None and args.limit < 1):
        msg = f'--pixels and --limit must be >= 1, got {args.pixels} and {args.limit}'
        raise CliError(msg)
    paths = args.checkpoints or [
        default_weights_dir() / DROPOUT_CHECKPOINT,
        *shipped_bootstrap_checkpoints(),
    ]
    ids = dataset_split(args.data, args.split, args.seed).val[: args.limit]
    if not ids:
        msg = f'{args.data} has no validation ids (--split {args.split})'
        raise CliError(msg)
    for path in paths:
        r = calibrate_checkpoint(
            path,
            args.data,
            ids,
            pixels_per_image=args.pixels,
            seed=args.seed,
            write=not args.dry_run,
        )
        print(
            f'{path.name}: temperature {r.temperature:.4f} ({r.pixels} pixels of {len(ids)} '
            f'frames); NLL {r.nll_before:.4f} -> {r.nll_after:.4f}, '
            f'ECE {r.ece_before:.4f} -> {r.ece_after:.4f}'
        )
    if args.out is not None and not args.dry_run:
        before = _methods(paths, args, ids, calibrated=False)
        after = _methods(paths, args, ids, calibrated=True)
        args.out.mkdir(parents=True, exist_ok=True)
        table = {
            name: {'ece_before': before[name].ece, 'ece_after': after[name].ece} for name in before
        }
        (args.out / 'calibration.json').write_text(json.dumps(table, indent=2) + '\n')
        for name, curves in (('before', before), ('after', after)):
            figure = reliability_figure(curves, f'Validation reliability, {name} scaling')
            figure.savefig(args.out / f'reliability_{name}.png', dpi=120)
        for name, row in table.items():
            print(f'{name}: ECE {row["ece_before"]:.4f} -> {row["ece_after"]:.4f}')
    return 0


def _methods(
    paths: list[Path], args: argparse.Namespace, ids: tuple[str, ...], *, calibrated: bool
) -> dict[str, Calibration]:
    segmenter = Segmenter.from_checkpoints(
        paths[0], paths[1:], device=args.device, calibrated=calibrated
    )
    methods = [m for m in METHODS if m[0] != 'bootstrap' or segmenter.num_bootstrap_models >= 5]
    return method_calibration(segmenter, args.data, ids, methods)
