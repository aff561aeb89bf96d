"""Scores of a segmentation model on a data set: pixel accuracy and IoU."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import torch

from riskaware_nav.semantics.classes import IGNORE_LABEL
from riskaware_nav.training.distributed import SINGLE_PROCESS, Ranks, all_sum

if TYPE_CHECKING:
    from numpy.typing import NDArray
    from torch.utils.data import DataLoader

    from riskaware_nav.perception.model import SegNet

__all__ = ['Evaluation', 'evaluate', 'scores']


class Evaluation(NamedTuple):
    """Pixel accuracy, mean IoU and per-class IoU (None: class absent) over a data set."""

    pixel_accuracy: float
    mean_iou: float
    class_iou: tuple[float | None, ...]
    confusion: NDArray[np.int64]


@torch.no_grad()
def evaluate(
    model: SegNet,
    loader: DataLoader[Any],
    device: torch.device,
    *,
    precision: torch.dtype | None = None,
    ranks: Ranks = SINGLE_PROCESS,
) -> Evaluation:
    """Deterministic (eval-mode) pixel accuracy and IoU of ``model`` on ``loader``.

    In a distributed run each rank passes its share of the data; the counts are summed.
    """
    model.eval()
    n = model.num_classes
    confusion = torch.zeros(n * n, dtype=torch.int64, device=device)
    for images, labels in loader:
        labels = labels.to(device, non_blocking=True)
        with torch.autocast(device.type, dtype=precision, enabled=precision is not None):
            predicted = model(images.to(device, non_blocking=True)).argmax(dim=1)
        keep = labels != IGNORE_LABEL
        confusion += torch.bincount(labels[keep] * n + predicted[keep], minlength=n * n)
    return scores(all_sum(confusion, ranks).view(n, n).cpu().numpy())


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
