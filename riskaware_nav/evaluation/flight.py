"""Evaluation of fused maps on a flight bag: accuracy, coverage and surprise of long paths.

Every frame of the bag is segmented once, placed by its pose (:mod:`riskaware_nav.maps.poses`) and
projected into the world's area (:mod:`riskaware_nav.maps.projection`), then fused under each rule
(:mod:`riskaware_nav.maps.fusion`); ``ground_truth`` fuses the frames' own ground-truth labels
instead (V̂ = 0), which measures what projection and resampling alone lose. Per rule:

- pixel accuracy of the fused labels against the world's ground truth, over the covered cells
  the world labels, next to the per-frame accuracy: in the image (against the frame's own
  labels) and projected (each frame's projected map alone against the world, the fused map's
  baseline in the same cells);
- coverage: the fraction of the area's cells that some frame saw;
- the surprise factor of start/goal pairs drawn on traversable covered ground-truth cells at
  least ``min_distance`` cells apart (by default the longest diagonal of the bounding box of
  any frame's footprint, so every path is longer than a single frame), planned on the fused
  C = L + λ·V̂ (unknown cells impassable), expected = Σ fused L, actual = Σ the world's
  ground-truth class cost (:func:`riskaware_nav.evaluation.pairs.evaluate_paths`, summarised
  by :func:`riskaware_nav.evaluation.summaries.summarize`, paired with the ``latest`` rule's
  paths and with the ground-truth optimal paths of the same pairs, planned on the world's cost);
  ``measure='expected_cost'`` plans ``log_probability`` on C = E_post[L] + λ·V̂ and expects
  Σ E_post[L] (:func:`planning_maps`).

The work is split so a set of flights can try many τ and λ cheaply: :func:`observe_flight`
segments and projects a flight once, :func:`fuse_views` fuses it under a rule and τ,
:mod:`riskaware_nav.evaluation.flight_paths` draws the pairs once per flight and plans them;
:func:`evaluate_flight` does all three.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from riskaware_nav.evaluation.flight_paths import references, score_paths
from riskaware_nav.evaluation.frames import FrameAccount, SkippedFrame
from riskaware_nav.evaluation.loop import machine
from riskaware_nav.evaluation.pairs import gt_cost_map
from riskaware_nav.evaluation.settings import EvaluationError, Setting
from riskaware_nav.evaluation.summaries import MethodSummary, PathRecord, summarize
from riskaware_nav.io.bags import read_frames
from riskaware_nav.maps.fusion import (
    FUSION_RULES,
    FusedMap,
    quantise_probabilities,
)
from riskaware_nav.maps.poses import PoseBuffer
from riskaware_nav.maps.projection import (
    GroundView,
    ProjectionError,
    camera_pose,
    project_layers,
    view_ground,
)
from riskaware_nav.semantics.classes import DEFAULT_CLASS_COSTS, IGNORE_LABEL
from riskaware_nav.synthesis.flight import FlightBag, read_flight

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

    from numpy.typing import NDArray

    from riskaware_nav.evaluation.flight_paths import References
    from riskaware_nav.io.bags import Frame
    from riskaware_nav.maps.projection import Projection
    from riskaware_nav.perception.sampler import Segmenter

__all__ = [
    'PLANNING_MEASURES',
    'FlightEvaluation',
    'FlightViews',
    'FusedResult',
    'View',
    'evaluate_flight',
    'evaluate_views',
    'fuse_views',
    'labelled_accuracy',
    'observe_flight',
    'planning_maps',
]

PLANNING_MEASURES = ('class_cost', 'expected_cost')
"""What a fused map's paths are planned on and expected to cost (:func:`planning_maps`)."""


class FusedResult(NamedTuple):
    """One fusion rule's map: accuracy and coverage against the world, and its paths."""

    rule: str
    accuracy: float
    coverage: float
    summary: MethodSummary


@dataclass
class FlightEvaluation:
    """The result of :func:`evaluate_flight`; ``fuse_ms``: median projection + fusion time.

    ``records``: every planned pair per rule (pair 0 keeps its path, for the plots);
    ``world_labels``: the world's ground truth the fused maps are scored on; ``seed``: the
    pairs' seed; ``requested_pairs``: the pairs asked for (``records`` may hold fewer: the
    covered ground had no more this far apart); ``covered_optimal``: the ground-truth optimal
    paths inside the covered cells, ``optimal`` on the whole world; ``measure``,
    ``view_weight``: what the paths were planned on (:func:`planning_maps`) and τ.
    """

    bag: Path
    setting: Setting
    frames: FrameAccount
    frame_accuracy: float
    projected_frame_accuracy: float
    min_distance: float
    results: list[FusedResult]
    fuse_ms: dict[str, float]
    machine: dict[str, str]
    maps: dict[str, FusedMap]
    records: dict[str, list[PathRecord]]
    world_labels: NDArray[np.uint8]
    seed: int
    requested_pairs: int = 0
    optimal: list[PathRecord] = field(default_factory=list)
    covered_optimal: list[PathRecord] = field(default_factory=list)
    measure: str = 'class_cost'
    view_weight: float = 1.0

    @property
    def pairs(self) -> int:
        """The pairs drawn and planned (the same for every rule)."""
        return len(next(iter(self.records.values()), []))


def labelled_accuracy(predicted: NDArray[np.uint8], truth: NDArray[np.uint8]) -> tuple[int, int]:
    """Correct and counted cells: where the truth is labelled and a prediction exists."""
    counted = (truth != IGNORE_LABEL) & (predicted != IGNORE_LABEL)
    return int(np.count_nonzero(counted & (predicted == truth))), int(np.count_nonzero(counted))


class View(NamedTuple):
    """One fused frame: its projected labels, L, V̂; where it lies (for the core) and its quanta.

    ``project_ms``: the time the labels, L, V̂ projection took; ``source_ms`` the ground view's.
    """

    projection: Projection
    sources: GroundView
    quanta: NDArray[np.uint8]
    project_ms: float
    source_ms: float


@dataclass
class FlightViews:
    """A flight's frames, segmented and projected once, ready to fuse under any rule and τ.

    ``frame_accuracy``/``projected_frame_accuracy``: per-frame pixel accuracy in the images
    and projected onto the world (each view of a cell counts: :meth:`view_counts` has them per
    cell); ``footprint``: the longest diagonal (cells) of any frame's
    footprint; ``references``: the pairs drawn so far and their optimal paths.
    """

    bag: Path
    setting: Setting
    flight: FlightBag
    class_costs: NDArray[np.float32]
    frames: FrameAccount
    views: list[View]
    frame_accuracy: float
    projected_frame_accuracy: float
    footprint: float
    references: dict[tuple[int, int, float], References] = field(default_factory=dict)

    def covered(self) -> NDArray[np.bool_]:
        """The world's cells some frame saw."""
        seen = np.zeros(self.flight.world_labels.shape, np.bool_)
        for view in self.views:
            r0, c0, rows, cols = view.projection.window
            seen[r0 : r0 + rows, c0 : c0 + cols] |= view.projection.valid
        return seen

    def view_counts(self) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
        """Per world cell: the views that saw it, and those whose projected label is right."""
        views = np.zeros(self.flight.world_labels.shape, np.int32)
        right = np.zeros_like(views)
        for view in self.views:
            r0, c0, rows, cols = view.projection.window
            truth = self.flight.world_labels[r0 : r0 + rows, c0 : c0 + cols]
            valid = view.projection.valid
            views[r0 : r0 + rows, c0 : c0 + cols] += valid
            right[r0 : r0 + rows, c0 : c0 + cols] += valid & (view.projection.layers[0] == truth)
        return views, right

    @property
    def world_cost(self) -> NDArray[np.float32]:
        """The cost of the world's ground-truth class in each cell."""
        return gt_cost_map(self.flight.world_labels, self.class_costs)


def _frame_layers(
    frame: Frame, segmenter: Segmenter | None, setting: Setting, costs: NDArray[np.float32]
) -> tuple[list[NDArray[Any]], NDArray[np.floating]]:
    """A frame's labels, L, V̂ and its class probabilities (H×W×classes) under ``setting``."""
    assert frame.labels is not None and frame.image is not None
    height, width = frame.labels.shape
    if setting.method == 'ground_truth':
        class_cost = gt_cost_map(frame.labels, costs)
        # One-hot; an unlabelled pixel is even (no evidence).
        table = np.vstack([np.eye(len(costs)), np.full(len(costs), 1 / len(costs))])
        probabilities = table[np.where(frame.labels == IGNORE_LABEL, len(costs), frame.labels)]
        return [frame.labels, class_cost, np.zeros_like(class_cost)], probabilities
    if segmenter is None:
        msg = f'a segmenter is needed for {setting.method}'
        raise EvaluationError(msg)
    seg = segmenter.segment(
        frame.image,
        method=setting.method,
        num_samples=max(setting.num_samples, 1),
        num_bootstraps=max(setting.num_bootstraps, 1),
        class_costs=costs,
        output_size=(height, width),
        class_probabilities=True,
    )
    assert seg.class_probabilities is not None  # asked for
    return [seg.labels, seg.class_cost, seg.uncertainty], seg.class_probabilities


def observe_flight(
    bag: Path,
    segmenter: Segmenter | None,
    setting: Setting,
    *,
    max_range: float = 200.0,
    class_costs: NDArray[np.floating] = DEFAULT_CLASS_COSTS,
) -> FlightViews:
    """Segment every frame of a flight bag once and project it into the world's area.

    ``ground_truth`` takes the frames' own labels (V̂ = 0, one-hot probabilities).
    """
    flight = read_flight(bag)
    area = flight.world_geometry
    costs = np.asarray(class_costs, np.float32)
    poses = PoseBuffer(tolerance=0.0, max_speed=math.inf)
    for stamp, (position, quaternion) in sorted(flight.poses.items()):
        poses.add(stamp, functools.partial(camera_pose, position, quaternion))
    account = FrameAccount()
    correct = counted = projected_correct = projected_counted = 0
    footprint = 0.0
    views = []
    for frame in read_frames(bag):
        account.total += 1
        if frame.skip_reason is not None or frame.image is None or frame.labels is None:
            account.skipped.append(
                SkippedFrame(frame.index, frame.stamp_ns, 'unusable_frame', str(frame.skip_reason))
            )
            continue
        assert frame.stamp_ns is not None
        height, width = frame.labels.shape
        layers, probabilities = _frame_layers(frame, segmenter, setting, costs)
        ok, n = labelled_accuracy(layers[0], frame.labels)
        correct, counted = correct + ok, counted + n
        try:
            pose = poses.match(frame.stamp_ns)
            camera = flight.camera.scaled(height, width)
            start = time.perf_counter()
            projection = project_layers(camera, pose, area, layers, max_range=max_range)
            middle = time.perf_counter()
            sources = view_ground(camera, pose, area, max_range=max_range)  # log_probability's
            end = time.perf_counter()
        except (ProjectionError, ValueError) as exc:
            account.skipped.append(
                SkippedFrame(frame.index, frame.stamp_ns, 'no_projection', str(exc))
            )
            continue
        valid = projection.valid
        seen_rows, seen_cols = np.nonzero(valid.any(axis=1))[0], np.nonzero(valid.any(axis=0))[0]
        if seen_rows.size:
            extent = (seen_rows[-1] - seen_rows[0] + 1, seen_cols[-1] - seen_cols[0] + 1)
            footprint = max(footprint, math.hypot(*extent))
        r0, c0, rows, cols = projection.window
        seen = np.where(valid, projection.layers[0], IGNORE_LABEL).astype(np.uint8)
        ok, n = labelled_accuracy(seen, flight.world_labels[r0 : r0 + rows, c0 : c0 + cols])
        projected_correct, projected_counted = projected_correct + ok, projected_counted + n
        quanta = quantise_probabilities(probabilities)
        views.append(
            View(projection, sources, quanta, 1e3 * (middle - start), 1e3 * (end - middle))
        )
        account.evaluated += 1
    if not account.evaluated:
        msg = f'no frame of {bag} could be fused'
        raise EvaluationError(msg)
    return FlightViews(
        bag,
        setting,
        flight,
        costs,
        account,
        views,
        correct / max(counted, 1),
        projected_correct / max(projected_counted, 1),
        footprint,
    )


def fuse_views(
    observed: FlightViews, rule: str, view_weight: float = 1.0, *, view_geometry: bool = False
) -> tuple[FusedMap, float]:
    """The fused map of a flight's views under ``rule`` (τ = ``view_weight``).

    ``view_geometry``: ``log_probability`` weights each view by its viewing geometry as well
    (:class:`~riskaware_nav.maps.fusion.FusedMap`). Also returns the median projection +
    fusion ms per frame.
    """
    fused = FusedMap(
        observed.flight.world_geometry,
        rule,
        observed.class_costs,
        view_weight=view_weight,
        view_geometry=view_geometry,
    )
    times = []
    for view in observed.views:
        start = time.perf_counter()
        if rule == 'log_probability':
            fused.fuse(view.sources, view.quanta)
            times.append(view.source_ms + 1e3 * (time.perf_counter() - start))
        else:
            fused.fuse(view.projection)
            times.append(view.project_ms + 1e3 * (time.perf_counter() - start))
    return fused, float(np.median(times))


def planning_maps(
    fused: FusedMap, risk_weight: float, measure: str
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """The cost a path is planned on and the cost it is expected to have, per cell.

    ``class_cost``: C = L + λ·V̂, expected L (the fused argmax's class cost);
    ``expected_cost``: C = E_post[L] + λ·V̂, expected E_post[L] (the fused posterior's mean cost;
    ``log_probability`` only, other rules have no posterior and keep L).
    """
    if measure not in PLANNING_MEASURES:
        msg = f'unknown planning measure {measure!r} (choose from {", ".join(PLANNING_MEASURES)})'
        raise EvaluationError(msg)
    expected = measure == 'expected_cost' and fused.rule == 'log_probability'
    cost = fused.cost(risk_weight, expected=expected)
    return cost, fused.expected_cost() if expected else fused.class_cost


def evaluate_flight(
    bag: Path,
    segmenter: Segmenter | None,
    setting: Setting,
    *,
    rules: Sequence[str] = FUSION_RULES,
    pairs: int = 20,
    seed: int = 0,
    max_range: float = 200.0,
    min_distance: float | None = None,
    class_costs: NDArray[np.floating] = DEFAULT_CLASS_COSTS,
    view_weight: float = 1.0,
    measure: str = 'class_cost',
) -> FlightEvaluation:
    """Fuse every frame of a flight bag under each rule and score the fused maps.

    ``view_weight``: τ of the ``log_probability`` rule (ground truth: one-hot probabilities);
    ``measure``: what its paths are planned on (:func:`planning_maps`).
    """
    observed = observe_flight(
        bag, segmenter, setting, max_range=max_range, class_costs=class_costs
    )
    return evaluate_views(
        observed,
        rules=rules,
        pairs=pairs,
        seed=seed,
        min_distance=min_distance,
        view_weight=view_weight,
        risk_weight=setting.risk_weight,
        measure=measure,
    )


def evaluate_views(
    observed: FlightViews,
    *,
    rules: Sequence[str] = FUSION_RULES,
    pairs: int = 20,
    seed: int = 0,
    min_distance: float | None = None,
    view_weight: float = 1.0,
    risk_weight: float = 0.0,
    measure: str = 'class_cost',
) -> FlightEvaluation:
    """:func:`evaluate_flight` on a flight already segmented and projected."""
    maps, fuse_ms = {}, {}
    for rule in rules:
        maps[rule], fuse_ms[rule] = fuse_views(observed, rule, view_weight)
    setting = observed.setting._replace(risk_weight=risk_weight)
    reference = references(observed, pairs=pairs, seed=seed, min_distance=min_distance)
    records = {
        rule: score_paths(observed, reference, setting, planning_maps(fused, risk_weight, measure))
        for rule, fused in maps.items()
    }
    baseline = records.get('latest')
    out = []
    for rule, fused in maps.items():
        ok, n = labelled_accuracy(fused.labels, observed.flight.world_labels)
        summary = summarize(  # one world, not frames: bootstrap over paths
            setting,
            records[rule],
            [],
            baseline if rule != 'latest' else None,
            reference.optimal,
            seed=seed,
            ci_unit='path',
        )
        out.append(FusedResult(rule, ok / max(n, 1), fused.coverage(), summary))
    return FlightEvaluation(
        observed.bag,
        setting,
        observed.frames,
        observed.frame_accuracy,
        observed.projected_frame_accuracy,
        reference.distance,
        out,
        fuse_ms,
        machine(),
        maps,
        records,
        observed.flight.world_labels,
        seed,
        requested_pairs=pairs,
        optimal=reference.optimal,
        covered_optimal=reference.covered,
        measure=measure,
        view_weight=view_weight,
    )
