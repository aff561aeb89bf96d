"""Training of the Bayesian SegNet (dropout) and of bootstrap SegNet ensembles.

Class-weighted cross-entropy with median-frequency balancing (as SegNet), the ignore label
excluded; augmentation by zoom, crop, flip and colour jitter; validation after every epoch,
keeping the checkpoint of the best validation pixel accuracy; resumable from the state saved
after each epoch. ``--bootstrap K`` trains K members, member k on its own resample with
replacement of the training ids (seeded by ``(seed, k)``).

On GPUs: automatic mixed precision (bf16, or fp16 with a gradient scaler), channels_last,
DataLoader worker processes that decode and augment, pinned memory. Under ``torchrun`` one model
trains with ``DistributedDataParallel`` and a ``DistributedSampler`` (:mod:`.distributed`); only
rank 0 writes checkpoints and logs.
"""

from __future__ import annotations

import dataclasses
import math
import os
import shlex
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812
from torch import nn
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, DistributedSampler, Subset
from tqdm import tqdm

from riskaware_nav.perception.checkpoint import (
    ModelMeta,
    load_checkpoint,
    save_checkpoint,
)
from riskaware_nav.perception.model import ARCHITECTURES, SegNet
from riskaware_nav.perception.sampler import SamplerError
from riskaware_nav.perception.sampler import resolve_device as torch_device
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES, IGNORE_LABEL
from riskaware_nav.training.dataset import SPLITS, AeroscapesDataset, DatasetError
from riskaware_nav.training.distributed import (
    SINGLE_PROCESS,
    Ranks,
    all_sum,
    average_buffers,
    broadcast,
    ranks_from_env,
)
from riskaware_nav.training.encoder_weights import load_encoder_weights
from riskaware_nav.training.scores import Evaluation, evaluate

if TYPE_CHECKING:
    from collections.abc import Iterable, Sequence

    from numpy.typing import NDArray

__all__ = [
    'PRECISIONS',
    'Run',
    'TrainConfig',
    'Trained',
    'TrainingError',
    'bootstrap_ids',
    'median_frequency_weights',
    'prepare_run',
    'resolve_device',
    'resolve_precision',
    'state_path',
    'train',
    'train_epoch',
]


PRECISIONS = ('auto', 'fp32', 'bf16', 'fp16')
"""``--precision`` values; ``auto``: bf16 on GPUs that have it, else fp16 on GPUs; fp32 on CPUs."""


class TrainingError(ValueError):
    """Training arguments that cannot work."""


@dataclass(frozen=True)
class TrainConfig:
    """Everything that determines a training run (``riskaware-nav train`` arguments)."""

    data: Path
    out: Path
    arch: str = 'bayesian_segnet'
    width: float = 1.0
    dropout: float | None = None
    input_size: tuple[int, int] = (360, 480)
    crop: tuple[int, int] | None = None
    epochs: int = 30
    batch_size: int = 4
    lr: float = 2e-3
    weight_decay: float = 1e-4
    balance_power: float = 1.0
    max_class_weight: float = 10.0
    split: str = 'dataset'
    bootstrap: int = 0
    seed: int = 0
    device: str = 'auto'
    threads: int | None = None
    encoder_weights: Path | None = None
    precision: str = 'auto'
    workers: int | None = None

    def __post_init__(self) -> None:
        """Reject arguments that cannot work."""
        if self.arch not in ARCHITECTURES:
            raise TrainingError(
                f'unknown model {self.arch!r}; expected one of {sorted(ARCHITECTURES)}'
            )
        if self.epochs < 1 or self.batch_size < 1 or self.bootstrap < 0:
            raise TrainingError('epochs and batch size must be positive, bootstrap K >= 0')
        if self.precision not in PRECISIONS:
            raise TrainingError(
                f'unknown precision {self.precision!r}; expected one of {", ".join(PRECISIONS)}'
            )
        if self.workers is not None and self.workers < 0:
            raise TrainingError(f'workers must be >= 0, got {self.workers}')
        if self.split not in SPLITS:
            raise TrainingError(
                f'unknown split {self.split!r}; expected one of {", ".join(SPLITS)}'
            )

    def command(self) -> str:
        """The ``riskaware-nav train`` command line that reproduces this run."""
        words = ['riskaware-nav', 'train', '--data', str(self.data), '--out', str(self.out)]
        words += ['--model', self.arch, '--width', f'{self.width:g}']
        if self.encoder_weights is not None:
            words += ['--encoder-weights', str(self.encoder_weights)]
        if self.dropout is not None:
            words += ['--dropout', f'{self.dropout:g}']
        words += ['--input-size', f'{self.input_size[0]}x{self.input_size[1]}']
        if self.crop is not None:
            words += ['--crop', f'{self.crop[0]}x{self.crop[1]}']
        words += ['--epochs', str(self.epochs), '--batch-size', str(self.batch_size)]
        words += ['--lr', f'{self.lr:g}', '--weight-decay', f'{self.weight_decay:g}']
        words += ['--balance-power', f'{self.balance_power:g}']
        words += ['--max-class-weight', f'{self.max_class_weight:g}', '--split', self.split]
        if self.bootstrap:
            words += ['--bootstrap', str(self.bootstrap)]
        words += ['--seed', str(self.seed)]
        if self.precision != 'auto':
            words += ['--precision', self.precision]
        return shlex.join(words)


class Trained(NamedTuple):
    """A finished run: the best checkpoint, its metadata, and every epoch's figures.

    ``history`` rows are [epoch, train loss, train pixel accuracy, val pixel accuracy, val mIoU];
    ``model`` is the model after the last epoch (on every rank of a distributed run).
    """

    path: Path
    meta: ModelMeta
    history: list[list[float]]
    model: SegNet


def resolve_device(device: str, local_rank: int = 0) -> torch.device:
    """``auto`` is CUDA when present, else the CPU; ``cuda`` is the local rank's GPU.

    Raises TrainingError for another name, or a GPU this machine's torch does not have.
    """
    try:
        return torch_device(device, index=local_rank)
    except SamplerError as exc:
        raise TrainingError(f'--device {device}: {exc}') from None


def resolve_precision(precision: str, device: torch.device) -> torch.dtype | None:
    """The autocast dtype of a ``--precision`` on ``device``; None is plain float32."""
    if precision == 'auto':
        if device.type != 'cuda':
            return None
        return torch.bfloat16 if torch.cuda.is_bf16_supported() else torch.float16
    return {'fp32': None, 'bf16': torch.bfloat16, 'fp16': torch.float16}[precision]


def bootstrap_ids(ids: Sequence[str], member: int, seed: int = 0) -> tuple[str, ...]:
    """Member ``member``'s resample with replacement of ``ids`` (same size, seeded)."""
    picks = np.random.default_rng([seed, member]).integers(0, len(ids), len(ids))
    return tuple(ids[i] for i in picks)


def median_frequency_weights(
    image_counts: NDArray[np.int64], power: float = 1.0, max_weight: float = math.inf
) -> NDArray[np.float32]:
    """SegNet's class weights (median(f) / f(c)) ** power, clipped to ``max_weight``.

    ``image_counts`` is images × classes pixel counts; f(c) is the pixel count of class c divided
    by the labelled pixels of the images where c is present. Absent classes get weight 0.
    ``power`` 1 is SegNet's median-frequency balancing, 0 no balancing; in between tempers it.
    """
    present = image_counts > 0
    totals = (image_counts.sum(axis=1, keepdims=True) * present).sum(axis=0)
    frequency = np.divide(
        image_counts.sum(axis=0), totals, out=np.zeros(image_counts.shape[1]), where=totals > 0
    )
    seen = frequency > 0
    if not seen.any():
        raise TrainingError('the training labels contain no class pixels')
    weights = np.zeros_like(frequency)
    weights[seen] = (np.median(frequency[seen]) / frequency[seen]) ** power
    clipped: NDArray[np.float32] = np.minimum(weights, max_weight).astype(np.float32)
    return clipped


def state_path(out: Path) -> Path:
    """The resume state that :func:`train` keeps beside ``out`` while it runs."""
    return out.with_name(f'{out.name}.resume')


class Run(NamedTuple):
    """The objects of one training run (:func:`prepare_run`)."""

    model: SegNet
    net: nn.Module  # ``model``, or its DistributedDataParallel wrapper
    optimizer: torch.optim.Optimizer
    schedule: torch.optim.lr_scheduler.LRScheduler
    scaler: torch.amp.GradScaler
    device: torch.device
    precision: torch.dtype | None
    ranks: Ranks
    encoder_weights: dict[str, str] | None  # the EncoderWeights record, if any


def train_epoch(
    run: Run, batches: Iterable[tuple[torch.Tensor, torch.Tensor]], class_weights: torch.Tensor
) -> tuple[float, float]:
    """One pass over ``batches``; return the mean loss and pixel accuracy (over all ranks)."""
    run.net.train()
    memory_format = torch.channels_last if run.device.type == 'cuda' else torch.preserve_format
    totals = torch.zeros(4, dtype=torch.float64, device=run.device)  # loss·n, n, correct, labelled
    samples = 0
    bar = batches if isinstance(batches, tqdm) and not batches.disable else None
    for step, (images, labels) in enumerate(batches):
        images = images.to(run.device, non_blocking=True, memory_format=memory_format)
        labels = labels.to(run.device, non_blocking=True)
        autocast = run.precision is not None
        with torch.autocast(run.device.type, dtype=run.precision, enabled=autocast):
            logits = run.net(images)
        loss = F.cross_entropy(
            logits.float(), labels, weight=class_weights, ignore_index=IGNORE_LABEL
        )
        run.optimizer.zero_grad(set_to_none=True)
        run.scaler.scale(loss).backward()  # type: ignore[no-untyped-call]
        run.scaler.step(run.optimizer)
        run.scaler.update()
        with torch.no_grad():  # summed on the device: no wait for it here
            keep = labels != IGNORE_LABEL
            totals[0] += loss.detach() * len(images)
            totals[2] += ((logits.argmax(dim=1) == labels) & keep).sum()
            totals[3] += keep.sum()
        samples += len(images)
        if bar is not None and step % 10 == 0:  # each update waits for the device
            bar.set_postfix(loss=f'{float(loss):.3f}', acc=f'{float(totals[2] / totals[3]):.3f}')
    totals[1] = samples
    run.schedule.step()
    average_buffers(run.model, run.ranks)
    loss_sum, samples, correct_sum, labelled = all_sum(totals, run.ranks).tolist()
    return loss_sum / max(1, samples), correct_sum / max(1, labelled)


def _worker_count(config: TrainConfig, device: torch.device, ranks: Ranks) -> int:
    """``--workers``, or by default 0 on CPUs (they train) and up to 8 per GPU."""
    if config.workers is not None:
        return config.workers
    if device.type != 'cuda':
        return 0
    local_processes = int(os.environ.get('LOCAL_WORLD_SIZE', ranks.world_size))
    return max(1, min(8, (os.cpu_count() or 1) // max(1, local_processes) - 1))


def prepare_run(
    config: TrainConfig, meta: ModelMeta, *, device: torch.device, ranks: Ranks, seed: int
) -> Run:
    """Build the model (encoder from ``config.encoder_weights``), optimizer, schedule, scaler.

    The model is initialised from ``seed``; on CUDA it is channels_last (with SyncBatchNorm
    over several ranks); over several ranks it is wrapped in DistributedDataParallel.
    """
    torch.manual_seed(seed)
    model = meta.build()
    encoder = None
    if config.encoder_weights is not None:
        encoder = load_encoder_weights(model, config.encoder_weights)._asdict()
    if device.type == 'cuda':
        if ranks.world_size > 1:
            nn.SyncBatchNorm.convert_sync_batchnorm(model)  # type: ignore[no-untyped-call]
        model.to(device).to(memory_format=torch.channels_last)  # type: ignore[call-overload]
    else:
        model.to(device)
    optimizer = torch.optim.AdamW(
        model.parameters(), lr=config.lr, weight_decay=config.weight_decay
    )
    net: nn.Module = model
    if ranks.world_size > 1:
        net = DistributedDataParallel(
            model, device_ids=[device.index] if device.type == 'cuda' else None
        )
        torch.manual_seed(seed * 1000 + ranks.rank)  # own dropout masks on each rank
    precision = resolve_precision(config.precision, device)
    return Run(
        model,
        net,
        optimizer,
        torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, config.epochs, config.lr * 0.05),
        torch.amp.GradScaler(device.type, enabled=precision == torch.float16),
        device,
        precision,
        ranks,
        encoder,
    )


def train(
    config: TrainConfig,
    out: Path,
    train_ids: Sequence[str],
    val_ids: Sequence[str],
    *,
    member: int | None = None,
    resume: bool = False,
    progress: bool = True,
    ranks: Ranks = SINGLE_PROCESS,
) -> Trained:
    """Train one model on ``train_ids``, keep the best checkpoint at ``out``.

    After every epoch the full training state goes to ``<out>.resume`` (removed at the end), so
    an interrupted run continues from its last finished epoch with ``resume=True``. With
    ``ranks`` of several processes (in their process group) the model trains data-parallel, each
    rank on its share of every epoch; rank 0 writes the files and prints.
    """
    device = resolve_device(config.device, ranks_from_env().local_rank)
    if device.type == 'cuda':
        torch.cuda.set_device(device)
        torch.backends.cudnn.benchmark = True
    seed = config.seed if member is None else config.seed * 1000 + member
    meta = ModelMeta(
        arch=config.arch, width=config.width, input_size=config.input_size, dropout=config.dropout
    )
    run = prepare_run(config, meta, device=device, ranks=ranks, seed=seed)
    model, precision = run.model, run.precision
    workers = _worker_count(config, device, ranks)
    crop = config.crop or config.input_size
    preload = workers == 0
    train_set = AeroscapesDataset(
        config.data, train_ids, meta, crop=crop, seed=seed, preload=preload
    )
    val_set = AeroscapesDataset(config.data, val_ids, meta, preload=preload)
    sampler: DistributedSampler[Any] = DistributedSampler(
        train_set, num_replicas=ranks.world_size, rank=ranks.rank, shuffle=True, seed=seed
    )
    loader_args: dict[str, Any] = {
        'batch_size': config.batch_size,
        'num_workers': workers,
        'pin_memory': device.type == 'cuda',
    }
    loader = DataLoader(
        train_set,
        sampler=sampler,
        drop_last=len(sampler) > config.batch_size,
        **loader_args,
    )
    val_loader = DataLoader(
        Subset(val_set, range(ranks.rank, len(val_set), ranks.world_size)), **loader_args
    )
    counts = train_set.class_pixels()
    weights = median_frequency_weights(counts, config.balance_power, config.max_class_weight)
    class_weights = torch.from_numpy(weights).to(device)
    history: list[list[float]] = []
    start, best, state_file = 0, -1.0, state_path(out)
    state = broadcast(
        torch.load(state_file, map_location='cpu', weights_only=True)
        if resume and ranks.is_main and state_file.is_file()
        else None,
        ranks,
    )
    if state is not None:
        model.load_state_dict(state['model'])
        run.optimizer.load_state_dict(state['optimizer'])
        run.schedule.load_state_dict(state['schedule'])
        if 'scaler' in state:  # resume files written before mixed precision have none
            run.scaler.load_state_dict(state['scaler'])
        start, best, history = state['epoch'], state['best'], list(state['history'])
    started = time.monotonic()
    name = '' if member is None else f'bootstrap {member}, '
    for epoch in range(start, config.epochs):
        train_set.reseed(seed, epoch)
        sampler.set_epoch(epoch)
        desc = f'{name}epoch {epoch + 1}/{config.epochs}'
        bar = tqdm(
            loader,
            desc=desc,
            disable=not (progress and ranks.is_main),
            mininterval=1.0,
            leave=False,
        )
        try:
            loss, accuracy = train_epoch(run, bar, class_weights)
            result = evaluate(model, val_loader, device, precision=precision, ranks=ranks)
        except DatasetError as exc:  # from a worker: the original message, not its traceback
            raise DatasetError(_last_line(exc)) from None
        history.append([epoch + 1, loss, accuracy, result.pixel_accuracy, result.mean_iou])
        if not ranks.is_main:
            continue
        print(
            f'{desc}: loss {loss:.4f}, train acc {accuracy:.4f}, '
            f'val acc {result.pixel_accuracy:.4f}, val mIoU {result.mean_iou:.4f}',
            flush=True,
        )
        if result.pixel_accuracy > best:
            best = result.pixel_accuracy
            summary = _data_summary(config, train_set, len(val_ids), counts, weights)
            summary.update(
                bootstrap_member=member,
                best_epoch=epoch + 1,
                history=history,
                device=str(device),
                precision=str(precision or torch.float32).removeprefix('torch.'),
                processes=ranks.world_size,
                encoder_weights=run.encoder_weights,
                seconds=round(time.monotonic() - started, 1),
            )
            save_checkpoint(out, model, _with_results(meta, summary, result))
        tmp = state_file.with_name(f'.{state_file.name}.tmp')
        torch.save(
            {
                'model': model.state_dict(),
                'optimizer': run.optimizer.state_dict(),
                'schedule': run.schedule.state_dict(),
                'scaler': run.scaler.state_dict(),
                'epoch': epoch + 1,
                'best': best,
                'history': history,
            },
            tmp,
        )
        tmp.replace(state_file)
    if ranks.is_main:
        state_file.unlink(missing_ok=True)
    saved = broadcast(load_checkpoint(out).meta if ranks.is_main else None, ranks)
    return Trained(out, saved, history, model.eval())


def _last_line(error: Exception) -> str:
    """The message of an error re-raised by a DataLoader worker, without the traceback."""
    line = str(error).strip().splitlines()[-1]
    return line.split(': ', 1)[1] if line.startswith(type(error).__module__) else line


def _data_summary(
    config: TrainConfig,
    train_set: AeroscapesDataset,
    val_images: int,
    counts: NDArray[np.int64],
    weights: NDArray[np.float32],
) -> dict[str, Any]:
    """How a model was trained: the command, the data and the class balancing."""
    pixels = counts.sum(axis=0)
    return {
        'command': config.command(),
        'data': str(config.data),
        'split': config.split,
        'train_images': len(train_set),
        'unique_train_images': len(set(train_set.ids)),
        'val_images': val_images,
        'class_frequency': [round(float(p / pixels.sum()), 6) for p in pixels],
        'class_weights': [round(float(w), 4) for w in weights],
        'epochs': config.epochs,
        'seed': config.seed,
    }


def _with_results(meta: ModelMeta, training: dict[str, Any], result: Evaluation) -> ModelMeta:
    """``meta`` with its training summary and validation figures."""
    metrics = {
        'val_pixel_accuracy': round(result.pixel_accuracy, 5),
        'val_mean_iou': round(result.mean_iou, 5),
        'val_class_iou': {
            name: None if v is None else round(v, 5)
            for name, v in zip(AEROSCAPES_CLASSES, result.class_iou, strict=True)
        },
    }
    return dataclasses.replace(meta, training=training, metrics=metrics)
