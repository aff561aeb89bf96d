# mypy: disable-error-code="no-untyped-call"
# (rclpy leaves Node.get_logger, Node.destroy_node, QoSProfile and Timer.reset unannotated.)
"""planner_node: A* on the latest risk-aware cost map → /plan, /plan_path, compute_path_to_pose."""

from __future__ import annotations

import math
import time
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from nav_msgs.srv import GetPlan
from rclpy.executors import MultiThreadedExecutor
from std_msgs.msg import Header

from riskaware_nav.maps.grid import OffMapError, occupancy_to_cost, point_to_pixel
from riskaware_nav.msg import (  # type: ignore[attr-defined]  # generated, no __all__
    CompactRiskCostMap,
    RiskCostMap,
)
from riskaware_nav.nodes._main import run_node
from riskaware_nav.nodes.cdr import path_cdr, read_compact_risk_costmap, read_risk_costmap
from riskaware_nav.nodes.counts import Counts
from riskaware_nav.nodes.intra_process import IntraProcessSubscription, has_publisher
from riskaware_nav.nodes.lifecycle import ManagedNode
from riskaware_nav.nodes.messages import (
    MAP_QOS,
    CostMap,
    SensorSubscription,
    compact_costmap_cost,
    costmap_layer,
    geometry_of,
    occupancy_grid_values,
    path_msg,
    stamp_ns,
)
from riskaware_nav.nodes.plan_action import PlanAction
from riskaware_nav.nodes.stages import mark, mark_message
from riskaware_nav.nodes.tables import PLANNER_PARAMETERS
from riskaware_nav.planning import (
    NoPathError,
    PlanFailure,
    PlanningError,
    StopFlag,
    check_cost_map,
    plan,
)

#: In ``auto``, a map of the current map's frame (same stamp) replaces it only if it is at
#: least as precise: the full map's C, then the compact map's, then the OccupancyGrid's.
PRECISION = {'grid': 0, 'compact': 1, 'full': 2}


class Planned(NamedTuple):
    """A planning attempt on a map: the pixels of the path, None if it failed (logged)."""

    costmap: CostMap
    path: npt.NDArray[np.int64] | None


class PlannerNode(ManagedNode):
    """A* on /risk_costmap/full, /compact or an OccupancyGrid → /plan, /plan_path."""

    def __init__(self) -> None:
        super().__init__('planner_node')
        self.declare_table(PLANNER_PARAMETERS)

        self._map: CostMap | None = None
        self._start: tuple[float, float] | None = None
        self._goal: PoseStamped | None = None
        failures = [f'plans_failed_{failure.name}' for failure in PlanFailure]
        names = ['plans_succeeded', 'plans_failed', *failures, 'refused_starts']
        self.counts = Counts(names, window=self.get_parameter('diagnostics_window').value)
        self._last_plan_ms = math.nan
        self._last_failure: PlanFailure | None = None
        self._start_frame = ''  # the frame of the last start from start_source ('' unchecked)
        self._plan_action: PlanAction | None = None
        self._intra_process_map: IntraProcessSubscription[CostMap] | None = None

    def configure(self) -> None:
        """Make the path publisher, the /diagnostics and the compute_path_to_pose server."""
        self._path_pub = self.create_lifecycle_publisher(Path, 'plan', 1)
        self._diagnostics = self.create_diagnostics(self._publish_diagnostics)
        self._plan_action = PlanAction(
            self, self._plan_goal, self._count_failure, self.counts, lambda: self.active
        )

    def release(self) -> None:
        """Forget the map, the start and the goal; stop and destroy the action server."""
        self._map = self._start = self._goal = None
        if self._plan_action is not None:
            if not self._plan_action.destroy(timeout=5.0):
                self.get_logger().error('a goal being planned did not end within 5 s')
            self._plan_action = None

    def activate(self) -> None:
        """Subscribe to the maps, goals and starts; serve plan_path (only while active)."""
        # Only the maps map_source needs: over a radio link every subscription is a copy sent.
        source = self.get_parameter('map_source').value
        if (
            source in ('auto', 'full')
            and self.get_parameter('use_intra_process_comms').value
            and has_publisher(self, 'risk_costmap/full')
        ):
            self._intra_process_map = IntraProcessSubscription(
                self, 'risk_costmap/full', self._on_intra_process_map
            )
            self.get_logger().info('risk_costmap/full: from this process, not over DDS')
        elif source in ('auto', 'full'):
            # Raw: read_risk_costmap takes the cost layer as a view of the bytes (rclpy: 0.4 ms).
            self.create_subscription(
                RiskCostMap, 'risk_costmap/full', self._on_full_map, MAP_QOS, raw=True
            )
        if source in ('auto', 'compact'):
            self.create_subscription(
                CompactRiskCostMap,
                'risk_costmap/compact',
                self._on_compact_map,
                MAP_QOS,
                raw=True,
            )
        if source in ('auto', 'grid'):
            self.create_subscription(OccupancyGrid, 'risk_costmap', self._on_grid_map, MAP_QOS)
        self.create_subscription(PoseStamped, 'goal_pose', self._on_goal, 10)
        self.create_subscription(PoseWithCovarianceStamped, 'initialpose', self._on_start, 10)
        self.create_service(GetPlan, 'plan_path', self._on_plan_request)
        self._subscribe_start()

    def _on_full_map(self, data: bytes) -> None:
        mark_message('full_callback', data)
        try:
            msg = read_risk_costmap(data)
            geometry, cost = geometry_of(msg.info), costmap_layer(msg, 'cost')
        except ValueError as exc:
            self.get_logger().error(f'ignoring malformed RiskCostMap: {exc}')
            return
        self._set_map(CostMap(msg.header, geometry, cost, 'full'))

    def deactivate(self) -> None:
        """Stop taking the in-process full map."""
        if self._intra_process_map is not None:
            self._intra_process_map.destroy()
            self._intra_process_map = None

    def _on_intra_process_map(self, costmap: CostMap) -> None:
        mark('full_callback', costmap.header.stamp.sec)
        self._set_map(costmap)

    def _on_compact_map(self, data: bytes) -> None:
        mark_message('compact_callback', data)
        try:
            msg = read_compact_risk_costmap(data)
            geometry, cost = geometry_of(msg.info), compact_costmap_cost(msg)
        except ValueError as exc:
            self.get_logger().error(f'ignoring malformed CompactRiskCostMap: {exc}')
            return
        self._set_map(CostMap(msg.header, geometry, cost, 'compact'))

    def _on_grid_map(self, msg: OccupancyGrid) -> None:
        mark('grid_callback', msg.header.stamp.sec)
        try:
            geometry, values = occupancy_grid_values(msg)
            cost = occupancy_to_cost(
                values,
                allow_unknown=self.get_parameter('allow_unknown').value,
                unknown_cost=self.get_parameter('unknown_cost').value,
            )
        except ValueError as exc:
            self.get_logger().error(f'ignoring malformed OccupancyGrid: {exc}')
            return
        self._set_map(CostMap(msg.header, geometry, cost, 'grid'))

    def _set_map(self, costmap: CostMap) -> None:
        """Plan on the newest map, unless it is unusable or a less precise copy of the current one.

        An unusable map is refused with its reason, and the last good map kept.
        """
        mark('map_read', costmap.header.stamp.sec)
        try:
            check_cost_map(costmap.cost)
        except PlanningError as exc:
            kept = 'the last good map' if self._map is not None else 'no map'
            self.get_logger().error(f'refusing the {costmap.source} map: {exc}; keeping {kept}')
            return
        current = self._map
        if (
            current is not None
            and stamp_ns(current.header.stamp) == stamp_ns(costmap.header.stamp)
            and PRECISION[costmap.source] < PRECISION[current.source]
        ):
            return
        self._map = costmap
        if self._goal is not None:
            self._publish_plan()

    def _on_start(self, msg: PoseWithCovarianceStamped) -> None:
        """Take a start pose; a non-finite or off-map one is refused, the last good one kept."""
        start = (msg.pose.pose.position.x, msg.pose.pose.position.y)
        try:
            self._check_start(start)
        except OffMapError as exc:
            self.get_logger().error(f'refusing /initialpose: {exc}; keeping the last good start')
            return
        self._start, self._start_frame = start, ''
        if self._goal is not None:
            self._publish_plan()

    def _on_goal(self, msg: PoseStamped) -> None:
        goal = (msg.pose.position.x, msg.pose.position.y)
        if not all(math.isfinite(v) for v in goal):
            self.get_logger().error(f'refusing /goal_pose: point {goal} m is not finite')
            return
        self._goal = msg
        self._publish_plan()

    def _current_start(self) -> tuple[float, float] | None:
        start = self.get_parameter_or('start', None).value
        if self._start is not None:
            return self._start
        return (float(start[0]), float(start[1])) if start is not None else None

    def _publish_plan(self) -> None:
        start = self._current_start()
        if start is None or self._goal is None:
            self.get_logger().warning('no start pose yet: set /initialpose or the start parameter')
            return
        goal = (self._goal.pose.position.x, self._goal.pose.position.y)
        planned = self._plan(start, goal, (self._start_frame, self._goal.header.frame_id), 0.0)
        if planned is not None and planned.path is not None:
            costmap = planned.costmap
            mark('planned', costmap.header.stamp.sec)
            self._path_pub.publish(path_cdr(costmap.header, costmap.geometry, planned.path))
            mark('plan_published', costmap.header.stamp.sec)

    def _on_plan_request(
        self, request: GetPlan.Request, response: GetPlan.Response
    ) -> GetPlan.Response:
        start_frame = request.start.header.frame_id
        start = (request.start.pose.position.x, request.start.pose.position.y)
        if not start_frame:
            current = self._current_start()
            if current is None:
                self.get_logger().error('plan_path: request has no start and none is set')
                return response
            start, start_frame = current, self._start_frame
        goal = (request.goal.pose.position.x, request.goal.pose.position.y)
        frames = (start_frame, request.goal.header.frame_id)
        tolerance = float(request.tolerance)
        if not (math.isfinite(tolerance) and tolerance >= 0):
            self.get_logger().error(f'plan_path: tolerance must be >= 0 m, got {tolerance}')
            return response
        planned = self._plan(start, goal, frames, tolerance)
        if planned is not None:  # an empty path with the map's header when planning failed
            costmap = planned.costmap
            cells = np.zeros((0, 2), np.int64) if planned.path is None else planned.path
            response.plan = path_msg(costmap.header, costmap.geometry, cells)
        return response

    def _subscribe_start(self) -> None:
        """The UGV's start topic of ``start_source`` (best effort or reliable publishers)."""
        source = self.get_parameter('start_source').value
        if source == 'pose':
            SensorSubscription(
                self,
                PoseStamped,
                'ugv/pose',
                lambda msg: self._on_ugv_pose(msg.header, msg.pose.position, 'ugv/pose'),
            )
        elif source == 'odometry':
            SensorSubscription(
                self,
                Odometry,
                'ugv/odom',
                lambda msg: self._on_ugv_pose(msg.header, msg.pose.pose.position, 'ugv/odom'),
            )

    def _plan(
        self,
        start: tuple[float, float],
        goal: tuple[float, float],
        frames: tuple[str, str],
        tolerance: float,
    ) -> Planned | None:
        """Plan between map-frame points on the current map; None without a map.

        ``frames``: the start's and the goal's frame ids ('' for either: the map's).

        A failure is logged with its code and counted (/diagnostics); its path is None.
        """
        costmap = self._map
        try:
            return Planned(*self._plan_on(costmap, start, goal, frames, tolerance, None))
        except PlanningError as exc:
            self._count_failure(exc)
            return None if costmap is None else Planned(costmap, None)

    def _plan_on(
        self,
        costmap: CostMap | None,
        start: tuple[float, float],
        goal: tuple[float, float],
        frames: tuple[str, str],
        tolerance: float,
        stop: StopFlag | None,
    ) -> tuple[CostMap, npt.NDArray[np.int64]]:
        """Plan on ``costmap``: it and the path's pixels; PlanningError (``failure``) if none."""
        if costmap is None:
            raise PlanningError('no map received yet', PlanFailure.NO_MAP)
        map_frame = costmap.header.frame_id
        for name, frame in zip(('start', 'goal'), frames, strict=True):
            if frame and frame != map_frame:
                msg = f"{name} frame '{frame}' is not the map's '{map_frame}'"
                raise PlanningError(msg, PlanFailure.TF_ERROR)
        geometry = costmap.geometry
        cells = []
        for name, point, failure in (
            ('start', start, PlanFailure.START_OUTSIDE_MAP),
            ('goal', goal, PlanFailure.GOAL_OUTSIDE_MAP),
        ):
            try:
                cells.append(point_to_pixel(geometry, *point))
            except OffMapError as exc:
                raise PlanningError(f'{name} {exc}', failure) from None
        mark('search_start', costmap.header.stamp.sec)
        began = time.perf_counter()
        try:
            result = plan(
                costmap.cost,
                cells[0],
                cells[1],
                connectivity=self.get_parameter('connectivity').value,
                diagonal=self.get_parameter('diagonal').value,
                tolerance=tolerance / geometry.resolution,
                time_limit=self.get_parameter('max_planning_time').value,
                stop=stop,
            )
        except NoPathError:
            within = f' within {tolerance:g} m of' if tolerance > 0 else ''
            raise NoPathError(f'no path from {start} m to{within} {goal} m') from None
        except PlanningError as exc:
            raise PlanningError(f'from {start} m to {goal} m: {exc}', exc.failure) from None
        finally:
            self._last_plan_ms = 1000 * (time.perf_counter() - began)
            mark('search_end', costmap.header.stamp.sec)
        self._last_failure = None
        self.counts.add('plans_succeeded')
        # Debug, as Nav2's planner_server: an info line per plan costs 0.6 ms through /rosout.
        self.get_logger().debug(f'planned {len(result.path)} cells, cost {result.cost:.1f}')
        return costmap, result.path

    def _count_failure(self, exc: PlanningError) -> None:
        """Count a failed plan by its code; log it (the same line once every 2 s at most)."""
        code = exc.failure.name
        self._last_failure = exc.failure
        text = f'cannot plan: {exc} ({code})'
        if (line := self.counts.problem(code, text, text, counter='plans_failed')) is not None:
            self.get_logger().error(line)

    def _check_start(self, start: tuple[float, float]) -> None:
        """Raise OffMapError unless ``start`` is on the current map (finite without one)."""
        if self._map is not None:
            point_to_pixel(self._map.geometry, *start)
        elif not all(math.isfinite(v) for v in start):
            raise OffMapError(f'point {start} m is not finite')

    def _on_ugv_pose(self, header: Header, position: Point, topic: str) -> None:
        """Take the UGV's pose as the start (no replanning: maps and goals replan).

        A pose that is not finite, off the map or in another frame than the map's is refused
        (counted, logged at a bounded rate) and the last good start kept.
        """
        start = (position.x, position.y)
        costmap, frame = self._map, header.frame_id
        try:
            if costmap is not None and frame != costmap.header.frame_id:
                raise OffMapError(f"frame '{frame}' is not the map's '{costmap.header.frame_id}'")
            self._check_start(start)
        except OffMapError as exc:
            text = f'refusing {topic}: {exc}; keeping the last good start'
            if (line := self.counts.problem(topic, str(exc), text, 'refused_starts')) is not None:
                self.get_logger().error(line)
            return
        self._start, self._start_frame = start, frame

    def _plan_goal(self, request: Any, stop: StopFlag) -> Path:
        """Plan an action goal (its start, or the current one); PlanningError if no path."""
        if request.planner_id not in ('', 'astar'):
            msg = f"no planner '{request.planner_id}': this node has one, 'astar' (or '')"
            raise PlanningError(msg, PlanFailure.INVALID_PLANNER)
        if request.use_start:
            start = (request.start.pose.position.x, request.start.pose.position.y)
            start_frame = request.start.header.frame_id
        else:
            current = self._current_start()
            if current is None:
                msg = 'use_start is false and no start is known (start_source, /initialpose)'
                raise PlanningError(msg, PlanFailure.NO_START)
            start, start_frame = current, self._start_frame
        goal = (request.goal.pose.position.x, request.goal.pose.position.y)
        frames = (start_frame, request.goal.header.frame_id)
        costmap, cells = self._plan_on(self._map, start, goal, frames, 0.0, stop)
        return path_msg(costmap.header, costmap.geometry, cells)

    def _publish_diagnostics(self) -> None:
        """Plans made and failed (by code), the last plan's time, the map's source and age.

        The level is WARN without a map, and after a failed plan or a refused start in the last
        ``diagnostics_window`` seconds.
        """
        counts = self.counts.snapshot()
        status = DiagnosticStatus(name=f'riskaware_nav: {self.get_name()}', hardware_id='ugv')
        status.message = f'{counts["plans_succeeded"]} plans, {counts["plans_failed"]} failed'
        if self.counts.last_problem:
            status.message += f'; last problem: {self.counts.last_problem}'
        costmap = self._map
        window = self.counts.recent.window = float(self.get_parameter('diagnostics_window').value)
        recent = self.counts.recent.count()
        if recent:
            status.message += f'; {recent} problems in the last {window:g} s'
        problems = costmap is None or recent
        status.level = DiagnosticStatus.WARN if problems else DiagnosticStatus.OK
        values = {key: str(value) for key, value in counts.items()}
        values['recent_problems'] = str(recent)
        values['last_plan_ms'] = f'{self._last_plan_ms:.2f}'
        values['last_failure'] = '' if self._last_failure is None else self._last_failure.name
        values['map_source'] = '' if costmap is None else costmap.source
        values['map_frame'] = '' if costmap is None else costmap.header.frame_id
        age = math.nan
        if costmap is not None:
            age = (self.get_clock().now().nanoseconds - stamp_ns(costmap.header.stamp)) / 1e9
        values['map_age_s'] = f'{age:.3f}'
        values['start_source'] = self.get_parameter('start_source').value
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(array)


def main(args: list[str] | None = None) -> int:
    """Run the planner node."""
    # Threads beside the one planning an action goal (the search is in C, without the GIL)
    # serve cancel requests, maps and services meanwhile.
    return run_node(PlannerNode, args, executor=lambda: MultiThreadedExecutor(num_threads=3))
