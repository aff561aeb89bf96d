"""Training throughput: images/s per device at widths 1/8 and 1, on 1 and 2 ranks.

Each configuration runs the training's own step (``training.prepare_run`` + ``train_epoch``:
autocast, GradScaler, channels_last on CUDA, DistributedDataParallel over several ranks) on
random N×3×H×W batches in processes joined by ``torch.distributed`` (gloo on CPUs, NCCL on GPUs),
exactly as ``torchrun`` would start them. Data loading is not timed (in training it runs in the
DataLoader's worker processes). A CPU "device" is one process with ``--threads`` threads; on CUDA,
rank r uses GPU r. Prints images/s per device and the ratios to 1 rank of the same width,
measured in one run.

Run: scripts/with_env.sh python bench/bench_training.py [--device cuda] [--input-size 128x160]
     [--batch-size 2] [--steps 3] [--widths 0.125 1] [--ranks 1 2]
"""

from __future__ import annotations

import argparse
import os
import socket
import time
from pathlib import Path

import torch
import torch.multiprocessing as mp

from riskaware_nav.cli import image_size
from riskaware_nav.perception.checkpoint import ModelMeta
from riskaware_nav.semantics.classes import NUM_CLASSES
from riskaware_nav.training.distributed import process_group, ranks_from_env
from riskaware_nav.training.loop import TrainConfig, prepare_run, resolve_device, train_epoch


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return int(s.getsockname()[1])


def _rank(rank: int, world: int, port: int, args: argparse.Namespace, width: float, queue) -> None:
    os.environ.update(
        MASTER_ADDR='127.0.0.1',
        MASTER_PORT=str(port),
        RANK=str(rank),
        WORLD_SIZE=str(world),
        LOCAL_RANK=str(rank),
        LOCAL_WORLD_SIZE=str(world),
    )
    torch.set_num_threads(args.threads)
    ranks = ranks_from_env()
    device = resolve_device(args.device, ranks.local_rank)
    config = TrainConfig(
        data=Path('.'),
        out=Path('.'),
        arch='segnet',
        width=width,
        input_size=args.input_size,
        batch_size=args.batch_size,
        precision=args.precision,
        device=args.device,
    )
    meta = ModelMeta(arch='segnet', width=width, input_size=args.input_size)
    h, w = args.input_size
    generator = torch.Generator().manual_seed(rank)
    batch = (
        torch.randn(args.batch_size, 3, h, w, generator=generator),
        torch.randint(0, NUM_CLASSES, (args.batch_size, h, w), generator=generator),
    )
    if device.type == 'cuda':  # as the DataLoader's pinned batches
        batch = (batch[0].pin_memory(), batch[1].pin_memory())
    weights = torch.ones(NUM_CLASSES, device=device)
    with process_group(ranks, device):
        run = prepare_run(config, meta, device=device, ranks=ranks, seed=0)
        train_epoch(run, [batch] * args.warmup, weights)
        if device.type == 'cuda':
            torch.cuda.synchronize(device)
        start = time.perf_counter()
        train_epoch(run, [batch] * args.steps, weights)  # ends with an all-reduce: in step
        if device.type == 'cuda':
            torch.cuda.synchronize(device)
        seconds = time.perf_counter() - start
    queue.put((rank, args.steps * args.batch_size / seconds))


def _measure(args: argparse.Namespace, width: float, world: int) -> list[float]:
    """Images/s of each rank of one configuration."""
    context = mp.get_context('spawn')
    queue = context.SimpleQueue()
    mp.start_processes(
        _rank,
        args=(world, _free_port(), args, width, queue),
        nprocs=world,
        join=True,
        start_method='spawn',
    )
    results = dict(queue.get() for _ in range(world))
    return [results[r] for r in range(world)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--device', default='cpu', help='cpu or cuda')
    parser.add_argument('--input-size', type=image_size, default=(128, 160))
    parser.add_argument('--batch-size', type=int, default=2, help='images per step per device')
    parser.add_argument('--steps', type=int, default=3, help='timed steps')
    parser.add_argument('--warmup', type=int, default=1, help='untimed steps first')
    parser.add_argument('--widths', type=float, nargs='+', default=[0.125, 1.0])
    parser.add_argument('--ranks', type=int, nargs='+', default=[1, 2])
    parser.add_argument('--precision', default='auto', help='auto, fp32, bf16 or fp16')
    parser.add_argument('--threads', type=int, default=1, help='torch threads per CPU rank')
    args = parser.parse_args()
    if args.device.startswith('cuda') and max(args.ranks) > torch.cuda.device_count():
        parser.error(
            f'{max(args.ranks)} ranks need as many GPUs, found {torch.cuda.device_count()}'
        )
    h, w = args.input_size
    print(
        f'device {args.device}, input {h}x{w}, batch {args.batch_size} per device, '
        f'{args.steps} timed steps after {args.warmup}, precision {args.precision}, '
        f'torch {torch.__version__}, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}'
    )
    print(f'{"width":>6} {"ranks":>5} {"img/s per device":>17} {"÷ 1 rank":>9} {"total ÷ 1":>10}')
    for width in args.widths:
        single = None
        for world in args.ranks:
            rates = _measure(args, width, world)
            per_device = sum(rates) / len(rates)
            single = single or (per_device if world == 1 else None)
            ratio = f'{per_device / single:9.2f}' if single else f'{"–":>9}'
            total = f'{sum(rates) / single:10.2f}' if single else f'{"–":>10}'
            print(f'{width:6g} {world:5d} {per_device:17.2f} {ratio} {total}', flush=True)
    print(f'load at the end {os.getloadavg()[0]:.2f}')


if __name__ == '__main__':
    main()
