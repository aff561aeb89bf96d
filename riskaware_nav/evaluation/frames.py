"""The frames of a bag made ready to evaluate, and the records of an evaluation."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from tqdm import tqdm

from riskaware_nav.evaluation.pairs import draw_pairs, gt_cost_map
from riskaware_nav.evaluation.settings import EvaluationError
from riskaware_nav.io.bags import check_bag, read_frames

if TYPE_CHECKING:
    from pathlib import Path

    from numpy.typing import NDArray

    from riskaware_nav.evaluation.segmentation_quality import Perception
    from riskaware_nav.evaluation.settings import EvaluationConfig, Setting
    from riskaware_nav.evaluation.summaries import MethodSummary, PathRecord
    from riskaware_nav.io.bags import Frame

__all__ = [
    'SKIP_CAUSES',
    'Evaluation',
    'FrameAccount',
    'FrameSegmentation',
    'PreparedFrame',
    'QualitativeFrame',
    'SkippedFrame',
    'prepare_frame',
    'prepare_frames',
]


class FrameSegmentation(NamedTuple):
    """A frame's segmentation as the evaluation reads it (from a segmenter or the graph's map)."""

    labels: NDArray[np.uint8]
    """Predicted class per pixel, H×W."""
    class_cost: NDArray[np.float32]
    """L(p), the cost of the predicted class."""
    uncertainty: NDArray[np.float32]
    """V̂(p) in the requested measure."""
    confidence: NDArray[np.float32]
    """The top mean softmax probability per pixel (for calibration)."""
    inference_ms: float
    """Time the segmentation took."""


SKIP_CAUSES = ('unusable_frame', 'unusable_labels', 'no_map', 'no_projection')
"""Why a frame is skipped: the bag's image or labels are missing or unreadable; the labels give
no ground-truth cost map or start/goal pairs; the map source gave no map; (flights) the frame
could not be projected."""


@dataclass(frozen=True)
class SkippedFrame:
    """A frame of the bag that was not evaluated: one of :data:`SKIP_CAUSES`, and the reason."""

    index: int
    stamp_ns: int | None
    cause: str
    reason: str


@dataclass
class FrameAccount:
    """Every frame of the bag: evaluated or skipped with its reason."""

    total: int = 0
    evaluated: int = 0
    skipped: list[SkippedFrame] = field(default_factory=list)


@dataclass
class QualitativeFrame:
    """One frame's pictures for the Figure-1-like panel: inputs, one method's view, paths."""

    index: int
    image: NDArray[np.uint8]
    gt_labels: NDArray[np.uint8]
    segmentations: dict[str, FrameSegmentation] = field(default_factory=dict)
    paths: dict[Setting, NDArray[np.integer]] = field(default_factory=dict)


@dataclass
class Evaluation:
    """The result of :func:`run_evaluation`."""

    bag: Path
    config: EvaluationConfig
    frames: FrameAccount
    summaries: list[MethodSummary]
    records: list[PathRecord]
    figure: QualitativeFrame | None
    machine: dict[str, str]
    models: dict[str, str] = field(default_factory=dict)
    perception: list[Perception] = field(default_factory=list)


@dataclass(frozen=True)
class PreparedFrame:
    """A usable frame with its ground-truth cost map and start/goal pairs (the same for all)."""

    index: int
    stamp_ns: int
    image: NDArray[np.uint8]
    labels: NDArray[np.uint8]
    gt_cost: NDArray[np.float32]
    pairs: NDArray[np.int64]


def prepare_frame(frame: Frame, config: EvaluationConfig) -> PreparedFrame | SkippedFrame:
    """Return a bag frame ready to evaluate, or why it cannot be evaluated."""
    if frame.skip_reason is not None or frame.image is None or frame.labels is None:
        return SkippedFrame(frame.index, frame.stamp_ns, 'unusable_frame', str(frame.skip_reason))
    assert frame.stamp_ns is not None
    class_costs = np.asarray(config.class_costs, dtype=np.float32)
    try:
        gt_cost = gt_cost_map(frame.labels, class_costs, config.unlabelled_cost)
        pairs = draw_pairs(
            frame.labels,
            config.pairs,
            seed=config.seed,
            frame_index=frame.index,
            class_costs=class_costs,
            non_traversable=config.non_traversable,
        )
    except EvaluationError as exc:
        return SkippedFrame(frame.index, frame.stamp_ns, 'unusable_labels', str(exc))
    return PreparedFrame(frame.index, frame.stamp_ns, frame.image, frame.labels, gt_cost, pairs)


def prepare_frames(
    bag: Path, config: EvaluationConfig, *, progress: bool | None = None
) -> tuple[FrameAccount, list[PreparedFrame]]:
    """Read and prepare every frame of ``bag``: the account of all, the usable ones."""
    account = FrameAccount()
    prepared = []
    total = check_bag(bag, image_topic=config.image_topic, label_topic=config.label_topic)
    frames = read_frames(bag, image_topic=config.image_topic, label_topic=config.label_topic)
    disable = None if progress is None else not progress
    for raw in tqdm(frames, total=total, desc='frames', unit='frame', disable=disable):
        account.total += 1
        frame = prepare_frame(raw, config)
        if isinstance(frame, SkippedFrame):
            account.skipped.append(frame)
        else:
            prepared.append(frame)
    account.evaluated = len(prepared)
    return account, prepared
