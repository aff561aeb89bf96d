# mypy: disable-error-code="no-untyped-call"
# (rclpy leaves Node.get_logger, Node.destroy_node, QoSProfile and Timer.reset unannotated.)
"""planner_node: A* on the latest risk-aware cost map → nav_msgs/Path, and /plan_path."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Path
from nav_msgs.srv import GetPlan
from std_msgs.msg import Header

from riskaware_nav.maps.grid import MapGeometry, OffMapError, occupancy_to_cost, point_to_pixel
from riskaware_nav.msg import (  # type: ignore[attr-defined]  # generated, no __all__
    CompactRiskCostMap,
    RiskCostMap,
)
from riskaware_nav.nodes._main import run_node
from riskaware_nav.nodes.cdr import path_cdr, read_compact_risk_costmap, read_risk_costmap
from riskaware_nav.nodes.lifecycle import ManagedNode
from riskaware_nav.nodes.messages import (
    MAP_QOS,
    compact_costmap_cost,
    costmap_layer,
    geometry_of,
    occupancy_grid_values,
    path_msg,
    stamp_ns,
)
from riskaware_nav.nodes.tables import PLANNER_PARAMETERS
from riskaware_nav.planning.planner import NoPathError, PlanningError, check_cost_map, plan

#: In ``auto``, a map of the current map's frame (same stamp) replaces it only if it is at
#: least as precise: the full map's C, then the compact map's, then the OccupancyGrid's.
PRECISION = {'grid': 0, 'compact': 1, 'full': 2}


class CostMap(NamedTuple):
    """The map the planner plans on."""

    header: Header
    geometry: MapGeometry
    cost: npt.NDArray[np.floating]
    source: str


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

    def configure(self) -> None:
        """Make the path publisher."""
        self._path_pub = self.create_lifecycle_publisher(Path, 'plan', 1)

    def release(self) -> None:
        """Forget the map, the start and the goal."""
        self._map = self._start = self._goal = None

    def activate(self) -> None:
        """Subscribe to the maps, goals and starts; serve plan_path (only while active)."""
        # Only the maps map_source needs: over a radio link every subscription is a copy sent.
        source = self.get_parameter('map_source').value
        if source in ('auto', 'full'):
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

    def _on_full_map(self, data: bytes) -> None:
        try:
            msg = read_risk_costmap(data)
            geometry, cost = geometry_of(msg.info), costmap_layer(msg, 'cost')
        except ValueError as exc:
            self.get_logger().error(f'ignoring malformed RiskCostMap: {exc}')
            return
        self._set_map(CostMap(msg.header, geometry, cost, 'full'))

    def _on_compact_map(self, data: bytes) -> None:
        try:
            msg = read_compact_risk_costmap(data)
            geometry, cost = geometry_of(msg.info), compact_costmap_cost(msg)
        except ValueError as exc:
            self.get_logger().error(f'ignoring malformed CompactRiskCostMap: {exc}')
            return
        self._set_map(CostMap(msg.header, geometry, cost, 'compact'))

    def _on_grid_map(self, msg: OccupancyGrid) -> None:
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
            if self._map is not None:
                point_to_pixel(self._map.geometry, *start)
            elif not all(math.isfinite(v) for v in start):
                raise OffMapError(f'point {start} m is not finite')
        except OffMapError as exc:
            self.get_logger().error(f'refusing /initialpose: {exc}; keeping the last good start')
            return
        self._start = start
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
        planned = self._plan(start, goal, self._goal.header.frame_id, 0.0)
        if planned is not None and planned.path is not None:
            costmap = planned.costmap
            self._path_pub.publish(path_cdr(costmap.header, costmap.geometry, planned.path))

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
            start, start_frame = current, ''
        goal = (request.goal.pose.position.x, request.goal.pose.position.y)
        frames = {start_frame, request.goal.header.frame_id} - {''}
        frame = frames.pop() if len(frames) == 1 else ('?' if frames else '')
        tolerance = float(request.tolerance)
        if not (math.isfinite(tolerance) and tolerance >= 0):
            self.get_logger().error(f'plan_path: tolerance must be >= 0 m, got {tolerance}')
            return response
        planned = self._plan(start, goal, frame, tolerance)
        if planned is not None:  # an empty path with the map's header when planning failed
            costmap = planned.costmap
            cells = np.zeros((0, 2), np.int64) if planned.path is None else planned.path
            response.plan = path_msg(costmap.header, costmap.geometry, cells)
        return response

    def _plan(
        self, start: tuple[float, float], goal: tuple[float, float], frame: str, tolerance: float
    ) -> Planned | None:
        """Plan between map-frame points on the current map; None without a map (logged)."""
        costmap = self._map
        log = self.get_logger()
        if costmap is None:
            log.error('cannot plan: no map received yet')
            return None
        if frame and frame != costmap.header.frame_id:
            map_frame = costmap.header.frame_id
            log.error(f"cannot plan: pose frame '{frame}' is not the map's '{map_frame}'")
            return Planned(costmap, None)
        geometry = costmap.geometry
        try:
            start_px = point_to_pixel(geometry, *start)
            goal_px = point_to_pixel(geometry, *goal)
            result = plan(
                costmap.cost,
                start_px,
                goal_px,
                connectivity=self.get_parameter('connectivity').value,
                diagonal=self.get_parameter('diagonal').value,
                tolerance=tolerance / geometry.resolution,
            )
        except NoPathError:
            within = f' within {tolerance:g} m of' if tolerance > 0 else ''
            log.error(f'cannot plan: no path from {start} m to{within} {goal} m')
            return Planned(costmap, None)
        except ValueError as exc:
            log.error(f'cannot plan from {start} m to {goal} m: {exc}')
            return Planned(costmap, None)
        # Debug, as Nav2's planner_server: an info line per plan costs 0.6 ms through /rosout.
        log.debug(f'planned {len(result.path)} cells, cost {result.cost:.1f}')
        return Planned(costmap, result.path)


def main(args: list[str] | None = None) -> int:
    """Run the planner node."""
    return run_node(PlannerNode, args)
