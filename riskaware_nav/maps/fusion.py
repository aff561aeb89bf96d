"""One persistent risk map of an area, fused from projected per-frame maps.

The area is an axis-aligned map (:class:`riskaware_nav.maps.grid.MapGeometry`); its memory is fixed
when it is made (:attr:`FusedMap.nbytes`). Every frame, resampled into the area by
:func:`riskaware_nav.maps.projection.project_layers` (layers: labels, L, V̂), updates the cells it
sees under one of the :data:`FUSION_RULES` (the per-cell update is compiled: ``_fusion.c``):

- ``latest``: the newest frame that saw a cell wins.
- ``min_uncertainty``: a cell keeps the frame whose V̂ there is lowest (ties: the newer).
- ``bayesian``: a confidence-weighted mean of the frames' class distributions. A per-frame map
  (RiskCostMap) carries the predicted class, not all class probabilities, so each frame votes
  a one-hot distribution with weight w = 1 / (1 + V̂²) (inverse variance, floored at one cost
  unit so that a frame with V̂ = 0 does not outvote all others). The fused class is the
  weighted-vote argmax and L its class cost (``class_costs``); V̂ is the standard deviation of
  the cost under the weighted mixture of the frames' estimates,
  V̂² = Σw(V̂ᵢ² + Lᵢ²) / Σw − (ΣwLᵢ / Σw)², which grows where frames disagree.

C = L + λ·V̂ is recomputed from the fused layers (:meth:`FusedMap.cost`), +inf for the classes
whose cost in ``class_costs`` is +inf (not traversable). Cells never seen are
unknown: label ``IGNORE_LABEL``, NaN L and V̂, ``unknown_cost`` in C.
"""

from __future__ import annotations

import ctypes
import math
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from riskaware_nav.native import load_library
from riskaware_nav.semantics.classes import IGNORE_LABEL

if TYPE_CHECKING:
    from collections.abc import Iterable, Sequence

    from numpy.typing import NDArray

    from riskaware_nav.maps.grid import MapGeometry
    from riskaware_nav.maps.projection import Projection

__all__ = [
    'FUSION_RULES',
    'FusedLayers',
    'FusedMap',
    'FusionError',
    'bytes_per_cell',
    'check_frame',
]

FUSION_RULES = ('latest', 'min_uncertainty', 'bayesian')
"""The rules, in the order of the compiled core's rule codes."""


def _state_floats(num_classes: int) -> int:
    """Floats per cell of the bayesian state: the votes, Σw, ΣwL, Σw(V̂² + L²), padded to 16."""
    return -(-(num_classes + 3) // 16) * 16


def bytes_per_cell(rule: str, num_classes: int) -> int:
    """Bytes a :class:`FusedMap` holds per cell under ``rule`` (label, L and V̂, the state)."""
    return 9 + (4 * _state_floats(num_classes) if rule == 'bayesian' else 0)


def _load_core() -> ctypes.CDLL:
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
        ctypes.c_void_p,  # bayesian: per cell votes, Σw, ΣwL, Σw(V̂² + L²) (or NULL)
        ctypes.c_int64,  # floats per cell of that state
    ]
    return core


_CORE = _load_core()


class FusionError(ValueError):
    """A bad fusion rule, area or frame."""


def check_frame(
    class_costs: NDArray[np.floating],
    risk_weight: float,
    layers: Sequence[NDArray[Any]],
    *,
    max_cost: float = math.inf,
) -> NDArray[np.float32]:
    """The class costs of a per-frame map (float32); FusionError if the map must not take it.

    ``layers``: labels, L, V̂ (image-shaped). Refused: a risk weight or class cost that is NaN,
    negative or above ``max_cost`` (a class cost may be +inf: not traversable; it must be
    positive), no class or more than ``IGNORE_LABEL - 1``, a label without a class cost (other
    than ``IGNORE_LABEL``), an L that is NaN or negative, a V̂ that is not finite or negative.
    """
    costs = np.asarray(class_costs, np.float64)
    if not (math.isfinite(risk_weight) and 0 <= risk_weight <= max_cost):
        msg = f'risk_weight must be a finite number in [0, {max_cost:g}], got {risk_weight}'
        raise FusionError(msg)
    if not 0 < len(costs) < IGNORE_LABEL:
        msg = f'number of class costs must be in 1..{IGNORE_LABEL - 1}, got {len(costs)}'
        raise FusionError(msg)
    bad = ~(((costs > 0) & (costs <= max_cost)) | np.isposinf(costs))
    if bad.any():
        k = int(np.argmax(bad))
        msg = (
            f'class cost {k} must be in (0, {max_cost:g}] or +inf (not traversable), '
            f'got {costs[k]} ({int(bad.sum())} of {len(costs)} bad)'
        )
        raise FusionError(msg)
    labels, class_cost, uncertainty = layers
    stray = (labels >= len(costs)) & (labels != IGNORE_LABEL)
    if stray.any():
        msg = f'{int(stray.sum())} labels without a class cost (largest {int(labels.max())})'
        raise FusionError(msg)
    for name, values, allowed, rule in (
        ('class_cost', class_cost, class_cost >= 0, 'L must be >= 0 (+inf: not traversable)'),
        (
            'uncertainty',
            uncertainty,
            (uncertainty >= 0) & np.isfinite(uncertainty),
            'V̂ must be finite and >= 0',
        ),
    ):
        if not allowed.all():
            wrong = values[~allowed]
            msg = f'{wrong.size} {name} cells are NaN, infinite or negative (e.g. {wrong[0]}): '
            raise FusionError(msg + rule)
    return costs.astype(np.float32)


class FusedLayers(NamedTuple):
    """The fused map, image-shaped: labels (IGNORE_LABEL unknown), L and V̂ (NaN unknown)."""

    labels: NDArray[np.uint8]
    class_cost: NDArray[np.float32]
    uncertainty: NDArray[np.float32]


class FusedMap:
    """A persistent map of ``area`` fused under ``rule`` from projected frames."""

    def __init__(self, area: MapGeometry, rule: str, class_costs: NDArray[np.floating]) -> None:
        """Allocate every layer the rule needs (the memory stays fixed afterwards).

        ``class_costs``: L per class, +inf for a class not to be traversed; it may be replaced
        later (:attr:`class_costs`), e.g. when the per-frame maps change it.
        """
        self.class_costs = np.asarray(class_costs, np.float32)
        num_classes = len(self.class_costs)
        if rule not in FUSION_RULES:
            msg = f'unknown fusion rule {rule!r} (choose from {", ".join(FUSION_RULES)})'
            raise FusionError(msg)
        if area.height < 1 or area.width < 1 or not area.resolution > 0:
            msg = f'area must have cells and a positive resolution, got {area}'
            raise FusionError(msg)
        if not 0 < num_classes < IGNORE_LABEL:
            msg = f'number of classes must be in 1..{IGNORE_LABEL - 1}, got {num_classes}'
            raise FusionError(msg)
        self.area, self.rule, self.num_classes = area, rule, num_classes
        shape = (area.height, area.width)
        self.labels = np.full(shape, IGNORE_LABEL, np.uint8)
        self.class_cost = np.full(shape, np.nan, np.float32)
        self.uncertainty = np.full(shape, np.nan, np.float32)
        self.frames = 0
        if rule == 'bayesian':
            # Per cell, together (one cache line for 12 classes).
            self._state = np.full((*shape, _state_floats(num_classes)), 0.0, np.float32)

    @property
    def nbytes(self) -> int:
        """Bytes held by the map's layers."""
        arrays: Iterable[NDArray[np.generic]] = (self.labels, self.class_cost, self.uncertainty)
        if self.rule == 'bayesian':
            arrays = (*arrays, self._state)
        return sum(a.nbytes for a in arrays)

    def known(self) -> NDArray[np.bool_]:
        """Cells seen by at least one frame."""
        known: NDArray[np.bool_] = self.labels != IGNORE_LABEL
        return known

    def coverage(self) -> float:
        """Fraction of the area's cells seen."""
        return float(np.count_nonzero(self.known())) / self.labels.size

    def fuse(self, projection: Projection) -> int:
        """Fuse one projected frame (layers: labels, L, V̂); return the number of cells it set.

        A frame that sets no cell (none seen, or no finite layers) leaves the map as it was.
        """
        stack = projection.stack
        r0, c0, rows, cols = projection.window
        if stack.dtype != np.float32 or stack.shape != (rows, cols, 4):
            msg = (
                f'a frame needs a {rows}×{cols}×4 float32 stack (labels, L, V̂, seen), '
                f'got {stack.shape} {stack.dtype}'
            )
            raise FusionError(msg)
        if stack.strides[2] != stack.itemsize or min(stack.strides) < 0:
            msg = f'the layers of a {rows}×{cols} frame must be interleaved, got {stack.strides}'
            raise FusionError(msg)
        if r0 < 0 or c0 < 0 or r0 + rows > self.area.height or c0 + cols > self.area.width:
            msg = f'window {projection.window} does not lie inside the {self.area} map'
            raise FusionError(msg)
        table = np.ascontiguousarray(self.class_costs, np.float32)
        first = r0 * self.area.width + c0
        updated = _CORE.ra_fuse(
            FUSION_RULES.index(self.rule),
            rows,
            cols,
            self.area.width,
            self.num_classes,
            stack.ctypes.data,
            stack.strides[0] // stack.itemsize,
            stack.strides[1] // stack.itemsize,
            table.ctypes.data,
            self.labels.ctypes.data + first,
            self.class_cost.ctypes.data + 4 * first,
            self.uncertainty.ctypes.data + 4 * first,
            *(
                (self._state.ctypes.data + 4 * first * self._state.shape[2], self._state.shape[2])
                if self.rule == 'bayesian'
                else (None, 0)
            ),
        )
        self.frames += updated > 0
        return int(updated)

    def layers(self) -> FusedLayers:
        """The fused layers (views of the map's own arrays)."""
        return FusedLayers(self.labels, self.class_cost, self.uncertainty)

    def cost(self, risk_weight: float, *, unknown_cost: float = math.inf) -> NDArray[np.float32]:
        """C = L + λ·V̂ of the fused map (float32), ``unknown_cost`` in cells never seen."""
        if not (risk_weight >= 0 and math.isfinite(risk_weight)):
            msg = f'risk weight must be finite and non-negative, got {risk_weight}'
            raise FusionError(msg)
        cost = self.class_cost + np.float32(risk_weight) * self.uncertainty
        table = np.append(self.class_costs, np.float32(0))  # IGNORE_LABEL: the last entry
        cost[np.isposinf(table[np.minimum(self.labels, len(table) - 1)])] = np.inf
        cost[~self.known()] = unknown_cost
        return cost
