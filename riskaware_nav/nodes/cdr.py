"""The graph's largest messages serialized straight from arrays, and read back without copies.

rclpy builds a message as Python objects and serializes them field by field: a 600-pose
nav_msgs/Path costs about 5 ms that way, a 360×480 RiskCostMap about 2 ms. The writers here
produce, with numpy, the messages ``rclpy.serialization.serialize_message`` would (for
``Publisher.publish(bytes)``): the same length, only the unspecified padding bytes may differ
(the tests read them back with rclpy). :func:`read_risk_costmap` and :func:`read_image` read what
a raw subscription delivers, the arrays as numpy views of the bytes: rclpy would take 0.4 ms for
a 360×480 RiskCostMap and 1.3 ms for a 1280×720 rgb8 Image.

The format is ROS 2's default CDR: a 4-byte encapsulation header (little endian), then the
fields in order, each primitive aligned to its size counted from the end of the header; a string
is a uint32 length (with the NUL) and the bytes and the NUL; a sequence a uint32 count and the
elements.
"""

from __future__ import annotations

import struct
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from builtin_interfaces.msg import Time
from nav_msgs.msg import MapMetaData
from std_msgs.msg import Header

from riskaware_nav.maps.compact import CompactLayers, encode_layers
from riskaware_nav.maps.grid import image_to_grid, path_poses

if TYPE_CHECKING:
    from collections.abc import Sequence

    import numpy.typing as npt

    from riskaware_nav.maps.grid import MapGeometry

__all__ = [
    'CdrReader',
    'CdrWriter',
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
            self._put(memoryview(little).cast('B'))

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
    """Read message fields in CDR order from serialized bytes; ValueError when they run out."""

    def __init__(self, data: bytes) -> None:
        if data[: len(CDR_LE)] != CDR_LE:
            raise ValueError(f'not little-endian plain CDR (header {bytes(data[:4])!r})')
        self._data = memoryview(data)[len(CDR_LE) :]
        self._pos = 0  # bytes read after the encapsulation header

    def scalar(self, fmt: str) -> Any:
        """A primitive in a little-endian :mod:`struct` format, e.g. ``'<I'`` or ``'<d'``."""
        size = struct.calcsize(fmt)
        self._align(size)
        return struct.unpack(fmt, self._take(size))[0]

    def string(self) -> str:
        """A string field."""
        data = self._take(self.scalar('<I'))
        return bytes(data[:-1]).decode()  # without the NUL

    def strings(self) -> list[str]:
        """A string[] field."""
        return [self.string() for _ in range(self.scalar('<I'))]

    def array(self, dtype: npt.DTypeLike) -> npt.NDArray[Any]:
        """A sequence of primitives, as a read-only numpy view of the bytes."""
        little = np.dtype(dtype).newbyteorder('<')
        count = self.scalar('<I')
        if count:
            self._align(little.itemsize)
        return np.frombuffer(self._take(count * little.itemsize), little)

    def header(self) -> Header:
        """A std_msgs/Header field."""
        stamp = self.time()
        return Header(stamp=stamp, frame_id=self.string())

    def time(self) -> Time:
        """A builtin_interfaces/Time field."""
        sec = self.scalar('<i')
        return Time(sec=sec, nanosec=self.scalar('<I'))

    def map_info(self) -> MapMetaData:
        """A nav_msgs/MapMetaData field."""
        info = MapMetaData(map_load_time=self.time())
        info.resolution = self.scalar('<f')
        info.width, info.height = self.scalar('<I'), self.scalar('<I')
        self._align(8)
        pose = struct.unpack('<7d', self._take(56))
        position, orientation = info.origin.position, info.origin.orientation
        position.x, position.y, position.z = pose[:3]
        orientation.x, orientation.y, orientation.z, orientation.w = pose[3:]
        return info

    def _align(self, size: int) -> None:
        self._take(-self._pos % size)

    def _take(self, size: int) -> memoryview:
        if self._pos + size > len(self._data):
            raise ValueError(
                f'message truncated: {size} more bytes needed at byte {self._pos}, '
                f'{len(self._data)} there'
            )
        self._pos += size
        return self._data[self._pos - size : self._pos]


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
    reader = CdrReader(data)
    return RiskCostMapFields(
        header=reader.header(),
        info=reader.map_info(),
        method=reader.string(),
        uncertainty_measure=reader.string(),
        num_samples=reader.scalar('<H'),
        risk_weight=reader.scalar('<f'),
        class_cost=reader.array(np.float32),
        uncertainty=reader.array(np.float32),
        cost=reader.array(np.float32),
        labels=reader.array(np.uint8),
        class_names=reader.strings(),
        class_costs=reader.array(np.float32),
        inference_ms=reader.scalar('<f'),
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
    reader = CdrReader(data)
    return ImageFields(
        header=reader.header(),
        height=reader.scalar('<I'),
        width=reader.scalar('<I'),
        encoding=reader.string(),
        is_bigendian=reader.scalar('<B'),
        step=reader.scalar('<I'),
        data=reader.array(np.uint8),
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
    reader = CdrReader(data)
    header, info = reader.header(), reader.map_info()
    method, measure = reader.string(), reader.string()
    num_samples, risk_weight = reader.scalar('<H'), reader.scalar('<f')
    class_names, class_costs = reader.strings(), reader.array(np.float32)
    compression = reader.string()
    labels = reader.array(np.uint8)
    step = reader.scalar('<f')
    uncertainty = reader.array(np.uint8)
    return CompactRiskCostMapFields(
        header=header,
        info=info,
        method=method,
        uncertainty_measure=measure,
        num_samples=num_samples,
        risk_weight=risk_weight,
        class_names=class_names,
        class_costs=class_costs,
        layers=CompactLayers(labels.tobytes(), uncertainty.tobytes(), step, compression),
        inference_ms=reader.scalar('<f'),
    )
