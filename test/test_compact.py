"""The compact map decodes to the labels exactly and to V̂ and C within the documented bound."""

from __future__ import annotations

import tracemalloc
import zlib

import numpy as np
import pytest

from riskaware_nav.maps.compact import (
    CompactLayers,
    CompactMapError,
    compact_cost,
    cost_error_bound,
    decode_layers,
    decode_probabilities,
    encode_layers,
    encode_probabilities,
)
from riskaware_nav.maps.costmap import risk_aware_cost
from riskaware_nav.semantics.classes import DEFAULT_CLASS_COSTS


def _layers(shape=(36, 48), seed=0):
    rng = np.random.default_rng(seed)
    labels = rng.integers(0, 12, size=shape).astype(np.uint8)
    uncertainty = (rng.random(shape) ** 3 * 7.5).astype(np.float32)
    return labels, uncertainty


@pytest.mark.parametrize('compression', ['zlib', 'none'])
def test_decoded_cost_is_within_the_bound_and_labels_are_exact(compression):
    labels, uncertainty = _layers()
    costs = DEFAULT_CLASS_COSTS.copy()
    costs[3] = np.inf
    layers = encode_layers(labels, uncertainty, compression)
    decoded_labels, decoded_uncertainty = decode_layers(layers, *labels.shape)
    np.testing.assert_array_equal(decoded_labels, labels)
    step = layers.uncertainty_step
    assert step == pytest.approx(uncertainty.max() / 255)
    assert np.abs(decoded_uncertainty - uncertainty).max() <= step / 2 * (1 + 1e-4)
    exact = risk_aware_cost(costs[labels], uncertainty, 8.0)
    decoded = compact_cost(decoded_labels, decoded_uncertainty, costs, 8.0)
    finite = np.isfinite(exact)
    np.testing.assert_array_equal(np.isfinite(decoded), finite)
    assert np.abs(decoded[finite] - exact[finite]).max() <= cost_error_bound(step, 8.0) * (
        1 + 1e-4
    )
    assert not finite.all()


def test_zlib_makes_a_smooth_map_smaller_than_its_cells():
    rows, cols = np.mgrid[0:90, 0:120]
    labels = ((rows // 30) * 4 + cols // 30).astype(np.uint8)
    uncertainty = (np.sin(rows / 9.0) + np.cos(cols / 7.0) + 2).astype(np.float32)
    layers = encode_layers(labels, uncertainty, 'zlib')
    assert len(layers.labels) + len(layers.uncertainty) < 0.25 * 2 * labels.size
    assert len(encode_layers(labels, uncertainty, 'none').uncertainty) == labels.size


def test_a_map_without_uncertainty_decodes_exactly():
    labels, _ = _layers()
    layers = encode_layers(labels, np.zeros(labels.shape, np.float32))
    assert layers.uncertainty_step == 0.0
    assert not decode_layers(layers, *labels.shape)[1].any()


@pytest.mark.parametrize(
    ('uncertainty', 'match'),
    [
        (np.full((2, 3), np.nan, np.float32), 'finite and non-negative'),
        (np.full((2, 3), -1.0, np.float32), 'finite and non-negative'),
        (np.zeros((3, 2), np.float32), 'same H×W shape'),
    ],
)
def test_bad_layers_are_refused(uncertainty, match):
    with pytest.raises(CompactMapError, match=match):
        encode_layers(np.zeros((2, 3), np.uint8), uncertainty)


def test_damaged_or_missized_layers_are_refused():
    labels, uncertainty = _layers()
    layers = encode_layers(labels, uncertainty, 'zlib')
    with pytest.raises(CompactMapError, match='truncated zlib data'):
        decode_layers(layers._replace(labels=layers.labels[:-9]), *labels.shape)
    with pytest.raises(CompactMapError, match='corrupt zlib data'):
        decode_layers(layers._replace(labels=b'not zlib'), *labels.shape)
    with pytest.raises(CompactMapError, match='labels inflates to more than 48 × 30 cells'):
        decode_layers(layers, 30, 48)
    with pytest.raises(CompactMapError, match='inflates to 1728 cells, expected 48 × 40'):
        decode_layers(layers, 40, 48)
    with pytest.raises(CompactMapError, match='3 bytes after its zlib data'):
        decode_layers(layers._replace(labels=layers.labels + b'abc'), *labels.shape)
    with pytest.raises(CompactMapError, match='unknown compression'):
        decode_layers(CompactLayers(b'', b'', 0.0, 'lz4'), 0, 0)
    with pytest.raises(CompactMapError, match='no class cost'):
        compact_cost(
            np.full((1, 1), 12, np.uint8), np.zeros((1, 1), np.float32), DEFAULT_CLASS_COSTS, 1.0
        )


def zlib_bomb(size: int) -> bytes:
    """zlib data of ``size`` zero bytes (about 1 KiB per MiB), compressed a MiB at a time."""
    deflate = zlib.compressobj(9)
    chunk = bytes(1 << 20)
    return b''.join(deflate.compress(chunk) for _ in range(size >> 20)) + deflate.flush()


@pytest.mark.parametrize('compression', ['zlib', 'none'])
def test_a_layer_longer_than_its_map_is_refused_without_inflating_it(compression):
    labels, uncertainty = _layers((10, 10))
    layers = encode_layers(labels, uncertainty, compression)
    bomb = zlib_bomb(64 << 20) if compression == 'zlib' else bytes(101)
    tracemalloc.start()
    try:
        with pytest.raises(CompactMapError, match=r'labels (inflates to more than|has 101 cells)'):
            decode_layers(layers._replace(labels=bomb), 10, 10)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 1 << 20  # the 64 MiB were never allocated


@pytest.mark.parametrize('compression', ['zlib', 'none'])
@pytest.mark.parametrize('shape', [(36, 48, 12), (3, 5, 3)])  # an odd number of quanta too
def test_class_probabilities_decode_within_a_thirtieth(compression, shape):
    probabilities = np.random.default_rng(2).dirichlet(np.ones(shape[2]), shape[:2])
    data = encode_probabilities(probabilities, compression)
    assert len(data) <= -(-np.prod(shape) // 2) + 64
    quanta = decode_probabilities(data, compression, *shape)
    assert quanta.shape == shape and quanta.dtype == np.uint8
    assert np.abs(quanta / 15.0 - probabilities).max() <= 1 / 30 + 1e-6


def test_bad_class_probabilities_are_refused():
    with pytest.raises(CompactMapError, match='1 class probabilities are NaN or outside'):
        encode_probabilities(np.array([[[0.5, np.nan]]]))
    data = encode_probabilities(np.full((4, 4, 3), 1 / 3), 'none')
    with pytest.raises(CompactMapError, match=r'class_probabilities has 24 cells, expected 25'):
        decode_probabilities(data, 'none', 5, 5, 2)
    with pytest.raises(CompactMapError, match='class_probabilities inflates to more than'):
        decode_probabilities(zlib_bomb(64 << 20), 'zlib', 4, 4, 3)
