"""The compact risk map: labels and a quantised V̂, sized for a radio link.

A 360×480 RiskCostMap carries four layers (L, V̂, C float32 and the labels): 2.2 MB. The
planner needs only C = L + λ·V̂, and L is a function of the labels (L(p) = class_costs[label],
+inf for a non-traversable class), so the compact form sends

- the labels, uint8 (exact, so L is exact);
- V̂ quantised to uint8 in steps of ``uncertainty_step = max V̂ / 255`` of that map, each
  row delta-coded (the difference to its left neighbour, modulo 256), which makes it compress.

Both byte layers are compressed with ``zlib`` (or sent as they are, ``none``). Decoded,
V̂' = step · q with |V̂' − V̂| ≤ step / 2, so every cell's cost is within
``λ · step / 2 = λ · max V̂ / 510`` of C (:func:`cost_error_bound`) and a path's cost within
that times its number of cells. Everything else of C is exact.

For fusion (``log_probability``) it may also send each cell's class probabilities, 4 bits a
class (:data:`PROBABILITY_LEVELS` = 15: round(15 p), within 1/30 of p), class-major planes
packed two quanta a byte and compressed like the other layers (:func:`encode_probabilities`):
8 bits a class would be 100 KB at 120×160 after zlib, 4 bits 27 KB (BENCHMARKS.md).
"""

from __future__ import annotations

import zlib
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from riskaware_nav.maps.costmap import risk_aware_cost
from riskaware_nav.maps.fusion import FusionError, quantise_probabilities

if TYPE_CHECKING:
    import numpy.typing as npt

__all__ = [
    'COMPRESSIONS',
    'CompactLayers',
    'CompactMapError',
    'compact_cost',
    'cost_error_bound',
    'decode_layers',
    'decode_probabilities',
    'encode_layers',
    'encode_probabilities',
]

COMPRESSIONS = ('zlib', 'none')
LEVELS = 255
"""Quantisation levels of V̂ (uint8)."""
PROBABILITY_LEVELS = 15
"""Quantisation levels of a class probability (4 bits)."""


class CompactMapError(ValueError):
    """Compact layers that do not decode into a map."""


class CompactLayers(NamedTuple):
    """The encoded layers of a compact map (one H×W array each, before compression)."""

    labels: bytes
    uncertainty: bytes
    uncertainty_step: float
    compression: str


def encode_layers(
    labels: npt.NDArray[np.uint8],
    uncertainty: npt.NDArray[np.floating],
    compression: str = 'zlib',
) -> CompactLayers:
    """Encode H×W labels and V̂ (finite, ≥ 0) into compact layers."""
    if compression not in COMPRESSIONS:
        raise CompactMapError(f'compression must be one of {COMPRESSIONS}, got {compression!r}')
    if labels.shape != uncertainty.shape or labels.ndim != 2:
        raise CompactMapError(
            f'labels {labels.shape} and uncertainty {uncertainty.shape} must be the same H×W shape'
        )
    spread = np.asarray(uncertainty, dtype=np.float32)
    top = float(spread.max()) if spread.size else 0.0
    if not np.isfinite(top) or (spread.size and float(spread.min()) < 0):
        raise CompactMapError('uncertainty must be finite and non-negative')
    step = top / LEVELS if top > 0 else 0.0
    quantised = (
        np.rint(spread / np.float32(step)).astype(np.uint8)
        if step > 0
        else np.zeros(spread.shape, np.uint8)
    )
    deltas = np.diff(quantised, axis=1, prepend=np.uint8(0))  # uint8: modulo 256
    return CompactLayers(
        _compress(np.ascontiguousarray(labels, dtype=np.uint8).tobytes(), compression),
        _compress(deltas.tobytes(), compression),
        step,
        compression,
    )


def decode_layers(
    layers: CompactLayers, height: int, width: int
) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.float32]]:
    """The H×W labels and V̂ of compact layers."""
    if layers.compression not in COMPRESSIONS:
        raise CompactMapError(f'unknown compression {layers.compression!r}')
    if not (np.isfinite(layers.uncertainty_step) and layers.uncertainty_step >= 0):
        raise CompactMapError(f'bad uncertainty_step {layers.uncertainty_step}')
    planes = []
    for name, data in (('labels', layers.labels), ('uncertainty', layers.uncertainty)):
        raw = _decompress(data, layers.compression, name, height, width)
        planes.append(np.frombuffer(raw, np.uint8).reshape(height, width))
    quantised = np.cumsum(planes[1], axis=1, dtype=np.uint8)  # undoes the deltas modulo 256
    return planes[0], quantised.astype(np.float32) * np.float32(layers.uncertainty_step)


def encode_probabilities(
    probabilities: npt.NDArray[np.floating], compression: str = 'zlib'
) -> bytes:
    """H×W×C class probabilities as 4-bit quanta, class-major, two a byte (low nibble first)."""
    if compression not in COMPRESSIONS:
        raise CompactMapError(f'compression must be one of {COMPRESSIONS}, got {compression!r}')
    try:
        quanta = quantise_probabilities(probabilities, PROBABILITY_LEVELS)
    except FusionError as exc:
        raise CompactMapError(str(exc)) from None
    planes = np.moveaxis(quanta, -1, 0).ravel()
    if planes.size % 2:
        planes = np.append(planes, np.uint8(0))
    return _compress((planes[0::2] | (planes[1::2] << 4)).tobytes(), compression)


def decode_probabilities(
    data: bytes, compression: str, height: int, width: int, classes: int
) -> npt.NDArray[np.uint8]:
    """The H×W×C quanta (0..:data:`PROBABILITY_LEVELS`) of :func:`encode_probabilities`."""
    if compression not in COMPRESSIONS:
        raise CompactMapError(f'unknown compression {compression!r}')
    quanta = height * width * classes
    raw = _decompress(data, compression, 'class_probabilities', 1, -(-quanta // 2))
    packed = np.frombuffer(raw, np.uint8)
    planes = np.stack([packed & 15, packed >> 4], axis=-1).ravel()[:quanta]
    if planes.size and int(planes.max()) > PROBABILITY_LEVELS:
        raise CompactMapError(f'a class probability quantum is {int(planes.max())}, above 15')
    return np.ascontiguousarray(np.moveaxis(planes.reshape(classes, height, width), 0, -1))


def compact_cost(
    labels: npt.NDArray[np.uint8],
    uncertainty: npt.NDArray[np.float32],
    class_costs: npt.NDArray[np.float32],
    risk_weight: float,
) -> npt.NDArray[np.float32]:
    """C = class_costs[label] + λ·V̂ (Eq. 1) of decoded layers; +inf class costs stay +inf."""
    if labels.size and int(labels.max()) >= len(class_costs):
        raise CompactMapError(
            f'label {int(labels.max())} has no class cost ({len(class_costs)} classes)'
        )
    class_cost = np.asarray(class_costs, dtype=np.float32)[labels]
    return risk_aware_cost(class_cost, uncertainty, risk_weight)


def cost_error_bound(uncertainty_step: float, risk_weight: float) -> float:
    """The largest |C' − C| of a cell decoded from compact layers: λ · step / 2."""
    return risk_weight * uncertainty_step / 2


def _compress(data: bytes, compression: str) -> bytes:
    return zlib.compress(data, 1) if compression == 'zlib' else data


def _decompress(data: bytes, compression: str, name: str, height: int, width: int) -> bytes:
    """A layer's H×W cells; never inflates more than one byte past them (a zlib bomb)."""
    cells = height * width
    if compression == 'none':
        if len(data) != cells:
            raise CompactMapError(f'{name} has {len(data)} cells, expected {width} × {height}')
        return bytes(data)
    inflate = zlib.decompressobj()
    try:
        raw = inflate.decompress(data, max(cells, 1))  # max_length 0 would mean no bound
        if len(raw) == cells and not inflate.eof:
            raw += inflate.decompress(inflate.unconsumed_tail, 1)
    except zlib.error as exc:
        raise CompactMapError(f'{name}: corrupt zlib data ({exc})') from None
    if len(raw) > cells:
        raise CompactMapError(f'{name} inflates to more than {width} × {height} cells')
    if not inflate.eof:
        raise CompactMapError(
            f'{name}: truncated zlib data ({len(raw)} of {width} × {height} cells)'
        )
    if len(raw) < cells:
        raise CompactMapError(f'{name} inflates to {len(raw)} cells, expected {width} × {height}')
    if inflate.unused_data:
        raise CompactMapError(f'{name}: {len(inflate.unused_data)} bytes after its zlib data')
    return raw
