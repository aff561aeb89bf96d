"""The graph's largest messages serialized straight from arrays, and read back without copies.

rclpy builds a message as Python objects and serializes them field by field: a 600-pose
nav_msgs/Path costs about 5 ms that way, a 360×480 RiskCostMap about 2 ms. The writers here
produce, with numpy, the bytes ``rclpy.serialization.serialize_message`` would (for
``Publisher.publish(bytes)``). The readers read what a raw subscription delivers with rosbags'
type store, the arrays as numpy views of the bytes: rclpy would take 0.4 ms for a 360×480
RiskCostMap and 1.3 ms for a 1280×720 rgb8 Image. rosbags writes the same bytes too, but
bench/bench_cdr.py measures it 3–4 ms slower for the Path, and on the main thread 4 ms for a
360×480 RiskCostMap (one more copy of the message, and malloc trims and refaults the heap).

The format is ROS 2's default CDR: a 4-byte encapsulation header (little endian), then the
fields in order, each primitive aligned to its size counted from the end of the header; a string
is a uint32 length (with the NUL) and the bytes and the NUL; a sequence a uint32 count and the
elements.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from ament_index_python.packages import get_package_share_directory
from builtin_interfaces.msg import Time
from nav_msgs.msg import MapMetaData
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.stores import ros2_jazzy
from std_msgs.msg import Header

from riskaware_nav.maps.compact import CompactLayers, encode_layers
from riskaware_nav.maps.grid import image_to_grid, path_poses

if TYPE_CHECKING:
    from collections.abc import Sequence

    import numpy.typing as npt
    from rosbags.typesys.store import Typestore

    from riskaware_nav.maps.grid import MapGeometry

__all__ = [
    'TYPESTORE',
    'CdrReader',
    'CompactRiskCostMapFields',
    'ImageFields',
    'RiskCostMapFields',
    'compact_risk_costmap_cdr',
    'occupancy_grid_cdr',
    'path_cdr',
    'read_compact_risk_costmap',
    'read_image',
    'read_risk_costmap',
    'risk_costmap_cdr',
]

CDR_LE = b'\x00\x01\x00\x00'
"""Encapsulation header of little-endian plain CDR."""

RISK_COSTMAP = 'riskaware_nav/msg/RiskCostMap'
COMPACT_RISK_COSTMAP = 'riskaware_nav/msg/CompactRiskCostMap'
IMAGE = 'sensor_msgs/msg/Image'


def _typestore() -> Typestore:
    """ROS 2 Jazzy's types and this package's cost maps (from the installed msg files)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    msg_dir = Path(get_package_share_directory('riskaware_nav')) / 'msg'
    for typename in (RISK_COSTMAP, COMPACT_RISK_COSTMAP):
        text = (msg_dir / f'{typename.rsplit("/", 1)[1]}.msg').read_text()
        store.register(get_types_from_msg(text, typename))
    return store


TYPESTORE = _typestore()
"""The rosbags type store that reads the messages."""


def _deserialize(data: bytes, typename: str) -> Any:
    """The rosbags message in ``data``; ValueError if it is not one (truncated, foreign)."""
    try:
        return TYPESTORE.deserialize_cdr(data, typename)
    except SerdeError as exc:
        raise ValueError(f'message truncated or not a {typename}: {exc}') from exc


def _header(header: ros2_jazzy.std_msgs__msg__Header) -> Header:
    stamp = Time(sec=header.stamp.sec, nanosec=header.stamp.nanosec)
    return Header(stamp=stamp, frame_id=header.frame_id)


def _map_info(info: ros2_jazzy.nav_msgs__msg__MapMetaData) -> MapMetaData:
    stamp = info.map_load_time
    msg = MapMetaData(map_load_time=Time(sec=stamp.sec, nanosec=stamp.nanosec))
    msg.resolution, msg.width, msg.height = info.resolution, info.width, info.height
    point, quaternion = info.origin.position, info.origin.orientation
    position, orientation = msg.origin.position, msg.origin.orientation
    position.x, position.y, position.z = point.x, point.y, point.z
    orientation.x, orientation.y = quaternion.x, quaternion.y
    orientation.z, orientation.w = quaternion.z, quaternion.w
    return msg


class CdrWriter:
    """Append message fields in CDR; :meth:`data` gives the serialized message."""

    def __init__(self) -> None:
        self._parts: list[bytes | memoryview] = []
        self._size = 0  # bytes after the encapsulation header

    def scalar(self, fmt: str, value: float) -> None:
        """A primitive in a little-endian :mod:`struct` format, e.g. ``'<I'`` or ``'<d'``."""
        data = struct.pack(fmt, value)
        self._align(len(data))
        self._put(data)

    def string(self, text: str) -> None:
        """A string field."""
        data = text.encode() + b'\x00'
        self.scalar('<I', len(data))
        self._put(data)

    def strings(self, texts: Sequence[str]) -> None:
        """A string[] field."""
        self.scalar('<I', len(texts))
        for text in texts:
            self.string(text)

    def array(self, values: npt.NDArray[Any]) -> None:
        """A sequence of primitives (e.g. float32[]): ``values`` flattened, in C order."""
        self.scalar('<I', values.size)
        if values.size:
            little = np.ascontiguousarray(values, dtype=values.dtype.newbyteorder('<'))
            self._align(little.itemsize)
            self._put(little.data.cast('B'))

    def header(self, header: Header) -> None:
        """A std_msgs/Header field."""
        self.time(header.stamp)
        self.string(header.frame_id)

    def time(self, stamp: Time) -> None:
        """A builtin_interfaces/Time field."""
        self.scalar('<i', stamp.sec)
        self.scalar('<I', stamp.nanosec)

    def map_info(self, geometry: MapGeometry, stamp: Time) -> None:
        """A nav_msgs/MapMetaData field: the geometry, unrotated, loaded at ``stamp``."""
        self.time(stamp)
        self.scalar('<f', geometry.resolution)
        self.scalar('<I', geometry.width)
        self.scalar('<I', geometry.height)
        origin = (geometry.origin_x, geometry.origin_y, 0.0, 0.0, 0.0, 0.0, 1.0)
        self.raw(struct.pack('<7d', *origin), 8)

    def raw(self, data: bytes, alignment: int) -> None:
        """Bytes already in CDR whose first field needs ``alignment``."""
        self._align(alignment)
        self._put(data)

    def data(self) -> bytes:
        """The serialized message."""
        return b''.join([CDR_LE, *self._parts])

    def _align(self, size: int) -> None:
        if pad := -self._size % size:
            self._put(bytes(pad))

    def _put(self, data: bytes | memoryview) -> None:
        self._parts.append(data)
        self._size += data.nbytes if isinstance(data, memoryview) else len(data)


def path_cdr(header: Header, geometry: MapGeometry, path: npt.NDArray[np.int64]) -> bytes:
    """A serialized nav_msgs/Path through the path's pixels; each pose has the path's header."""
    poses = path_poses(geometry, path)
    writer = CdrWriter()
    writer.header(header)
    writer.scalar('<I', len(poses))
    if not len(poses):
        return writer.data()
    writer.header(header)  # the first pose on its own: its padding depends on what precedes
    writer.raw(poses[0].tobytes(), 8)
    # Every later pose starts 8-aligned, so all of them share one layout.
    head = CdrWriter()
    head.header(header)
    head.raw(b'', 8)
    head_bytes = head.data()[len(CDR_LE) :]
    layout = np.dtype([('head', f'V{len(head_bytes)}'), ('pose', '<f8', (7,))])
    rest = np.empty(len(poses) - 1, layout)
    rest['head'] = np.void(head_bytes)
    rest['pose'] = poses[1:]
    writer.raw(rest.tobytes(), 8)
    return writer.data()


def occupancy_grid_cdr(
    header: Header, geometry: MapGeometry, values: npt.NDArray[np.int8]
) -> bytes:
    """A serialized nav_msgs/OccupancyGrid from image-shaped values, flipped into grid order."""
    writer = CdrWriter()
    writer.header(header)
    writer.map_info(geometry, header.stamp)
    writer.array(image_to_grid(values.astype(np.int8, copy=False)))
    return writer.data()


def _costmap_head(
    header: Header,
    geometry: MapGeometry,
    method: str,
    measure: str,
    num_samples: int,
    risk_weight: float,
) -> CdrWriter:
    """A writer holding the fields both cost map messages begin with."""
    writer = CdrWriter()
    writer.header(header)
    writer.map_info(geometry, header.stamp)
    writer.string(method)
    writer.string(measure)
    writer.scalar('<H', num_samples)
    writer.scalar('<f', risk_weight)
    return writer


def risk_costmap_cdr(
    header: Header,
    geometry: MapGeometry,
    *,
    method: str,
    measure: str,
    num_samples: int,
    risk_weight: float,
    class_cost: npt.NDArray[np.float32],
    uncertainty: npt.NDArray[np.float32],
    cost: npt.NDArray[np.float32],
    labels: npt.NDArray[np.uint8],
    class_names: Sequence[str],
    class_costs: npt.NDArray[np.float32],
    inference_ms: float,
) -> bytes:
    """A serialized riskaware_nav/RiskCostMap from image-shaped arrays.

    The fields go in the order of ``msg/RiskCostMap.msg``, the layers flipped into grid order
    (riskaware_nav.maps.grid); ``class_costs`` are per class (+inf = not traversable).
    """
    writer = _costmap_head(header, geometry, method, measure, num_samples, risk_weight)
    for layer in (class_cost, uncertainty, cost):
        writer.array(image_to_grid(layer.astype(np.float32, copy=False)))
    writer.array(image_to_grid(labels.astype(np.uint8, copy=False)))
    writer.strings(class_names)
    writer.array(np.asarray(class_costs, dtype=np.float32))
    writer.scalar('<f', inference_ms)
    return writer.data()


def compact_risk_costmap_cdr(
    header: Header,
    geometry: MapGeometry,
    *,
    method: str,
    measure: str,
    num_samples: int,
    risk_weight: float,
    uncertainty: npt.NDArray[np.float32],
    labels: npt.NDArray[np.uint8],
    class_names: Sequence[str],
    class_costs: npt.NDArray[np.float32],
    compression: str,
    inference_ms: float,
) -> bytes:
    """A serialized riskaware_nav/CompactRiskCostMap from image-shaped labels and V̂.

    The layers are encoded by :func:`riskaware_nav.maps.compact.encode_layers` in grid order;
    ``class_costs`` are per class (+inf = not traversable).
    """
    layers = encode_layers(labels[::-1], uncertainty[::-1], compression)  # rows in grid order
    writer = _costmap_head(header, geometry, method, measure, num_samples, risk_weight)
    writer.strings(class_names)
    writer.array(np.asarray(class_costs, dtype=np.float32))
    writer.string(layers.compression)
    writer.array(np.frombuffer(layers.labels, np.uint8))
    writer.scalar('<f', layers.uncertainty_step)
    writer.array(np.frombuffer(layers.uncertainty, np.uint8))
    writer.scalar('<f', inference_ms)
    return writer.data()


class CdrReader:
    """Read a message's first fields in CDR order; ValueError when they run out.

    For what needs a stamp without the rest (rosbags reads whole messages).
    """

    def __init__(self, data: bytes) -> None:
        if data[: len(CDR_LE)] != CDR_LE:
            raise ValueError(f'not little-endian plain CDR (header {bytes(data[:4])!r})')
        self._data = memoryview(data)[len(CDR_LE) :]
        self._pos = 0  # bytes read after the encapsulation header

    def scalar(self, fmt: str) -> Any:
        """A primitive in a little-endian :mod:`struct` format, e.g. ``'<I'`` or ``'<d'``."""
        size = struct.calcsize(fmt)
        self._pos += -self._pos % size
        if self._pos + size > len(self._data):
            raise ValueError(
                f'message truncated: {size} more bytes needed at byte {self._pos}, '
                f'{len(self._data)} there'
            )
        self._pos += size
        return struct.unpack(fmt, self._data[self._pos - size : self._pos])[0]

    def time(self) -> Time:
        """A builtin_interfaces/Time field."""
        sec = self.scalar('<i')
        return Time(sec=sec, nanosec=self.scalar('<I'))


class RiskCostMapFields(NamedTuple):
    """The fields of a riskaware_nav/RiskCostMap, its per-cell layers as numpy arrays."""

    header: Header
    info: MapMetaData
    method: str
    uncertainty_measure: str
    num_samples: int
    risk_weight: float
    class_cost: npt.NDArray[np.float32]
    uncertainty: npt.NDArray[np.float32]
    cost: npt.NDArray[np.float32]
    labels: npt.NDArray[np.uint8]
    class_names: list[str]
    class_costs: npt.NDArray[np.float32]
    inference_ms: float


def read_risk_costmap(data: bytes) -> RiskCostMapFields:
    """Read a serialized RiskCostMap (as a raw subscription gets it); ValueError if truncated."""
    msg = _deserialize(data, RISK_COSTMAP)
    return RiskCostMapFields(
        header=_header(msg.header),
        info=_map_info(msg.info),
        method=msg.method,
        uncertainty_measure=msg.uncertainty_measure,
        num_samples=msg.num_samples,
        risk_weight=msg.risk_weight,
        class_cost=msg.class_cost,
        uncertainty=msg.uncertainty,
        cost=msg.cost,
        labels=msg.labels,
        class_names=msg.class_names,
        class_costs=msg.class_costs,
        inference_ms=msg.inference_ms,
    )


class ImageFields(NamedTuple):
    """The fields of a sensor_msgs/Image, its pixels as a numpy array."""

    header: Header
    height: int
    width: int
    encoding: str
    is_bigendian: int
    step: int
    data: npt.NDArray[np.uint8]


def read_image(data: bytes) -> ImageFields:
    """Read a serialized sensor_msgs/Image; ValueError if truncated."""
    msg: ros2_jazzy.sensor_msgs__msg__Image = _deserialize(data, IMAGE)
    return ImageFields(
        header=_header(msg.header),
        height=msg.height,
        width=msg.width,
        encoding=msg.encoding,
        is_bigendian=msg.is_bigendian,
        step=msg.step,
        data=msg.data,
    )


class CompactRiskCostMapFields(NamedTuple):
    """The fields of a riskaware_nav/CompactRiskCostMap, its layers still encoded."""

    header: Header
    info: MapMetaData
    method: str
    uncertainty_measure: str
    num_samples: int
    risk_weight: float
    class_names: list[str]
    class_costs: npt.NDArray[np.float32]
    layers: CompactLayers
    inference_ms: float


def read_compact_risk_costmap(data: bytes) -> CompactRiskCostMapFields:
    """Read a serialized CompactRiskCostMap; ValueError if truncated."""
    msg = _deserialize(data, COMPACT_RISK_COSTMAP)
    return CompactRiskCostMapFields(
        header=_header(msg.header),
        info=_map_info(msg.info),
        method=msg.method,
        uncertainty_measure=msg.uncertainty_measure,
        num_samples=msg.num_samples,
        risk_weight=msg.risk_weight,
        class_names=msg.class_names,
        class_costs=msg.class_costs,
        layers=CompactLayers(
            msg.labels.tobytes(), msg.uncertainty.tobytes(), msg.uncertainty_step, msg.compression
        ),
        inference_ms=msg.inference_ms,
    )
