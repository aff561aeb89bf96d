"""The nodes' CDR writers give the bytes rclpy and rosbags serialize, and their readers read
what rclpy serializes.

rclpy leaves the padding between fields as the buffer held it; rosbags and the writers zero it.
"""

from __future__ import annotations

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from nav_msgs.msg import MapMetaData, OccupancyGrid, Path
from rclpy.serialization import deserialize_message, serialize_message
from riskaware_nav.msg import CompactRiskCostMap, RiskCostMap
from sensor_msgs.msg import Image
from std_msgs.msg import Header

from riskaware_nav.maps.compact import decode_layers, decode_probabilities
from riskaware_nav.maps.grid import MapGeometry, grid_to_image
from riskaware_nav.nodes.cdr import (
    TYPESTORE,
    compact_risk_costmap_cdr,
    occupancy_grid_cdr,
    path_cdr,
    read_compact_risk_costmap,
    read_image,
    read_risk_costmap,
    risk_costmap_cdr,
)
from riskaware_nav.nodes.messages import path_msg
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES, DEFAULT_CLASS_COSTS

GEOMETRY = MapGeometry(height=40, width=60, resolution=0.25, origin_x=-1.5, origin_y=2.0)
# Frame ids of every length modulo 8 move the padding before the poses' doubles.
FRAME_IDS = ['', 'm', 'ma', 'map', 'mapx', 'map_f', 'map_fr', 'map_fra', 'map_fram']


def map_info(geometry: MapGeometry, stamp: Time) -> MapMetaData:
    """The MapMetaData the writers must produce: the geometry, no rotation, loaded at ``stamp``."""
    info = MapMetaData(map_load_time=stamp, resolution=geometry.resolution)
    info.width, info.height = geometry.width, geometry.height
    info.origin.position.x, info.origin.position.y = geometry.origin_x, geometry.origin_y
    info.origin.orientation.w = 1.0
    return info


def padding(message: object, typename: str, size: int) -> np.ndarray:
    """Mask of the bytes of rosbags' encoding of ``message`` that no field writes."""
    serialize = TYPESTORE.get_msgdef(typename).serialize_cdr_le
    encodings = []
    for fill in (0x00, 0xFF):
        data = bytearray([fill]) * (size - 4)  # after the encapsulation header
        serialize(memoryview(data), 0, message, TYPESTORE)
        encodings.append(np.frombuffer(data, np.uint8))
    return np.concatenate([np.zeros(4, bool), encodings[0] != encodings[1]])


def assert_encoding(msg: object, typename: str, data: bytes | None = None) -> None:
    """rosbags encodes ``msg`` as rclpy does but for the padding (zeroed), and as ``data``."""
    expected = serialize_message(msg)
    message = TYPESTORE.deserialize_cdr(expected, typename)
    encoded = bytes(TYPESTORE.serialize_cdr(message, typename, little_endian=True))
    assert len(encoded) == len(expected)
    pad = padding(message, typename, len(encoded))
    ours, theirs = np.frombuffer(encoded, np.uint8), np.frombuffer(expected, np.uint8)
    np.testing.assert_array_equal(ours[~pad], theirs[~pad])
    assert not ours[pad].any()
    if data is not None:
        assert data == encoded


def _header(frame_id: str) -> Header:
    header = Header(frame_id=frame_id)
    header.stamp.sec, header.stamp.nanosec = 1_797_000_123, 456_789
    return header


@pytest.mark.parametrize('frame_id', FRAME_IDS)
@pytest.mark.parametrize('length', [0, 1, 2, 17])
def test_path_cdr_is_the_path_message(frame_id, length):
    steps = np.random.default_rng(length).integers(-1, 2, size=(length, 2))
    path = (np.cumsum(steps, axis=0) + np.array([20, 30])).astype(np.int64)
    header = _header(frame_id)
    expected = path_msg(header, GEOMETRY, path)
    data = path_cdr(header, GEOMETRY, path)
    assert deserialize_message(data, Path) == expected
    assert_encoding(expected, 'nav_msgs/msg/Path', data)


@pytest.mark.parametrize('frame_id', FRAME_IDS)
@pytest.mark.parametrize('shape', [(40, 60), (1, 3), (0, 0)])
def test_occupancy_grid_cdr_reads_back_as_its_fields(frame_id, shape):
    values = np.random.default_rng(2).integers(-1, 101, size=shape).astype(np.int8)
    geometry = GEOMETRY._replace(height=shape[0], width=shape[1])
    header = _header(frame_id)
    data = occupancy_grid_cdr(header, geometry, values)
    msg = deserialize_message(data, OccupancyGrid)
    assert msg.header == header
    assert msg.info == map_info(geometry, header.stamp)
    np.testing.assert_array_equal(grid_to_image(np.asarray(msg.data, np.int8), *shape), values)
    assert_encoding(msg, 'nav_msgs/msg/OccupancyGrid', data)


CASES = [
    ('map', 'dropout', (40, 60), AEROSCAPES_CLASSES),
    ('', 'ground_truth', (3, 5), AEROSCAPES_CLASSES),
    ('map_fra', 'bootstrap', (1, 1), ('a',)),
    ('abc', '', (0, 0), ()),
]


def _risk_costmap(frame_id, method, shape, names):
    """A RiskCostMap's arguments of random layers, and its serialization."""
    rng = np.random.default_rng(3)
    geometry = GEOMETRY._replace(height=shape[0], width=shape[1])
    layers = {
        'class_cost': rng.random(shape, dtype=np.float32),
        'uncertainty': rng.random(shape, dtype=np.float32),
        'cost': np.where(rng.random(shape) < 0.1, np.inf, rng.random(shape)).astype(np.float32),
        'labels': rng.integers(0, 12, size=shape).astype(np.uint8),
    }
    class_costs = DEFAULT_CLASS_COSTS[: len(names)]
    layers['class_probabilities'] = rng.random((*shape, len(names)), dtype=np.float32)
    header = _header(frame_id)
    data = risk_costmap_cdr(
        header,
        geometry,
        method=method,
        measure='cost_std',
        num_samples=5,
        risk_weight=8.0,
        class_names=names,
        class_costs=class_costs,
        inference_ms=12.5,
        cvar_alpha=0.25,
        **layers,
    )
    return header, geometry, layers, class_costs, data


@pytest.mark.parametrize(('frame_id', 'method', 'shape', 'names'), CASES)
def test_risk_costmap_cdr_reads_back_as_its_fields(frame_id, method, shape, names):
    header, geometry, layers, class_costs, data = _risk_costmap(frame_id, method, shape, names)
    msg = deserialize_message(data, RiskCostMap)
    assert msg.header == header
    assert msg.info == map_info(geometry, header.stamp)
    assert (msg.method, msg.uncertainty_measure, msg.num_samples) == (method, 'cost_std', 5)
    assert (msg.risk_weight, msg.cvar_alpha, msg.inference_ms) == (8.0, 0.25, 12.5)
    probabilities = layers.pop('class_probabilities')
    for name, layer in layers.items():
        cells = np.asarray(getattr(msg, name), dtype=layer.dtype)
        np.testing.assert_array_equal(grid_to_image(cells, *shape), layer)
    quanta = np.asarray(msg.class_probabilities, np.uint8).reshape(*shape, len(names))[::-1]
    assert np.abs(quanta / 255.0 - probabilities).max(initial=0.0) <= 1 / 510 + 1e-6
    assert msg.class_names == list(names)
    np.testing.assert_array_equal(np.asarray(msg.class_costs, np.float32), class_costs)
    assert_encoding(msg, 'riskaware_nav/msg/RiskCostMap', data)


@pytest.mark.parametrize('frame_id', FRAME_IDS)
@pytest.mark.parametrize(('method', 'shape', 'names'), [case[1:] for case in CASES])
def test_read_risk_costmap_reads_what_rclpy_serializes(frame_id, method, shape, names):
    *_, data = _risk_costmap(frame_id, method, shape, names)
    msg = deserialize_message(data, RiskCostMap)
    data = serialize_message(msg)  # rclpy's own bytes, padding included
    fields = read_risk_costmap(data)
    for name, value in fields._asdict().items():
        expected = getattr(msg, name)
        if isinstance(value, np.ndarray):
            assert value.dtype == np.asarray(expected).dtype
            np.testing.assert_array_equal(value, np.asarray(expected))
        else:
            assert value == expected, name


def test_read_risk_costmap_refuses_truncated_and_foreign_bytes():
    *_, data = _risk_costmap('map', 'dropout', (4, 6), AEROSCAPES_CLASSES)
    for length in range(len(data)):
        with pytest.raises(ValueError, match=r'truncated'):
            read_risk_costmap(data[:length])
    with pytest.raises(ValueError, match='CDR'):
        read_risk_costmap(b'\x00\x07\x00\x00' + data[4:])  # no CDR encapsulation


def test_read_risk_costmap_reads_big_endian_cdr():
    *_, data = _risk_costmap('map', 'dropout', (4, 6), AEROSCAPES_CLASSES)
    message = TYPESTORE.deserialize_cdr(data, 'riskaware_nav/msg/RiskCostMap')
    big = TYPESTORE.serialize_cdr(message, 'riskaware_nav/msg/RiskCostMap', little_endian=False)
    for name, value in read_risk_costmap(bytes(big))._asdict().items():
        expected = getattr(read_risk_costmap(data), name)
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(value, expected)
        else:
            assert value == expected, name


IMAGES = [('rgb8', 3, 5, 3), ('mono8', 4, 7, 1), ('', 0, 0, 0)]


@pytest.mark.parametrize('frame_id', FRAME_IDS)
@pytest.mark.parametrize(('encoding', 'height', 'width', 'channels'), IMAGES)
def test_read_image_reads_what_rclpy_serializes(frame_id, encoding, height, width, channels):
    size = height * width * channels
    pixels = np.random.default_rng(1).integers(0, 256, size=size, dtype=np.uint8)
    msg = Image(header=_header(frame_id), height=height, width=width, encoding=encoding)
    msg.is_bigendian, msg.step, msg.data = 1, width * channels, pixels.tobytes()
    assert_encoding(msg, 'sensor_msgs/msg/Image')
    data = serialize_message(msg)
    fields = read_image(data)
    assert fields.header == msg.header
    assert (fields.height, fields.width, fields.step) == (height, width, width * channels)
    assert (fields.encoding, fields.is_bigendian) == (encoding, 1)
    np.testing.assert_array_equal(fields.data, pixels)
    with pytest.raises(ValueError, match='truncated'):
        read_image(data[:-1])


@pytest.mark.parametrize('frame_id', FRAME_IDS)
@pytest.mark.parametrize('compression', ['zlib', 'none'])
def test_compact_risk_costmap_cdr_reads_back_with_rclpy_and_decodes(frame_id, compression):
    rng = np.random.default_rng(len(frame_id))
    shape = (GEOMETRY.height, GEOMETRY.width)
    labels = rng.integers(0, 12, size=shape).astype(np.uint8)
    uncertainty = rng.random(shape).astype(np.float32) * 3
    class_costs = DEFAULT_CLASS_COSTS.copy()
    class_costs[1] = np.inf
    header = _header(frame_id)
    data = compact_risk_costmap_cdr(
        header,
        GEOMETRY,
        method='dropout',
        measure='cost_std',
        num_samples=5,
        risk_weight=8.0,
        uncertainty=uncertainty,
        labels=labels,
        class_names=AEROSCAPES_CLASSES,
        class_costs=class_costs,
        compression=compression,
        inference_ms=12.5,
        class_probabilities=(probabilities := rng.dirichlet(np.ones(12), shape)),
        cvar_alpha=0.25,
    )
    msg = deserialize_message(data, CompactRiskCostMap)
    assert_encoding(msg, 'riskaware_nav/msg/CompactRiskCostMap', data)
    assert msg.header == header and msg.info == map_info(GEOMETRY, header.stamp)
    assert (msg.method, msg.num_samples, msg.compression) == ('dropout', 5, compression)
    assert msg.cvar_alpha == 0.25
    assert list(msg.class_names) == list(AEROSCAPES_CLASSES)
    fields = read_compact_risk_costmap(data)
    assert fields.layers.labels == bytes(msg.labels)
    assert fields.layers.uncertainty == bytes(msg.uncertainty)
    assert fields.layers.uncertainty_step == pytest.approx(msg.uncertainty_step)
    decoded_labels, decoded_uncertainty = decode_layers(fields.layers, *shape)
    np.testing.assert_array_equal(decoded_labels[::-1], labels)
    step = fields.layers.uncertainty_step
    decoded = decoded_uncertainty[::-1]
    assert np.abs(decoded - uncertainty).max() <= step / 2 * (1 + 1e-4)
    np.testing.assert_array_equal(fields.class_costs, class_costs)
    assert fields.inference_ms == 12.5
    assert fields.class_probabilities == bytes(msg.class_probabilities)
    quanta = decode_probabilities(fields.class_probabilities, compression, *shape, 12)[::-1]
    assert np.abs(quanta / 15.0 - probabilities).max() <= 1 / 30 + 1e-6
