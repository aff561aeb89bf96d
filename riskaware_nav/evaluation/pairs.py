"""Start/goal pairs of a frame and the surprise factor of the paths planned between them.

N start/goal pairs are drawn on traversable ground-truth cells (seeded, the same pairs for every
setting), each planned on a setting's cost map; expected E = Σ L(p) along the path (cost of the
predicted class), actual A = Σ cost of the ground-truth class along the path, surprise =
|E − A| / A (or another of :data:`~riskaware_nav.evaluation.metrics.SURPRISE_DEFINITIONS`).
Ground-truth pixels labelled 255 (unlabelled) count at ``unlabelled_cost``, by default
Background's.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from riskaware_nav.evaluation.metrics import surprise_factor
from riskaware_nav.evaluation.settings import EvaluationError
from riskaware_nav.planning.planner import PlanningError
from riskaware_nav.semantics.classes import IGNORE_LABEL

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable

    from numpy.typing import NDArray

    PlanFn = Callable[[tuple[int, int], tuple[int, int]], NDArray[np.integer]]
    """``plan_fn(start, goal) -> path`` (N×2 cells); raises ``planner.PlanningError``."""

__all__ = ['Cell', 'PathResult', 'draw_pairs', 'evaluate_paths', 'gt_cost_map']

Cell = tuple[int, int]
"""A grid cell, (row, column)."""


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
