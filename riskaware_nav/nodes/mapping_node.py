# mypy: disable-error-code="no-untyped-call"
# (rclpy leaves Node.get_logger, Node.destroy_node, QoSProfile and Timer.reset unannotated.)
"""mapping_node: per-frame risk maps + camera poses → one persistent fused map of an area."""

from __future__ import annotations

import contextlib
import math
import time
from typing import TYPE_CHECKING, Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import OccupancyGrid
from std_msgs.msg import Header

from riskaware_nav.maps.fusion import FusedMap, FusionError, centred_area, check_frame
from riskaware_nav.maps.grid import MapGeometry, cost_to_occupancy
from riskaware_nav.maps.poses import (
    NoPoseError,
    PoseBuffer,
    PoseJumpError,
    StampError,
    check_stamp,
)
from riskaware_nav.maps.projection import (
    OutsideAreaError,
    PoseError,
    ProjectionError,
    camera_model,
    camera_pose,
    mounted_pose,
    project_layers,
    view_ground,
)
from riskaware_nav.msg import RiskCostMap  # type: ignore[attr-defined]  # generated, no __all__
from riskaware_nav.nodes._main import run_node
from riskaware_nav.nodes.cdr import occupancy_grid_cdr, risk_costmap_cdr
from riskaware_nav.nodes.counts import RecentWindow
from riskaware_nav.nodes.lifecycle import ManagedNode
from riskaware_nav.nodes.mapping_sources import (
    PENDING,
    POSE_WAIT,
    Source,
    Waiting,
    class_probabilities,
    read_frame,
)
from riskaware_nav.nodes.mapping_table import MAPPING_PARAMETERS, area_problem
from riskaware_nav.nodes.messages import MAP_QOS, stamp_ns
from riskaware_nav.nodes.tables import MAX_COST

if TYPE_CHECKING:
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import CameraInfo
SKIP_REASONS = (
    'malformed',
    'bad_values',
    'bad_stamp',
    'no_camera_info',
    'bad_camera_info',
    'no_pose',
    'bad_pose',
    'pose_jump',
    'no_ground',
    'outside_area',
    'no_cells',
)
POSE_REASONS = ('bad_stamp', 'wrong_frame', 'bad_pose', 'pose_jump')
"""Why a pose (or odometry message) is refused: counted as ``refused_pose_<reason>``."""


class MappingNode(ManagedNode):
    """Fuses per-frame maps placed by their camera poses into fused/risk_costmap(/full).

    Each source (:mod:`.mapping_sources`) sends risk_costmap/full or /compact (``map_source``),
    uav/camera/pose (or uav/odom) and uav/camera/camera_info under its namespace.
    """

    def __init__(self) -> None:
        super().__init__('mapping_node')
        self._sources: list[Source] = []  # made on configure
        self.declare_table(MAPPING_PARAMETERS, self._invalid)

    def configure(self) -> None:
        """Allocate the area's map and the pose buffer, make the publishers and timers."""
        (x0, y0), (width_m, height_m) = self._value('area_origin'), self._value('area_size')
        res = self._value('resolution')
        self._area = MapGeometry(round(height_m / res), round(width_m / res), res, x0, y0)
        self._fused: FusedMap | None = None  # made from the first frame's class costs
        self._sources = [
            Source(name, PoseBuffer(self._value('pose_tolerance'), self._value('max_speed')))
            for name in self._value('sources')
        ]
        self._meta: dict[str, Any] = {}
        self._stamp: Any = None
        self._dirty = False
        self._counts = {
            'received': 0,
            'fused': 0,
            'poses': 0,
            'bad_poses': 0,
            'camera_infos': 0,
            'bad_camera_infos': 0,
        }
        self._skipped = dict.fromkeys(SKIP_REASONS, 0)
        self._recent_skips = RecentWindow(self._value('diagnostics_window'))
        self._refused_poses = dict.fromkeys(POSE_REASONS, 0)
        self._last_reason = ''
        self._last_logged: dict[str, float] = {}
        self._fuse_ms = 0.0

        self._grid_pub = self.create_lifecycle_publisher(
            OccupancyGrid, 'fused/risk_costmap', MAP_QOS
        )
        self._full_pub = self.create_lifecycle_publisher(
            RiskCostMap, 'fused/risk_costmap/full', MAP_QOS
        )
        self._diagnostics = self.create_diagnostics(self._publish_diagnostics)
        self._publish_timer = self.create_timer(1.0 / self._value('publish_rate'), self._publish)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.get_logger().info(
            f'ready: {self._value("fusion")} fusion of a {width_m:g} × {height_m:g} m area '
            + ('following the UAV' if self._value('rolling_window') else f'at ({x0:g}, {y0:g})')
            + f', {self._area.width} × {self._area.height} cells of {res:g} m, '
            + f'from {self._source_names()}'
        )

    def activate(self) -> None:
        """Subscribe to the per-frame maps, the poses and CameraInfo; send the kept map again."""
        self._dirty = self._fused is not None
        pose_source = self._value('pose_source')
        for source in self._sources:
            source.subscribe(
                self,
                self._value('map_source'),
                pose_source,
                self._on_frame,
                self._on_pose if pose_source == 'pose' else self._on_odometry,
                self._on_camera_info,
            )

    def _source_names(self) -> str:
        """The sources' map topics, for the log."""
        topic = f'risk_costmap/{self._value("map_source")}'
        return ', '.join(self.resolve_topic_name(s.topic(topic)) for s in self._sources)

    def release(self) -> None:
        """Drop the fused map and the frames waiting for their poses."""
        with contextlib.suppress(ValueError):  # not added before the first configure
            self.remove_post_set_parameters_callback(self._apply_parameters)
        self._fused = None
        for source in self._sources:
            source.pending.clear()

    # -- parameters -------------------------------------------------------------------------

    def _value(self, name: str) -> Any:
        return self.get_parameter(name).value

    def _invalid(self, name: str, value: Any) -> str | None:
        """Why ``value`` is refused beyond the table: an area of too many cells, or None."""
        if name != 'resolution':
            return None
        return area_problem(self._value('area_size'), value, self._value('fusion'))

    def _apply_parameters(self, params: list[Parameter]) -> None:
        """Apply accepted run-time changes that the node holds outside its parameters."""
        for p in params:
            if p.name == 'pose_tolerance':
                for source in self._sources:
                    source.poses.tolerance = p.value
            elif p.name == 'max_speed':
                for source in self._sources:
                    source.poses.max_speed = p.value
            elif p.name == 'publish_rate':
                self._publish_timer.timer_period_ns = round(1e9 / p.value)
                self._publish_timer.reset()

    # -- input ------------------------------------------------------------------------------

    def _on_pose(self, source: Source, msg: PoseStamped) -> None:
        p, q = msg.pose.position, msg.pose.orientation
        self._add_pose(
            source, msg.header, lambda: camera_pose([p.x, p.y, p.z], [q.x, q.y, q.z, q.w])
        )

    def _on_odometry(self, source: Source, msg: Odometry) -> None:
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        self._add_pose(
            source,
            msg.header,
            lambda: mounted_pose(
                [p.x, p.y, p.z],
                [q.x, q.y, q.z, q.w],
                self._value('mount_translation'),
                self._value('mount_rotation'),
            ),
        )

    def _now_ns(self) -> int | None:
        """The node's clock in ns; None while it reads 0 (simulated time before /clock)."""
        now = self.get_clock().now().nanoseconds
        return int(now) or None

    def _add_pose(self, source: Source, header: Header, make: Any) -> None:
        """Add a pose (its stamp and frame checked), or count and log why it is refused."""
        self._counts['poses'] += 1
        frame_id = self._value('frame_id')
        at = f'{header.stamp.sec}.{header.stamp.nanosec:09d} s'
        if header.frame_id != frame_id:
            self._refuse_pose(
                'wrong_frame',
                f'{at}: in frame {header.frame_id!r}, the area is in {frame_id!r}',
            )
            return
        try:
            stamp = check_stamp(
                header.stamp.sec, header.stamp.nanosec, self._now_ns(), source.newest_frame
            )
        except StampError as exc:
            self._refuse_pose('bad_stamp', f'{at}: {exc}')
            return
        error = source.poses.add(stamp, make)
        if error is not None:
            self._refuse_pose(
                'pose_jump' if isinstance(error, PoseJumpError) else 'bad_pose', f'{at}: {error}'
            )
        self._retry_waiting(source)

    def _refuse_pose(self, kind: str, text: str) -> None:
        """Count a refused pose by reason; log it unless that reason was logged in 2 s."""
        self._counts['bad_poses'] += 1
        self._refused_poses[kind] += 1
        self._log(f'pose_{kind}', f'rejecting the pose at {text}')

    def _retry_waiting(self, source: Source) -> None:
        """Place again the frames of a source that wait for a pose (waiting, fused or skipped)."""
        waiting = list(source.pending)
        source.pending.clear()
        for frame in waiting:
            self._place(source, frame)

    def _on_camera_info(self, source: Source, msg: CameraInfo) -> None:
        self._counts['camera_infos'] += 1
        try:
            source.camera = camera_model(msg.k, msg.height, msg.width)
            source.camera_error = None
        except ProjectionError as exc:
            self._counts['bad_camera_infos'] += 1
            source.camera, source.camera_error = None, f'bad CameraInfo: {exc}'
            self._log('camera_info', f'{source.camera_error}; frames wait for a good one')

    def _on_frame(self, source: Source, data: bytes) -> None:
        self._counts['received'] += 1
        kind = 'RiskCostMap' if self._value('map_source') == 'full' else 'CompactRiskCostMap'
        try:
            frame = read_frame(data, self._value('map_source'))
        except ValueError as exc:
            where = f' from {source.name}' if source.name else ''
            self._skip('malformed', f'unreadable {kind}{where}: {exc}')
            return
        msg, layers = frame.msg, frame.layers
        sec, nanosec = msg.header.stamp.sec, msg.header.stamp.nanosec
        try:
            stamp = check_stamp(sec, nanosec, self._now_ns())
        except StampError as exc:
            self._skip('bad_stamp', f'frame at {sec}.{nanosec:09d} s: {exc}')
            return
        try:
            check_frame(msg.class_costs, msg.risk_weight, layers, max_cost=MAX_COST)
        except FusionError as exc:
            self._skip('bad_values', f'frame at {stamp / 1e9:.3f} s: {exc}')
            return
        if self._value('fusion') == 'log_probability':
            try:
                frame = frame._replace(probabilities=class_probabilities(frame))
            except ValueError as exc:
                self._skip('bad_values', f'frame at {stamp / 1e9:.3f} s: {exc}')
                return
        source.newest_frame = max(stamp, source.newest_frame or stamp)
        if source.camera is None:
            info = source.topic('uav/camera/camera_info')
            reason = source.camera_error or f'no CameraInfo on {info} yet'
            self._skip(
                'bad_camera_info' if source.camera_error else 'no_camera_info',
                f'frame at {stamp / 1e9:.3f} s: {reason}',
            )
            return
        self._place(source, frame._replace(arrived=time.monotonic()))

    def _place(self, source: Source, frame: Waiting) -> None:
        """Match the frame to its pose, project and fuse it; or let it wait, or skip it."""
        msg, layers = frame.msg, frame.layers
        stamp = stamp_ns(msg.header.stamp)
        at = f'frame at {stamp / 1e9:.3f} s'
        assert source.camera is not None
        try:
            pose = source.poses.match(stamp)
        except NoPoseError as exc:
            newest = source.poses.newest_stamp
            later = newest is None or newest < stamp
            if later and time.monotonic() - frame.arrived < POSE_WAIT:
                source.pending.append(frame)  # a later pose may still come
                while len(source.pending) > PENDING:
                    oldest = stamp_ns(source.pending.popleft().msg.header.stamp)
                    self._skip(
                        'no_pose', f'frame at {oldest / 1e9:.3f} s: too many frames wait for poses'
                    )
                return
            self._skip('no_pose', f'{at}: {exc}')
            return
        except PoseJumpError as exc:
            self._skip('pose_jump', f'{at}: {exc}')
            return
        except PoseError as exc:
            self._skip('bad_pose', f'{at}: {exc}')
            return
        height, width = layers[0].shape
        started = time.perf_counter()
        if self._value('rolling_window'):
            self._follow(float(pose.position[0]), float(pose.position[1]))
        try:
            camera, reach = source.camera.scaled(height, width), self._value('max_range')
            projection = (
                project_layers(camera, pose, self._area, layers, max_range=reach)
                if frame.probabilities is None
                else view_ground(camera, pose, self._area, max_range=reach)
            )
        except OutsideAreaError as exc:
            self._skip('outside_area', f'{at}: {exc}')
            return
        except ProjectionError as exc:
            self._skip('no_ground', f'{at}: {exc}')
            return
        class_costs = np.asarray(msg.class_costs, np.float32)
        try:
            if self._fused is None:
                self._fused = FusedMap(
                    self._area,
                    self._value('fusion'),
                    class_costs,
                    view_weight=self._value('view_weight'),
                    view_geometry=self._value('view_geometry'),
                )
            elif len(class_costs) != len(self._fused.class_costs):
                raise FusionError(
                    f'{len(class_costs)} class costs, the map has {len(self._fused.class_costs)}'
                )
            self._fused.class_costs = class_costs
            fused_cells = self._fused.fuse(projection, frame.probabilities, frame.levels)
        except FusionError as exc:
            self._skip('malformed', f'{at}: {exc}')
            return
        if not fused_cells:
            self._skip(
                'no_cells',
                f'{at}: no pixel of it with finite layers lands in the area within max_range',
            )
            return
        self._fuse_ms = 1e3 * (time.perf_counter() - started)
        self._meta = {
            'method': msg.method,
            'measure': msg.uncertainty_measure,
            'num_samples': msg.num_samples,
            'risk_weight': msg.risk_weight,
            'class_names': msg.class_names,
        }
        self._stamp = msg.header.stamp
        self._counts['fused'] += 1
        source.fused += 1
        self._dirty = True

    def _follow(self, x: float, y: float) -> None:
        """Rolling window: centre the area on the UAV, moved once it is 1/8 of the area off."""
        if self._fused is None:
            self._area = centred_area(self._area, x, y)
            return
        side = min(self._area.width, self._area.height) * self._area.resolution
        self._fused.recentre(x, y, slack=side / 8)
        self._area = self._fused.area

    def _skip(self, kind: str, text: str) -> None:
        """Count a skipped frame by reason; log it unless that reason was logged in 2 s."""
        self._skipped[kind] += 1
        self._recent_skips.add()
        self._last_reason = text
        self._log(kind, f'skipping {text}')

    def _log(self, kind: str, text: str) -> None:
        now = time.monotonic()
        if now - self._last_logged.get(kind, -math.inf) >= 2.0:
            self._last_logged[kind] = now
            self.get_logger().warning(text)

    # -- output -----------------------------------------------------------------------------

    def _publish(self) -> None:
        if not self._dirty or self._fused is None:
            return
        self._dirty = False
        fused, meta = self._fused, self._meta
        header = Header(stamp=self._stamp, frame_id=self._value('frame_id'))
        unknown = self._value('unknown_cost')
        cost = fused.cost(meta['risk_weight'], unknown_cost=math.nan)
        grid = cost_to_occupancy(cost, self._value('occupancy_max_cost'))
        self._grid_pub.publish(occupancy_grid_cdr(header, self._area, grid))
        cost[~fused.known()] = unknown if unknown >= 0 else math.inf
        self._full_pub.publish(
            risk_costmap_cdr(
                header,
                self._area,
                method=meta['method'],
                measure=meta['measure'],
                num_samples=meta['num_samples'],
                risk_weight=meta['risk_weight'],
                class_cost=fused.class_cost,
                uncertainty=fused.uncertainty,
                cost=cost,
                labels=fused.labels,
                class_names=meta['class_names'],
                class_costs=fused.class_costs,
                inference_ms=self._fuse_ms,
            )
        )

    def _publish_diagnostics(self) -> None:
        """Publish the counts (cumulative) and the level.

        The level is WARN after a skipped frame in the last ``diagnostics_window`` seconds.
        """
        for source in self._sources:  # frames whose pose never came are skipped here
            self._retry_waiting(source)
        skipped = sum(self._skipped.values())
        window = self._recent_skips.window = float(self._value('diagnostics_window'))
        recent = self._recent_skips.count()
        status = DiagnosticStatus(name=f'riskaware_nav: {self.get_name()}', hardware_id='uav')
        status.level = DiagnosticStatus.WARN if recent else DiagnosticStatus.OK
        coverage = self._fused.coverage() if self._fused is not None else 0.0
        status.message = (
            f'{self._counts["fused"]} frames fused, {skipped} skipped '
            f'({recent} in the last {window:g} s), {100 * coverage:.1f} % of the area covered'
        )
        status.values = [KeyValue(key=k, value=str(v)) for k, v in self._counts.items()]
        status.values.append(KeyValue(key='recent_skipped', value=str(recent)))
        status.values += [
            KeyValue(key=f'skipped_{k}', value=str(v)) for k, v in self._skipped.items()
        ]
        status.values += [
            KeyValue(key=f'refused_pose_{k}', value=str(v)) for k, v in self._refused_poses.items()
        ]
        status.values += [
            KeyValue(key=f'fused_{s.name}', value=str(s.fused)) for s in self._sources if s.name
        ]
        waiting = sum(len(s.pending) for s in self._sources)
        status.values.append(KeyValue(key='waiting_for_pose', value=str(waiting)))
        status.values.append(KeyValue(key='coverage', value=f'{coverage:.4f}'))
        status.values.append(KeyValue(key='fuse_ms', value=f'{self._fuse_ms:.2f}'))
        status.values.append(KeyValue(key='last_skip_reason', value=self._last_reason))
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(array)


def main(args: list[str] | None = None) -> int:
    """Run the mapping node."""
    return run_node(MappingNode, args)
