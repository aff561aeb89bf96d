"""Training of the Bayesian SegNet (dropout) and of bootstrap SegNet ensembles.

Class-weighted cross-entropy with median-frequency balancing (as SegNet), the ignore label
excluded; augmentation by zoom, crop, flip and colour jitter; validation after every epoch,
keeping the checkpoint of the best validation pixel accuracy; resumable from the state saved
after each epoch. ``--bootstrap K`` trains K members, member k on its own resample with
replacement of the training ids (seeded by ``(seed, k)``).
"""

from __future__ import annotations

import dataclasses
import math
import shlex
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812
from torch.utils.data import DataLoader
from tqdm import tqdm

from riskaware_nav.checkpoint import (
    ModelMeta,
    load_checkpoint,
    save_checkpoint,
)
from riskaware_nav.classes import AEROSCAPES_CLASSES, IGNORE_LABEL
from riskaware_nav.data import SPLITS, AeroscapesDataset
from riskaware_nav.model import ARCHITECTURES

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import NDArray

    from riskaware_nav.model import SegNet

__all__ = [
    'Evaluation',
    'TrainConfig',
    'Trained',
    'TrainingError',
    'bootstrap_ids',
    'evaluate',
    'median_frequency_weights',
    'resolve_device',
    'scores',
    'state_path',
    'train',
]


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

    def __post_init__(self) -> None:
        """Reject arguments that cannot work."""
        if self.arch not in ARCHITECTURES:
            raise TrainingError(
                f'unknown model {self.arch!r}; expected one of {sorted(ARCHITECTURES)}'
            )
        if self.epochs < 1 or self.batch_size < 1 or self.bootstrap < 0:
            raise TrainingError('epochs and batch size must be positive, bootstrap K >= 0')
        if self.split not in SPLITS:
            raise TrainingError(
                f'unknown split {self.split!r}; expected one of {", ".join(SPLITS)}'
            )

    def command(self) -> str:
        """The ``riskaware-nav train`` command line that reproduces this run."""
        words = ['riskaware-nav', 'train', '--data', str(self.data), '--out', str(self.out)]
        words += ['--model', self.arch, '--width', f'{self.width:g}']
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
        return shlex.join(words)


class Trained(NamedTuple):
    """A finished run: the best checkpoint, its metadata, and every epoch's figures.

    ``history`` rows are [epoch, train loss, train pixel accuracy, val pixel accuracy, val mIoU].
    """

    path: Path
    meta: ModelMeta
    history: list[list[float]]


class Evaluation(NamedTuple):
    """Pixel accuracy, mean IoU and per-class IoU (None: class absent) over a data set."""

    pixel_accuracy: float
    mean_iou: float
    class_iou: tuple[float | None, ...]
    confusion: NDArray[np.int64]


def resolve_device(device: str) -> torch.device:
    """``auto`` is CUDA when present, else the CPU; anything else is passed to torch."""
    if device == 'auto':
        return torch.device('cuda' if torch.cuda.is_available() else 'cpu')
    return torch.device(device)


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


@torch.no_grad()
def evaluate(model: SegNet, loader: DataLoader[Any], device: torch.device) -> Evaluation:
    """Deterministic (eval-mode) pixel accuracy and IoU of ``model`` on ``loader``."""
    model.eval()
    n = model.num_classes
    confusion = torch.zeros(n * n, dtype=torch.int64, device=device)
    for images, labels in loader:
        labels = labels.to(device)
        predicted = model(images.to(device)).argmax(dim=1)
        keep = labels != IGNORE_LABEL
        confusion += torch.bincount(labels[keep] * n + predicted[keep], minlength=n * n)
    return scores(confusion.view(n, n).cpu().numpy())


def scores(matrix: NDArray[np.int64]) -> Evaluation:
    """Pixel accuracy and IoUs of a confusion matrix (rows: true class, columns: predicted)."""
    n = matrix.shape[0]
    correct = np.diag(matrix)
    union = matrix.sum(axis=0) + matrix.sum(axis=1) - correct
    present = matrix.sum(axis=1) > 0
    iou = tuple(float(correct[c] / union[c]) if present[c] else None for c in range(n))
    seen = [v for v in iou if v is not None]
    return Evaluation(
        float(correct.sum() / max(1, matrix.sum())),
        float(np.mean(seen)) if seen else 0.0,
        iou,
        matrix,
    )


def state_path(out: Path) -> Path:
    """The resume state that :func:`train` keeps beside ``out`` while it runs."""
    return out.with_name(f'{out.name}.resume')


class _Run(NamedTuple):
    """The objects of one training run."""

    model: SegNet
    optimizer: torch.optim.Optimizer
    schedule: torch.optim.lr_scheduler.LRScheduler
    weights: torch.Tensor


def _train_epoch(run: _Run, *, device: torch.device, bar: tqdm[Any]) -> tuple[float, float]:
    """One pass over ``loader``; return the mean loss and the pixel accuracy."""
    run.model.train()
    total_loss, samples, correct, labelled = 0.0, 0, 0, 0
    for images, labels in bar:
        images, labels = images.to(device), labels.to(device)
        logits = run.model(images)
        loss = F.cross_entropy(logits, labels, weight=run.weights, ignore_index=IGNORE_LABEL)
        run.optimizer.zero_grad(set_to_none=True)
        loss.backward()  # type: ignore[no-untyped-call]
        run.optimizer.step()
        keep = labels != IGNORE_LABEL
        correct += int((logits.argmax(dim=1)[keep] == labels[keep]).sum())
        labelled += int(keep.sum())
        total_loss += float(loss.detach()) * len(images)
        samples += len(images)
        bar.set_postfix(
            loss=f'{float(loss.detach()):.3f}', acc=f'{correct / max(1, labelled):.3f}'
        )
    run.schedule.step()
    return total_loss / max(1, samples), correct / max(1, labelled)


def train(
    config: TrainConfig,
    out: Path,
    train_ids: Sequence[str],
    val_ids: Sequence[str],
    *,
    member: int | None = None,
    resume: bool = False,
    progress: bool = True,
) -> Trained:
    """Train one model on ``train_ids``, keep the best checkpoint at ``out``.

    After every epoch the full training state goes to ``<out>.resume`` (removed at the end), so
    an interrupted run continues from its last finished epoch with ``resume=True``.
    """
    device = resolve_device(config.device)
    seed = config.seed if member is None else config.seed * 1000 + member
    torch.manual_seed(seed)
    meta = ModelMeta(
        arch=config.arch, width=config.width, input_size=config.input_size, dropout=config.dropout
    )
    crop = config.crop or config.input_size
    train_set = AeroscapesDataset(config.data, train_ids, meta, crop=crop, seed=seed)
    val_loader = DataLoader(
        AeroscapesDataset(config.data, val_ids, meta), batch_size=config.batch_size
    )
    counts = train_set.class_pixels()
    weights = median_frequency_weights(counts, config.balance_power, config.max_class_weight)
    model = meta.build().to(device)
    optimizer = torch.optim.AdamW(
        model.parameters(), lr=config.lr, weight_decay=config.weight_decay
    )
    run = _Run(
        model,
        optimizer,
        torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, config.epochs, config.lr * 0.05),
        torch.from_numpy(weights).to(device),
    )
    history: list[list[float]] = []
    start, best, state_file = 0, -1.0, state_path(out)
    if resume and state_file.is_file():
        state = torch.load(state_file, map_location='cpu', weights_only=True)
        model.load_state_dict(state['model'])
        optimizer.load_state_dict(state['optimizer'])
        run.schedule.load_state_dict(state['schedule'])
        start, best, history = state['epoch'], state['best'], list(state['history'])
    started = time.monotonic()
    for epoch in range(start, config.epochs):
        train_set.reseed(seed, epoch)
        loader = DataLoader(
            train_set,
            batch_size=config.batch_size,
            shuffle=True,
            generator=torch.Generator().manual_seed(seed * 7919 + epoch),
            drop_last=len(train_set) > config.batch_size,
        )
        desc = f'epoch {epoch + 1}/{config.epochs}'
        bar = tqdm(loader, desc=desc, disable=not progress, mininterval=1.0, leave=False)
        loss, accuracy = _train_epoch(run, device=device, bar=bar)
        result = evaluate(model, val_loader, device)
        history.append([epoch + 1, loss, accuracy, result.pixel_accuracy, result.mean_iou])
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
                seconds=round(time.monotonic() - started, 1),
            )
            save_checkpoint(out, model, _with_results(meta, summary, result))
        tmp = state_file.with_name(f'.{state_file.name}.tmp')
        torch.save(
            {
                'model': model.state_dict(),
                'optimizer': optimizer.state_dict(),
                'schedule': run.schedule.state_dict(),
                'epoch': epoch + 1,
                'best': best,
                'history': history,
            },
            tmp,
        )
        tmp.replace(state_file)
    state_file.unlink(missing_ok=True)
    return Trained(out, load_checkpoint(out).meta, history)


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
