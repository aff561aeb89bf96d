"""The surprise-factor evaluation of a bag (the paper's Results section): one loop for both paths.

For every frame and every setting (method, λ, T, K, measure): N start/goal pairs drawn on
traversable ground-truth cells (seeded, the same pairs for every setting), each planned on that
setting's cost map C = L + λ·V̂; expected E = Σ L(p) along the path (cost of the predicted
class), actual A = Σ cost of the ground-truth class along the path, surprise = |E − A| / A (or
another of :data:`~riskaware_nav.evaluation.metrics.SURPRISE_DEFINITIONS`). Ground-truth
pixels labelled 255 (unlabelled) count at ``unlabelled_cost``, by default Background's.

:func:`run_evaluation` is the loop over settings, frames and pairs. Where the segmentations come
from (a :class:`MapSource`) and how a cost map is planned on (a :data:`Planner`) are injected:
``riskaware-nav evaluate`` segments in-process (:class:`SegmenterSource`, :func:`evaluate_bag`),
``evaluator_node`` asks the node graph and plans through the planner node.

Controls (:data:`CONTROLS`) reuse a stochastic method's segmentation with another V̂:
``placebo`` the V̂ of the next frame, ``constant`` the frame's mean V̂ everywhere, ``oracle``
|L − L_gt|; ``kappa0`` adds the method's λ = 0 rows (its averaged labels, no risk term).
``max_prob`` is the one-pass baseline: the deterministic pass with V̂ = L·(1 − max softmax).
"""

from __future__ import annotations

import itertools
import math
import os
import platform
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple, Protocol

import cv2
import numpy as np
from tqdm import tqdm

from riskaware_nav.evaluation.metrics import (
    SURPRISE_DEFINITIONS,
    Calibration,
    auroc,
    bootstrap_ci,
    cluster_bootstrap_ci,
    paired_difference,
    surprise_factor,
)
from riskaware_nav.io.bags import IMAGE_TOPIC, LABEL_TOPIC, Frame, check_bag, read_frames
from riskaware_nav.maps.costmap import risk_aware_cost
from riskaware_nav.planning.planner import PlanningError, plan
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES, DEFAULT_CLASS_COSTS, IGNORE_LABEL
from riskaware_nav.semantics.names import MEASURES

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Mapping, Sequence

    from numpy.typing import NDArray

    from riskaware_nav.perception.sampler import Segmentation, Segmenter

    PlanFn = Callable[[tuple[int, int], tuple[int, int]], NDArray[np.integer]]
    """``plan_fn(start, goal) -> path`` (N×2 cells); raises ``planner.PlanningError``."""
    Planner = Callable[[NDArray[np.floating]], PlanFn]
    """``planner(cost) -> plan_fn`` planning on the cost map ``cost``."""

__all__ = [
    'CONTROLS',
    'METHODS',
    'REFERENCE',
    'Comparison',
    'Evaluation',
    'EvaluationConfig',
    'EvaluationError',
    'FrameAccount',
    'Interval',
    'MapAnswer',
    'MapSource',
    'MethodSummary',
    'PathRecord',
    'PathResult',
    'Perception',
    'PreparedFrame',
    'QualitativeFrame',
    'SegmenterSource',
    'Setting',
    'SkippedFrame',
    'astar_planner',
    'describe_models',
    'draw_pairs',
    'evaluate_bag',
    'evaluate_paths',
    'gt_cost_map',
    'load_segmenter',
    'machine',
    'map_mismatch',
    'perception_name',
    'prepare_frame',
    'prepare_frames',
    'run_evaluation',
    'settings',
    'summarize',
    'summarize_all',
]

METHODS = ('ground_truth', 'deterministic', 'max_prob', 'dropout', 'bootstrap', 'combined')
"""The compared methods: planning on the ground truth, risk-neutral, the one-pass baseline and
three risk-aware ones."""
STOCHASTIC = ('dropout', 'bootstrap', 'combined')
"""The methods with T or K stochastic outputs: they get controls and κ = 0 rows."""
CONTROLS = ('placebo', 'constant', 'oracle', 'kappa0')
"""Controls of each stochastic setting (see the module docstring)."""
CI_UNITS = ('frame', 'path')
"""What a bootstrap resample draws: whole frames with their paths (the default) or paths."""

Cell = tuple[int, int]


class EvaluationError(ValueError):
    """Bad evaluation input: a setting, a label map or a frame that cannot be evaluated."""


class Setting(NamedTuple):
    """One evaluated configuration: method, λ, T (dropout passes), K (bootstrap members), V̂.

    ``num_samples`` and ``num_bootstraps`` are 0 where the method does not use them; the
    risk-neutral methods (ground_truth, deterministic) have λ = 0. A control (``placebo``,
    ``constant``, ``oracle``) names the stochastic method whose segmentation it uses in ``base``.
    """

    method: str
    risk_weight: float
    num_samples: int
    num_bootstraps: int
    measure: str = 'cost_std'
    base: str = ''

    @property
    def samples(self) -> int:
        """Number of stochastic outputs combined: T, K, T + K, 1 (one pass) or 0."""
        return {'ground_truth': 0, 'deterministic': 1, 'max_prob': 1}.get(
            self.base or self.method, self.num_samples + self.num_bootstraps
        )

    @property
    def segmenter_method(self) -> str:
        """The segmenter method that gives this setting's labels and V̂."""
        return 'deterministic' if self.method == 'max_prob' else self.base or self.method

    @property
    def segmentation_key(self) -> tuple[str, int, int, str]:
        """The settings that share this key share one segmentation of a frame."""
        return self.segmenter_method, self.num_samples, self.num_bootstraps, self.measure

    @property
    def request(self) -> Setting:
        """The setting whose cost map the graph publishes for this one (a control's base)."""
        if not self.base:
            return self
        return Setting(
            self.base, self.risk_weight, self.num_samples, self.num_bootstraps, self.measure
        )

    def label(self) -> str:
        """Short human-readable name, e.g. ``dropout λ=8 T=5`` or ``placebo/dropout λ=8 T=5``."""
        if self.method in ('ground_truth', 'deterministic'):
            return self.method
        name = f'{self.method}/{self.base}' if self.base else self.method
        parts = [name, f'λ={self.risk_weight:g}']
        if self.num_samples:
            parts.append(f'T={self.num_samples}')
        if self.num_bootstraps:
            parts.append(f'K={self.num_bootstraps}')
        if self.measure != 'cost_std' and self.method != 'max_prob':
            parts.append(self.measure)
        return ' '.join(parts)


REFERENCE = Setting('dropout', 8.0, 5, 5)
"""The paper's reference choice: λ = 8, T = K = 5."""


def settings(
    methods: Iterable[str],
    risk_weights: Iterable[float],
    samples: Iterable[int],
    bootstraps: Iterable[int],
    *,
    measure: str = 'cost_std',
    controls: Iterable[str] = (),
) -> list[Setting]:
    """Return every setting of the sweep (the product of the values each method uses).

    ``controls``: names from :data:`CONTROLS`, added for every stochastic setting with λ > 0.
    """
    weights, ts, ks = list(risk_weights), list(samples), list(bootstraps)
    for name, values, low in (('risk weight', weights, 0), ('T', ts, 1), ('K', ks, 1)):
        if not values or any(not math.isfinite(v) or v < low for v in values):
            msg = f'{name} values must be finite and ≥ {low}, got {values}'
            raise EvaluationError(msg)
    if measure not in MEASURES:
        msg = f'unknown uncertainty measure {measure!r} (choose from {", ".join(MEASURES)})'
        raise EvaluationError(msg)
    wanted = list(controls)
    if unknown := sorted(set(wanted) - set(CONTROLS)):
        msg = f'unknown controls {unknown} (choose from {", ".join(CONTROLS)})'
        raise EvaluationError(msg)
    out: list[Setting] = []
    for method in methods:
        if method not in METHODS:
            msg = f'unknown method {method!r} (choose from {", ".join(METHODS)})'
            raise EvaluationError(msg)
        if method == 'ground_truth':
            out.append(Setting(method, 0.0, 0, 0))
            continue
        if method == 'deterministic':
            out.append(Setting(method, 0.0, 0, 0, measure))
            continue
        if method == 'max_prob':
            out.extend(Setting(method, float(w), 0, 0, 'max_prob') for w in weights)
            continue
        if method == 'dropout':
            combos: Iterable[tuple[float, int, int]] = itertools.product(weights, ts, [0])
        elif method == 'bootstrap':
            combos = itertools.product(weights, [0], ks)
        else:
            combos = itertools.product(weights, ts, ks)
        own = [Setting(method, float(w), t, k, measure) for w, t, k in combos]
        out.extend(own)
        for s in own:
            if s.risk_weight <= 0:
                continue
            if 'kappa0' in wanted:
                out.append(s._replace(risk_weight=0.0))
            out.extend(s._replace(method=c, base=method) for c in CONTROLS[:3] if c in wanted)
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
    plan_fn: PlanFn,
    class_cost: NDArray[np.floating],
    gt_cost: NDArray[np.floating],
    definition: str = 'actual',
) -> list[PathResult]:
    """Plan every pair with ``plan_fn(start, goal) -> path`` and score it.

    Expected cost: the sum of ``class_cost`` (L, the predicted class's cost) along the path;
    actual: the sum of ``gt_cost``. ``plan_fn`` raises ``planner.PlanningError`` (e.g.
    ``NoPathError``) when it finds no path; that pair is then recorded as failed.
    ``definition``: the surprise definition
    (:data:`~riskaware_nav.evaluation.metrics.SURPRISE_DEFINITIONS`).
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
        score = surprise_factor(path, class_cost, gt_cost, definition)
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


class Comparison(NamedTuple):
    """A setting against the deterministic baseline on the pairs both planned.

    ``surprise`` and ``actual_cost``: mean paired differences (this − deterministic) with 95%
    intervals; ``win_rate``: the fraction of pairs where this path is cheaper in reality (ties
    count half).
    """

    surprise: Interval
    actual_cost: Interval
    win_rate: float
    pairs: int


class MethodSummary(NamedTuple):
    """Aggregate of one setting over all pairs of all evaluated frames.

    Means are over the successful paths; the surprise is a mean of per-path ratios. Intervals
    are 95% bootstraps (over frames by default). ``actual_to_optimal``: mean actual cost over
    the mean actual cost of the ground-truth optimal paths of the same pairs. ``signed_error``:
    mean E − A; ``overestimated``/``underestimated``: fractions of paths with E > A / E < A.
    ``inference_ms``: the median over frames of the segmentation time.
    """

    setting: Setting
    frames: int
    paths: int
    failed_paths: int
    mean_expected_cost: float
    mean_actual_cost: float
    actual_cost_ci95: tuple[float, float]
    actual_to_optimal: float
    signed_error: float
    overestimated: float
    underestimated: float
    mean_surprise: float
    ci95: tuple[float, float]
    median_surprise: float
    inference_ms: float
    vs_deterministic: Comparison | None

    @property
    def method(self) -> str:
        """The setting's method."""
        return self.setting.method

    @property
    def risk_weight(self) -> float:
        """The setting's λ."""
        return self.setting.risk_weight

    @property
    def num_samples(self) -> int:
        """The setting's T."""
        return self.setting.num_samples

    @property
    def num_bootstraps(self) -> int:
        """The setting's K."""
        return self.setting.num_bootstraps

    @property
    def samples(self) -> int:
        """Stochastic outputs combined."""
        return self.setting.samples


def _ci(
    values: NDArray[np.float64], frames: NDArray[np.int64], unit: str, seed: int
) -> tuple[float, float]:
    if unit == 'frame':
        return cluster_bootstrap_ci(values, frames, seed=seed)
    return bootstrap_ci(values, seed=seed)


def summarize(
    setting: Setting,
    records: Sequence[PathRecord],
    inference_ms: Sequence[float],
    baseline: Sequence[PathRecord] | None = None,
    optimal: Sequence[PathRecord] | None = None,
    *,
    seed: int = 0,
    ci_unit: str = 'frame',
) -> MethodSummary:
    """Aggregate the records of ``setting``, paired with ``baseline`` and ``optimal`` records.

    ``baseline``: the deterministic setting's records; ``optimal``: the ground truth's.
    """
    ok = [r for r in records if r.result.error is None]
    nan = math.nan
    surprises = np.array([r.result.surprise for r in ok], dtype=np.float64)
    expected = np.array([r.result.expected_cost for r in ok], dtype=np.float64)
    actual = np.array([r.result.actual_cost for r in ok], dtype=np.float64)
    frames = np.array([r.frame_index for r in ok], dtype=np.int64)
    ci95 = actual_ci = (nan, nan)
    if ok:
        ci95 = _ci(surprises, frames, ci_unit, seed)
        actual_ci = _ci(actual, frames, ci_unit, seed)
    return MethodSummary(
        setting=setting,
        frames=len({r.frame_index for r in records}),
        paths=len(records),
        failed_paths=len(records) - len(ok),
        mean_expected_cost=float(expected.mean()) if ok else nan,
        mean_actual_cost=float(actual.mean()) if ok else nan,
        actual_cost_ci95=actual_ci,
        actual_to_optimal=_to_optimal(ok, optimal),
        signed_error=float((expected - actual).mean()) if ok else nan,
        overestimated=float((expected > actual).mean()) if ok else nan,
        underestimated=float((expected < actual).mean()) if ok else nan,
        mean_surprise=float(surprises.mean()) if ok else nan,
        ci95=ci95,
        median_surprise=float(np.median(surprises)) if ok else nan,
        inference_ms=float(np.median(inference_ms)) if len(inference_ms) else nan,
        vs_deterministic=None
        if baseline is None
        else _compare(ok, baseline, seed=seed, ci_unit=ci_unit),
    )


def _by_pair(records: Iterable[PathRecord]) -> dict[tuple[int, int], PathResult]:
    return {(r.frame_index, r.result.pair): r.result for r in records if r.result.error is None}


def _to_optimal(ok: Sequence[PathRecord], optimal: Sequence[PathRecord] | None) -> float:
    if optimal is None:
        return math.nan
    best = _by_pair(optimal)
    paired = [
        (r.result.actual_cost, best[key].actual_cost)
        for r in ok
        if (key := (r.frame_index, r.result.pair)) in best
    ]
    if not paired:
        return math.nan
    ours, theirs = np.array(paired, dtype=np.float64).T
    return float(ours.mean() / theirs.mean())


def _compare(
    ok: Sequence[PathRecord], baseline: Sequence[PathRecord], *, seed: int, ci_unit: str
) -> Comparison | None:
    base = _by_pair(baseline)
    paired = [
        (r.frame_index, r.result, base[key])
        for r in ok
        if (key := (r.frame_index, r.result.pair)) in base
    ]
    if not paired:
        return None
    frames = np.array([f for f, _, _ in paired], dtype=np.int64)
    clusters = frames if ci_unit == 'frame' else None
    intervals = []
    for name in ('surprise', 'actual_cost'):
        ours = np.array([getattr(r, name) for _, r, _ in paired], dtype=np.float64)
        theirs = np.array([getattr(b, name) for _, _, b in paired], dtype=np.float64)
        d = paired_difference(ours, theirs, clusters=clusters, seed=seed)
        intervals.append(Interval(float(d.mean), float(d.low), float(d.high)))
    wins = [
        1.0 if r.actual_cost < b.actual_cost else 0.5 if r.actual_cost == b.actual_cost else 0.0
        for _, r, b in paired
    ]
    return Comparison(intervals[0], intervals[1], float(np.mean(wins)), len(paired))


# The whole bag


@dataclass(frozen=True)
class EvaluationConfig:
    """What to evaluate and how; the defaults are the paper's.

    ``surprise``: one of :data:`~riskaware_nav.evaluation.metrics.SURPRISE_DEFINITIONS`;
    ``ci_unit``: one of :data:`CI_UNITS`.
    """

    settings: tuple[Setting, ...]
    pairs: int = 10
    seed: int = 0
    class_costs: tuple[float, ...] = tuple(float(c) for c in DEFAULT_CLASS_COSTS)
    unlabelled_cost: float | None = None
    non_traversable: tuple[int, ...] = ()
    image_topic: str = IMAGE_TOPIC
    label_topic: str = LABEL_TOPIC
    surprise: str = 'actual'
    ci_unit: str = 'frame'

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
        if self.surprise not in SURPRISE_DEFINITIONS:
            msg = f'unknown surprise {self.surprise!r} (choose from {SURPRISE_DEFINITIONS})'
            raise EvaluationError(msg)
        if self.ci_unit not in CI_UNITS:
            msg = f'unknown bootstrap unit {self.ci_unit!r} (choose from {CI_UNITS})'
            raise EvaluationError(msg)

    @property
    def effective_unlabelled_cost(self) -> float:
        """The cost of unlabelled ground-truth pixels (default: Background's)."""
        return self.class_costs[0] if self.unlabelled_cost is None else self.unlabelled_cost

    @property
    def planned_class_costs(self) -> NDArray[np.float32]:
        """The class costs a segmentation node plans with: +inf for the non-traversable."""
        costs = np.asarray(self.class_costs, dtype=np.float32)
        return np.where(np.isin(np.arange(len(costs)), self.non_traversable), np.inf, costs)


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


# The loop, its map sources and planners


class MapAnswer(NamedTuple):
    """A frame's segmentation for a requested setting.

    ``plan``: plans on the cost map the source made for the request (the graph's planner), or
    None: the loop plans with its injected planner.
    """

    segmentation: Segmentation
    plan: PlanFn | None = None


class MapSource(Protocol):
    """Where the loop gets segmentations from."""

    def segment(self, frame: PreparedFrame, request: Setting) -> MapAnswer | str:
        """The frame's segmentation for ``request``, or why there is none (skips the frame)."""
        ...

    def ground_truth(self, frame: PreparedFrame, cost: NDArray[np.float32]) -> None:
        """The ground-truth cost map of a frame is evaluated (e.g. publish it)."""
        ...


def astar_planner(cost: NDArray[np.floating]) -> PlanFn:
    """The in-process planner: A* on ``cost`` (the planner node's algorithm)."""

    def plan_fn(start: Cell, goal: Cell) -> NDArray[np.integer]:
        return plan(cost, start, goal).path

    return plan_fn


class SegmenterSource:
    """Segments in-process; one segmentation per frame and (method, T, K, measure)."""

    def __init__(self, segmenter: Segmenter, config: EvaluationConfig) -> None:
        self._segmenter = segmenter
        self._costs = np.asarray(config.class_costs, dtype=np.float32)
        self._cache: dict[tuple[int, tuple[str, int, int, str]], Segmentation] = {}

    def segment(self, frame: PreparedFrame, request: Setting) -> MapAnswer | str:
        """Segment the frame (or reuse its segmentation for another λ)."""
        key = (frame.index, request.segmentation_key)
        if key not in self._cache:
            if any(k[1] != key[1] for k in self._cache):
                self._cache.clear()  # the requests come grouped by key
            height, width = frame.labels.shape
            self._cache[key] = self._segmenter.segment(
                frame.image,
                method=request.segmenter_method,
                num_samples=max(request.num_samples, 1),
                num_bootstraps=max(request.num_bootstraps, 1),
                measure=request.measure,
                class_costs=self._costs,
                output_size=(height, width),
            )
        return MapAnswer(self._cache[key])

    def ground_truth(self, frame: PreparedFrame, cost: NDArray[np.float32]) -> None:
        """Nothing to do in-process."""


def map_mismatch(
    request: Setting,
    config: EvaluationConfig,
    *,
    method: str,
    measure: str,
    num_samples: int,
    risk_weight: float,
    class_costs: Sequence[float],
) -> str | None:
    """Why a received cost map was not made with ``request``'s settings, or None.

    Checks the method, the measure, T/K (``num_samples``: T, K or T + K), λ and the class costs
    (+inf for the non-traversable ones). ``combined`` maps carry only T + K.
    """
    wanted: list[tuple[str, object, object]] = [
        ('method', request.segmenter_method, method),
        ('measure', request.measure, measure),
        ('T/K', request.samples, num_samples),
    ]
    problems = [f'{name} {got!r} (wanted {want!r})' for name, want, got in wanted if want != got]
    if not math.isclose(risk_weight, request.risk_weight, rel_tol=1e-6, abs_tol=1e-6):
        problems.append(f'λ {risk_weight:g} (wanted {request.risk_weight:g})')
    costs = np.asarray(class_costs, dtype=np.float64)
    expected = config.planned_class_costs.astype(np.float64)
    if costs.shape != expected.shape or not np.allclose(costs, expected, rtol=1e-6):
        problems.append(f'class costs {costs.tolist()} (wanted {expected.tolist()})')
    return '; '.join(problems) or None


def _grouped(config_settings: Sequence[Setting]) -> dict[Setting, list[Setting]]:
    """The requests (settings the source makes maps for), grouped by segmentation key."""
    out: dict[Setting, list[Setting]] = {}
    for s in config_settings:
        out.setdefault(s.request, []).append(s)
    order = {key: i for i, key in enumerate(dict.fromkeys(r.segmentation_key for r in out))}
    return dict(sorted(out.items(), key=lambda item: order[item[0].segmentation_key]))


def _control_uncertainty(
    method: str, answers: Sequence[MapAnswer | None], index: int, frame: PreparedFrame
) -> NDArray[np.float32]:
    answer = answers[index]
    assert answer is not None
    seg = answer.segmentation
    if method == 'constant':
        return np.full(seg.uncertainty.shape, seg.uncertainty.mean(), dtype=np.float32)
    if method == 'oracle':
        return np.asarray(np.abs(seg.class_cost - frame.gt_cost), dtype=np.float32)
    others = [a for a in (*answers[index + 1 :], *answers[:index]) if a is not None]
    other = (others[0] if others else answer).segmentation.uncertainty  # placebo: the next
    height, width = seg.uncertainty.shape
    if other.shape != (height, width):
        return np.asarray(cv2.resize(other, (width, height)), dtype=np.float32)
    return other


class _PerceptionTally:
    """Accumulates :class:`Perception` frame by frame."""

    def __init__(self, name: str, measure: str, num_classes: int) -> None:
        self.name, self.measure = name, measure
        self.confusion = np.zeros((num_classes, num_classes), dtype=np.int64)
        self.calibration = Calibration(15)
        self.scores: dict[str, list[NDArray[np.float32]]] = {measure: [], '1-max_prob': []}
        self.errors: list[NDArray[np.bool_]] = []
        self.cost_error: list[NDArray[np.float32]] = []

    def add(self, seg: Segmentation, frame: PreparedFrame) -> None:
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


def run_evaluation(
    bag: Path,
    account: FrameAccount,
    frames: Sequence[PreparedFrame],
    config: EvaluationConfig,
    source: MapSource,
    planner: Planner = astar_planner,
    *,
    progress: bool | None = None,
) -> Evaluation:
    """Evaluate every setting of ``config`` on every prepared frame: the one evaluation loop.

    The settings are visited by request (the map a source makes; a control's is its base's),
    grouped by segmentation, then frame by frame; each request's own setting is planned with the
    answer's ``plan`` where it has one, everything else with ``planner``. A frame without an
    answer for some request is reported skipped and left out of every setting. ``account``:
    the bag's frames so far (:func:`prepare_frames`); ``evaluated`` is set here.
    """
    definition = config.surprise
    records: list[PathRecord] = []
    timings: dict[Setting, list[float]] = {s: [] for s in config.settings}
    failed: dict[int, SkippedFrame] = {}
    perception: dict[tuple[str, int, int, str], _PerceptionTally] = {}
    figure = (
        QualitativeFrame(frames[0].index, frames[0].image, frames[0].labels) if frames else None
    )
    non_traversable = config.non_traversable
    groups = _grouped(config.settings)
    disable = None if progress is None else not progress
    bar = tqdm(total=len(groups) * len(frames), desc='maps', unit='map', disable=disable)

    def score(
        setting: Setting, frame: PreparedFrame, class_cost: NDArray[np.floating], plan_fn: PlanFn
    ) -> None:
        results = evaluate_paths(frame.pairs, plan_fn, class_cost, frame.gt_cost, definition)
        if figure is not None and frame.index == figure.index and results[0].path is not None:
            figure.paths[setting] = results[0].path
        records.extend(
            PathRecord(setting, frame.index, frame.stamp_ns, r._replace(path=None))
            for r in results
        )

    for request, scored in groups.items():
        if request.method == 'ground_truth':
            for frame in frames:
                source.ground_truth(frame, frame.gt_cost)
                cost = risk_aware_cost(
                    frame.gt_cost,
                    np.zeros_like(frame.gt_cost),
                    0.0,
                    labels=frame.labels,
                    non_traversable=non_traversable,
                )
                score(request, frame, frame.gt_cost, planner(cost))
                timings[request].append(0.0)
                bar.update()
            continue
        key = request.segmentation_key
        tally = None
        if key not in perception:
            tally = perception[key] = _PerceptionTally(
                perception_name(request), request.measure, len(AEROSCAPES_CLASSES)
            )
        answers: list[MapAnswer | None] = []
        for frame in frames:
            answer = source.segment(frame, request)
            bar.update()
            if isinstance(answer, str):
                failed.setdefault(frame.index, SkippedFrame(frame.index, frame.stamp_ns, answer))
                answers.append(None)
                continue
            answers.append(answer)
            seg = answer.segmentation
            if tally is not None:
                tally.add(seg, frame)
            if figure is not None and frame.index == figure.index:
                figure.segmentations.setdefault(request.method, seg)
            if request in scored:
                cost = risk_aware_cost(
                    seg.class_cost,
                    seg.uncertainty,
                    request.risk_weight,
                    labels=seg.labels,
                    non_traversable=non_traversable,
                )
                score(request, frame, seg.class_cost, answer.plan or planner(cost))
                timings[request].append(float(seg.inference_ms))
        for setting in scored:
            if setting == request:
                continue
            for index, frame in enumerate(frames):
                stored = answers[index]
                if stored is None:
                    continue
                seg = stored.segmentation
                cost = risk_aware_cost(
                    seg.class_cost,
                    _control_uncertainty(setting.method, answers, index, frame),
                    setting.risk_weight,
                    labels=seg.labels,
                    non_traversable=non_traversable,
                )
                score(setting, frame, seg.class_cost, planner(cost))
                timings[setting].append(float(seg.inference_ms))
    bar.close()
    records = [r for r in records if r.frame_index not in failed]
    account.skipped.extend(failed.values())
    account.evaluated = len(frames) - len(failed)
    return Evaluation(
        bag,
        config,
        account,
        summarize_all(config, records, timings),
        records,
        figure,
        machine(),
        perception=[t.result() for t in perception.values()],
    )


def evaluate_bag(
    bag: Path,
    segmenter: Segmenter | None,
    config: EvaluationConfig,
    *,
    progress: bool | None = None,
) -> Evaluation:
    """Evaluate every setting of ``config`` on every frame of ``bag``, segmenting in-process.

    Each frame is segmented once per (method, T, K, measure) and that segmentation is reused
    for every λ and control. ``segmenter`` may be None when only ``ground_truth`` is evaluated.
    ``progress``: show a progress bar (None: only on a terminal).
    """
    if segmenter is None and any(s.method != 'ground_truth' for s in config.settings):
        msg = 'a segmenter is needed for methods other than ground_truth'
        raise EvaluationError(msg)
    account, frames = prepare_frames(bag, config, progress=progress)
    source: MapSource = _NoSegmenter() if segmenter is None else SegmenterSource(segmenter, config)
    evaluation = run_evaluation(bag, account, frames, config, source, progress=progress)
    if segmenter is not None:
        evaluation.models = describe_models(segmenter)
    return evaluation


class _NoSegmenter:
    def segment(self, frame: PreparedFrame, request: Setting) -> MapAnswer | str:
        raise EvaluationError('a segmenter is needed for methods other than ground_truth')

    def ground_truth(self, frame: PreparedFrame, cost: NDArray[np.float32]) -> None:
        pass


def summarize_all(
    config: EvaluationConfig,
    records: Sequence[PathRecord],
    inference_ms: Mapping[Setting, Sequence[float]],
) -> list[MethodSummary]:
    """Summarise each setting's records, paired with the deterministic and ground-truth ones."""
    by_setting: dict[Setting, list[PathRecord]] = {s: [] for s in config.settings}
    for record in records:
        by_setting[record.setting].append(record)
    baseline = next((s for s in config.settings if s.method == 'deterministic'), None)
    optimal = next((s for s in config.settings if s.method == 'ground_truth'), None)
    return [
        summarize(
            s,
            by_setting[s],
            inference_ms.get(s, ()),
            None if baseline in (None, s) else by_setting[baseline],
            None if optimal is None else by_setting[optimal],
            seed=config.seed,
            ci_unit=config.ci_unit,
        )
        for s in config.settings
    ]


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
    from riskaware_nav.perception.checkpoint import bootstrap_checkpoint, default_weights_dir
    from riskaware_nav.perception.sampler import Segmenter

    if checkpoints:
        return Segmenter.from_checkpoints(checkpoints[0], checkpoints[1:], device=device)
    folder = default_weights_dir()
    members = itertools.count()
    shipped = next(k for k in members if not (folder / bootstrap_checkpoint(k)).is_file())
    return Segmenter.default(num_bootstraps=shipped, device=device)
