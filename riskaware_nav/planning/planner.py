"""Exact A* path planning on a risk-aware cost map.

The path cost is the sum of the costs of all cells on the path, start and goal included (the
paper: "the path cost is found by summing up the cost associated with every pixel along the
path"). With ``diagonal='sqrt2'`` a diagonal step into a cell costs √2 times that cell's cost.
Cells of cost ``+inf`` are impassable. The search runs in a compiled C core (``_astar.c``,
loaded with ctypes, which releases the GIL meanwhile): A* that accumulates in float64 with an
admissible, consistent heuristic (the grid distance to the goal × the map's minimum cost),
so the returned cost is the optimum of the cost model.

Every failure says why in :class:`PlanFailure` (the names of the error codes of
``riskaware_nav/action/ComputePathToPose``). A search stops within 1024 expansions of its time
limit or of a :class:`StopFlag` being set from another thread (a cancelled goal).
Ties are broken canonically, so that the path is a function of the map alone and not of the
queue's order (issue 25: on integer-valued maps most pairs have many cheapest paths): among the
cheapest paths, one of the fewest cells; among those, the walk back from the goal takes at each
cell the first predecessor on such a path in the core's step order (the cells below, right,
left, above, then below-right, below-left, above-right, above-left). The first rule is planning
on cost + ε per cell for any 0 < ε < δ / N, δ the smallest positive difference between two path
costs (1 on an integer-valued map under ``diagonal='uniform'``) and N the map's cell count (a
path's cell count, so ε·(its difference) < δ): ε never changes the optimal cost, only picks
among its paths. "Cheapest" is exact where the float64 sums are (integer or dyadic costs under
``'uniform'``); under ``'sqrt2'`` paths whose sums round differently are not tied. With a
``tolerance``, ties between end cells go to the fewest cells, then the lowest (row, col).
"""

from __future__ import annotations

import ctypes
import enum
import math
import numbers
import operator
import time
from typing import TYPE_CHECKING, Literal, NamedTuple

import numpy as np

from riskaware_nav.native import load_library

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

__all__ = [
    'NoPathError',
    'PlanAbortedError',
    'PlanFailure',
    'PlanResult',
    'PlanningError',
    'StopFlag',
    'check_cost_map',
    'plan',
]

_CORE_NAME = '_astar'
_MAX_CELLS = 2**31 - 1  # the core indexes cells with int32


class PlanFailure(enum.Enum):
    """Why no path was planned (the ComputePathToPose error code of the same name)."""

    UNKNOWN = enum.auto()
    """Anything else: a bad option or map, costs too far apart."""
    INVALID_PLANNER = enum.auto()
    """A planner was asked for by a name this planner does not have."""
    TF_ERROR = enum.auto()
    """The start's or the goal's frame is not the map's."""
    NO_MAP = enum.auto()
    """No usable map yet."""
    NO_START = enum.auto()
    """No start given and none known."""
    START_OUTSIDE_MAP = enum.auto()
    GOAL_OUTSIDE_MAP = enum.auto()
    START_OCCUPIED = enum.auto()
    """The start is in an impassable (+inf) cell."""
    GOAL_OCCUPIED = enum.auto()
    """The goal is in an impassable (+inf) cell (and no tolerance reaches a passable one)."""
    NO_VALID_PATH = enum.auto()
    TIMEOUT = enum.auto()
    """The search ran out of its time limit and was stopped."""
    CANCELLED = enum.auto()
    """The search was stopped by its :class:`StopFlag`."""


class PlanningError(ValueError):
    """Bad input to the planner (the map, start, goal or an option), or no plan: ``failure``."""

    def __init__(self, message: str, failure: PlanFailure = PlanFailure.UNKNOWN) -> None:
        super().__init__(message)
        self.failure = failure


class NoPathError(PlanningError):
    """No passable path connects the start to the goal."""

    def __init__(self, message: str) -> None:
        super().__init__(message, PlanFailure.NO_VALID_PATH)


class PlanAbortedError(PlanningError):
    """The search was stopped before it ended: TIMEOUT or CANCELLED."""


class StopFlag:
    """A flag that stops a running :func:`plan` when another thread sets it (cancel a goal)."""

    def __init__(self) -> None:
        self._flag = np.zeros(1, dtype=np.int32)  # read by the C core while it searches

    def set(self) -> None:
        """Stop the search that reads this flag, within 1024 expansions."""
        self._flag[0] = 1

    def is_set(self) -> bool:
        """Whether the flag was set."""
        return bool(self._flag[0])

    @property
    def address(self) -> int:
        """The address of the flag's int32, for the C core."""
        return int(self._flag.ctypes.data)


class PlanResult(NamedTuple):
    """A planned path: (row, col) cells from start to goal, and the path's cost."""

    path: NDArray[np.int64]
    cost: float


def _load_core() -> ctypes.CDLL:
    """Load the compiled core and declare its function."""
    core = load_library('planning', _CORE_NAME, 'the planner core')
    core.ra_astar.restype = ctypes.c_int64
    core.ra_astar.argtypes = [
        ctypes.c_void_p,  # cost
        ctypes.c_int32,  # is_float32
        ctypes.c_int32,  # rows
        ctypes.c_int32,  # cols
        ctypes.c_int32,  # start
        ctypes.c_int32,  # goal
        ctypes.c_void_p,  # targets (or NULL)
        ctypes.c_int32,  # connectivity
        ctypes.c_int32,  # sqrt2_diagonal
        ctypes.c_double,  # h_scale
        ctypes.c_void_p,  # stop (or NULL)
        ctypes.c_double,  # time_limit
        ctypes.c_void_p,  # path
        ctypes.POINTER(ctypes.c_double),  # path_cost
    ]
    return core


_CORE = _load_core()


def _as_cost_map(cost: ArrayLike) -> tuple[NDArray[np.floating], float]:
    """Return the map as a C-contiguous float32/float64 array and its minimum cost."""
    array = np.asarray(cost)
    if array.ndim != 2:
        msg = f'cost map must be 2-D, got shape {array.shape}'
        raise PlanningError(msg)
    if array.size == 0:
        msg = f'cost map is empty (shape {array.shape})'
        raise PlanningError(msg)
    if array.size > _MAX_CELLS:
        msg = f'cost map has {array.size} cells, more than the planner supports ({_MAX_CELLS})'
        raise PlanningError(msg)
    if array.dtype.kind not in 'iuf':
        msg = f'cost map must be numeric, got dtype {array.dtype}'
        raise PlanningError(msg)
    dtype = np.float32 if array.dtype == np.float32 else np.float64
    array = np.ascontiguousarray(array, dtype=dtype)
    lowest = float(array.min())  # NaN when any cost is NaN
    if math.isnan(lowest):
        msg = 'cost map contains NaN'
        raise PlanningError(msg)
    if lowest <= 0:
        msg = f'cost map has zero or negative costs (minimum {lowest}); costs must be > 0'
        raise PlanningError(msg)
    return array, lowest


def check_cost_map(cost: ArrayLike) -> None:
    """Raise PlanningError unless :func:`plan` accepts the map (2-D, numeric, > 0 or +inf)."""
    _as_cost_map(cost)


def _as_cell(
    cell: tuple[int, int], shape: tuple[int, ...], name: str, outside: PlanFailure
) -> tuple[int, int]:
    """Validate a (row, col) cell against the map's shape (``outside``: its failure if off it)."""
    try:
        row, col = (operator.index(value) for value in cell)
    except (TypeError, ValueError):
        msg = f'{name} must be a (row, col) pair of integers, got {cell!r}'
        raise PlanningError(msg) from None
    if not (0 <= row < shape[0] and 0 <= col < shape[1]):
        msg = f'{name} {(row, col)} is outside the {shape[0]}×{shape[1]} map'
        raise PlanningError(msg, outside)
    return row, col


def _tolerance_targets(
    cost: NDArray[np.floating], goal: tuple[int, int], tolerance: float
) -> NDArray[np.uint8]:
    """Mark the passable cells within ``tolerance`` cells (Euclidean) of the goal."""
    rows, cols = cost.shape
    reach = math.floor(tolerance)
    r0, r1 = max(goal[0] - reach, 0), min(goal[0] + reach + 1, rows)
    c0, c1 = max(goal[1] - reach, 0), min(goal[1] + reach + 1, cols)
    dr = np.arange(r0, r1)[:, None] - goal[0]
    dc = np.arange(c0, c1)[None, :] - goal[1]
    targets = np.zeros(cost.shape, dtype=np.uint8)
    window = (dr * dr + dc * dc <= tolerance * tolerance) & np.isfinite(cost[r0:r1, c0:c1])
    targets[r0:r1, c0:c1] = window
    return targets


def _search(
    cost: NDArray[np.floating],
    start: int,
    goal: int,
    targets: NDArray[np.uint8] | None,
    connectivity: int,
    sqrt2: bool,
    h_scale: float,
    stop: StopFlag | None,
    deadline: float,
) -> PlanResult | None:
    """Run the compiled search (to ``targets`` when given); None when no path exists.

    ``deadline``: the :func:`time.monotonic` time by which the search must end.
    """
    time_limit = deadline - time.monotonic()
    if time_limit <= 0:
        msg = 'planning ran out of time before the search'
        raise PlanAbortedError(msg, PlanFailure.TIMEOUT)
    path = np.empty(cost.size, dtype=np.int32)
    path_cost = ctypes.c_double()
    length = _CORE.ra_astar(
        cost.ctypes.data,
        cost.dtype == np.float32,
        cost.shape[0],
        cost.shape[1],
        start,
        goal,
        None if targets is None else targets.ctypes.data,
        connectivity,
        sqrt2,
        h_scale,
        None if stop is None else stop.address,
        time_limit,
        path.ctypes.data,
        ctypes.byref(path_cost),
    )
    if length == -1:
        msg = f'out of memory planning on a {cost.shape[0]}×{cost.shape[1]} map'
        raise MemoryError(msg)
    if length == -2:
        msg = 'cost map costs span too wide a range: float64 path sums absorb the small ones'
        raise PlanningError(msg)
    if length == -3:
        msg = 'planning was cancelled'
        raise PlanAbortedError(msg, PlanFailure.CANCELLED)
    if length == -4:
        msg = f'planning took more than its time limit, stopped after {time_limit:.3g} s of search'
        raise PlanAbortedError(msg, PlanFailure.TIMEOUT)
    if length == 0:
        return None
    rows, cols = np.divmod(path[length - 1 :: -1].astype(np.int64), cost.shape[1])
    return PlanResult(np.stack([rows, cols], axis=1), path_cost.value)


def plan(
    cost: ArrayLike,
    start: tuple[int, int],
    goal: tuple[int, int],
    *,
    connectivity: Literal[4, 8] = 8,
    diagonal: Literal['uniform', 'sqrt2'] = 'uniform',
    tolerance: float = 0.0,
    time_limit: float = math.inf,
    stop: StopFlag | None = None,
) -> PlanResult:
    """Plan the cheapest path from ``start`` to ``goal`` on an image-shaped cost map.

    cost: H×W costs, > 0 or ``+inf`` (impassable); float32 maps are read without a copy.
    start, goal: (row, col) cells. connectivity: 4 or 8 neighbours. diagonal: a diagonal
    step costs the entered cell's cost (``'uniform'``) or √2 times it (``'sqrt2'``).
    tolerance: when the goal is impassable or unreachable, plan instead to the
    cheapest-to-reach passable cell within this many cells of it (NavFn semantics); the path
    then ends at that cell. time_limit: seconds :func:`plan` may take, checking the inputs
    included. stop: a flag another thread may set to stop the search.
    then ends at that cell. Ties between paths are broken canonically (the module docstring).

    Raises PlanningError (a ValueError) on bad input, its ``failure`` saying why; NoPathError
    when no path exists, PlanAbortedError when out of time or stopped.
    """
    deadline = time.monotonic() + time_limit
    if connectivity not in (4, 8):
        msg = f'connectivity must be 4 or 8, got {connectivity!r}'
        raise PlanningError(msg)
    if diagonal not in ('uniform', 'sqrt2'):
        msg = f"diagonal must be 'uniform' or 'sqrt2', got {diagonal!r}"
        raise PlanningError(msg)
    if not (isinstance(tolerance, numbers.Real) and 0 <= tolerance < math.inf):
        msg = f'tolerance must be a finite number >= 0, got {tolerance!r}'
        raise PlanningError(msg)
    if not (isinstance(time_limit, numbers.Real) and time_limit > 0):
        msg = f'time_limit must be a number > 0 s, got {time_limit!r}'
        raise PlanningError(msg)
    array, lowest = _as_cost_map(cost)
    start_cell = _as_cell(start, array.shape, 'start', PlanFailure.START_OUTSIDE_MAP)
    goal_cell = _as_cell(goal, array.shape, 'goal', PlanFailure.GOAL_OUTSIDE_MAP)
    if not math.isfinite(array[start_cell]):
        msg = f'start {start_cell} is in an impassable cell'
        raise PlanningError(msg, PlanFailure.START_OCCUPIED)
    goal_blocked = not math.isfinite(array[goal_cell])
    if goal_blocked and tolerance == 0:
        msg = f'goal {goal_cell} is in an impassable cell'
        raise PlanningError(msg, PlanFailure.GOAL_OCCUPIED)
    cols = array.shape[1]
    start_idx = start_cell[0] * cols + start_cell[1]
    goal_idx = goal_cell[0] * cols + goal_cell[1]
    sqrt2 = diagonal == 'sqrt2'
    if not goal_blocked:
        result = _search(
            array, start_idx, goal_idx, None, connectivity, sqrt2, lowest, stop, deadline
        )
        if result is not None:
            return result
    if tolerance > 0:
        targets = _tolerance_targets(array, goal_cell, tolerance)
        result = _search(
            array, start_idx, goal_idx, targets, connectivity, sqrt2, 0.0, stop, deadline
        )
        if result is not None:
            return result
        msg = f'no path from {start_cell} to within {tolerance} cells of {goal_cell}'
        raise NoPathError(msg)
    msg = f'no path from {start_cell} to {goal_cell}'
    raise NoPathError(msg)
