"""Pixel-level quality of the segmentations an evaluation used (accuracy, IoU, ECE, AUROC)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from riskaware_nav.evaluation.metrics import Calibration, auroc
from riskaware_nav.semantics.classes import IGNORE_LABEL

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from riskaware_nav.evaluation.frames import FrameSegmentation, PreparedFrame
    from riskaware_nav.evaluation.settings import Setting

__all__ = ['Perception', 'PerceptionTally', 'perception_name']


@dataclass
class Perception:
    """Pixel-level quality of one segmentation (method, T, K, measure) over the frames.

    Labelled ground-truth pixels only. ``auroc``: how well each score ranks the wrongly
    classified pixels above the right ones (V̂ of the measure, and 1 − max softmax).
    ``over``/``under``: fractions of pixels whose predicted class costs more / less than the
    true one, with the mean excess / shortfall (cost units) over those pixels.
    """

    name: str
    pixels: int
    pixel_accuracy: float
    mean_iou: float
    ece: float
    calibration: Calibration
    auroc: dict[str, float]
    over: float
    under: float
    mean_over: float
    mean_under: float


class PerceptionTally:
    """Accumulates :class:`Perception` frame by frame."""

    def __init__(self, name: str, measure: str, num_classes: int) -> None:
        self.name, self.measure = name, measure
        self.confusion = np.zeros((num_classes, num_classes), dtype=np.int64)
        self.calibration = Calibration(15)
        self.scores: dict[str, list[NDArray[np.float32]]] = {measure: [], '1-max_prob': []}
        self.errors: list[NDArray[np.bool_]] = []
        self.cost_error: list[NDArray[np.float32]] = []

    def add(self, seg: FrameSegmentation, frame: PreparedFrame) -> None:
        """Count a frame's segmentation against its ground truth."""
        known = frame.labels != IGNORE_LABEL
        truth = frame.labels[known].astype(np.int64)
        predicted = seg.labels[known].astype(np.int64)
        n = len(self.confusion)
        self.confusion += np.bincount(truth * n + predicted, minlength=n * n).reshape(n, n)
        confidence = np.clip(seg.confidence[known], 0.0, 1.0)
        self.calibration.add(confidence, predicted == truth)
        self.scores[self.measure].append(seg.uncertainty[known])
        self.scores['1-max_prob'].append((1 - confidence).astype(np.float32))
        self.errors.append(predicted != truth)
        self.cost_error.append((seg.class_cost - frame.gt_cost)[known])

    def result(self) -> Perception:
        """The quality over the frames counted so far."""
        pixels = int(self.confusion.sum())
        diagonal = np.diag(self.confusion).astype(np.float64)
        union = self.confusion.sum(0) + self.confusion.sum(1) - diagonal
        present = self.confusion.sum(1) > 0  # classes in the ground truth
        iou = diagonal[present] / union[present]
        errors = np.concatenate(self.errors) if self.errors else np.zeros(0, bool)
        difference = np.concatenate(self.cost_error) if self.cost_error else np.zeros(0)
        nan = math.nan
        over, under = difference > 0, difference < 0
        return Perception(
            name=self.name,
            pixels=pixels,
            pixel_accuracy=float(diagonal.sum() / pixels) if pixels else nan,
            mean_iou=float(iou.mean()) if iou.size else nan,
            ece=self.calibration.ece,
            calibration=self.calibration,
            auroc={
                name: auroc(np.concatenate(parts), errors) if parts else nan
                for name, parts in self.scores.items()
            },
            over=float(over.mean()) if pixels else nan,
            under=float(under.mean()) if pixels else nan,
            mean_over=float(difference[over].mean()) if over.any() else nan,
            mean_under=float(-difference[under].mean()) if under.any() else nan,
        )


def perception_name(request: Setting) -> str:
    """The name of a segmentation in the report: the request's label without λ."""
    if request.method in ('deterministic', 'max_prob'):
        return request.method
    return ' '.join(p for p in request.label().split(' ') if not p.startswith('λ='))
