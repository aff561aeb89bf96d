"""One persistent risk map of an area, fused from projected per-frame maps.

The area is an axis-aligned map (:class:`riskaware_nav.maps.grid.MapGeometry`); its memory is fixed
when it is made (:attr:`FusedMap.nbytes`). Every frame, resampled into the area by
:func:`riskaware_nav.maps.projection.project_layers` (layers: labels, L, V̂) or, for
``log_probability``, placed by :func:`riskaware_nav.maps.projection.view_ground` (the compiled
core projects each cell into the frame and reads its pixel's class probabilities: nothing
image- or window-sized is made per frame), updates the cells it sees under one of the
:data:`FUSION_RULES` (the per-cell update is compiled: ``_fusion.c``):

- ``latest``: the newest frame that saw a cell wins (the baseline).
- ``min_uncertainty``: a cell keeps the frame whose V̂ there is lowest (ties: the newer). Biased:
  V̂ is itself a noisy estimate, and its minimum over frames picks the frames whose V̂ came out
  low by chance, which are also those that under-predict the cost (a winner's curse: on the
  bundled flight the mean C of its cells was 11.9 against 14.8); do not plan on it unhedged.
- ``bayesian``: a confidence-weighted vote of the frames' hard labels, weight
  w = 1 / (1 + V̂²) (inverse variance, floored at one cost unit). The fused class is the
  weighted-vote argmax and L its class cost; V̂ is the standard deviation of the cost under the
  weighted mixture of the frames' estimates, V̂² = Σw(Lᵢ − M)² / Σw + ΣwV̂ᵢ² / Σw with M the
  weighted mean cost (not the reported L), kept as centred running sums (West's weighted
  update), so it does not cancel in float32. It stays at the frames' V̂ as agreeing frames
  accumulate: it is a spread of the frames, not of the fused estimate.
- ``log_probability``: Bayes' rule on each cell's class posterior, from the per-class
  probabilities of every frame's pixels (:func:`quantise_probabilities`): the cell's
  log-posterior gains τ·log pₖ per class for every view, normalised like log-sum-exp (kept as
  the normalised posterior itself, float32, whose statistics are computed centred: checked
  against a float64 log-domain reference over 10⁴ updates; float32 because the posterior is
  renormalised and floored at every view, so a rounding never grows, while 16-bit floats
  could not hold the floor and would drift by ~2⁻¹¹ a view; a quantum 0 counts as a quarter
  quantum, p = 1/1020 for uint8, 1/60 for 4 bits). τ = ``view_weight`` in (0, 1] tempers
  the views: frames of one network over one cell are correlated, and τ = 1 would count each
  as independent evidence. A class never falls below a posterior of 1e-12
  (−27.6 nats), so the map can still change its mind. The fused class is the posterior's
  argmax and L its class cost (not the expected cost: L stays the cost of a class, exact,
  like the other rules); V̂ is the standard deviation of the class cost under the posterior,
  (Σₖ pₖ (Lₖ − E[L])²)^½, in cost units whatever the frames' uncertainty measure: it shrinks
  as agreeing views accumulate and grows where they disagree. A class that is not traversable
  (+inf) enters V̂ at the largest finite class cost. The frames' own V̂ is not used. A frame
  updates only the posteriors; the label, L and V̂ of the cells it changed are made when the
  map is next read (:meth:`FusedMap.read_layers`), once for all the frames since.
  With ``view_geometry``, each view of a cell is weighted as well: τ·w with
  w = min(1, s / g) · cos θ · (1 − ρ²/2), g the pixel's ground sampling distance (the square
  root of its footprint on the ground; s the map's cell size: a pixel finer than a cell is
  whole evidence for it), θ its ray's angle from straight down and ρ its distance from the
  principal point over the image's half-diagonal, at the pixel's centre; w is rounded to 1/16
  (at least 1/16): 1 for the centre of a nadir view whose pixels are no coarser than the cells.

C = L + λ·V̂ is recomputed from the fused layers (:meth:`FusedMap.cost`), +inf for the classes
whose cost in ``class_costs`` is +inf (not traversable). Cells never seen are
unknown: label ``IGNORE_LABEL``, NaN L and V̂, ``unknown_cost`` in C.

A rolling window (Nav2's ``rolling_window``): :meth:`FusedMap.recentre` moves the area by whole
cells to centre it on the UAV, shifting every layer and the state in place; cells that leave
are dropped, those that enter are unknown, and the memory stays the same.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from riskaware_nav.maps.fusion_core import CORE as _CORE
from riskaware_nav.maps.fusion_core import fuse_view, read_posteriors, spread_costs
from riskaware_nav.maps.projection import GroundView
from riskaware_nav.semantics.classes import IGNORE_LABEL

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import NDArray

    from riskaware_nav.maps.grid import MapGeometry
    from riskaware_nav.maps.projection import Projection

__all__ = [
    'FUSION_RULES',
    'FusedLayers',
    'FusedMap',
    'FusionError',
    'bytes_per_cell',
    'centred_area',
    'check_frame',
    'quantise_probabilities',
]

FUSION_RULES = ('latest', 'min_uncertainty', 'bayesian', 'log_probability')
"""The rules, in the order of the compiled core's rule codes."""
STATEFUL = {'bayesian': (4, 16), 'log_probability': (0, 4)}
"""The rules that keep a per-cell state: floats it holds beyond one per class, padded to."""
WEIGHT_LEVELS = 16
"""``view_geometry`` weights are rounded to multiples of 1/16 (one likelihood table each)."""
PROBABILITY_LEVELS = 255
"""A class probability p travels as round(n p), n = 255 (uint8, RiskCostMap) or 15 (4 bits,
CompactRiskCostMap): within 1/(2n) of p."""
SMALLEST_QUANTUM = 0.25
"""Quanta a probability quantised to 0 counts as (p < 1/(2n): taken as 1/(4n))."""


def _state_floats(rule: str, num_classes: int) -> int:
    """Floats per cell of a rule's state.

    bayesian: the votes, Σw, M, Σw(L − M)², ΣwV̂², padded to 16 (one cache line);
    log_probability: the class posterior, padded to 4 (the core's vectors of 4 classes).
    """
    if rule not in STATEFUL:
        return 0
    extra, multiple = STATEFUL[rule]
    return -(-(num_classes + extra) // multiple) * multiple


def bytes_per_cell(rule: str, num_classes: int) -> int:
    """Bytes a :class:`FusedMap` holds per cell under ``rule`` (label, L and V̂, the state)."""
    return 9 + 4 * _state_floats(rule, num_classes)


def quantise_probabilities(
    probabilities: NDArray[np.floating], levels: int = PROBABILITY_LEVELS
) -> NDArray[np.uint8]:
    """Per-class probabilities (… × classes, each in [0, 1]) as uint8 quanta round(levels p).

    Each quantum is within 1/(2 levels) of its probability. FusionError for NaN or values
    outside [0, 1] (by more than float rounding).
    """
    p = np.asarray(probabilities, np.float32)
    if not (np.isfinite(p).all() and (p >= -1e-6).all() and (p <= 1 + 1e-6).all()):
        bad = p[~(np.isfinite(p) & (p >= -1e-6) & (p <= 1 + 1e-6))]
        msg = f'{bad.size} class probabilities are NaN or outside [0, 1] (e.g. {bad[0]})'
        raise FusionError(msg)
    return np.rint(np.clip(p, 0, 1) * levels).astype(np.uint8)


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


def centred_area(area: MapGeometry, x: float, y: float) -> MapGeometry:
    """``area`` moved by whole cells so that the cell holding (x, y) m is its centre cell."""
    res = area.resolution
    column = math.floor((x - area.origin_x) / res) - area.width // 2
    row = math.floor((y - area.origin_y) / res) - area.height // 2
    return area._replace(origin_x=area.origin_x + column * res, origin_y=area.origin_y + row * res)


class FusedLayers(NamedTuple):
    """The fused map, image-shaped: labels (IGNORE_LABEL unknown), L and V̂ (NaN unknown)."""

    labels: NDArray[np.uint8]
    class_cost: NDArray[np.float32]
    uncertainty: NDArray[np.float32]


class FusedMap:
    """A persistent map of ``area`` fused under ``rule`` from projected frames."""

    def __init__(
        self,
        area: MapGeometry,
        rule: str,
        class_costs: NDArray[np.floating],
        *,
        view_weight: float = 1.0,
        view_geometry: bool = False,
    ) -> None:
        """Allocate every layer the rule needs (the memory stays fixed afterwards).

        ``class_costs``: L per class, +inf for a class not to be traversed; it may be replaced
        later (:attr:`class_costs`), e.g. when the per-frame maps change it. ``view_weight``:
        τ of ``log_probability``, in (0, 1]; ``view_geometry``: weight its views by their
        viewing geometry as well (the module's docstring).
        """
        num_classes = len(class_costs)
        if rule not in FUSION_RULES:
            msg = f'unknown fusion rule {rule!r} (choose from {", ".join(FUSION_RULES)})'
            raise FusionError(msg)
        if area.height < 1 or area.width < 1 or not area.resolution > 0:
            msg = f'area must have cells and a positive resolution, got {area}'
            raise FusionError(msg)
        if not 0 < num_classes < IGNORE_LABEL:
            msg = f'number of classes must be in 1..{IGNORE_LABEL - 1}, got {num_classes}'
            raise FusionError(msg)
        if not 0 < view_weight <= 1:
            msg = f'view_weight must be in (0, 1], got {view_weight}'
            raise FusionError(msg)
        self.area, self.rule, self.num_classes = area, rule, num_classes
        shape = (area.height, area.width)
        self._labels = np.full(shape, IGNORE_LABEL, np.uint8)
        self._class_cost = np.full(shape, np.nan, np.float32)
        self._uncertainty = np.full(shape, np.nan, np.float32)
        # log_probability: per row, the columns [first, last) fused since read_layers.
        self._unread = np.zeros((area.height if rule == 'log_probability' else 0, 2), np.int32)
        self._class_costs = np.asarray(class_costs, np.float32)
        self.frames = 0
        # Per cell, together (bayesian: one cache line for 12 classes); empty for the stateless
        # rules. Written now: its pages fault in here, not in the frames that first reach them.
        self._state = np.full((*shape, _state_floats(rule, num_classes)), 0.0, np.float32)
        self.view_weight = view_weight
        self.view_geometry = view_geometry

    @property
    def nbytes(self) -> int:
        """Bytes held by the map's layers."""
        arrays = (self._labels, self._class_cost, self._uncertainty, self._state)
        return sum(a.nbytes for a in arrays)  # and 8 bytes a row for _unread

    @property
    def class_costs(self) -> NDArray[np.float32]:
        """L per class (+inf: not traversable); replace it, do not change it in place."""
        return self._class_costs

    @class_costs.setter
    def class_costs(self, value: NDArray[np.floating]) -> None:
        if not np.array_equal(costs := np.asarray(value, np.float32), self._class_costs):
            self.read_layers()  # the cells fused so far take the costs they were fused with
        self._class_costs = costs

    @property
    def labels(self) -> NDArray[np.uint8]:
        """The fused class per cell (``IGNORE_LABEL``: never seen)."""
        self.read_layers()
        return self._labels

    @property
    def class_cost(self) -> NDArray[np.float32]:
        """L per cell (NaN: never seen)."""
        self.read_layers()
        return self._class_cost

    @property
    def uncertainty(self) -> NDArray[np.float32]:
        """V̂ per cell (NaN: never seen)."""
        self.read_layers()
        return self._uncertainty

    def read_layers(self) -> int:
        """Make the label, L and V̂ of the cells fused since the last read; return how many.

        ``log_probability``, whose frames update only the posteriors (0 for the other rules).
        """
        if not self._unread[:, 1].any():
            return 0
        layers = (self._labels, self._class_cost, self._uncertainty)
        return read_posteriors(self._state, self._unread, self._class_costs, layers)

    def known(self) -> NDArray[np.bool_]:
        """Cells seen by at least one frame."""
        known: NDArray[np.bool_] = self.labels != IGNORE_LABEL
        return known

    def coverage(self) -> float:
        """Fraction of the area's cells seen."""
        return float(np.count_nonzero(self.known())) / self.labels.size

    def fuse(
        self,
        projection: Projection | GroundView,
        probabilities: NDArray[np.uint8] | None = None,
        levels: int = PROBABILITY_LEVELS,
    ) -> int:
        """Fuse one projected frame; return the number of cells it set.

        ``projection``: the frame's labels, L, V̂ projected (:class:`Projection`); for
        ``log_probability`` where it lies (:class:`GroundView`) and its pixels' class
        probabilities, quantised to ``levels`` (:func:`quantise_probabilities`,
        H×W×classes), as ``probabilities``. A frame that sets no cell (none seen, or no
        finite layers) leaves the map as it was.
        """
        if self.rule == 'log_probability':
            return self._fuse_view(projection, probabilities, levels)
        if isinstance(projection, GroundView):
            msg = f'{self.rule} fusion needs a projection of labels, L, V̂, got a ground view'
            raise FusionError(msg)
        stack = projection.stack
        r0, c0, rows, cols = self._check_window(projection.window)
        if stack.dtype != np.float32 or stack.shape != (rows, cols, 4):
            msg = (
                f'a frame needs a {rows}×{cols}×4 float32 stack (labels, L, V̂, seen), '
                f'got {stack.shape} {stack.dtype}'
            )
            raise FusionError(msg)
        if stack.strides[2] != stack.itemsize or min(stack.strides) < 0:
            msg = f'the layers of a {rows}×{cols} frame must be interleaved, got {stack.strides}'
            raise FusionError(msg)
        table = np.ascontiguousarray(self.class_costs, np.float32)
        first = r0 * self.area.width + c0
        width = self._state.shape[2]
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
            self._labels.ctypes.data + first,
            self._class_cost.ctypes.data + 4 * first,
            self._uncertainty.ctypes.data + 4 * first,
            self._state.ctypes.data + 4 * first * width if width else None,
            width,
        )
        self.frames += updated > 0
        return int(updated)

    def _check_window(self, window: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
        """The window, or FusionError when it does not lie inside the map."""
        r0, c0, rows, cols = window
        if r0 < 0 or c0 < 0 or r0 + rows > self.area.height or c0 + cols > self.area.width:
            msg = f'window {tuple(window)} does not lie inside the {self.area} map'
            raise FusionError(msg)
        return r0, c0, rows, cols

    def _fuse_view(
        self,
        view: Projection | GroundView,
        probabilities: NDArray[np.uint8] | None,
        levels: int,
    ) -> int:
        """``log_probability``: one frame placed by ``view``; the compiled core projects it."""
        if not isinstance(view, GroundView):
            msg = 'log_probability fusion needs a ground view of the frame (view_ground)'
            raise FusionError(msg)
        r0, c0, rows, cols = self._check_window(view.window)
        image = (view.camera.height, view.camera.width)
        quanta = self._check_probabilities(probabilities, image)
        if not 1 <= levels <= PROBABILITY_LEVELS:
            msg = f'probability levels must be in 1..{PROBABILITY_LEVELS}, got {levels}'
            raise FusionError(msg)
        # Quanta above ``levels`` count as certain (p = 1). One table per weight level.
        steps = np.clip(np.arange(PROBABILITY_LEVELS + 1), SMALLEST_QUANTUM, levels) / levels
        weights = np.arange(1, WEIGHT_LEVELS + 1) / WEIGHT_LEVELS if self.view_geometry else [1]
        exponents = self.view_weight * np.asarray(weights, np.float64)[:, None]
        likelihood = np.ascontiguousarray(steps[None, :] ** exponents, np.float32)
        geometry = np.ascontiguousarray(view.geometry, np.float64)
        updated = fuse_view(
            self._state,
            self._unread,
            (r0, c0, rows, cols),
            geometry,
            quanta,
            image,
            likelihood,
            WEIGHT_LEVELS if self.view_geometry else 0,
            self.num_classes,
        )
        self.frames += updated > 0
        return int(updated)

    def _check_probabilities(
        self, probabilities: NDArray[np.uint8] | None, image: tuple[int, int]
    ) -> NDArray[np.uint8]:
        """The frame's quanta (image rows × cols × classes) as pixels × classes, or FusionError."""
        if (
            probabilities is None
            or probabilities.dtype != np.uint8
            or probabilities.shape != (*image, self.num_classes)
        ):
            got = (
                'none' if probabilities is None else f'{probabilities.shape} {probabilities.dtype}'
            )
            msg = (
                f'log_probability fusion needs {image[0]}×{image[1]}×{self.num_classes} uint8 '
                f"class probabilities per frame (the camera's size), got {got}"
            )
            raise FusionError(msg)
        return np.ascontiguousarray(probabilities).reshape(-1, self.num_classes)

    def recentre(self, x: float, y: float, *, slack: float = 0.0) -> bool:
        """Move the map's window (a rolling window) so that (x, y) m lies in its centre cell.

        Only when (x, y) is more than ``slack`` m (in x or y) from the centre: each move
        shifts all the map's memory. Cells that leave the window are dropped, those that enter
        are unknown; the memory stays the same. True when the window moved.
        """
        if not (math.isfinite(x) and math.isfinite(y)):
            msg = f'a rolling window follows a finite position, got ({x}, {y}) m'
            raise FusionError(msg)
        area, res = self.area, self.area.resolution
        centre_x = area.origin_x + (area.width // 2 + 0.5) * res
        centre_y = area.origin_y + (area.height // 2 + 0.5) * res
        if max(abs(x - centre_x), abs(y - centre_y)) <= slack:
            return False
        moved = centred_area(area, x, y)
        right = round((moved.origin_x - area.origin_x) / res)
        up = round((moved.origin_y - area.origin_y) / res)
        if right == 0 and up == 0:
            return False
        self.read_layers()  # the spans of unread cells stay where they are
        unknown = np.float32(np.nan).tobytes()
        for array, fill in (
            (self._labels, bytes([IGNORE_LABEL])),
            (self._class_cost, unknown),
            (self._uncertainty, unknown),
            (self._state, bytes(4 * self._state.shape[2])),
        ):
            if fill:  # the stateless rules' state holds nothing
                _CORE.ra_shift(
                    array.ctypes.data, area.height, area.width, len(fill), up, -right, fill
                )
        self.area = moved
        return True

    def layers(self) -> FusedLayers:
        """The fused layers (views of the map's own arrays)."""
        return FusedLayers(self.labels, self.class_cost, self.uncertainty)

    def expected_cost(self) -> NDArray[np.float32]:
        """E_post[L] = Σₖ pₖ Lₖ under each cell's fused class posterior (``log_probability``).

        The posterior mean of the class cost, not the cost of its argmax: planning on the
        argmax's L makes the planner seek cells whose unsure posterior came out cheap (a
        winner's curse), which then cost more than expected. A class that is not traversable
        (+inf) counts at the largest finite class cost, like V̂; NaN in cells never seen.
        FusionError for the rules without a posterior.
        """
        if self.rule != 'log_probability':
            msg = f'the {self.rule} rule keeps no class posterior: no expected cost'
            raise FusionError(msg)
        spread = spread_costs(self.class_costs)
        expected = (self._state[..., : self.num_classes] @ spread).astype(np.float32)
        expected[~self.known()] = np.nan
        return expected

    def cost(
        self, risk_weight: float, *, unknown_cost: float = math.inf, expected: bool = False
    ) -> NDArray[np.float32]:
        """C = L + λ·V̂ of the fused map (float32), ``unknown_cost`` in cells never seen.

        ``expected``: C = E_post[L] + λ·V̂ (:meth:`expected_cost`, ``log_probability`` only).
        """
        if not (risk_weight >= 0 and math.isfinite(risk_weight)):
            msg = f'risk weight must be finite and non-negative, got {risk_weight}'
            raise FusionError(msg)
        mean = self.expected_cost() if expected else self.class_cost
        cost = mean + np.float32(risk_weight) * self.uncertainty
        table = np.append(self.class_costs, np.float32(0))  # IGNORE_LABEL: the last entry
        cost[np.isposinf(table[np.minimum(self.labels, len(table) - 1)])] = np.inf
        cost[~self.known()] = unknown_cost
        return cost
