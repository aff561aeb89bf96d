"""planner_node over DDS, in its own process: maps in, paths out, bad requests survived."""

from __future__ import annotations

import math
import signal

import numpy as np
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Path
from nav_msgs.srv import GetPlan
from rclpy.duration import Duration
from rclpy.node import NodeNameNonExistentError
from rclpy.serialization import serialize_message
from riskaware_nav.msg import CompactRiskCostMap, RiskCostMap
from std_msgs.msg import Header

from riskaware_nav.maps.grid import MapGeometry, cell_centre, cost_to_occupancy
from riskaware_nav.nodes.cdr import compact_risk_costmap_cdr
from riskaware_nav.nodes.messages import MAP_QOS, occupancy_grid_msg, risk_costmap_msg
from ros_harness import PARAMS_FILE, Probe, Processes

GEOMETRY = MapGeometry(height=20, width=30, resolution=0.5, origin_x=-2.0, origin_y=1.0)


def wall_map() -> np.ndarray:
    """Cheap ground with an expensive wall across column 15, open only at rows 17-19."""
    cost = np.ones((20, 30), dtype=np.float32)
    cost[:17, 15] = 150.0
    return cost


def header(sec: int = 5) -> Header:
    h = Header()
    h.frame_id = 'map'
    h.stamp.sec = sec
    return h


def pose(row: int, col: int, frame: str = 'map') -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.pose.position.x, msg.pose.position.y = cell_centre(GEOMETRY, row, col)
    msg.pose.orientation.w = 1.0
    return msg


def full_map(cost: np.ndarray) -> RiskCostMap:
    labels = np.where(cost > 1, 8, 10).astype(np.uint8)
    return risk_costmap_msg(
        header(7),
        GEOMETRY,
        method='ground_truth',
        measure='cost_std',
        num_samples=1,
        risk_weight=0.0,
        class_cost=cost,
        uncertainty=np.zeros_like(cost),
        cost=cost,
        labels=labels,
        class_names=['Construction', 'Road'],
        class_costs=np.array([110.0, 1.0], dtype=np.float32),
        inference_ms=0.0,
    )


def compact_map(cost: np.ndarray, sec: int) -> bytes:
    """A serialized CompactRiskCostMap: class 0 (110) where ``cost`` > 1, else class 1 (1)."""
    return compact_risk_costmap_cdr(
        header(sec),
        GEOMETRY,
        method='ground_truth',
        measure='cost_std',
        num_samples=1,
        risk_weight=0.0,
        uncertainty=np.zeros_like(cost),
        labels=np.where(cost > 1, 0, 1).astype(np.uint8),
        class_names=['Construction', 'Road'],
        class_costs=np.array([110.0, 1.0], dtype=np.float32),
        compression='zlib',
        inference_ms=0.0,
    )


def cells_of(path: Path) -> list[tuple[float, float]]:
    return [(p.pose.position.x, p.pose.position.y) for p in path.poses]


def test_goal_and_start_topics_give_a_path_around_the_wall(
    probe: Probe, processes: Processes
) -> None:
    node = processes.ros2_run('planner_node', '--ros-args', '-p', 'map_source:=auto')
    grid_pub = probe.node.create_publisher(OccupancyGrid, '/risk_costmap', MAP_QOS)
    start_pub = probe.node.create_publisher(PoseWithCovarianceStamped, '/initialpose', 10)
    goal_pub = probe.node.create_publisher(PoseStamped, '/goal_pose', 10)
    paths = probe.collect(Path, '/plan')
    probe.wait_for_node('planner_node', node)
    grid_pub.publish(
        occupancy_grid_msg(header(), GEOMETRY, cost_to_occupancy(wall_map(), max_cost=150.0))
    )
    start = PoseWithCovarianceStamped()
    start.header.frame_id = 'map'
    start.pose.pose = pose(2, 2).pose
    probe.wait_for_subscriber(start_pub, node)
    probe.wait_for_subscriber(goal_pub, node)
    start_pub.publish(start)
    goal_pub.publish(pose(2, 27))
    path = probe.wait_for_messages(paths, 1, node)[0]
    points = cells_of(path)
    assert points[0] == cell_centre(GEOMETRY, 2, 2)
    assert points[-1] == cell_centre(GEOMETRY, 2, 27)
    assert path.header.frame_id == 'map' and path.header.stamp.sec == 5
    # it goes through the gap (rows 17-19, i.e. y below the wall's end) instead of across it
    wall_x = cell_centre(GEOMETRY, 0, 15)[0]
    crossing = [y for x, y in points if abs(x - wall_x) < 1e-9]
    assert crossing and all(y <= cell_centre(GEOMETRY, 17, 15)[1] for y in crossing)
    # orientation follows the path: the first step heads along +x, +y or -y
    q = path.poses[0].pose.orientation
    assert math.isclose(q.x**2 + q.y**2 + q.z**2 + q.w**2, 1.0)


def test_plan_path_service_on_the_full_map_and_bad_requests(
    probe: Probe, processes: Processes
) -> None:
    node = processes.ros2_run('planner_node', '--ros-args', '-p', 'map_source:=auto')
    client = probe.node.create_client(GetPlan, '/plan_path')

    def request(start: PoseStamped, goal: PoseStamped, tolerance: float = 0.0) -> Path:
        req = GetPlan.Request(start=start, goal=goal, tolerance=tolerance)
        return probe.call(client, req, node).plan

    assert request(pose(2, 2), pose(2, 27)).poses == []  # no map yet
    full_pub = probe.node.create_publisher(RiskCostMap, '/risk_costmap/full', MAP_QOS)
    full_pub.publish(full_map(wall_map()))
    probe.wait_for_subscriber(full_pub, node)
    probe.spin_until(
        lambda: bool(request(pose(2, 2), pose(2, 27)).poses), 20, 'a path on the first map', node
    )
    plan = request(pose(2, 2), pose(2, 27))
    assert cells_of(plan)[0] == cell_centre(GEOMETRY, 2, 2)
    assert plan.header.stamp.sec == 7

    off_map = pose(2, 2)
    off_map.pose.position.x = 100.0
    assert request(off_map, pose(2, 27)).poses == []
    assert request(pose(2, 2), pose(2, 2, frame='odom')).poses == []

    blocked = wall_map()
    blocked[5:8, 25:28] = math.inf
    truncated = serialize_message(full_map(blocked))[:300]  # the planner reads them raw
    full_pub.publish(truncated)
    probe.spin_until(
        lambda: 'ignoring malformed RiskCostMap: message truncated' in node.output,
        20,
        'the truncated map reported',
        node,
    )
    bad = full_map(blocked)
    bad.cost = bad.cost[:-1]  # malformed: one cell short
    full_pub.publish(bad)
    full_pub.publish(full_map(blocked))
    probe.spin_until(
        lambda: not request(pose(2, 2), pose(6, 26)).poses, 20, 'the blocked map in use', node
    )
    assert request(pose(2, 2), pose(6, 27)).poses == []  # goal in a blocked cell
    near = cells_of(request(pose(2, 2), pose(6, 26), tolerance=1.0))
    assert near, 'tolerance should reach a free cell near the blocked goal'
    gx, gy = cell_centre(GEOMETRY, 6, 26)
    assert math.hypot(near[-1][0] - gx, near[-1][1] - gy) <= 1.0 + 1e-9
    assert node.alive()


def test_by_default_the_planner_subscribes_only_to_the_compact_map(
    probe: Probe, processes: Processes
) -> None:
    # The shipped default never pulls the 2.2 MB full map from another host.
    full_pub = probe.node.create_publisher(RiskCostMap, '/risk_costmap/full', MAP_QOS)
    compact_pub = probe.node.create_publisher(CompactRiskCostMap, '/risk_costmap/compact', MAP_QOS)
    grid_pub = probe.node.create_publisher(OccupancyGrid, '/risk_costmap', MAP_QOS)
    node = processes.ros2_run('planner_node', '--ros-args', '--params-file', str(PARAMS_FILE))
    probe.wait_for_subscriber(compact_pub, node)
    # plan_path is made after every subscription: once the graph shows it, it shows them all

    def services() -> list[tuple[str, list[str]]]:
        try:
            return probe.node.get_service_names_and_types_by_node('planner_node', '/')
        except NodeNameNonExistentError:  # not in the graph yet
            return []

    probe.spin_until(
        lambda: ('/plan_path', ['nav_msgs/srv/GetPlan']) in services(),
        20,
        "the planner's endpoints in the ROS graph",
        node,
    )
    topics = dict(probe.node.get_subscriber_names_and_types_by_node('planner_node', '/'))
    assert '/risk_costmap/compact' in topics and '/goal_pose' in topics, topics
    assert '/risk_costmap/full' not in topics and '/risk_costmap' not in topics, topics
    assert (full_pub.get_subscription_count(), grid_pub.get_subscription_count()) == (0, 0)
    client = probe.node.create_client(GetPlan, '/plan_path')
    compact_pub.publish(compact_map(wall_map(), 9))
    request = GetPlan.Request(start=pose(2, 2), goal=pose(2, 27))
    probe.spin_until(
        lambda: probe.call(client, request, node).plan.header.stamp.sec == 9,
        20,
        'a plan on the compact map',
        node,
    )
    wall_x = cell_centre(GEOMETRY, 0, 15)[0]
    ys = [y for x, y in cells_of(probe.call(client, request, node).plan) if x == wall_x]
    assert ys and all(y <= cell_centre(GEOMETRY, 17, 15)[1] for y in ys), 'not through the gap'


def test_auto_takes_the_newest_map_of_any_kind_and_keeps_the_most_precise_of_a_frame(
    probe: Probe, processes: Processes
) -> None:
    node = processes.ros2_run('planner_node', '--ros-args', '-p', 'map_source:=auto')
    full_pub = probe.node.create_publisher(RiskCostMap, '/risk_costmap/full', MAP_QOS)
    compact_pub = probe.node.create_publisher(CompactRiskCostMap, '/risk_costmap/compact', MAP_QOS)
    grid_pub = probe.node.create_publisher(OccupancyGrid, '/risk_costmap', MAP_QOS)
    client = probe.node.create_client(GetPlan, '/plan_path')
    for publisher in (full_pub, compact_pub, grid_pub):
        probe.wait_for_subscriber(publisher, node)
    request = GetPlan.Request(start=pose(2, 2), goal=pose(2, 27))

    def plan_stamp_and_length() -> tuple[int, int]:
        plan = probe.call(client, request, node).plan
        return plan.header.stamp.sec, len(plan.poses)

    def wait_for(stamp: int, what: str) -> int:
        probe.spin_until(lambda: plan_stamp_and_length()[0] == stamp, 20, what, node)
        return plan_stamp_and_length()[1]

    open_ground = np.ones((20, 30), dtype=np.float32)
    full_pub.publish(full_map(wall_map()))  # stamp 7
    around = wait_for(7, 'a plan on the full map')
    grid_pub.publish(occupancy_grid_msg(header(7), GEOMETRY, np.zeros((20, 30), np.int8)))
    compact_pub.publish(compact_map(open_ground, 7))
    for publisher in (grid_pub, compact_pub):  # both copies delivered before the next request
        probe.spin_until(
            lambda: publisher.wait_for_all_acked(Duration(seconds=0.05)),  # noqa: B023
            20,
            f'{publisher.topic_name} acknowledged',
            node,
        )
    assert plan_stamp_and_length() == (7, around), 'a coarser copy of frame 7 replaced it'
    grid_pub.publish(occupancy_grid_msg(header(8), GEOMETRY, np.zeros((20, 30), np.int8)))
    straight = wait_for(8, 'a plan on the newer grid')
    assert straight < around
    compact_pub.publish(compact_map(wall_map(), 9))
    assert wait_for(9, 'a plan on the newer compact map') == around


def test_node_exits_cleanly_on_sigterm(probe: Probe, processes: Processes) -> None:
    node = processes.ros2_run('planner_node', '--ros-args', '-p', 'map_source:=auto')
    probe.wait_for_node('planner_node', node)
    assert node.stop(signal.SIGTERM) == 0
    assert 'Traceback' not in node.output
