"""The compiled fusion core (``_fusion.c``), loaded once, with its functions' signatures."""

from __future__ import annotations

import ctypes
import itertools
import os
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING

import numpy as np

from riskaware_nav.native import load_library

if TYPE_CHECKING:
    from collections.abc import Callable

    from numpy.typing import NDArray

__all__ = ['CORE', 'fuse_view', 'in_parallel', 'read_posteriors', 'spread_costs']


def _load() -> ctypes.CDLL:
    """Load the compiled core (``_fusion.c``) and declare its functions."""
    core = load_library('maps', '_fusion', 'the fusion core')
    core.ra_fuse.restype = ctypes.c_int64
    core.ra_fuse.argtypes = [
        ctypes.c_int32,  # rule
        ctypes.c_int32,  # rows
        ctypes.c_int32,  # cols
        ctypes.c_int64,  # stride: the map's width
        ctypes.c_int32,  # classes
        ctypes.c_void_p,  # frame: float32 label, cost, uncertainty, seen (> 0) per cell
        ctypes.c_int64,  # frame row stride (floats)
        ctypes.c_int64,  # frame pixel stride (floats)
        ctypes.c_void_p,  # class_costs
        *(ctypes.c_void_p,) * 3,  # map: labels, cost, uncertainty (window's first cell)
        ctypes.c_void_p,  # the per-cell state (bayesian; or NULL)
        ctypes.c_int64,  # floats per cell of that state
    ]
    core.ra_fuse_view.restype = ctypes.c_int64
    core.ra_fuse_view.argtypes = [
        ctypes.c_int32,  # the first window row to fuse
        ctypes.c_int32,  # one past the last
        ctypes.c_int32,  # cols
        ctypes.c_int64,  # stride: the map's width
        ctypes.c_int32,  # classes
        ctypes.c_void_p,  # the view's geometry: GroundView.geometry, 23 doubles
        ctypes.c_int32,  # image rows
        ctypes.c_int32,  # image cols
        ctypes.c_void_p,  # the frame's uint8 class probabilities, pixels × classes
        ctypes.c_void_p,  # tempered likelihoods: 256 per quantum, per weight level
        ctypes.c_int32,  # weight levels (0: no view_geometry weights)
        ctypes.c_void_p,  # with them: the pixels' weight levels (ra_weight_levels)
        ctypes.c_void_p,  # the class posteriors (window's first cell)
        ctypes.c_int64,  # floats per cell of them
        ctypes.c_void_p,  # the spans of cells to read again, int32 first, last + 1 a row
        ctypes.c_int32,  # the window's first column
    ]
    core.ra_weight_levels.restype = None
    core.ra_weight_levels.argtypes = [
        ctypes.c_void_p,  # the view's geometry
        *(ctypes.c_int32,) * 3,  # image rows, image cols, weight levels
        ctypes.c_void_p,  # out: a byte per pixel
    ]
    core.ra_read_posteriors.restype = ctypes.c_int64
    core.ra_read_posteriors.argtypes = [
        ctypes.c_int32,  # rows
        ctypes.c_int64,  # stride: the map's width
        ctypes.c_int32,  # classes
        ctypes.c_void_p,  # the spans of cells to read, int32 first, last + 1 a row (emptied)
        ctypes.c_void_p,  # class_costs
        ctypes.c_void_p,  # class costs for V̂ (+inf: the largest finite one)
        *(ctypes.c_void_p,) * 3,  # map: labels, cost, uncertainty
        ctypes.c_void_p,  # the class posteriors
        ctypes.c_int64,  # floats per cell of them
    ]
    core.ra_shift.restype = None
    core.ra_shift.argtypes = [
        ctypes.c_void_p,  # the cells
        *(ctypes.c_int64,) * 3,  # rows, cols, bytes a cell
        *(ctypes.c_int64,) * 2,  # the move: rows down, columns right
        ctypes.c_void_p,  # what an entering cell holds (bytes a cell)
    ]
    return core


CORE = _load()
"""The loaded core; its functions are declared."""

PARALLEL_CELLS = 1 << 16
"""Row ranges of windows of at least this many cells are fused and read on several threads."""
_pool: ThreadPoolExecutor | None = None


def in_parallel(rows: int, cells: int, run: Callable[[int, int], int]) -> int:
    """``run(first, end)`` over row ranges that split ``rows``: its results summed.

    The core's calls release the GIL, so with ``cells`` ≥ PARALLEL_CELLS the ranges run on as
    many threads as this process may use CPUs (at most 4), this one among them; the core's
    functions passed here touch only their own rows.
    """
    parts = min(len(os.sched_getaffinity(0)), 4, rows) if cells >= PARALLEL_CELLS else 1
    if parts <= 1:
        return run(0, rows)
    global _pool  # one pool for the process, made when first needed
    if _pool is None:
        _pool = ThreadPoolExecutor(3, thread_name_prefix='fusion')
    bounds = [rows * k // parts for k in range(parts + 1)]
    others = [_pool.submit(run, a, b) for a, b in itertools.pairwise(bounds[1:])]
    return run(bounds[0], bounds[1]) + sum(future.result() for future in others)


def spread_costs(class_costs: NDArray[np.floating]) -> NDArray[np.float64]:
    """The class costs V̂ is the spread of: +inf (not traversable) as the largest finite one."""
    table = np.asarray(class_costs, np.float64)
    finite = table[np.isfinite(table)]
    return np.where(np.isfinite(table), table, finite.max() if finite.size else 0)


def fuse_view(
    state: NDArray[np.float32],
    unread: NDArray[np.int32],
    window: tuple[int, int, int, int],
    geometry: NDArray[np.float64],
    quanta: NDArray[np.uint8],
    image: tuple[int, int],
    likelihood: NDArray[np.float32],
    weight_levels: int,
    classes: int,
) -> int:
    """``log_probability``: one frame into the posteriors of ``window`` (r0, c0, rows, cols).

    ``state``: the map's class posteriors (rows × cols × padded classes); ``unread`` widened to
    the cells set; ``geometry``: the frame's GroundView.geometry; ``quanta``: its pixels ×
    ``classes`` uint8 probabilities (``image``: rows, cols); ``likelihood``: 256 tempered
    likelihoods per quantum and weight level (``weight_levels``, 0 without view_geometry).
    Returns the cells updated.
    """
    r0, c0, rows, cols = window
    levels = np.empty(image if weight_levels else 0, np.uint8)
    if weight_levels:
        CORE.ra_weight_levels(geometry.ctypes.data, *image, weight_levels, levels.ctypes.data)
    width, floats = state.shape[1], state.shape[2]
    origin = state.ctypes.data + 4 * (r0 * width + c0) * floats

    def fuse(first: int, end: int) -> int:  # window rows first .. end - 1
        return int(
            CORE.ra_fuse_view(
                first,
                end,
                cols,
                width,
                classes,
                geometry.ctypes.data,
                *image,
                quanta.ctypes.data,
                likelihood.ctypes.data,
                weight_levels,
                levels.ctypes.data,
                origin,
                floats,
                unread.ctypes.data + 8 * r0,
                c0,
            )
        )

    return in_parallel(rows, rows * cols, fuse)


def read_posteriors(
    state: NDArray[np.float32],
    unread: NDArray[np.int32],
    class_costs: NDArray[np.float32],
    layers: tuple[NDArray[np.uint8], NDArray[np.float32], NDArray[np.float32]],
) -> int:
    """The label, L and V̂ (``layers``, map-shaped) of the cells ``unread`` marks, from ``state``.

    ``state``: the map's class posteriors (rows × cols × padded classes); ``unread``: per row,
    the columns [first, last) to read, emptied here. Returns the cells read (those seen).
    """
    costs = np.ascontiguousarray(class_costs, np.float32)  # both held here: the core reads them
    spread = spread_costs(costs).astype(np.float32)
    labels, class_cost, uncertainty = layers
    width = state.shape[1]

    def read(first: int, end: int) -> int:
        return int(
            CORE.ra_read_posteriors(
                end - first,
                width,
                len(costs),
                unread.ctypes.data + 8 * first,
                costs.ctypes.data,
                spread.ctypes.data,
                labels.ctypes.data + first * width,
                class_cost.ctypes.data + 4 * first * width,
                uncertainty.ctypes.data + 4 * first * width,
                state.ctypes.data + 4 * first * width * state.shape[2],
                state.shape[2],
            )
        )

    spans = unread[:, 1] > unread[:, 0]
    rows = np.flatnonzero(spans)
    if not rows.size:
        return 0
    first, end = int(rows[0]), int(rows[-1]) + 1  # the rows to read
    cells = int((unread[first:end, 1] - unread[first:end, 0]).clip(0).sum())
    return in_parallel(end - first, cells, lambda a, b: read(first + a, first + b))
