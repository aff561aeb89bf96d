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
  paths and with the ground-truth optimal paths of the same pairs, planned on the world's cost).
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from riskaware_nav.evaluation.frames import FrameAccount, SkippedFrame
from riskaware_nav.evaluation.loop import machine
from riskaware_nav.evaluation.pairs import evaluate_paths, gt_cost_map
from riskaware_nav.evaluation.settings import EvaluationError, Setting
from riskaware_nav.evaluation.summaries import MethodSummary, PathRecord, summarize
from riskaware_nav.io.bags import read_frames
from riskaware_nav.maps.fusion import FUSION_RULES, FusedMap, quantise_probabilities
from riskaware_nav.maps.poses import PoseBuffer
from riskaware_nav.maps.projection import (
    ProjectionError,
    camera_pose,
    project_layers,
    view_ground,
)
from riskaware_nav.planning.planner import plan
from riskaware_nav.semantics.classes import DEFAULT_CLASS_COSTS, IGNORE_LABEL
from riskaware_nav.synthesis.flight import read_flight

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

    from numpy.typing import NDArray

    from riskaware_nav.perception.sampler import Segmenter

__all__ = ['FlightEvaluation', 'FusedResult', 'evaluate_flight']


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
    pairs' seed.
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


def _accuracy(predicted: NDArray[np.uint8], truth: NDArray[np.uint8]) -> tuple[int, int]:
    """Correct and counted cells: where the truth is labelled and a prediction exists."""
    counted = (truth != IGNORE_LABEL) & (predicted != IGNORE_LABEL)
    return int(np.count_nonzero(counted & (predicted == truth))), int(np.count_nonzero(counted))


def _long_pairs(
    candidates: NDArray[np.bool_], n: int, min_distance: float, seed: int
) -> NDArray[np.int64]:
    """Up to ``n`` start/goal pairs (n×2×2 cells) of ``candidates`` at least this far apart."""
    cells = np.argwhere(candidates)
    if len(cells) < 2:
        msg = f'the fused maps cover {len(cells)} traversable labelled cells, 2 are needed'
        raise EvaluationError(msg)
    rng = np.random.default_rng([seed, 31])
    pairs = []
    for _ in range(200 * n):
        a, b = cells[rng.choice(len(cells), 2, replace=False)]
        if math.dist(a, b) >= min_distance:
            pairs.append([a, b])
            if len(pairs) == n:
                break
    if not pairs:
        msg = f'no two covered cells are {min_distance:.0f} cells apart: the flight is too short'
        raise EvaluationError(msg)
    return np.asarray(pairs, np.int64)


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
) -> FlightEvaluation:
    """Fuse every frame of a flight bag under each rule and score the fused maps.

    ``view_weight``: τ of the ``log_probability`` rule (ground truth: one-hot probabilities).
    """
    flight = read_flight(bag)
    area = flight.world_geometry
    costs = np.asarray(class_costs, np.float32)
    maps = {rule: FusedMap(area, rule, costs, view_weight=view_weight) for rule in rules}
    poses = PoseBuffer(tolerance=0.0, max_speed=math.inf)
    for stamp, (position, quaternion) in sorted(flight.poses.items()):
        poses.add(stamp, functools.partial(camera_pose, position, quaternion))
    account = FrameAccount()
    correct = counted = projected_correct = projected_counted = 0
    footprint = 0.0
    fuse_times: dict[str, list[float]] = {rule: [] for rule in rules}
    for frame in read_frames(bag):
        account.total += 1
        if frame.skip_reason is not None or frame.image is None or frame.labels is None:
            account.skipped.append(
                SkippedFrame(frame.index, frame.stamp_ns, 'unusable_frame', str(frame.skip_reason))
            )
            continue
        assert frame.stamp_ns is not None
        height, width = frame.labels.shape
        if setting.method == 'ground_truth':
            labels = frame.labels
            class_cost = gt_cost_map(frame.labels, costs)
            uncertainty = np.zeros_like(class_cost)
            # One-hot; an unlabelled pixel is even (no evidence).
            table = np.vstack([np.eye(len(costs)), np.full(len(costs), 1 / len(costs))])
            probabilities = table[np.where(labels == IGNORE_LABEL, len(costs), labels)]
        else:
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
            labels, class_cost, uncertainty = seg.labels, seg.class_cost, seg.uncertainty
            assert seg.class_probabilities is not None  # asked for
            probabilities = seg.class_probabilities
        ok, n = _accuracy(labels, frame.labels)
        correct, counted = correct + ok, counted + n
        try:
            pose = poses.match(frame.stamp_ns)
            camera = flight.camera.scaled(height, width)
            start = time.perf_counter()
            projection = project_layers(
                camera, pose, area, [labels, class_cost, uncertainty], max_range=max_range
            )
            projected = time.perf_counter() - start
        except (ProjectionError, ValueError) as exc:
            account.skipped.append(
                SkippedFrame(frame.index, frame.stamp_ns, 'no_projection', str(exc))
            )
            continue
        seen_rows, seen_cols = (
            np.nonzero(projection.valid.any(axis=1))[0],
            np.nonzero(projection.valid.any(axis=0))[0],
        )
        if seen_rows.size:
            extent = (seen_rows[-1] - seen_rows[0] + 1, seen_cols[-1] - seen_cols[0] + 1)
            footprint = max(footprint, math.hypot(*extent))
        r0, c0, rows, cols = projection.window
        seen = np.where(projection.valid, projection.layers[0], IGNORE_LABEL).astype(np.uint8)
        ok, n = _accuracy(seen, flight.world_labels[r0 : r0 + rows, c0 : c0 + cols])
        projected_correct, projected_counted = projected_correct + ok, projected_counted + n
        for rule, fused in maps.items():
            start = time.perf_counter()
            if rule == 'log_probability':  # the core projects the frame's cells itself
                quanta = quantise_probabilities(probabilities)
                fused.fuse(view_ground(camera, pose, area, max_range=max_range), quanta)
                fuse_times[rule].append(time.perf_counter() - start)
                continue
            fused.fuse(projection)
            fuse_times[rule].append(projected + time.perf_counter() - start)
        account.evaluated += 1
    if not account.evaluated:
        msg = f'no frame of {bag} could be fused'
        raise EvaluationError(msg)
    distance = footprint if min_distance is None else min_distance
    world_cost = gt_cost_map(flight.world_labels, costs)
    known = next(iter(maps.values())).known()
    traversable = (flight.world_labels != IGNORE_LABEL) & np.isfinite(world_cost)
    drawn = _long_pairs(known & traversable, pairs, distance, seed)
    truth = Setting('ground_truth', 0.0, 0, 0)
    optimal = [
        PathRecord(truth, 0, 0, r._replace(path=None))
        for r in evaluate_paths(
            drawn, lambda a, b: plan(world_cost, a, b).path, world_cost, world_cost
        )
    ]
    records: dict[str, list[PathRecord]] = {}
    for rule, fused in maps.items():
        cost = fused.cost(setting.risk_weight)

        def plan_fn(start: tuple[int, int], goal: tuple[int, int]) -> NDArray[np.int64]:
            return plan(cost, start, goal).path  # noqa: B023 - called inside this iteration

        results = evaluate_paths(drawn, plan_fn, fused.class_cost, world_cost)
        records[rule] = [
            PathRecord(setting, 0, 0, r if r.pair == 0 else r._replace(path=None)) for r in results
        ]
    baseline = records.get('latest')
    out = []
    for rule, fused in maps.items():
        ok, n = _accuracy(fused.labels, flight.world_labels)
        summary = summarize(  # one world, not frames: bootstrap over paths
            setting,
            records[rule],
            [],
            baseline if rule != 'latest' else None,
            optimal,
            seed=seed,
            ci_unit='path',
        )
        out.append(FusedResult(rule, ok / max(n, 1), fused.coverage(), summary))
    return FlightEvaluation(
        bag,
        setting,
        account,
        correct / max(counted, 1),
        projected_correct / max(projected_counted, 1),
        distance,
        out,
        {rule: 1e3 * float(np.median(times)) for rule, times in fuse_times.items()},
        machine(),
        maps,
        records,
        flight.world_labels,
        seed,
    )
