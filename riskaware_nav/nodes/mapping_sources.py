# mypy: disable-error-code="no-untyped-call"
# (rclpy leaves QoSProfile unannotated.)
"""mapping_node's sources: one UAV's per-frame maps, poses and CameraInfo, and its waiting frames.

A source named ``uav1`` reads ``uav1/risk_costmap/full`` (or ``/compact``),
``uav1/uav/camera/pose`` (or ``uav1/uav/odom``) and ``uav1/uav/camera/camera_info``: the topics
of a segmentation node and a flight started in namespace ``uav1``. The source ``''`` (the
default, alone) reads them in the node's own namespace. Each source keeps its own pose
buffer, camera and frames waiting for a pose; all of them fuse into the node's one map.
"""

from __future__ import annotations

from collections import deque
from functools import partial
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo

from riskaware_nav.maps.compact import PROBABILITY_LEVELS, decode_layers, decode_probabilities
from riskaware_nav.maps.fusion import PROBABILITY_LEVELS as FULL_LEVELS
from riskaware_nav.msg import (  # type: ignore[attr-defined]  # generated, no __all__
    CompactRiskCostMap,
    RiskCostMap,
)
from riskaware_nav.nodes.cdr import read_compact_risk_costmap, read_risk_costmap
from riskaware_nav.nodes.messages import SensorSubscription, costmap_layer, geometry_of

if TYPE_CHECKING:
    from collections.abc import Callable

    import numpy.typing as npt
    from rclpy.node import Node

    from riskaware_nav.maps.poses import PoseBuffer
    from riskaware_nav.maps.projection import CameraModel

__all__ = [
    'MAX_FRAME_CELLS',
    'PENDING',
    'POSE_WAIT',
    'Source',
    'Waiting',
    'class_probabilities',
    'read_frame',
]

PENDING = 8
"""Frames of a source that may wait for a pose newer than their stamp (poses can come later)."""
POSE_WAIT = 1.0
"""Seconds a frame waits for such a pose before it is skipped (no_pose)."""
MAX_FRAME_CELLS = 1 << 24
"""Most cells of a per-frame map (4096 × 4096): a larger one is refused before it is decoded."""


class Waiting(NamedTuple):
    """A per-frame map waiting for its pose."""

    msg: Any
    """The map's fields but its layers (RiskCostMapFields or CompactRiskCostMapFields)."""
    layers: list[npt.NDArray[Any]]
    """Labels, L, V̂, image-shaped."""
    arrived: float
    probabilities: npt.NDArray[np.uint8] | None = None
    """H×W×classes quanta, for log_probability fusion."""
    levels: int = FULL_LEVELS
    """Quantisation levels of ``probabilities``: 255 (full map) or 15 (compact map)."""


LAYERS = (('labels', np.uint8), ('class_cost', np.float32), ('uncertainty', np.float32))
"""A full map's layers that fusion reads, and their types."""


def read_frame(data: bytes, map_source: str) -> Waiting:
    """A serialized RiskCostMap (``full``) or CompactRiskCostMap (``compact``); ValueError if bad.

    ``arrived`` is left 0, the class probabilities unread (:func:`class_probabilities`). A
    compact map's L is its class cost per label, the largest finite class cost for a class
    that is not traversable (its C is +inf in the fused map all the same).
    """
    if map_source == 'full':
        full = read_risk_costmap(data)
        return Waiting(full, [costmap_layer(full, name, dtype) for name, dtype in LAYERS], 0.0)
    compact = read_compact_risk_costmap(data)
    shape = _checked_shape(compact.info)
    grid_labels, grid_uncertainty = decode_layers(compact.layers, *shape)
    labels, uncertainty = grid_labels[::-1], grid_uncertainty[::-1]  # grid rows → image rows
    layers: list[npt.NDArray[Any]] = [
        labels,
        _class_cost(labels, compact.class_costs),
        uncertainty,
    ]
    return Waiting(compact, layers, 0.0, levels=PROBABILITY_LEVELS)


def class_probabilities(frame: Waiting) -> npt.NDArray[np.uint8]:
    """A frame's class probabilities, image-shaped H×W×classes; ValueError if it has none."""
    msg, (height, width) = frame.msg, frame.layers[0].shape
    classes = len(msg.class_costs)
    compact = frame.levels == PROBABILITY_LEVELS
    if not compact:
        grid_order = np.asarray(msg.class_probabilities, np.uint8)
    elif msg.class_probabilities:  # b'': not sent
        grid_order = decode_probabilities(
            msg.class_probabilities, msg.layers.compression, height, width, classes
        )
    else:
        grid_order = np.zeros(0, np.uint8)
    if grid_order.size != height * width * classes:
        flag = 'compact_class_probabilities' if compact else 'class_probabilities'
        text = (
            f'{grid_order.size} class_probabilities, log_probability fusion needs one per cell '
            f'and class ({height} × {width} × {classes}; segmentation_node sends them with '
            f'{flag}:=true)'
        )
        raise ValueError(text)
    return np.ascontiguousarray(grid_order.reshape(height, width, classes)[::-1])


def _checked_shape(info: Any) -> tuple[int, int]:
    """A compact map's H, W; ValueError past :data:`MAX_FRAME_CELLS` (before inflating it)."""
    geometry = geometry_of(info)
    if geometry.height * geometry.width > MAX_FRAME_CELLS:
        text = (
            f'a {geometry.width} × {geometry.height} compact map has more than '
            f'{MAX_FRAME_CELLS} cells'
        )
        raise ValueError(text)
    return geometry.height, geometry.width


def _class_cost(labels: npt.NDArray[np.uint8], class_costs: Any) -> npt.NDArray[np.float32]:
    """L per cell from its label; a label without a class cost gets 0 (check_frame refuses it)."""
    table = np.asarray(class_costs, np.float32)
    finite = table[np.isfinite(table)]
    table = np.where(np.isfinite(table), table, finite.max() if finite.size else 0)
    known = labels < len(table)
    if not len(table):
        return np.zeros(labels.shape, np.float32)
    return np.where(known, table[np.minimum(labels, len(table) - 1)], 0).astype(np.float32)


class Source:
    """One UAV's topics, pose buffer, camera and frames waiting for a pose."""

    def __init__(self, name: str, poses: PoseBuffer) -> None:
        self.name = name
        self.poses = poses
        self.camera: CameraModel | None = None
        self.camera_error: str | None = None
        self.pending: deque[Waiting] = deque()
        self.newest_frame: int | None = None
        """Stamp (ns) of the newest frame received."""
        self.fused = 0

    def topic(self, relative: str) -> str:
        """``relative`` under the source's namespace."""
        return f'{self.name}/{relative}' if self.name else relative

    def subscribe(
        self,
        node: Node,
        map_source: str,
        pose_source: str,
        on_frame: Callable[[Source, bytes], None],
        on_pose: Callable[[Source, Any], None],
        on_camera_info: Callable[[Source, CameraInfo], None],
    ) -> None:
        """Subscribe to the source's per-frame maps, poses (or odometry) and CameraInfo."""
        # Reliable and transient local, like the maps it reads: a frame published before the
        # subscription matched (start-up) still arrives; depth 10 while a frame is fused.
        frames = QoSProfile(
            depth=10,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
        kind = RiskCostMap if map_source == 'full' else CompactRiskCostMap
        node.create_subscription(
            kind,
            self.topic(f'risk_costmap/{map_source}'),
            partial(on_frame, self),  # raw: the serialized map
            frames,
            raw=True,
        )
        pose_kind, pose_topic = (
            (PoseStamped, 'uav/camera/pose') if pose_source == 'pose' else (Odometry, 'uav/odom')
        )
        SensorSubscription(node, pose_kind, self.topic(pose_topic), partial(on_pose, self), 100)
        SensorSubscription(
            node,
            CameraInfo,
            self.topic('uav/camera/camera_info'),
            partial(on_camera_info, self),
        )
