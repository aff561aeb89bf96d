"""The surprise-factor evaluation of a bag (the paper's Results section): one loop for both paths.

For every frame and every setting (method, λ, T, K, measure): the frame's start/goal pairs
(:mod:`~riskaware_nav.evaluation.pairs`) are planned on that setting's cost map
C = L + λ·V̂ and scored with the surprise factor, then summarised per setting
(:mod:`~riskaware_nav.evaluation.summaries`).

:func:`run_evaluation` is the loop over settings, frames and pairs. Where the segmentations come
from (a :class:`MapSource`) and how a cost map is planned on (a :data:`Planner`) are injected:
``riskaware-nav evaluate`` segments in-process (:class:`SegmenterSource`, :func:`evaluate_bag`),
``evaluator_node`` asks the node graph and plans through the planner node.
"""

from __future__ import annotations

import math
import os
import platform
import sys
from importlib import metadata
from typing import TYPE_CHECKING, NamedTuple, Protocol

import cv2
import numpy as np
from tqdm import tqdm

from riskaware_nav.evaluation.frames import (
    Evaluation,
    FrameAccount,
    FrameSegmentation,
    PreparedFrame,
    QualitativeFrame,
    SkippedFrame,
    prepare_frames,
)
from riskaware_nav.evaluation.pairs import evaluate_paths
from riskaware_nav.evaluation.segmentation_quality import PerceptionTally, perception_name
from riskaware_nav.evaluation.settings import EvaluationError
from riskaware_nav.evaluation.summaries import PathRecord, summarize_all
from riskaware_nav.maps.costmap import risk_aware_cost
from riskaware_nav.planning.planner import plan
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence
    from pathlib import Path

    from numpy.typing import NDArray

    from riskaware_nav.evaluation.pairs import Cell, PlanFn
    from riskaware_nav.evaluation.settings import EvaluationConfig, Setting
    from riskaware_nav.perception.sampler import Segmenter

    Planner = Callable[[NDArray[np.floating]], PlanFn]
    """``planner(cost) -> plan_fn`` planning on the cost map ``cost``."""

__all__ = [
    'MapAnswer',
    'MapSource',
    'SegmenterSource',
    'astar_planner',
    'describe_models',
    'evaluate_bag',
    'machine',
    'map_mismatch',
    'run_evaluation',
]


class MapAnswer(NamedTuple):
    """A frame's segmentation for a requested setting.

    ``plan``: plans on the cost map the source made for the request (the graph's planner), or
    None: the loop plans with its injected planner.
    """

    segmentation: FrameSegmentation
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
        self._cache: dict[tuple[int, tuple[str, int, int, str, float]], FrameSegmentation] = {}

    def segment(self, frame: PreparedFrame, request: Setting) -> MapAnswer | str:
        """Segment the frame (or reuse its segmentation for another λ)."""
        key = (frame.index, request.segmentation_key)
        if key not in self._cache:
            if any(k[1] != key[1] for k in self._cache):
                self._cache.clear()  # the requests come grouped by key
            height, width = frame.labels.shape
            seg = self._segmenter.segment(
                frame.image,
                method=request.segmenter_method,
                num_samples=max(request.num_samples, 1),
                num_bootstraps=max(request.num_bootstraps, 1),
                measure=request.measure,
                class_costs=self._costs,
                output_size=(height, width),
                cvar_alpha=request.cvar_alpha,
            )
            self._cache[key] = FrameSegmentation(
                seg.labels, seg.class_cost, seg.uncertainty, seg.confidence, seg.inference_ms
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
    cvar_alpha: float = 0.0,
) -> str | None:
    """Why a received cost map was not made with ``request``'s settings, or None.

    Checks the method, the measure, T/K (``num_samples``: T, K or T + K), λ, the class costs
    (+inf for the non-traversable ones) and, for ``cvar``, α. ``combined`` maps carry only T + K.
    """
    wanted: list[tuple[str, object, object]] = [
        ('method', request.segmenter_method, method),
        ('measure', request.measure, measure),
        ('T/K', request.samples, num_samples),
    ]
    problems = [f'{name} {got!r} (wanted {want!r})' for name, want, got in wanted if want != got]
    if not math.isclose(risk_weight, request.risk_weight, rel_tol=1e-6, abs_tol=1e-6):
        problems.append(f'λ {risk_weight:g} (wanted {request.risk_weight:g})')
    if request.measure == 'cvar' and not math.isclose(
        cvar_alpha, request.cvar_alpha, rel_tol=1e-6
    ):
        problems.append(f'cvar_alpha {cvar_alpha:g} (wanted {request.cvar_alpha:g})')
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
    perception: dict[tuple[str, int, int, str, float], PerceptionTally] = {}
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
            tally = perception[key] = PerceptionTally(
                perception_name(request), request.measure, len(AEROSCAPES_CLASSES)
            )
        answers: list[MapAnswer | None] = []
        for frame in frames:
            answer = source.segment(frame, request)
            bar.update()
            if isinstance(answer, str):
                failed.setdefault(
                    frame.index, SkippedFrame(frame.index, frame.stamp_ns, 'no_map', answer)
                )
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


def describe_models(segmenter: Segmenter) -> dict[str, str]:
    """Describe the segmenter's models (for the report): which weights gave the numbers."""
    meta = segmenter.meta
    height, width = meta.input_size
    return {
        'reference model': f'{meta.arch}, width {meta.width:g}, input {height}×{width}',
        'dropout model': 'yes' if segmenter.has_dropout_model else 'no',
        'bootstrap members': str(segmenter.num_bootstrap_models),
        'device': str(segmenter.device),
        'temperature': ', '.join(f'{t:.4g}' for t in segmenter.temperatures),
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
    """Describe the machine the evaluation runs on (for the report).

    torch's threads and accelerator are those of the torch this process has loaded to segment
    (``unknown`` where it segments nowhere: the evaluation itself never loads torch).
    """
    torch = sys.modules.get('torch')
    unknown = 'unknown (torch not loaded)'
    accelerator = threads = unknown
    if torch is not None:
        threads = str(torch.get_num_threads())
        accelerator = torch.cuda.get_device_name(0) if torch.cuda.is_available() else 'CPU only'
    try:
        version = metadata.version('torch')
    except metadata.PackageNotFoundError:
        version = 'not installed'
    return {
        'platform': platform.platform(),
        'processor': platform.processor() or platform.machine(),
        'cpus': str(os.cpu_count()),
        'load average (1, 5, 15 min)': ', '.join(f'{v:.2f}' for v in os.getloadavg()),
        'python': platform.python_version(),
        'torch': version,
        'torch_threads': threads,
        'accelerator': accelerator,
    }
