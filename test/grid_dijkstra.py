"""An independent optimum of the planner's cost model: Dijkstra on the grid graph (scipy).

Used by test/test_planner.py and bench/bench_planner.py. Edge u → v weighs the cost of v
(times √2 for a diagonal step under ``diagonal='sqrt2'``); a path's cost adds the start cell.
:func:`canonical_path` is the planner's tie-break among the cheapest paths, computed another way.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra


def grid_graph(cost: NDArray[np.floating], connectivity: int, diagonal: str) -> csr_matrix:
    """The directed graph of the cost model; impassable (+inf) cells have no edges."""
    rows, cols = cost.shape
    steps = [(-1, 0), (0, -1), (0, 1), (1, 0)]
    if connectivity == 8:
        steps += [(-1, -1), (-1, 1), (1, -1), (1, 1)]
    padded = np.pad(cost.astype(np.float64), 1, constant_values=math.inf)  # off-map: no edge
    sqrt2 = diagonal == 'sqrt2'
    weight = np.stack(
        [
            padded[1 + dr : 1 + dr + rows, 1 + dc : 1 + dc + cols]
            * (math.sqrt(2) if sqrt2 and dr and dc else 1.0)
            for dr, dc in steps
        ],
        axis=-1,
    )
    weight[~np.isfinite(cost)] = math.inf  # nor out of an impassable cell
    target = np.arange(cost.size, dtype=np.int32).reshape(rows, cols, 1) + np.array(
        [dr * cols + dc for dr, dc in steps], dtype=np.int32
    )
    edge = np.isfinite(weight)
    # row-major sources with their edges in order: the CSR layout, built without sorting
    indptr = np.concatenate([[0], np.cumsum(edge.reshape(cost.size, -1).sum(axis=1))])
    return csr_matrix((weight[edge], target[edge], indptr), shape=(cost.size, cost.size))


def path_cost(cost: NDArray[np.floating], path: NDArray[np.integer], diagonal: str) -> float:
    """The cost model evaluated along a path of (row, col) cells, in float64."""
    cells = cost[path[:, 0], path[:, 1]].astype(np.float64)
    diagonal_steps = np.abs(np.diff(path, axis=0)).sum(axis=1) == 2
    factor = math.sqrt(2) if diagonal == 'sqrt2' else 1.0
    return float(cells[0] + (cells[1:] * np.where(diagonal_steps, factor, 1.0)).sum())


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


STEPS = ((-1, 0), (0, -1), (0, 1), (1, 0), (-1, -1), (-1, 1), (1, -1), (1, 1))
"""The planner's step order (``_astar.c``): the 4 orthogonal steps, then the 4 diagonal ones."""


def canonical_path(
    cost: NDArray[np.floating],
    start: tuple[int, int],
    goal: tuple[int, int],
    connectivity: int = 8,
    diagonal: str = 'uniform',
) -> NDArray[np.int64] | None:
    """The planner's canonical path by another search; None where no path exists.

    Dijkstra over the whole map (heapq, the planner's float64 sums: g(start) = cost(start),
    g(v) = g(u) + w(u, v)), then for each cell the fewest cells of a cheapest path (in order of
    g), then the walk back from the goal to the first predecessor in :data:`STEPS` order whose
    count is one less.
    """
    rows, cols = cost.shape
    steps = STEPS[:connectivity]
    weight = [math.sqrt(2) if diagonal == 'sqrt2' and dr and dc else 1.0 for dr, dc in steps]
    g = np.full(cost.shape, math.inf)
    g[start] = float(cost[start])
    queue = [(g[start], start)]
    done = np.zeros(cost.shape, dtype=bool)
    while queue:
        g_u, (r, c) = heapq.heappop(queue)
        if done[r, c]:
            continue
        done[r, c] = True
        for (dr, dc), w in zip(steps, weight, strict=True):
            v = (r + dr, c + dc)
            if 0 <= v[0] < rows and 0 <= v[1] < cols and math.isfinite(cost[v]):
                candidate = g_u + w * float(cost[v])
                if candidate < g[v]:
                    g[v] = candidate
                    heapq.heappush(queue, (candidate, v))
    if not math.isfinite(g[goal]):
        return None

    def predecessors(v: tuple[int, int]) -> list[tuple[int, int]]:
        out = []
        for (dr, dc), w in zip(steps, weight, strict=True):
            p = (v[0] - dr, v[1] - dc)
            inside = 0 <= p[0] < rows and 0 <= p[1] < cols
            if inside and g[p] < g[v] and g[p] + w * float(cost[v]) == g[v]:
                out.append(p)
        return out

    count = np.zeros(cost.shape, dtype=np.int64)
    for flat in np.argsort(g, axis=None, kind='stable'):
        v = (int(flat) // cols, int(flat) % cols)
        if not math.isfinite(g[v]):
            break
        before = predecessors(v)
        count[v] = 1 if v == start else 1 + min(int(count[p]) for p in before)
    path = [goal]
    while path[-1] != start:
        v = path[-1]
        path.append(next(p for p in predecessors(v) if count[p] == count[v] - 1))
    return np.array(path[::-1], dtype=np.int64)
