"""Train one tiny model under torchrun and save this rank's final weights (test_distributed).

Usage: torchrun --standalone --nproc_per_node N test/tools/ddp_train.py DATA OUT
"""

from __future__ import annotations

import sys
from pathlib import Path

import torch

from riskaware_nav.data import dataset_split
from riskaware_nav.distributed import process_group, ranks_from_env
from riskaware_nav.training import TrainConfig, train


def main(data: Path, out: Path) -> None:
    """Train data-parallel over the ranks; write ``rank<R>.pt`` beside ``out``."""
    ranks = ranks_from_env()
    config = TrainConfig(
        data=data,
        out=out,
        arch='bayesian_segnet',
        width=1 / 32,
        input_size=(32, 48),
        epochs=2,
        batch_size=2,
        lr=1e-2,
        device='cpu',
        workers=1,
    )
    split = dataset_split(data)
    with process_group(ranks, torch.device('cpu')):
        trained = train(config, out, split.train, split.val, progress=False, ranks=ranks)
    torch.save(trained.model.state_dict(), out.with_name(f'rank{ranks.rank}.pt'))


if __name__ == '__main__':
    main(Path(sys.argv[1]), Path(sys.argv[2]))
