"""The planner: exact optimum of the cost model, its canonical tie-break, bad input, tolerance."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from numpy.typing import NDArray

import riskaware_nav.planning.planner
from grid_dijkstra import canonical_path, optimal_costs, path_cost
from riskaware_nav.planning.planner import (
    NoPathError,
    PlanningError,
    PlanResult,
    check_cost_map,
    plan,
)

INF = math.inf
MODELS = [(8, 'uniform'), (8, 'sqrt2'), (4, 'uniform')]


def assert_valid_path(
    result: PlanResult,
    cost: NDArray[np.floating],
    start: tuple[int, int],
    end: tuple[int, int],
    connectivity: int,
    diagonal: str,
) -> None:
    path = result.path
    assert path.dtype == np.int64
    assert path.ndim == 2
    assert path.shape[1] == 2
    assert tuple(path[0]) == start
    assert tuple(path[-1]) == end
    steps = np.abs(np.diff(path, axis=0))
    assert np.all(steps.max(axis=1, initial=1) == 1), 'every step goes to a neighbour'
    if connectivity == 4:
        assert np.all(steps.sum(axis=1) == 1)
    assert np.all(np.isfinite(cost[path[:, 0], path[:, 1]]))
    assert path_cost(cost, path, diagonal) == pytest.approx(result.cost, rel=1e-9)


@st.composite
def maps_and_pairs(
    draw: st.DrawFn,
) -> tuple[NDArray[np.floating], tuple[int, int], tuple[int, int]]:
    """A small map with impassable cells, and a passable start and goal."""
    dtype = draw(st.sampled_from([np.float32, np.float64]))
    shape = draw(st.tuples(st.integers(1, 8), st.integers(1, 8)))
    finite = st.floats(0.0625, 200.0, width=32)
    cost = draw(arrays(dtype, shape, elements=st.one_of(finite, finite, st.just(INF))))
    passable = np.argwhere(np.isfinite(cost))
    if len(passable) == 0:
        cost.flat[0] = 1.0
        passable = np.argwhere(np.isfinite(cost))
    cells = [(int(r), int(c)) for r, c in passable]
    return cost, draw(st.sampled_from(cells)), draw(st.sampled_from(cells))


@settings(max_examples=300, deadline=None)
@given(maps_and_pairs(), st.sampled_from(MODELS))
def test_plan_cost_equals_dijkstra_optimum(
    case: tuple[NDArray[np.floating], tuple[int, int], tuple[int, int]],
    model: tuple[int, str],
) -> None:
    cost, start, goal = case
    connectivity, diagonal = model
    (optimum,) = optimal_costs(cost, [(start, goal)], connectivity, diagonal)
    if optimum == INF:
        with pytest.raises(NoPathError):
            plan(cost, start, goal, connectivity=connectivity, diagonal=diagonal)
        return
    result = plan(cost, start, goal, connectivity=connectivity, diagonal=diagonal)
    assert result.cost == pytest.approx(optimum, rel=1e-9)
    assert_valid_path(result, cost, start, goal, connectivity, diagonal)


@pytest.mark.parametrize(('connectivity', 'diagonal'), MODELS)
def test_plan_is_optimal_on_risk_like_maps(connectivity: int, diagonal: str) -> None:
    rng = np.random.default_rng(7)
    classes = np.kron(rng.integers(0, 4, (6, 8)), np.ones((8, 8), dtype=np.int64))
    cost = np.float32([1, 10, 60, 150])[classes] + rng.uniform(0, 3, classes.shape).astype(
        np.float32
    )
    cost[rng.random(cost.shape) < 0.05] = INF
    cells = np.argwhere(np.isfinite(cost))
    pairs = [
        ((int(cells[i][0]), int(cells[i][1])), (int(cells[j][0]), int(cells[j][1])))
        for i, j in rng.integers(0, len(cells), (10, 2))
    ]
    optima = optimal_costs(cost, pairs, connectivity, diagonal)
    for (start, goal), optimum in zip(pairs, optima, strict=True):
        result = plan(cost, start, goal, connectivity=connectivity, diagonal=diagonal)
        assert result.cost == pytest.approx(optimum, rel=1e-9)
        assert_valid_path(result, cost, start, goal, connectivity, diagonal)


@st.composite
def tied_maps_and_pairs(
    draw: st.DrawFn,
) -> tuple[NDArray[np.floating], tuple[int, int], tuple[int, int]]:
    """A small map of a few integer costs (many cheapest paths) and a passable start and goal."""
    shape = draw(st.tuples(st.integers(1, 9), st.integers(1, 9)))
    levels = st.sampled_from([1.0, 1.0, 2.0, 3.0, INF])
    cost = draw(arrays(draw(st.sampled_from([np.float32, np.float64])), shape, elements=levels))
    cost.flat[0] = 1.0
    cells = [(int(r), int(c)) for r, c in np.argwhere(np.isfinite(cost))]
    return cost, draw(st.sampled_from(cells)), draw(st.sampled_from(cells))


UNIFORM_MODELS = [(8, 'uniform'), (4, 'uniform')]


@settings(max_examples=300, deadline=None)
@given(tied_maps_and_pairs(), st.sampled_from(UNIFORM_MODELS))
def test_ties_break_like_one_epsilon_per_cell(
    case: tuple[NDArray[np.floating], tuple[int, int], tuple[int, int]],
    model: tuple[int, str],
) -> None:
    # On integer costs two path costs differ by >= 1 or not at all, and a path has at most
    # cost.size cells: planning on cost + eps, eps < 1 / cost.size, keeps the optimal cost and
    # takes the fewest cells. eps is a power of two: the sums stay exact in float64.
    cost, start, goal = case
    connectivity, diagonal = model
    eps = 2.0 ** -math.ceil(math.log2(cost.size + 1))
    (optimum,) = optimal_costs(cost, [(start, goal)], connectivity, diagonal)
    if optimum == INF:
        return
    (perturbed,) = optimal_costs(cost.astype(np.float64) + eps, [(start, goal)], *model)
    result = plan(cost, start, goal, connectivity=connectivity, diagonal=diagonal)
    assert result.cost == optimum
    assert result.cost + eps * len(result.path) == perturbed
    assert_valid_path(result, cost, start, goal, connectivity, diagonal)


@settings(max_examples=300, deadline=None)
@given(tied_maps_and_pairs(), st.sampled_from(MODELS))
def test_plan_is_the_canonical_path_of_an_independent_dijkstra(
    case: tuple[NDArray[np.floating], tuple[int, int], tuple[int, int]],
    model: tuple[int, str],
) -> None:
    # A* with a radix heap and a heapq Dijkstra over the whole map pop cells in different
    # orders; the tie-break makes the path a function of the map alone.
    cost, start, goal = case
    expected = canonical_path(cost, start, goal, *model)
    if expected is None:
        with pytest.raises(NoPathError):
            plan(cost, start, goal, connectivity=model[0], diagonal=model[1])
        return
    result = plan(cost, start, goal, connectivity=model[0], diagonal=model[1])
    assert result.path.tolist() == expected.tolist()


@pytest.mark.parametrize(('connectivity', 'diagonal'), UNIFORM_MODELS)
def test_transposed_and_flipped_maps_give_paths_of_the_same_cost_and_cells(
    connectivity: int, diagonal: str
) -> None:
    rng = np.random.default_rng(3)
    cost = rng.choice([1.0, 1.0, 2.0, 5.0, INF], (30, 40))
    cells = np.argwhere(np.isfinite(cost))
    images = {
        'transposed': (lambda a: a.T, lambda r, c: (c, r)),
        'flipped': (lambda a: a[::-1], lambda r, c: (29 - r, c)),
        'mirrored': (lambda a: a[:, ::-1], lambda r, c: (r, 39 - c)),
    }
    for i, j in rng.integers(0, len(cells), (20, 2)):
        start, goal = (int(cells[i][0]), int(cells[i][1])), (int(cells[j][0]), int(cells[j][1]))
        try:
            result = plan(cost, start, goal, connectivity=connectivity, diagonal=diagonal)
        except NoPathError:
            continue
        for image, cell in images.values():
            other = plan(image(cost), cell(*start), cell(*goal), connectivity=connectivity)
            assert (other.cost, len(other.path)) == (result.cost, len(result.path))


def test_among_equal_cost_paths_the_fewest_cells_one_is_planned() -> None:
    cost = [
        [1.0, 3.0, 1.0],
        [1.0, 1.0, 1.0],
    ]  # straight across: 1 + 3 + 1 in 3 cells; around: 5 cells of 1
    result = plan(cost, (0, 0), (0, 2), connectivity=4)
    assert result.path.tolist() == [[0, 0], [0, 1], [0, 2]]
    assert result.cost == 5.0


def test_on_a_plateau_the_walk_back_takes_the_first_step_in_order() -> None:
    # Every 5-cell path from (1, 0) to (1, 4) costs 5; walking back from the goal the first
    # predecessor in step order (below, right, left, above, then the diagonals) on a fewest-cells
    # path is the left neighbour, all the way.
    result = plan(np.ones((3, 5)), (1, 0), (1, 4))
    assert result.path.tolist() == [[1, 0], [1, 1], [1, 2], [1, 3], [1, 4]]


def test_plan_accumulates_a_float32_map_in_float64() -> None:
    cost = np.full((1, 20001), 0.1, dtype=np.float32)
    result = plan(cost, (0, 0), (0, 20000))
    assert result.cost == pytest.approx(20001 * float(np.float32(0.1)), rel=1e-12)
    assert len(result.path) == 20001


def test_plan_from_a_cell_to_itself_is_that_cell() -> None:
    result = plan([[3.0, 1.0], [1.0, 1.0]], (0, 0), (0, 0))
    assert result.path.tolist() == [[0, 0]]
    assert result.cost == 3.0


def test_plan_counts_start_and_goal_and_takes_the_cheap_detour() -> None:
    cost = [
        [1.0, 9.0, 1.0],
        [1.0, 9.0, 1.0],
        [1.0, 1.0, 1.0],
    ]
    result = plan(cost, (0, 0), (0, 2), connectivity=4)
    assert result.cost == 7.0
    assert result.path.tolist() == [[0, 0], [1, 0], [2, 0], [2, 1], [2, 2], [1, 2], [0, 2]]


def test_sqrt2_diagonal_prefers_two_straight_steps_when_cheaper() -> None:
    cost = [[1.0, 1.0], [1.0, 1.0]]
    assert plan(cost, (0, 0), (1, 1)).cost == 2.0
    assert plan(cost, (0, 0), (1, 1), diagonal='sqrt2').cost == pytest.approx(1 + math.sqrt(2))
    assert plan(cost, (0, 0), (1, 1), connectivity=4).cost == 3.0


def test_plan_raises_no_path_error_behind_a_wall() -> None:
    cost = np.ones((5, 5))
    cost[:, 2] = INF
    with pytest.raises(NoPathError, match=r'no path from \(0, 0\) to \(4, 4\)'):
        plan(cost, (0, 0), (4, 4))


def test_diagonal_gap_is_closed_for_four_connectivity_only() -> None:
    cost = [[1.0, INF], [INF, 1.0]]
    assert plan(cost, (0, 0), (1, 1)).path.tolist() == [[0, 0], [1, 1]]
    with pytest.raises(NoPathError):
        plan(cost, (0, 0), (1, 1), connectivity=4)


@pytest.mark.parametrize(
    ('cost', 'match'),
    [
        (np.ones(5), 'must be 2-D'),
        (np.ones((2, 2, 2)), 'must be 2-D'),
        (np.ones((0, 4)), 'empty'),
        (np.array([[1.0, math.nan]]), 'NaN'),
        (np.array([[1.0, 0.0]]), 'zero or negative'),
        (np.array([[1.0, -2.0]]), 'zero or negative'),
        (np.array([[1.0, -INF]]), 'zero or negative'),
        (np.array([['a', 'b']]), 'numeric'),
        (np.array([[True, True]]), 'numeric'),
    ],
)
def test_bad_cost_maps_are_rejected(cost: NDArray[np.generic], match: str) -> None:
    with pytest.raises(PlanningError, match=match):
        plan(cost, (0, 0), (0, 0))


@pytest.mark.parametrize(
    ('start', 'goal', 'match'),
    [
        ((-1, 0), (1, 1), r'start \(-1, 0\) is outside the 3×4 map'),
        ((3, 0), (1, 1), r'start \(3, 0\) is outside'),
        ((0, 4), (1, 1), r'start \(0, 4\) is outside'),
        ((0, 0), (0, -1), r'goal \(0, -1\) is outside'),
        ((0, 0), (5, 5), r'goal \(5, 5\) is outside'),
        ((0.5, 0), (1, 1), 'start must be a \\(row, col\\) pair of integers'),
        ((0, 0, 0), (1, 1), 'start must be a \\(row, col\\) pair'),
        ((0, 0), 7, 'goal must be a \\(row, col\\) pair'),
        ((2, 3), (1, 1), r'start \(2, 3\) is in an impassable cell'),
        ((0, 0), (2, 3), r'goal \(2, 3\) is in an impassable cell'),
    ],
)
def test_bad_start_and_goal_are_rejected(start: object, goal: object, match: str) -> None:
    cost = np.ones((3, 4))
    cost[2, 3] = INF
    with pytest.raises(PlanningError, match=match):
        plan(cost, start, goal)


@pytest.mark.parametrize(
    ('options', 'match'),
    [
        ({'connectivity': 6}, 'connectivity must be 4 or 8'),
        ({'diagonal': 'euclidean'}, "diagonal must be 'uniform' or 'sqrt2'"),
        ({'tolerance': -1.0}, 'tolerance must be a finite number >= 0'),
        ({'tolerance': math.nan}, 'tolerance must be'),
        ({'tolerance': INF}, 'tolerance must be'),
        ({'tolerance': '2'}, 'tolerance must be'),
    ],
)
def test_bad_options_are_rejected(options: dict[str, object], match: str) -> None:
    with pytest.raises(PlanningError, match=match):
        plan(np.ones((2, 2)), (0, 0), (1, 1), **options)


def test_planning_errors_are_value_errors() -> None:
    assert issubclass(PlanningError, ValueError)
    assert issubclass(NoPathError, PlanningError)


def test_costs_too_far_apart_for_float64_are_reported() -> None:
    with pytest.raises(PlanningError, match='too wide a range'):
        plan([[1e20, 1e-10, 1e-10]], (0, 0), (0, 2))


def test_tolerance_plans_to_the_cheapest_cell_near_a_blocked_goal() -> None:
    cost = np.array(
        [
            [1.0, 1.0, 1.0, 1.0, 1.0],
            [1.0, 1.0, 5.0, 1.0, 1.0],
            [1.0, 5.0, INF, 5.0, 1.0],
            [1.0, 1.0, 5.0, 1.0, 1.0],
        ]
    )
    result = plan(cost, (0, 0), (2, 2), tolerance=1.0)
    assert tuple(result.path[-1]) == (1, 2)  # ties (2, 1) in cost and cells, lower index
    assert result.cost == 7.0  # e.g. (0, 0) (1, 1) (1, 2): 1 + 1 + 5
    diagonal = plan(cost, (0, 0), (2, 2), tolerance=1.5)
    assert diagonal.path.tolist() == [[0, 0], [1, 1]]
    assert diagonal.cost == 2.0


def test_tolerance_reaches_around_an_enclosed_goal() -> None:
    cost = np.ones((7, 7))
    cost[2:5, 2:5] = INF
    cost[3, 3] = 1.0  # passable, but walled in
    with pytest.raises(NoPathError):
        plan(cost, (0, 0), (3, 3))
    with pytest.raises(NoPathError, match=r'within 1\.0 cells'):
        plan(cost, (0, 0), (3, 3), tolerance=1.0)
    result = plan(cost, (0, 0), (3, 3), tolerance=2.0)
    end = (int(result.path[-1, 0]), int(result.path[-1, 1]))
    assert math.dist(end, (3, 3)) <= 2.0
    candidates = [
        (r, c)
        for r in range(7)
        for c in range(7)
        if math.dist((r, c), (3, 3)) <= 2.0 and np.isfinite(cost[r, c]) and (r, c) != (3, 3)
    ]
    best = min(optimal_costs(cost, [((0, 0), cell) for cell in candidates]))
    assert result.cost == pytest.approx(best)
    assert_valid_path(result, cost, (0, 0), end, 8, 'uniform')


def test_tolerance_keeps_a_reachable_goal() -> None:
    cost = np.ones((4, 4))
    cost[3, 3] = 50.0
    result = plan(cost, (0, 0), (3, 3), tolerance=2.0)
    assert tuple(result.path[-1]) == (3, 3)
    assert result.cost == 53.0


def test_a_missing_core_is_a_clear_import_error(tmp_path: Path) -> None:
    package = tmp_path / 'riskaware_nav'
    (package / 'planning').mkdir(parents=True)
    source = Path(riskaware_nav.planning.planner.__file__).parents[1]
    for module in ('__init__.py', 'native.py', 'planning/__init__.py', 'planning/planner.py'):
        shutil.copy(source / module, package / module)
    env = {**os.environ, 'PYTHONPATH': str(tmp_path)}  # no colcon install, no source tree
    result = subprocess.run(
        [sys.executable, '-c', 'import riskaware_nav.planning'],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 1
    assert (
        f'planner core _astar.so is not built (searched {package / "planning"})' in result.stderr
    )
    assert 'make setup' in result.stderr


@pytest.mark.parametrize(
    ('cost', 'reason'),
    [
        ([[1.0, math.nan]], 'contains NaN'),
        ([[0.0, 0.0]], 'zero or negative costs'),
        ([[1.0, -math.inf]], 'zero or negative costs'),
    ],
)
def test_check_cost_map_refuses_what_plan_refuses(cost: list[list[float]], reason: str) -> None:
    with pytest.raises(PlanningError, match=reason):
        check_cost_map(cost)
    check_cost_map([[1.0, math.inf]])
