"""The graph's largest messages in CDR: rosbags' type store, and a numpy Path writer.

The cost maps, the grid and images are written and read with rosbags' type store (this
package's messages registered from the installed msg files), the arrays as numpy views of the
bytes when read: rclpy would take 0.4 ms to read a 360×480 RiskCostMap and 1.3 ms for a
1280×720 rgb8 Image. A nav_msgs/Path is written here with numpy: rclpy builds 600 pose objects
for a 600-pose path (about 5 ms), rosbags as many (3 ms); :func:`path_cdr` writes the bytes
rclpy's ``serialize_message`` would in 0.1 ms (bench/bench_cdr.py).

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

from riskaware_nav.maps.compact import CompactLayers, encode_layers, encode_probabilities
from riskaware_nav.maps.fusion import quantise_probabilities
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
OCCUPANCY_GRID = 'nav_msgs/msg/OccupancyGrid'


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


def _bags_header(header: Header) -> ros2_jazzy.std_msgs__msg__Header:
    stamp = ros2_jazzy.builtin_interfaces__msg__Time(
        sec=header.stamp.sec, nanosec=header.stamp.nanosec
    )
    return ros2_jazzy.std_msgs__msg__Header(stamp=stamp, frame_id=header.frame_id)


def _bags_map_info(geometry: MapGeometry, header: Header) -> ros2_jazzy.nav_msgs__msg__MapMetaData:
    """The geometry, unrotated, loaded at the header's stamp."""
    return ros2_jazzy.nav_msgs__msg__MapMetaData(
        map_load_time=_bags_header(header).stamp,
        resolution=geometry.resolution,
        width=geometry.width,
        height=geometry.height,
        origin=ros2_jazzy.geometry_msgs__msg__Pose(
            position=ros2_jazzy.geometry_msgs__msg__Point(
                x=geometry.origin_x, y=geometry.origin_y, z=0.0
            ),
            orientation=ros2_jazzy.geometry_msgs__msg__Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
        ),
    )


def _serialize(message: object, typename: str) -> bytes:
    """``message`` in little-endian CDR, as the bytes ``Publisher.publish`` takes."""
    return bytes(TYPESTORE.serialize_cdr(message, typename, little_endian=True))


def _costmap_fields(
    header: Header,
    geometry: MapGeometry,
    method: str,
    measure: str,
    num_samples: int,
    risk_weight: float,
    cvar_alpha: float,
    class_names: Sequence[str],
    class_costs: npt.NDArray[np.float32],
    inference_ms: float,
) -> dict[str, Any]:
    """The fields both cost map messages share."""
    return {
        'header': _bags_header(header),
        'info': _bags_map_info(geometry, header),
        'method': method,
        'uncertainty_measure': measure,
        'num_samples': num_samples,
        'risk_weight': risk_weight,
        'cvar_alpha': cvar_alpha,
        'class_names': list(class_names),
        'class_costs': np.ascontiguousarray(class_costs, dtype=np.float32),
        'inference_ms': inference_ms,
    }


def occupancy_grid_cdr(
    header: Header, geometry: MapGeometry, values: npt.NDArray[np.int8]
) -> bytes:
    """A serialized nav_msgs/OccupancyGrid from image-shaped values, flipped into grid order."""
    msg = ros2_jazzy.nav_msgs__msg__OccupancyGrid(
        header=_bags_header(header),
        info=_bags_map_info(geometry, header),
        data=np.ascontiguousarray(image_to_grid(values.astype(np.int8, copy=False))),
    )
    return _serialize(msg, OCCUPANCY_GRID)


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
    class_probabilities: npt.NDArray[np.floating] | None = None,
    cvar_alpha: float = 0.0,
) -> bytes:
    """A serialized riskaware_nav/RiskCostMap from image-shaped arrays.

    The layers are flipped into grid order (riskaware_nav.maps.grid); ``class_costs`` are per
    class (+inf = not traversable); ``class_probabilities`` (H×W×C, quantised to uint8) are
    sent where given.
    """
    layers = {
        name: np.ascontiguousarray(image_to_grid(layer.astype(dtype, copy=False)))
        for name, layer, dtype in (
            ('class_cost', class_cost, np.float32),
            ('uncertainty', uncertainty, np.float32),
            ('cost', cost, np.float32),
            ('labels', labels, np.uint8),
        )
    }
    layers['class_probabilities'] = (
        np.zeros(0, np.uint8)
        if class_probabilities is None
        else image_to_grid(quantise_probabilities(class_probabilities))
    )
    head = _costmap_fields(
        header,
        geometry,
        method,
        measure,
        num_samples,
        risk_weight,
        cvar_alpha,
        class_names,
        class_costs,
        inference_ms,
    )
    return _serialize(TYPESTORE.types[RISK_COSTMAP](**head, **layers), RISK_COSTMAP)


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
    class_probabilities: npt.NDArray[np.floating] | None = None,
    cvar_alpha: float = 0.0,
) -> bytes:
    """A serialized riskaware_nav/CompactRiskCostMap from image-shaped labels and V̂.

    The layers are encoded by :func:`riskaware_nav.maps.compact.encode_layers` in grid order;
    ``class_costs`` are per class (+inf = not traversable); ``class_probabilities`` (H×W×C)
    by :func:`riskaware_nav.maps.compact.encode_probabilities`, where given.
    """
    layers = encode_layers(labels[::-1], uncertainty[::-1], compression)  # rows in grid order
    msg = TYPESTORE.types[COMPACT_RISK_COSTMAP](
        **_costmap_fields(
            header,
            geometry,
            method,
            measure,
            num_samples,
            risk_weight,
            cvar_alpha,
            class_names,
            class_costs,
            inference_ms,
        ),
        compression=layers.compression,
        labels=np.frombuffer(layers.labels, np.uint8),
        uncertainty_step=layers.uncertainty_step,
        uncertainty=np.frombuffer(layers.uncertainty, np.uint8),
        class_probabilities=np.frombuffer(
            b''
            if class_probabilities is None
            else encode_probabilities(class_probabilities[::-1], compression),
            np.uint8,
        ),
    )
    return _serialize(msg, COMPACT_RISK_COSTMAP)


def path_cdr(header: Header, geometry: MapGeometry, path: npt.NDArray[np.int64]) -> bytes:
    """A serialized nav_msgs/Path through the path's pixels; each pose has the path's header."""
    poses = path_poses(geometry, path)
    frame_id = header.frame_id.encode() + b'\x00'
    head = struct.pack('<iII', header.stamp.sec, header.stamp.nanosec, len(frame_id)) + frame_id
    data = bytearray(CDR_LE)
    _put(data, head, 4)
    _put(data, struct.pack('<I', len(poses)), 4)
    if not len(poses):
        return bytes(data)
    _put(data, head, 4)  # the first pose on its own: its padding depends on what precedes
    _put(data, poses[0].tobytes(), 8)
    # Every later pose starts 8-aligned, so all of them share one layout.
    aligned_head = head + bytes(-len(head) % 8)
    layout = np.dtype([('head', f'V{len(aligned_head)}'), ('pose', '<f8', (7,))])
    rest = np.empty(len(poses) - 1, layout)
    rest['head'] = np.void(aligned_head)
    rest['pose'] = poses[1:]
    data += rest.tobytes()
    return bytes(data)


def _put(data: bytearray, field: bytes, alignment: int) -> None:
    """Append ``field`` to ``data``, aligned to ``alignment`` counted from the encapsulation."""
    data += bytes(-(len(data) - len(CDR_LE)) % alignment)
    data += field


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
    cvar_alpha: float
    class_cost: npt.NDArray[np.float32]
    uncertainty: npt.NDArray[np.float32]
    cost: npt.NDArray[np.float32]
    labels: npt.NDArray[np.uint8]
    class_names: list[str]
    class_costs: npt.NDArray[np.float32]
    inference_ms: float
    class_probabilities: npt.NDArray[np.uint8]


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
        cvar_alpha=msg.cvar_alpha,
        class_cost=msg.class_cost,
        uncertainty=msg.uncertainty,
        cost=msg.cost,
        labels=msg.labels,
        class_names=msg.class_names,
        class_costs=msg.class_costs,
        inference_ms=msg.inference_ms,
        class_probabilities=msg.class_probabilities,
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
    cvar_alpha: float
    class_names: list[str]
    class_costs: npt.NDArray[np.float32]
    layers: CompactLayers
    inference_ms: float
    class_probabilities: bytes
    """Still encoded (:func:`riskaware_nav.maps.compact.decode_probabilities`); b'': not sent."""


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
        cvar_alpha=msg.cvar_alpha,
        class_names=msg.class_names,
        class_costs=msg.class_costs,
        layers=CompactLayers(
            msg.labels.tobytes(), msg.uncertainty.tobytes(), msg.uncertainty_step, msg.compression
        ),
        inference_ms=msg.inference_ms,
        class_probabilities=msg.class_probabilities.tobytes(),
    )
