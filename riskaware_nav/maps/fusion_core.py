"""The compiled fusion core (``_fusion.c``), loaded once, with its functions' signatures."""

from __future__ import annotations

import ctypes

from riskaware_nav.native import load_library

__all__ = ['CORE']


def _load() -> ctypes.CDLL:
    """Load the compiled core (``_fusion.c``) and declare its function."""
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
        ctypes.c_void_p,  # class_costs
        ctypes.c_void_p,  # class costs for V̂ (+inf: the largest finite one)
        *(ctypes.c_void_p,) * 3,  # map: labels, cost, uncertainty (window's first cell)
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
