"""``riskaware-nav train``: train a Bayesian SegNet, or K bootstrap SegNets.

Under ``torchrun --nproc_per_node N -m riskaware_nav train ...`` a plain run trains one model
data-parallel on N processes; ``--bootstrap K`` trains member k on rank k mod N.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any

import torch

from riskaware_nav.cli import SEED, add_option, image_size
from riskaware_nav.nodes.parameter_spec import Spec
from riskaware_nav.nodes.tables import MAX_NUM_BOOTSTRAPS, SEGMENTATION_PARAMETERS
from riskaware_nav.perception.checkpoint import bootstrap_checkpoint
from riskaware_nav.perception.model import ARCHITECTURES
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES
from riskaware_nav.training.dataset import SPLITS, dataset_split
from riskaware_nav.training.distributed import broadcast, process_group, ranks_from_env
from riskaware_nav.training.encoder_weights import check_encoder_file
from riskaware_nav.training.loop import (
    PRECISIONS,
    TrainConfig,
    bootstrap_ids,
    resolve_device,
    state_path,
    train,
)

OPTIONS = {
    spec.name: spec
    for spec in (
        Spec('width', 'float', 1.0, 'channel multiplier (1 = VGG16)', low=1 / 64, high=4.0),
        Spec(
            'dropout',
            'float',
            None,
            'dropout of a bayesian_segnet (none: 0.5)',
            low=0.0,
            high=0.95,
        ),
        Spec('epochs', 'int', 30, 'training epochs', low=1, high=100_000),
        Spec('batch_size', 'int', 4, 'images per step on each device', low=1, high=4096),
        Spec('lr', 'float', 2e-3, 'AdamW learning rate, cosine-annealed', low=0.0, high=10.0),
        Spec('weight_decay', 'float', 1e-4, 'AdamW weight decay', low=0.0, high=10.0),
        Spec(
            'balance_power',
            'float',
            1.0,
            'exponent of the median-frequency class weights (1 = SegNet, 0 = unweighted)',
            low=0.0,
            high=10.0,
        ),
        Spec(
            'max_class_weight',
            'float',
            10.0,
            'clip of the median-frequency class weights',
            low=1e-3,
            high=1e6,
        ),
        Spec(
            'bootstrap',
            'int',
            0,
            'K: train K bootstrap members on resamples of the training ids (0: one model)',
            low=0,
            high=MAX_NUM_BOOTSTRAPS,
        ),
        SEED._replace(description='seed of the initialisation, split and resamples'),
        next(s for s in SEGMENTATION_PARAMETERS if s.name == 'device')._replace(
            description='torch device (auto: CUDA when present)'
        ),
        Spec(
            'workers',
            'int',
            None,
            'DataLoader processes that decode and augment (none: 0 on CPUs, up to 8 a GPU)',
            low=0,
            high=256,
        ),
        Spec(
            'threads',
            'int',
            None,
            'CPU threads for torch (1 is fastest on a busy CPU)',
            low=1,
            high=1024,
        ),
    )
}
"""The numeric options and the device, with their allowed values."""


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``riskaware-nav train``."""
    parser.add_argument(
        '--data', type=Path, required=True, help='Aeroscapes-layout data set folder'
    )
    parser.add_argument(
        '--out',
        type=Path,
        required=True,
        help='checkpoint to write; with --bootstrap a folder for bootstrap_<k>.pt',
    )
    parser.add_argument(
        '--model', dest='arch', choices=sorted(ARCHITECTURES), default='bayesian_segnet'
    )
    add_option(parser, OPTIONS['width'])
    parser.add_argument(
        '--encoder-weights',
        type=Path,
        default=None,
        metavar='FILE',
        help='start the encoder from a torchvision vgg16 or vgg16_bn state-dict file (width 1)',
    )
    add_option(parser, OPTIONS['dropout'])
    parser.add_argument(
        '--input-size',
        type=image_size,
        default=(360, 480),
        help='model input HxW (default 360x480)',
    )
    parser.add_argument(
        '--crop',
        type=image_size,
        default=None,
        help='train on random crops HxW of the input (default: whole input)',
    )
    for name in ('epochs', 'batch_size', 'lr', 'weight_decay', 'balance_power'):
        add_option(parser, OPTIONS[name])
    add_option(parser, OPTIONS['max_class_weight'])
    parser.add_argument(
        '--split',
        choices=SPLITS,
        default='dataset',
        help='dataset: trn.txt/val.txt; paper: 1963/653/653 of all ids',
    )
    add_option(parser, OPTIONS['bootstrap'])
    add_option(parser, OPTIONS['seed'])
    add_option(parser, OPTIONS['device'])
    parser.add_argument(
        '--precision',
        choices=PRECISIONS,
        default='auto',
        help='mixed precision; auto: bf16 (else fp16) on GPUs, fp32 on CPUs',
    )
    add_option(parser, OPTIONS['workers'])
    add_option(parser, OPTIONS['threads'])
    parser.add_argument(
        '--resume', action='store_true', help='continue interrupted runs from their last epoch'
    )
    parser.add_argument('--quiet', action='store_true', help='no progress bars')


def run(args: argparse.Namespace) -> int:
    """Train the model(s) and print the validation figures of each best checkpoint."""
    fields = {f.name for f in dataclasses.fields(TrainConfig)}
    config = TrainConfig(**{k: v for k, v in vars(args).items() if k in fields})
    ranks = ranks_from_env()
    device = resolve_device(config.device, ranks.local_rank)  # refused before any work
    if config.encoder_weights is not None:
        check_encoder_file(config.encoder_weights)
    if config.threads:
        torch.set_num_threads(config.threads)
    split = dataset_split(config.data, config.split, config.seed)
    progress = not args.quiet and sys.stderr.isatty()
    if config.bootstrap:  # member k on rank k mod N, each alone: no process group needed
        config.out.mkdir(parents=True, exist_ok=True)
        for k in range(ranks.rank, config.bootstrap, ranks.world_size):
            out = config.out / bootstrap_checkpoint(k)
            if args.resume and out.is_file() and not state_path(out).is_file():
                print(f'{out}: already trained, skipped')
                continue
            ids = bootstrap_ids(split.train, k, config.seed)
            trained = train(
                config, out, ids, split.val, member=k, resume=args.resume, progress=progress
            )
            _report(out, trained.meta.metrics)
        return 0
    with process_group(ranks, device):
        if ranks.is_main:
            config.out.parent.mkdir(parents=True, exist_ok=True)
        done = args.resume and config.out.is_file() and not state_path(config.out).is_file()
        if broadcast(done, ranks):
            if ranks.is_main:
                print(f'{config.out}: already trained, skipped')
            return 0
        trained = train(
            config,
            config.out,
            split.train,
            split.val,
            resume=args.resume,
            progress=progress,
            ranks=ranks,
        )
    if ranks.is_main:
        _report(config.out, trained.meta.metrics)
    return 0


def _report(out: Path, metrics: dict[str, Any]) -> None:
    """Print the validation figures of the checkpoint ``out``."""
    print(
        f'{out}: val pixel accuracy {metrics["val_pixel_accuracy"]:.4f}, '
        f'mean IoU {metrics["val_mean_iou"]:.4f}'
    )
    for name in AEROSCAPES_CLASSES:
        iou = metrics['val_class_iou'][name]
        print(f'  {name:<13}' + ('   absent' if iou is None else f'{iou:9.4f}'))
