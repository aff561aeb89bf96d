"""The surprise-factor evaluation of a bag (the paper's Results section), in one process.

For every frame and every setting (method, λ, T, K): N start/goal pairs drawn on traversable
ground-truth cells (seeded, the same pairs for every setting), each planned on that setting's
cost map C = L + λ·V̂; expected = Σ L(p) along the path (cost of the predicted class), actual =
Σ cost of the ground-truth class along the path, surprise = |expected − actual| / actual.
Ground-truth pixels labelled 255 (unlabelled) count at ``unlabelled_cost``, by default
Background's. A setting's mean surprise is the mean of the per-path ratios.

The building blocks (:func:`prepare_frames`: each frame's ground-truth cost map and pairs;
:func:`evaluate_paths`; :func:`summarize_all`) are shared with ``evaluator_node``, which gets the
cost maps and paths through the node graph instead.
"""

from __future__ import annotations

import itertools
import math
import os
import platform
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from tqdm import tqdm

from riskaware_nav.bags import IMAGE_TOPIC, LABEL_TOPIC, Frame, check_bag, read_frames
from riskaware_nav.classes import AEROSCAPES_CLASSES, DEFAULT_CLASS_COSTS, IGNORE_LABEL
from riskaware_nav.costmap import risk_aware_cost
from riskaware_nav.metrics import bootstrap_ci, paired_difference, surprise_factor
from riskaware_nav.planner import PlanningError, plan

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Mapping, Sequence

    from numpy.typing import NDArray

    from riskaware_nav.sampler import Segmentation, Segmenter

__all__ = [
    'BASELINE',
    'METHODS',
    'REFERENCE',
    'Evaluation',
    'EvaluationConfig',
    'EvaluationError',
    'FrameAccount',
    'MethodSummary',
    'PathRecord',
    'PathResult',
    'PreparedFrame',
    'QualitativeFrame',
    'Setting',
    'SkippedFrame',
    'describe_models',
    'draw_pairs',
    'evaluate_bag',
    'evaluate_paths',
    'gt_cost_map',
    'load_segmenter',
    'machine',
    'prepare_frame',
    'prepare_frames',
    'settings',
    'summarize',
    'summarize_all',
]

METHODS = ('ground_truth', 'deterministic', 'dropout', 'bootstrap', 'combined')
"""The compared methods: planning on the ground truth, risk-neutral, and three risk-aware."""

Cell = tuple[int, int]


class EvaluationError(ValueError):
    """Bad evaluation input: a setting, a label map or a frame that cannot be evaluated."""


class Setting(NamedTuple):
    """One evaluated configuration: method, λ, T (dropout passes) and K (bootstrap members).

    ``num_samples`` and ``num_bootstraps`` are 0 where the method does not use them; the
    risk-neutral methods (ground_truth, deterministic) have λ = 0.
    """

    method: str
    risk_weight: float
    num_samples: int
    num_bootstraps: int

    @property
    def samples(self) -> int:
        """Number of stochastic outputs combined: T, K, T + K, 1 (deterministic) or 0."""
        return {'ground_truth': 0, 'deterministic': 1}.get(
            self.method, self.num_samples + self.num_bootstraps
        )

    @property
    def segmentation_key(self) -> tuple[str, int, int]:
        """The settings that share this key share one segmentation of a frame."""
        return self.method, self.num_samples, self.num_bootstraps

    def label(self) -> str:
        """Short human-readable name, e.g. ``dropout λ=8 T=5``."""
        if self.method in ('ground_truth', 'deterministic'):
            return self.method
        parts = [self.method, f'λ={self.risk_weight:g}']
        if self.num_samples:
            parts.append(f'T={self.num_samples}')
        if self.num_bootstraps:
            parts.append(f'K={self.num_bootstraps}')
        return ' '.join(parts)


REFERENCE = Setting('dropout', 8.0, 5, 5)
"""The paper's reference choice: λ = 8, T = K = 5."""


def settings(
    methods: Iterable[str],
    risk_weights: Iterable[float],
    samples: Iterable[int],
    bootstraps: Iterable[int],
) -> list[Setting]:
    """Return every setting of the sweep (the product of the values each method uses)."""
    weights, ts, ks = list(risk_weights), list(samples), list(bootstraps)
    for name, values, low in (('risk weight', weights, 0), ('T', ts, 1), ('K', ks, 1)):
        if not values or any(not math.isfinite(v) or v < low for v in values):
            msg = f'{name} values must be finite and ≥ {low}, got {values}'
            raise EvaluationError(msg)
    out: list[Setting] = []
    for method in methods:
        if method not in METHODS:
            msg = f'unknown method {method!r} (choose from {", ".join(METHODS)})'
            raise EvaluationError(msg)
        if method in ('ground_truth', 'deterministic'):
            combos: Iterable[tuple[float, int, int]] = [(0.0, 0, 0)]
        elif method == 'dropout':
            combos = itertools.product(weights, ts, [0])
        elif method == 'bootstrap':
            combos = itertools.product(weights, [0], ks)
        else:
            combos = itertools.product(weights, ts, ks)
        out.extend(Setting(method, float(w), t, k) for w, t, k in combos)
    return list(dict.fromkeys(out))


# Per-frame building blocks


def gt_cost_map(
    gt_labels: NDArray[np.integer],
    class_costs: NDArray[np.floating],
    unlabelled_cost: float | None = None,
) -> NDArray[np.float32]:
    """Return the cost of each pixel's ground-truth class (float32 H×W).

    Pixels labelled 255 (unlabelled) cost ``unlabelled_cost``, by default Background's cost.
    """
    costs = np.asarray(class_costs, dtype=np.float32)
    fill = float(costs[0]) if unlabelled_cost is None else unlabelled_cost
    if not (math.isfinite(fill) and fill > 0):
        msg = f'unlabelled cost must be finite and positive, got {fill}'
        raise EvaluationError(msg)
    labels = _check_labels(gt_labels, len(costs))
    table = np.full(IGNORE_LABEL + 1, fill, dtype=np.float32)
    table[: len(costs)] = costs
    return np.asarray(table[labels], dtype=np.float32)


def _check_labels(gt_labels: NDArray[np.integer], num_classes: int) -> NDArray[np.integer]:
    labels = np.asarray(gt_labels)
    if labels.ndim != 2 or labels.size == 0 or not np.issubdtype(labels.dtype, np.integer):
        msg = f'ground-truth labels must be a non-empty H×W integer array, got {labels.shape}'
        raise EvaluationError(msg)
    bad = (labels < 0) | ((labels >= num_classes) & (labels != IGNORE_LABEL))
    if bad.any():
        values = sorted({int(v) for v in labels[bad][:100]})
        msg = f'ground-truth labels hold values {values} outside 0..{num_classes - 1} and 255'
        raise EvaluationError(msg)
    return labels


def draw_pairs(
    gt_labels: NDArray[np.integer],
    n: int,
    *,
    seed: int,
    frame_index: int,
    class_costs: NDArray[np.floating],
    non_traversable: Iterable[int] = (),
) -> NDArray[np.int64]:
    """Draw ``n`` start/goal pairs on traversable ground-truth cells: int array n×2×2.

    ``pairs[i] = [[start_row, start_col], [goal_row, goal_col]]``, start ≠ goal. Traversable:
    labelled (not 255), of finite cost and not in ``non_traversable``. The pairs depend only
    on (``seed``, ``frame_index``) and the labels, so every method gets the same ones.
    """
    if n < 1:
        msg = f'number of pairs must be ≥ 1, got {n}'
        raise EvaluationError(msg)
    costs = np.asarray(class_costs, dtype=np.float64)
    labels = _check_labels(gt_labels, len(costs))
    allowed = np.isfinite(costs)
    allowed[list(non_traversable)] = False
    known = labels != IGNORE_LABEL
    cells = np.flatnonzero(known & allowed[np.where(known, labels, 0)])
    if cells.size < 2:
        msg = f'frame {frame_index} has {cells.size} traversable labelled cells, 2 are needed'
        raise EvaluationError(msg)
    rng = np.random.default_rng([seed, frame_index])
    chosen = np.stack([rng.choice(cells, size=2, replace=False) for _ in range(n)])
    rows, cols = np.divmod(chosen, labels.shape[1])
    return np.stack([rows, cols], axis=-1).astype(np.int64)


class PathResult(NamedTuple):
    """The outcome of one start/goal pair; a failed pair has ``error`` and NaN costs."""

    pair: int
    start: Cell
    goal: Cell
    expected_cost: float
    actual_cost: float
    surprise: float
    cells: int
    error: str | None
    path: NDArray[np.integer] | None


def evaluate_paths(
    pairs: NDArray[np.integer],
    plan_fn: Callable[[Cell, Cell], NDArray[np.integer]],
    class_cost: NDArray[np.floating],
    gt_cost: NDArray[np.floating],
) -> list[PathResult]:
    """Plan every pair with ``plan_fn(start, goal) -> path`` and score it.

    Expected cost: the sum of ``class_cost`` (L, the predicted class's cost) along the path;
    actual: the sum of ``gt_cost``. ``plan_fn`` raises ``planner.PlanningError`` (e.g.
    ``NoPathError``) when it finds no path; that pair is then recorded as failed.
    """
    results = []
    for index, (start_cell, goal_cell) in enumerate(np.asarray(pairs)):
        start: Cell = (int(start_cell[0]), int(start_cell[1]))
        goal: Cell = (int(goal_cell[0]), int(goal_cell[1]))
        try:
            path = np.asarray(plan_fn(start, goal))
        except PlanningError as exc:
            nan = math.nan
            results.append(PathResult(index, start, goal, nan, nan, nan, 0, str(exc), None))
            continue
        score = surprise_factor(path, class_cost, gt_cost)
        results.append(
            PathResult(
                index,
                start,
                goal,
                float(score.expected),
                float(score.actual),
                float(score.surprise),
                len(path),
                None,
                path,
            )
        )
    return results


class PathRecord(NamedTuple):
    """A :class:`PathResult` with the frame and setting it belongs to."""

    setting: Setting
    frame_index: int
    stamp_ns: int
    result: PathResult


class Interval(NamedTuple):
    """A point estimate and its 95% confidence interval."""

    mean: float
    low: float
    high: float


class MethodSummary(NamedTuple):
    """Aggregate of one setting over all pairs of all evaluated frames.

    Means are over the successful paths; ``mean_surprise`` is a mean of per-path ratios, with
    its 95% bootstrap ``ci95``. ``inference_ms``: the median over frames of the segmentation
    time (robust to other load on the machine). ``vs_deterministic``: the mean paired difference
    (this − deterministic) in surprise over the pairs both planned, with its 95% interval.
    """

    method: str
    risk_weight: float
    num_samples: int
    num_bootstraps: int
    samples: int
    frames: int
    paths: int
    failed_paths: int
    mean_expected_cost: float
    mean_actual_cost: float
    mean_surprise: float
    ci95: tuple[float, float]
    inference_ms: float
    vs_deterministic: Interval | None

    @property
    def setting(self) -> Setting:
        """The setting summarised."""
        return Setting(self.method, self.risk_weight, self.num_samples, self.num_bootstraps)


def summarize(
    setting: Setting,
    records: Sequence[PathRecord],
    inference_ms: Sequence[float],
    baseline: Sequence[PathRecord] | None = None,
    *,
    seed: int = 0,
) -> MethodSummary:
    """Aggregate the records of ``setting`` (and pair them with the ``baseline`` records)."""
    ok = [r.result for r in records if r.result.error is None]
    surprises = np.array([r.surprise for r in ok], dtype=np.float64)
    nan = math.nan
    if ok:
        low, high = bootstrap_ci(surprises, seed=seed)
        ci95 = (float(low), float(high))
    else:
        ci95 = (nan, nan)
    difference = None
    if baseline is not None:
        base = {
            (r.frame_index, r.result.pair): r.result.surprise
            for r in baseline
            if r.result.error is None
        }
        paired = [
            (r.result.surprise, base[key])
            for r in records
            if r.result.error is None and (key := (r.frame_index, r.result.pair)) in base
        ]
        if paired:
            ours, theirs = np.array(paired, dtype=np.float64).T
            result = paired_difference(ours, theirs, seed=seed)
            difference = Interval(float(result.mean), float(result.low), float(result.high))
    return MethodSummary(
        method=setting.method,
        risk_weight=setting.risk_weight,
        num_samples=setting.num_samples,
        num_bootstraps=setting.num_bootstraps,
        samples=setting.samples,
        frames=len({r.frame_index for r in records}),
        paths=len(records),
        failed_paths=len(records) - len(ok),
        mean_expected_cost=float(np.mean([r.expected_cost for r in ok])) if ok else nan,
        mean_actual_cost=float(np.mean([r.actual_cost for r in ok])) if ok else nan,
        mean_surprise=float(surprises.mean()) if ok else nan,
        ci95=ci95,
        inference_ms=float(np.median(inference_ms)) if len(inference_ms) else nan,
        vs_deterministic=difference,
    )


BASELINE = Setting('deterministic', 0.0, 0, 0)
"""The risk-neutral baseline every other setting is paired with."""


# The whole bag


@dataclass(frozen=True)
class EvaluationConfig:
    """What to evaluate and how; the defaults are the paper's."""

    settings: tuple[Setting, ...]
    pairs: int = 10
    seed: int = 0
    class_costs: tuple[float, ...] = tuple(float(c) for c in DEFAULT_CLASS_COSTS)
    unlabelled_cost: float | None = None
    non_traversable: tuple[int, ...] = ()
    image_topic: str = IMAGE_TOPIC
    label_topic: str = LABEL_TOPIC

    def __post_init__(self) -> None:
        """Reject what no frame could be evaluated with."""
        if self.pairs < 1:
            msg = f'pairs per frame must be ≥ 1, got {self.pairs}'
            raise EvaluationError(msg)
        if len(self.class_costs) != len(AEROSCAPES_CLASSES) or not all(
            c > 0 for c in self.class_costs
        ):
            msg = f'need {len(AEROSCAPES_CLASSES)} positive class costs, got {self.class_costs}'
            raise EvaluationError(msg)
        if not set(self.non_traversable) <= set(range(len(AEROSCAPES_CLASSES))):
            msg = f'non-traversable classes must be class indices, got {self.non_traversable}'
            raise EvaluationError(msg)

    @property
    def effective_unlabelled_cost(self) -> float:
        """The cost of unlabelled ground-truth pixels (default: Background's)."""
        return self.class_costs[0] if self.unlabelled_cost is None else self.unlabelled_cost


@dataclass(frozen=True)
class SkippedFrame:
    """A frame of the bag that was not evaluated, and why."""

    index: int
    stamp_ns: int | None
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
    segmentations: dict[str, Segmentation] = field(default_factory=dict)
    paths: dict[Setting, NDArray[np.integer]] = field(default_factory=dict)


@dataclass
class Evaluation:
    """The result of :func:`evaluate_bag`."""

    bag: Path
    config: EvaluationConfig
    frames: FrameAccount
    summaries: list[MethodSummary]
    records: list[PathRecord]
    figure: QualitativeFrame | None
    machine: dict[str, str]
    models: dict[str, str] = field(default_factory=dict)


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
        return SkippedFrame(frame.index, frame.stamp_ns, str(frame.skip_reason))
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
        return SkippedFrame(frame.index, frame.stamp_ns, str(exc))
    return PreparedFrame(frame.index, frame.stamp_ns, frame.image, frame.labels, gt_cost, pairs)


def prepare_frames(
    bag: Path, config: EvaluationConfig
) -> tuple[FrameAccount, list[PreparedFrame]]:
    """Read and prepare every frame of ``bag``: the account of all, the usable ones."""
    account = FrameAccount()
    prepared = []
    frames = read_frames(bag, image_topic=config.image_topic, label_topic=config.label_topic)
    for raw in frames:
        account.total += 1
        frame = prepare_frame(raw, config)
        if isinstance(frame, SkippedFrame):
            account.skipped.append(frame)
        else:
            prepared.append(frame)
    account.evaluated = len(prepared)
    return account, prepared


def evaluate_bag(
    bag: Path,
    segmenter: Segmenter | None,
    config: EvaluationConfig,
    *,
    progress: bool | None = None,
) -> Evaluation:
    """Evaluate every setting of ``config`` on every frame of ``bag``.

    Each frame is segmented once per (method, T, K) and that segmentation is reused for every
    λ. ``segmenter`` may be None when only ``ground_truth`` is evaluated. ``progress``: show
    a progress bar (None: only on a terminal).
    """
    if segmenter is None and any(s.method != 'ground_truth' for s in config.settings):
        msg = 'a segmenter is needed for methods other than ground_truth'
        raise EvaluationError(msg)
    class_costs = np.asarray(config.class_costs, dtype=np.float32)
    account = FrameAccount()
    records: list[PathRecord] = []
    timings: dict[Setting, list[float]] = {s: [] for s in config.settings}
    figure: QualitativeFrame | None = None
    total = check_bag(bag, image_topic=config.image_topic, label_topic=config.label_topic)
    frames = read_frames(bag, image_topic=config.image_topic, label_topic=config.label_topic)
    disable = None if progress is None else not progress
    for raw in tqdm(frames, total=total, desc='frames', unit='frame', disable=disable):
        account.total += 1
        frame = prepare_frame(raw, config)
        if isinstance(frame, SkippedFrame):
            account.skipped.append(frame)
            continue
        if figure is None:
            figure = QualitativeFrame(frame.index, frame.image, frame.labels)
        keep_paths = figure.index == frame.index
        segmentations: dict[tuple[str, int, int], Segmentation] = {}
        for setting in config.settings:
            if setting.method == 'ground_truth':
                class_cost = frame.gt_cost
                cost = risk_aware_cost(
                    frame.gt_cost,
                    np.zeros_like(frame.gt_cost),
                    0.0,
                    labels=frame.labels,
                    non_traversable=config.non_traversable,
                )
                timings[setting].append(0.0)
            else:
                assert segmenter is not None
                key = setting.segmentation_key
                if key not in segmentations:
                    height, width = frame.labels.shape
                    segmentations[key] = segmenter.segment(
                        frame.image,
                        method=setting.method,
                        num_samples=max(setting.num_samples, 1),
                        num_bootstraps=max(setting.num_bootstraps, 1),
                        class_costs=class_costs,
                        output_size=(height, width),
                    )
                    if keep_paths:
                        figure.segmentations.setdefault(setting.method, segmentations[key])
                seg = segmentations[key]
                timings[setting].append(float(seg.inference_ms))
                class_cost = seg.class_cost
                cost = risk_aware_cost(
                    seg.class_cost,
                    seg.uncertainty,
                    setting.risk_weight,
                    labels=seg.labels,
                    non_traversable=config.non_traversable,
                )
            results = evaluate_paths(frame.pairs, _planner(cost), class_cost, frame.gt_cost)
            if keep_paths and results[0].path is not None:
                figure.paths[setting] = results[0].path
            records.extend(
                PathRecord(setting, frame.index, frame.stamp_ns, r._replace(path=None))
                for r in results
            )
        account.evaluated += 1
    summaries = summarize_all(config, records, timings)
    models = {} if segmenter is None else describe_models(segmenter)
    return Evaluation(bag, config, account, summaries, records, figure, machine(), models)


def summarize_all(
    config: EvaluationConfig,
    records: Sequence[PathRecord],
    inference_ms: Mapping[Setting, Sequence[float]],
) -> list[MethodSummary]:
    """Summarise each setting's records, paired with :data:`BASELINE` when it was evaluated."""
    by_setting: dict[Setting, list[PathRecord]] = {s: [] for s in config.settings}
    for record in records:
        by_setting[record.setting].append(record)
    baseline = by_setting.get(BASELINE)
    return [
        summarize(
            s,
            by_setting[s],
            inference_ms.get(s, ()),
            baseline if s != BASELINE else None,
            seed=config.seed,
        )
        for s in config.settings
    ]


def _planner(cost: NDArray[np.floating]) -> Callable[[Cell, Cell], NDArray[np.integer]]:
    def plan_fn(start: Cell, goal: Cell) -> NDArray[np.integer]:
        return plan(cost, start, goal).path

    return plan_fn


def describe_models(segmenter: Segmenter) -> dict[str, str]:
    """Describe the segmenter's models (for the report): which weights gave the numbers."""
    meta = segmenter.meta
    height, width = meta.input_size
    return {
        'reference model': f'{meta.arch}, width {meta.width:g}, input {height}×{width}',
        'dropout model': 'yes' if segmenter.has_dropout_model else 'no',
        'bootstrap members': str(segmenter.num_bootstrap_models),
        'device': str(segmenter.device),
        'training': ', '.join(
            f'{key} {meta.training[key]}'
            for key in ('data', 'epochs', 'best_epoch', 'seed')
            if key in meta.training
        ),
        'validation': ', '.join(
            f'{key} {value}' for key, value in meta.metrics.items() if not isinstance(value, dict)
        ),
    }


def machine() -> dict[str, str]:
    """Describe the machine the evaluation runs on (for the report)."""
    import torch

    device = torch.cuda.get_device_name(0) if torch.cuda.is_available() else 'CPU only'
    return {
        'platform': platform.platform(),
        'processor': platform.processor() or platform.machine(),
        'cpus': str(os.cpu_count()),
        'load average (1, 5, 15 min)': ', '.join(f'{v:.2f}' for v in os.getloadavg()),
        'python': platform.python_version(),
        'torch': torch.__version__,
        'torch_threads': str(torch.get_num_threads()),
        'accelerator': device,
    }


def load_segmenter(checkpoints: Sequence[Path] | None, device: str) -> Segmenter:
    """Return the segmenter of ``checkpoints``: the Bayesian SegNet, then bootstrap members.

    Without checkpoints: the shipped weights, with every bootstrap member shipped.
    """
    from riskaware_nav.checkpoint import bootstrap_checkpoint, default_weights_dir
    from riskaware_nav.sampler import Segmenter

    if checkpoints:
        return Segmenter.from_checkpoints(checkpoints[0], checkpoints[1:], device=device)
    folder = default_weights_dir()
    members = itertools.count()
    shipped = next(k for k in members if not (folder / bootstrap_checkpoint(k)).is_file())
    return Segmenter.default(num_bootstraps=shipped, device=device)
