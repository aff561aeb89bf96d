# mypy: disable-error-code="no-untyped-call"
# (rclpy leaves Node.get_logger, Node.destroy_node, QoSProfile and Timer.reset unannotated.)
"""Message ⇄ array conversions and the QoS profiles of the graph (the ROS edge of the core)."""

from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import numpy.typing as npt
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import MapMetaData, OccupancyGrid, Path
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Image
from std_msgs.msg import Header

from riskaware_nav.maps.compact import compact_cost, decode_layers
from riskaware_nav.maps.grid import MapGeometry, check_geometry, grid_to_image, path_poses
from riskaware_nav.msg import RiskCostMap  # type: ignore[attr-defined]  # generated, no __all__
from riskaware_nav.nodes.cdr import (
    CompactRiskCostMapFields,
    RiskCostMapFields,
    occupancy_grid_cdr,
    risk_costmap_cdr,
)

if TYPE_CHECKING:
    from collections.abc import Callable

    from rclpy.node import Node

#: Maps: reliable, transient local, keep last 1 (the map_server / Nav2 convention).
MAP_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


class CostMap(NamedTuple):
    """A map the planner plans on: C per cell, and which map it came from."""

    header: Header
    geometry: MapGeometry
    cost: npt.NDArray[np.floating]
    source: str  # 'full', 'compact' or 'grid'


def sensor_qos(depth: int = 10) -> QoSProfile:
    """Sensor-input QoS (CameraInfo, poses, odometry): best effort, volatile, keep last ``depth``.

    A best-effort subscription matches best-effort drivers (MAVROS's sensor-data QoS) and
    reliable ones alike; a reliable one would never connect to the former.
    """
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.VOLATILE,
    )


class SensorSubscription:
    """A sensor topic read from best-effort and reliable publishers alike, each message once.

    A best-effort subscription (:func:`sensor_qos`) matches both kinds of publisher, but drops
    what a publisher sends before the subscription has discovered it — a CameraInfo published
    once, say. A second, reliable subscription gets those from reliable publishers (a
    best-effort publisher does not match it, which is expected and not logged). A reliable
    publisher's message then comes through both: the second copy, byte for byte one that came
    through the other subscription and was passed on, is dropped.
    """

    def __init__(
        self,
        node: Node,
        kind: type[Any],
        topic: str,
        callback: Callable[[Any], None],
        depth: int = 10,
    ) -> None:
        self._callback = callback
        # Messages passed on from each subscription whose copy has not come through the other.
        self._unpaired: tuple[deque[bytes], deque[bytes]] = (
            deque(maxlen=depth),
            deque(maxlen=depth),
        )
        quiet = SubscriptionEventCallbacks(incompatible_qos=lambda _: None)
        node.create_subscription(kind, topic, lambda msg: self._receive(msg, 0), sensor_qos(depth))
        node.create_subscription(
            kind,
            topic,
            lambda msg: self._receive(msg, 1),
            QoSProfile(depth=depth),
            event_callbacks=quiet,
        )

    def _receive(self, msg: Any, via: int) -> None:
        data = serialize_message(msg)
        other = self._unpaired[1 - via]
        if data in other:  # the copy of a message already passed on
            other.remove(data)
            return
        self._unpaired[via].append(data)
        self._callback(msg)


def image_qos(reliability: str, depth: int = 1) -> QoSProfile:
    """Camera-input QoS: 'best_effort' (sensor data, the default) or 'reliable'."""
    if reliability == 'best_effort':
        profile = QoSProfile(depth=depth)
        profile.reliability = qos_profile_sensor_data.reliability
        profile.durability = qos_profile_sensor_data.durability
        return profile
    if reliability == 'reliable':
        return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
    raise ValueError(f"image_reliability must be 'best_effort' or 'reliable', got {reliability!r}")


def stamp_ns(stamp: Time) -> int:
    """Nanoseconds of a builtin_interfaces/Time."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def geometry_of(info: MapMetaData) -> MapGeometry:
    """Map geometry of a MapMetaData; ValueError for a malformed one (NaN, inf, rotated, empty)."""
    q = info.origin.orientation
    if not abs(q.x) + abs(q.y) + abs(q.z) <= 1e-6:
        raise ValueError('rotated map origins are not supported')
    return check_geometry(
        MapGeometry(
            int(info.height),
            int(info.width),
            float(info.resolution),
            float(info.origin.position.x),
            float(info.origin.position.y),
        )
    )


def costmap_layer(
    msg: RiskCostMap | RiskCostMapFields, field: str, dtype: npt.DTypeLike = np.float32
) -> npt.NDArray[Any]:
    """One per-cell field of a RiskCostMap (or of its raw read), image-shaped; ValueError if bad.

    ``field``: 'cost', 'class_cost', 'uncertainty' (float32) or 'labels' (uint8).
    """
    geometry = geometry_of(msg.info)
    cells = np.asarray(getattr(msg, field), dtype=dtype)
    return grid_to_image(cells, geometry.height, geometry.width)


def compact_costmap_cost(msg: CompactRiskCostMapFields) -> npt.NDArray[np.float32]:
    """The image-shaped cost C of a CompactRiskCostMap's raw read; ValueError if malformed."""
    geometry = geometry_of(msg.info)
    labels, uncertainty = decode_layers(msg.layers, geometry.height, geometry.width)
    cost = compact_cost(labels, uncertainty, msg.class_costs, msg.risk_weight)
    return np.ascontiguousarray(cost[::-1])  # grid rows → image rows


def risk_costmap_msg(header: Header, geometry: MapGeometry, **fields: Any) -> RiskCostMap:
    """A RiskCostMap from image-shaped arrays (the arguments of ``risk_costmap_cdr``).

    One encoder serves both: :func:`riskaware_nav.nodes.cdr.risk_costmap_cdr`, read back here.
    """
    msg: RiskCostMap = deserialize_message(
        risk_costmap_cdr(header, geometry, **fields), RiskCostMap
    )
    return msg


def occupancy_grid_msg(
    header: Header, geometry: MapGeometry, values: npt.NDArray[np.int8]
) -> OccupancyGrid:
    """An OccupancyGrid from image-shaped values (see riskaware_nav.maps.grid for the value rule).

    Read back from :func:`riskaware_nav.nodes.cdr.occupancy_grid_cdr`, which the node publishes.
    """
    return deserialize_message(occupancy_grid_cdr(header, geometry, values), OccupancyGrid)


def occupancy_grid_values(msg: OccupancyGrid) -> tuple[MapGeometry, npt.NDArray[np.int8]]:
    """Geometry and image-shaped values of an OccupancyGrid; ValueError if malformed."""
    geometry = geometry_of(msg.info)
    values = np.asarray(msg.data, dtype=np.int8)
    return geometry, grid_to_image(values, geometry.height, geometry.width).astype(
        np.int8, copy=False
    )


def path_msg(header: Header, geometry: MapGeometry, path: npt.NDArray[np.int64]) -> Path:
    """A nav_msgs/Path through the centres of the path's pixels (see :func:`path_poses`).

    The same message as :func:`riskaware_nav.nodes.cdr.path_cdr`, as an object (for services).
    """
    msg = Path()
    msg.header = header
    for x, y, _, _, _, qz, qw in path_poses(geometry, path).tolist():
        pose = PoseStamped()
        pose.header = header
        pose.pose.position.x = x
        pose.pose.position.y = y
        pose.pose.orientation.z = qz
        pose.pose.orientation.w = qw
        msg.poses.append(pose)
    return msg


def image_msg(header: Header, array: npt.NDArray[np.generic], encoding: str) -> Image:
    """A sensor_msgs/Image of an H × W (× channels) array."""
    msg = Image()
    msg.header = header
    msg.height, msg.width = int(array.shape[0]), int(array.shape[1])
    msg.encoding = encoding
    data = np.ascontiguousarray(array)
    msg.step = int(data.strides[0])
    msg.data = data.tobytes()
    return msg
