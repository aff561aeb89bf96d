"""An independent optimum of the planner's cost model: Dijkstra on the grid graph (scipy).

Used by test/test_planner.py and bench/bench_planner.py. Edge u → v weighs the cost of v
(times √2 for a diagonal step under ``diagonal='sqrt2'``); a path's cost adds the start cell.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra


def grid_graph(cost: NDArray[np.floating], connectivity: int, diagonal: str) -> csr_matrix:
    """The directed graph of the cost model; impassable (+inf) cells have no edges."""
    rows, cols = cost.shape
    index = np.arange(cost.size).reshape(rows, cols)
    steps = [(-1, 0), (0, -1), (0, 1), (1, 0)]
    if connectivity == 8:
        steps += [(-1, -1), (-1, 1), (1, -1), (1, 1)]
    sources, targets, weights = [], [], []
    for dr, dc in steps:
        r0, r1 = max(0, -dr), rows - max(0, dr)
        c0, c1 = max(0, -dc), cols - max(0, dc)
        entered = cost[r0 + dr : r1 + dr, c0 + dc : c1 + dc].astype(np.float64)
        passable = np.isfinite(entered) & np.isfinite(cost[r0:r1, c0:c1])
        factor = math.sqrt(2) if diagonal == 'sqrt2' and dr and dc else 1.0
        sources.append(index[r0:r1, c0:c1][passable])
        targets.append(index[r0 + dr : r1 + dr, c0 + dc : c1 + dc][passable])
        weights.append(entered[passable] * factor)
    return csr_matrix(
        (np.concatenate(weights), (np.concatenate(sources), np.concatenate(targets))),
        shape=(cost.size, cost.size),
    )


def optimal_costs(
    cost: NDArray[np.floating],
    pairs: Sequence[tuple[tuple[int, int], tuple[int, int]]],
    connectivity: int = 8,
    diagonal: str = 'uniform',
) -> list[float]:
    """The optimal path cost of each (start, goal) pair; inf where no path exists."""
    graph = grid_graph(cost, connectivity, diagonal)
    cols = cost.shape[1]
    starts = sorted({start for start, _ in pairs})
    distances = dijkstra(graph, indices=[r * cols + c for r, c in starts])
    row_of = {start: i for i, start in enumerate(starts)}
    return [
        float(distances[row_of[start], goal[0] * cols + goal[1]] + cost[start])
        for start, goal in pairs
    ]
