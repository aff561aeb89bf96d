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

from riskaware_nav.cli import image_size
from riskaware_nav.perception.checkpoint import bootstrap_checkpoint
from riskaware_nav.perception.model import ARCHITECTURES
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES
from riskaware_nav.training.dataset import SPLITS, dataset_split
from riskaware_nav.training.distributed import broadcast, process_group, ranks_from_env
from riskaware_nav.training.loop import (
    PRECISIONS,
    TrainConfig,
    bootstrap_ids,
    resolve_device,
    state_path,
    train,
)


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
    parser.add_argument('--width', type=float, default=1.0, help='channel multiplier (1 = VGG16)')
    parser.add_argument(
        '--encoder-weights',
        type=Path,
        default=None,
        metavar='FILE',
        help='start the encoder from a torchvision vgg16 or vgg16_bn state-dict file (width 1)',
    )
    parser.add_argument(
        '--dropout', type=float, default=None, help='dropout of a bayesian_segnet (default 0.5)'
    )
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
    parser.add_argument('--epochs', type=int, default=30)
    parser.add_argument(
        '--batch-size', type=int, default=4, help='images per step on each device (default 4)'
    )
    parser.add_argument(
        '--lr', type=float, default=2e-3, help='AdamW learning rate, cosine-annealed'
    )
    parser.add_argument('--weight-decay', type=float, default=1e-4)
    parser.add_argument(
        '--balance-power',
        type=float,
        default=1.0,
        help='exponent of the median-frequency class weights (1 = SegNet, 0 = unweighted)',
    )
    parser.add_argument(
        '--max-class-weight',
        type=float,
        default=10.0,
        help='clip of the median-frequency class weights',
    )
    parser.add_argument(
        '--split',
        choices=SPLITS,
        default='dataset',
        help='dataset: trn.txt/val.txt; paper: 1963/653/653 of all ids',
    )
    parser.add_argument(
        '--bootstrap',
        type=int,
        default=0,
        metavar='K',
        help='train K bootstrap members on resamples of the training ids',
    )
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument(
        '--device', default='auto', help='auto (CUDA when present), cpu, cuda, cuda:1, ...'
    )
    parser.add_argument(
        '--precision',
        choices=PRECISIONS,
        default='auto',
        help='mixed precision; auto: bf16 (else fp16) on GPUs, fp32 on CPUs',
    )
    parser.add_argument(
        '--workers',
        type=int,
        default=None,
        help='DataLoader processes that decode and augment (default: 0 on CPUs, up to 8 a GPU)',
    )
    parser.add_argument(
        '--threads',
        type=int,
        default=None,
        help='CPU threads for torch (1 is fastest on a busy CPU)',
    )
    parser.add_argument(
        '--resume', action='store_true', help='continue interrupted runs from their last epoch'
    )
    parser.add_argument('--quiet', action='store_true', help='no progress bars')


def run(args: argparse.Namespace) -> int:
    """Train the model(s) and print the validation figures of each best checkpoint."""
    fields = {f.name for f in dataclasses.fields(TrainConfig)}
    config = TrainConfig(**{k: v for k, v in vars(args).items() if k in fields})
    if config.threads:
        torch.set_num_threads(config.threads)
    ranks = ranks_from_env()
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
    device = resolve_device(config.device, ranks.local_rank)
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
