"""Planner speed and optimality: riskaware_nav.planning vs heapq A*, pyastar2d, skimage MCP.

Random risk-like maps (smooth blobs of the Aeroscapes class costs 1..150 plus λ·V̂-like noise,
float32) at 360×480, 720×960 and 1440×1920; the same random (start, goal) pairs for every
method (the slow MCP and heapq A* on only --slow-pairs of them beyond 360×480). Prints the
median time per pair, the median over pairs of each method's time ÷ the project planner's
time on the same pair and cost model (measured in this run), and how many results are
optimal: path cost (float64, the planner's cost model) within 1e-9 of Dijkstra's optimum
(scipy.sparse.csgraph, test/grid_dijkstra.py).

Run: scripts/with_env.sh python bench/bench_planner.py [--pairs 20] [--slow-pairs 3]
"""

from __future__ import annotations

import argparse
import heapq
import math
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from importlib.metadata import version
from pathlib import Path

import cv2
import numpy as np
import pyastar2d
from numpy.typing import NDArray
from skimage.graph import MCP

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))
from grid_dijkstra import optimal_costs, path_cost
from riskaware_nav.planning.planner import plan
from riskaware_nav.semantics.classes import DEFAULT_CLASS_COSTS

SIZES = ((360, 480), (720, 960), (1440, 1920))
PAIRS_PER_MAP = 10
Cell = tuple[int, int]
Planner = Callable[[NDArray[np.float32], Cell, Cell], NDArray[np.integer]]


def risk_map(rng: np.random.Generator, rows: int, cols: int) -> NDArray[np.float32]:
    """C = L + λ·V̂ look-alike: class-cost blobs plus a smooth and a per-pixel uncertainty."""
    blobs = cv2.GaussianBlur(rng.standard_normal((rows, cols)).astype(np.float32), (0, 0), 12)
    edges = np.quantile(blobs, np.linspace(0, 1, len(DEFAULT_CLASS_COSTS) + 1)[1:-1])
    class_cost = rng.permutation(DEFAULT_CLASS_COSTS)[np.digitize(blobs, edges)]
    smooth = cv2.GaussianBlur(rng.random((rows, cols), dtype=np.float32), (0, 0), 6)
    uncertainty = 0.5 * smooth + 0.1 * rng.random((rows, cols), dtype=np.float32)
    return (class_cost + 20.0 * uncertainty).astype(np.float32)


def heapq_astar(cost: NDArray[np.float32], start: Cell, goal: Cell) -> NDArray[np.int64]:
    """Plain-Python A* (heapq, float64, Chebyshev × minimum cost), 8-connected, uniform."""
    rows, cols = cost.shape
    flat = cost.ravel().tolist()
    scale = min(flat)
    goal_row, goal_col = goal
    source, target = start[0] * cols + start[1], goal_row * cols + goal_col
    g = {source: flat[source]}
    parent = {source: source}
    closed = set()
    frontier = [(flat[source], source)]
    while frontier:
        _, idx = heapq.heappop(frontier)
        if idx == target:
            break
        if idx in closed:
            continue
        closed.add(idx)
        row, col = divmod(idx, cols)
        for r in range(max(row - 1, 0), min(row + 2, rows)):
            for c in range(max(col - 1, 0), min(col + 2, cols)):
                nxt = r * cols + c
                candidate = g[idx] + flat[nxt]
                if nxt not in closed and candidate < g.get(nxt, math.inf):
                    g[nxt] = candidate
                    parent[nxt] = idx
                    h = scale * max(abs(r - goal_row), abs(c - goal_col))
                    heapq.heappush(frontier, (candidate + h, nxt))
    path = [target]
    while path[-1] != source:
        path.append(parent[path[-1]])
    return np.array([divmod(idx, cols) for idx in reversed(path)], dtype=np.int64)


def mcp_route(cost: NDArray[np.float32], start: Cell, goal: Cell) -> NDArray[np.int64]:
    """scikit-image's minimum-cost path (Dijkstra), 8-connected, cost of the entered cell."""
    mcp = MCP(cost, fully_connected=True)
    mcp.find_costs([start], [goal])
    return np.array(mcp.traceback(goal), dtype=np.int64)


def project(connectivity: int, diagonal: str) -> Planner:
    """The project planner under one cost model."""
    return lambda cost, start, goal: (
        plan(
            cost,
            start,
            goal,
            connectivity=connectivity,  # type: ignore[arg-type]
            diagonal=diagonal,  # type: ignore[arg-type]
        ).path
    )


# name: (planner, connectivity, diagonal); ratios are against the project planner's same model
METHODS: dict[str, tuple[Planner, int, str]] = {
    'project 8 uniform': (project(8, 'uniform'), 8, 'uniform'),
    'pyastar2d 8': (
        lambda c, s, g: pyastar2d.astar_path(c, s, g, allow_diagonal=True),
        8,
        'uniform',
    ),
    'skimage MCP 8': (mcp_route, 8, 'uniform'),
    'heapq A* 8': (heapq_astar, 8, 'uniform'),
    'project 8 sqrt2': (project(8, 'sqrt2'), 8, 'sqrt2'),
    'project 4': (project(4, 'uniform'), 4, 'uniform'),
    'pyastar2d 4': (
        lambda c, s, g: pyastar2d.astar_path(c, s, g, allow_diagonal=False),
        4,
        'uniform',
    ),
}
SLOW = ('skimage MCP 8', 'heapq A* 8')  # run on --slow-pairs pairs only beyond the first size
BASELINE = {
    (8, 'uniform'): 'project 8 uniform',
    (8, 'sqrt2'): 'project 8 sqrt2',
    (4, 'uniform'): 'project 4',
}


def run_size(rows: int, cols: int, pairs: int, slow_pairs: int, seed: int) -> None:
    """Time and check every method on the same maps and pairs at one size."""
    rng = np.random.default_rng(seed)
    times: dict[str, list[float]] = {name: [] for name in METHODS}
    ratios: dict[str, list[float]] = {name: [] for name in METHODS}
    optimal = dict.fromkeys(METHODS, 0)
    done = 0
    while done < pairs:
        cost = risk_map(rng, rows, cols)
        count = min(PAIRS_PER_MAP, pairs - done)
        cells = rng.integers(0, (rows, cols), (count, 2, 2))
        pair_list = [((int(s[0]), int(s[1])), (int(g[0]), int(g[1]))) for s, g in cells]
        optima = {model: optimal_costs(cost, pair_list, *model) for model in BASELINE}
        for k, (start, goal) in enumerate(pair_list):
            elapsed: dict[str, float] = {}
            for name, (planner, connectivity, diagonal) in METHODS.items():
                if name in SLOW and done + k >= slow_pairs:
                    continue
                t0 = time.perf_counter()
                path = planner(cost, start, goal)
                elapsed[name] = time.perf_counter() - t0
                times[name].append(elapsed[name])
                reference = optima[connectivity, diagonal][k]
                found = path_cost(cost, path, diagonal)
                optimal[name] += abs(found - reference) <= 1e-9 * reference
            for name, (_, connectivity, diagonal) in METHODS.items():
                if name in elapsed:
                    ratios[name].append(elapsed[name] / elapsed[BASELINE[connectivity, diagonal]])
        done += count
    print(f'\n{rows}×{cols}, {pairs} pairs')
    print(f'  {"method":20s} {"median ms":>10s} {"÷ project":>10s} {"optimal":>8s}')
    for name in METHODS:
        n = len(times[name])
        median_ms = 1e3 * statistics.median(times[name])
        ratio = statistics.median(ratios[name])
        print(f'  {name:20s} {median_ms:10.2f} {ratio:10.2f} {optimal[name]:>5d}/{n}')
    faster = statistics.median(ratios['pyastar2d 8'])
    print(f'  target: project {faster:.2f}× as fast as pyastar2d (8-connected, same pairs)')


def machine() -> str:
    """CPU model and core count, for the record in BENCHMARKS.md."""
    cpuinfo = Path('/proc/cpuinfo')
    models = [
        line.split(':', 1)[1].strip()
        for line in (cpuinfo.read_text().splitlines() if cpuinfo.exists() else [])
        if line.startswith('model name')
    ]
    return f'{models[0] if models else platform.machine()}, {os.cpu_count()} cores'


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--pairs', type=int, default=20, help='random pairs per size')
    parser.add_argument(
        '--slow-pairs', type=int, default=3, help='pairs for the slow methods beyond 360×480'
    )
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args()
    print(
        f'{machine()}; Python {platform.python_version()}, numpy {np.__version__}, '
        f'pyastar2d {version("pyastar2d")}, scikit-image {version("scikit-image")}'
    )
    started = time.perf_counter()
    for rows, cols in SIZES:
        slow_pairs = args.pairs if (rows, cols) == SIZES[0] else args.slow_pairs
        run_size(rows, cols, args.pairs, slow_pairs, args.seed)
    load = ', '.join(f'{value:.1f}' for value in os.getloadavg())
    print(f'\ntotal {time.perf_counter() - started:.0f} s; load average {load}')


if __name__ == '__main__':
    main()
