"""Train one tiny model under torchrun and save this rank's final weights (test_distributed).

Usage: torchrun --standalone --nproc_per_node N test/tools/ddp_train.py DATA OUT
       [--arch A] [--epochs E] [--resume]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from riskaware_nav.training.dataset import dataset_split
from riskaware_nav.training.distributed import process_group, ranks_from_env
from riskaware_nav.training.loop import TrainConfig, train


def main() -> None:
    """Train data-parallel over the ranks; write ``rank<R>.pt`` beside ``out``."""
    parser = argparse.ArgumentParser()
    parser.add_argument('data', type=Path)
    parser.add_argument('out', type=Path)
    parser.add_argument('--arch', default='bayesian_segnet')
    parser.add_argument('--epochs', type=int, default=2)
    parser.add_argument('--resume', action='store_true')
    args = parser.parse_args()
    data, out = args.data, args.out
    ranks = ranks_from_env()
    config = TrainConfig(
        data=data,
        out=out,
        arch=args.arch,
        width=1 / 32,
        input_size=(32, 48),
        epochs=args.epochs,
        batch_size=2,
        lr=1e-2,
        device='cpu',
        workers=1,
    )
    split = dataset_split(data)
    with process_group(ranks, torch.device('cpu')):
        trained = train(
            config,
            out,
            split.train,
            split.val,
            resume=args.resume,
            progress=False,
            ranks=ranks,
        )
    torch.save(trained.model.state_dict(), out.with_name(f'rank{ranks.rank}.pt'))


if __name__ == '__main__':
    main()
