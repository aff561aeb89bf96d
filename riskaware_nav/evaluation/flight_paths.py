"""The long start/goal pairs of a flight and their paths: drawn once, planned on any map.

Pairs are drawn on the traversable cells some frame saw, at least a frame's footprint apart
(so every path is longer than a single frame); their ground-truth optimal paths are planned on
the world's cost, over the whole world and inside the covered cells, and kept with the flight's
views so every rule, τ and λ is scored on the same pairs against the same optima.
"""

from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from riskaware_nav.evaluation.pairs import evaluate_paths
from riskaware_nav.evaluation.settings import EvaluationError, Setting
from riskaware_nav.evaluation.summaries import PathRecord
from riskaware_nav.planning.planner import plan
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES, IGNORE_LABEL

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import NDArray

    from riskaware_nav.evaluation.flight import FlightViews

__all__ = ['References', 'path_surprises', 'references', 'score_paths']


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


def _plan_on(
    cost: NDArray[np.float32], start: tuple[int, int], goal: tuple[int, int]
) -> NDArray[np.int64]:
    """The A* path on ``cost``."""
    return plan(cost, start, goal).path


class References(NamedTuple):
    """A flight's drawn pairs and their ground-truth optimal paths.

    ``optimal``: on the whole world; ``covered``: inside the covered cells (the best a map of
    these cells allows); ``distance``: the least distance of a pair, cells.
    """

    pairs: NDArray[np.int64]
    optimal: list[PathRecord]
    covered: list[PathRecord]
    distance: float


def references(
    observed: FlightViews,
    *,
    pairs: int = 20,
    seed: int = 0,
    min_distance: float | None = None,
) -> References:
    """Long pairs on the covered traversable cells and their optimal paths (kept per flight).

    The same for every rule: drawn on the cells some frame saw (:meth:`FlightViews.covered`).
    Fewer than ``pairs`` are drawn when the covered ground has fewer this far apart.
    """
    distance = observed.footprint if min_distance is None else min_distance
    key = (pairs, seed, distance)
    known = observed.covered()
    if key in observed.references:
        return observed.references[key]
    world_cost = observed.world_cost
    traversable = (observed.flight.world_labels != IGNORE_LABEL) & np.isfinite(world_cost)
    drawn = _long_pairs(known & traversable, pairs, distance, seed)
    covered_cost = np.where(known, world_cost, np.inf).astype(np.float32)
    truth = Setting('ground_truth', 0.0, 0, 0)
    optimal, covered = (
        [
            PathRecord(truth, 0, 0, r._replace(path=None))
            for r in evaluate_paths(
                drawn, functools.partial(_plan_on, cost), world_cost, world_cost
            )
        ]
        for cost in (world_cost, covered_cost)
    )
    observed.references[key] = References(drawn, optimal, covered, distance)
    return observed.references[key]


def score_paths(
    observed: FlightViews,
    reference: References,
    setting: Setting,
    planning: tuple[NDArray[np.float32], NDArray[np.float32]],
    *,
    keep_paths: bool = False,
) -> list[PathRecord]:
    """Plan the reference pairs on ``planning``'s cost, expected: its mean cost (planning_maps).

    Pair 0 keeps its path (for the plots); every pair with ``keep_paths``.
    """
    cost, expected = planning
    results = evaluate_paths(
        reference.pairs, functools.partial(_plan_on, cost), expected, observed.world_cost
    )
    return [
        PathRecord(setting, 0, 0, r if keep_paths or r.pair == 0 else r._replace(path=None))
        for r in results
    ]


def path_surprises(
    records: Sequence[PathRecord],
    labels: NDArray[np.uint8],
    mean_map: NDArray[np.float32],
    world_labels: NDArray[np.uint8],
    world_cost: NDArray[np.float32],
) -> str:
    """The two (world class → fused class) pairs holding most of the paths' Σ(A − E)."""
    cells = [r.result.path for r in records if r.result.path is not None]
    if not cells:
        return ''
    rows, cols = np.concatenate(cells).T
    excess = (world_cost[rows, cols] - mean_map[rows, cols]).astype(np.float64)
    key = world_labels[rows, cols].astype(np.int64) * 256 + labels[rows, cols]
    kinds, where = np.unique(key, return_inverse=True)
    by_kind = np.bincount(where, weights=excess)
    total = excess.sum()
    if not total > 0:
        return ''
    names = (*AEROSCAPES_CLASSES, *('?',) * (256 - len(AEROSCAPES_CLASSES)))
    return ', '.join(
        f'{names[kinds[k] // 256]}→{names[kinds[k] % 256]} {100 * by_kind[k] / total:.0f} %'
        for k in np.argsort(by_kind)[::-1][:2]
    )
