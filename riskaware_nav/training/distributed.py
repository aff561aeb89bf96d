"""Several devices or hosts through ``torch.distributed``, launched by ``torchrun``.

``torchrun --standalone --nproc_per_node N -m riskaware_nav train ...`` starts N processes and
sets ``RANK``, ``WORLD_SIZE`` and ``LOCAL_RANK`` (several hosts: ``--nnodes`` and a rendezvous
endpoint instead of ``--standalone``). A plain run then trains one model with
``DistributedDataParallel`` over a process group (NCCL on GPUs, gloo on CPUs); ``--bootstrap K``
needs no communication: member k trains on rank k mod N alone.
"""

from __future__ import annotations

import os
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any, NamedTuple

import torch
import torch.distributed as dist

if TYPE_CHECKING:
    from collections.abc import Iterator

    from torch import nn

__all__ = [
    'SINGLE_PROCESS',
    'Ranks',
    'all_sum',
    'average_buffers',
    'broadcast',
    'process_group',
    'ranks_from_env',
]


class Ranks(NamedTuple):
    """This process's place among the processes of a run (torchrun's environment variables)."""

    rank: int
    world_size: int
    local_rank: int

    @property
    def is_main(self) -> bool:
        """Whether this is rank 0, the one that writes checkpoints and logs."""
        return self.rank == 0


SINGLE_PROCESS = Ranks(0, 1, 0)
"""A run of one process."""


def ranks_from_env() -> Ranks:
    """The ranks torchrun set (``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK``); one process if unset."""
    env = os.environ
    return Ranks(
        int(env.get('RANK', 0)), int(env.get('WORLD_SIZE', 1)), int(env.get('LOCAL_RANK', 0))
    )


@contextmanager
def process_group(ranks: Ranks, device: torch.device) -> Iterator[None]:
    """Join the run's process group for the duration (NCCL on CUDA, else gloo); none for one."""
    if ranks.world_size == 1:
        yield
        return
    if device.type == 'cuda':
        torch.cuda.set_device(device)
        dist.init_process_group('nccl', device_id=device)
    else:
        dist.init_process_group('gloo')
    try:
        yield
    finally:
        dist.destroy_process_group()


def broadcast(value: Any, ranks: Ranks) -> Any:
    """Rank 0's ``value`` on every rank (any picklable object; tensors travel on the CPU)."""
    if ranks.world_size == 1:
        return value
    box = [value if ranks.is_main else None]
    dist.broadcast_object_list(box, src=0)
    return box[0]


def all_sum(tensor: torch.Tensor, ranks: Ranks) -> torch.Tensor:
    """The elementwise sum of ``tensor`` over all ranks (in place)."""
    if ranks.world_size > 1:
        dist.all_reduce(tensor, op=dist.ReduceOp.SUM)
    return tensor


@torch.no_grad()
def average_buffers(module: nn.Module, ranks: Ranks) -> None:
    """Replace ``module``'s float buffers (BatchNorm running statistics) by their rank average.

    DistributedDataParallel keeps the parameters equal; each rank's last forward pass updates
    its own running statistics, so without this the ranks would validate different models.
    """
    if ranks.world_size == 1:
        return
    for buffer in module.buffers():
        if buffer.is_floating_point():
            all_sum(buffer, ranks).div_(ranks.world_size)
