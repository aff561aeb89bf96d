"""The compiled fusion core (``_fusion.c``), loaded once, with its functions' signatures."""

from __future__ import annotations

import ctypes
from typing import TYPE_CHECKING

import numpy as np

from riskaware_nav.native import load_library

if TYPE_CHECKING:
    from numpy.typing import NDArray

__all__ = ['CORE', 'read_posteriors', 'spread_costs']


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
        ctypes.c_int32,  # rows
        ctypes.c_int32,  # cols
        ctypes.c_int64,  # stride: the map's width
        ctypes.c_int32,  # classes
        ctypes.c_void_p,  # the view's geometry: GroundView.geometry, 23 doubles
        ctypes.c_int32,  # image rows
        ctypes.c_int32,  # image cols
        ctypes.c_void_p,  # the frame's uint8 class probabilities, pixels × classes
        ctypes.c_void_p,  # tempered likelihoods: 256 per quantum, per weight level
        ctypes.c_int32,  # weight levels (0: no view_geometry weights)
        ctypes.c_void_p,  # with them: a byte per pixel, for its weight level
        ctypes.c_void_p,  # the class posteriors (window's first cell)
        ctypes.c_int64,  # floats per cell of them
        ctypes.c_void_p,  # the spans of cells to read again, int32 first, last + 1 a row
        ctypes.c_int32,  # the window's first column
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


def spread_costs(class_costs: NDArray[np.floating]) -> NDArray[np.float64]:
    """The class costs V̂ is the spread of: +inf (not traversable) as the largest finite one."""
    table = np.asarray(class_costs, np.float64)
    finite = table[np.isfinite(table)]
    return np.where(np.isfinite(table), table, finite.max() if finite.size else 0)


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
    return int(
        CORE.ra_read_posteriors(
            state.shape[0],
            state.shape[1],
            len(costs),
            unread.ctypes.data,
            costs.ctypes.data,
            spread.ctypes.data,
            labels.ctypes.data,
            class_cost.ctypes.data,
            uncertainty.ctypes.data,
            state.ctypes.data,
            state.shape[2],
        )
    )
