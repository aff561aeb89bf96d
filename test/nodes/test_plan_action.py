"""compute_path_to_pose over DDS: each error code, timeout, cancel, the start from odometry."""

from __future__ import annotations

import math
import signal
import time
from typing import Any

import numpy as np
import pytest
from action_msgs.msg import GoalStatus
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.action import ActionClient
from rclpy.qos import qos_profile_sensor_data
from riskaware_nav.action import ComputePathToPose
from riskaware_nav.msg import RiskCostMap
from test_hardening import set_parameters
from test_planner_node import GEOMETRY, full_map, header, pose, wall_map

from riskaware_nav.maps.grid import MapGeometry, cell_centre
from riskaware_nav.nodes.messages import MAP_QOS, occupancy_grid_msg
from ros_harness import NodeProcess, Probe, Processes, diagnostics_of

Result = ComputePathToPose.Result
INF = math.inf


def blocked_map() -> np.ndarray:
    """The wall map with an impassable block (rows 5-7, cols 25-27) and an enclosed corner.

    The corner cells (17-19, 27-29) are walled off by +inf at row 16 and column 26.
    """
    cost = wall_map()
    cost[5:8, 25:28] = INF
    cost[16, 26:] = INF
    cost[16:, 26] = INF
    return cost


def goal(to: PoseStamped, start: PoseStamped | None = None, planner_id: str = '') -> Any:
    msg = ComputePathToPose.Goal(goal=to, planner_id=planner_id)
    if start is not None:
        msg.start, msg.use_start = start, True
    return msg


def send(probe: Probe, client: ActionClient, request: Any, *nodes: NodeProcess) -> Any:
    """Send a goal and wait for its result (the GetResult response: status and result).

    A goal whose acceptance did not come back within 5 s is sent again (a response sent right
    after discovery can be lost, as for services; the new goal preempts the old one).
    """
    probe.spin_until(client.server_is_ready, 20, 'the compute_path_to_pose server', *nodes)
    deadline = time.monotonic() + 30
    while True:
        sent = client.send_goal_async(request)
        resend = min(time.monotonic() + 5, deadline)

        def answered(sent: Any = sent, resend: float = resend) -> bool:
            return bool(sent.done()) or time.monotonic() > resend

        probe.spin_until(answered, 40, 'the goal accepted', *nodes)
        if sent.done():
            break
        assert time.monotonic() < deadline, 'no goal was accepted within 30 s'
    handle = sent.result()
    assert handle.accepted
    done = handle.get_result_async()
    probe.spin_until(done.done, 60, 'the result', *nodes)
    return done.result()


def seconds(duration: Any) -> float:
    return float(duration.sec) + 1e-9 * float(duration.nanosec)


def test_every_error_code_a_success_and_the_failures_in_diagnostics(
    probe: Probe, processes: Processes
) -> None:
    node = processes.ros2_run(
        'planner_node', '--ros-args', '-p', 'map_source:=full', '-p', 'diagnostics_window:=2.0'
    )
    client = ActionClient(probe.node, ComputePathToPose, '/compute_path_to_pose')
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics')

    def level() -> bytes | None:
        """The level of the planner's last status, None before one."""
        statuses = [s for a in diagnostics for s in a.status if s.name.endswith(' planner_node')]
        return statuses[-1].level if statuses else None

    def code(request: Any) -> tuple[int, str]:
        response = send(probe, client, request, node)
        result = response.result
        ok = result.error_code == Result.NONE
        expected = GoalStatus.STATUS_SUCCEEDED if ok else GoalStatus.STATUS_ABORTED
        assert response.status == expected, (response.status, result.error_msg)
        assert (result.error_code == 0) == bool(result.path.poses), result.error_msg
        return result.error_code, result.error_msg

    assert code(goal(pose(2, 27)))[0] == Result.NO_START  # no start given, none known
    assert code(goal(pose(2, 27), pose(2, 2)))[0] == Result.NO_MAP
    assert code(goal(pose(2, 27), pose(2, 2), 'GridBased'))[0] == Result.INVALID_PLANNER

    full_pub = probe.node.create_publisher(RiskCostMap, '/risk_costmap/full', MAP_QOS)
    probe.wait_for_subscriber(full_pub, node)
    full_pub.publish(full_map(blocked_map()))
    probe.spin_until(
        lambda: code(goal(pose(2, 27), pose(2, 2)))[0] == Result.NONE, 20, 'the map', node
    )
    response = send(probe, client, goal(pose(2, 27), pose(2, 2)), node)
    path = response.result.path
    first = path.poses[0].pose.position
    last = path.poses[-1].pose.position
    assert (first.x, first.y) == cell_centre(GEOMETRY, 2, 2)
    assert (last.x, last.y) == cell_centre(GEOMETRY, 2, 27)
    assert path.header.frame_id == 'map' and path.header.stamp.sec == 7
    assert seconds(response.result.planning_time) > 0
    assert response.result.error_msg == ''

    off_map = pose(2, 2)
    off_map.pose.position.x = 100.0
    not_finite = pose(2, 2)
    not_finite.pose.position.y = math.nan
    failures = {
        Result.START_OUTSIDE_MAP: goal(pose(2, 27), off_map),
        Result.GOAL_OUTSIDE_MAP: goal(not_finite, pose(2, 2)),
        Result.START_OCCUPIED: goal(pose(2, 27), pose(6, 26)),
        Result.GOAL_OCCUPIED: goal(pose(6, 26), pose(2, 2)),
        Result.NO_VALID_PATH: goal(pose(18, 28), pose(2, 2)),
        Result.TF_ERROR: goal(pose(2, 27, frame='odom'), pose(2, 2)),
    }
    for expected, request in failures.items():
        got, message = code(request)
        assert got == expected, message
        assert message, expected
    assert 'outside the 30 × 20 map' in code(failures[Result.START_OUTSIDE_MAP])[1]
    assert "goal frame 'odom' is not the map's 'map'" in code(failures[Result.TF_ERROR])[1]

    # Each failing goal was sent once, but START_OUTSIDE_MAP and TF_ERROR twice, and NO_MAP
    # until the map came.
    want = {
        'plans_failed_NO_START': '1',
        'plans_failed_INVALID_PLANNER': '1',
        'plans_failed_START_OUTSIDE_MAP': '2',
        'plans_failed_GOAL_OUTSIDE_MAP': '1',
        'plans_failed_START_OCCUPIED': '1',
        'plans_failed_GOAL_OCCUPIED': '1',
        'plans_failed_NO_VALID_PATH': '1',
        'plans_failed_TF_ERROR': '2',
        'plans_failed_TIMEOUT': '0',
        'map_source': 'full',
        'map_frame': 'map',
    }

    def reported() -> dict[str, str]:
        values = diagnostics_of(diagnostics, 'planner_node')
        return {key: values.get(key, '') for key in want}

    probe.spin_until(lambda: reported() == want, 20, f'/diagnostics with {want}', node)
    values = diagnostics_of(diagnostics, 'planner_node')
    assert int(values['plans_succeeded']) >= 2 and int(values['plans_failed_NO_MAP']) >= 1
    assert int(values['plans_failed']) == sum(
        int(v) for k, v in values.items() if k.startswith('plans_failed_')
    )
    assert float(values['last_plan_ms']) > 0
    assert 'cannot plan: no map received yet (NO_MAP)' in node.output
    # WARN while a failure lies in the last diagnostics_window (2 s), then OK again
    assert code(failures[Result.NO_VALID_PATH])[0] == Result.NO_VALID_PATH
    probe.spin_until(lambda: level() == DiagnosticStatus.WARN, 20, 'a WARN status', node)
    probe.spin_until(lambda: level() == DiagnosticStatus.OK, 20, 'OK after the window', node)


def walled_off_grid(side: int) -> tuple[MapGeometry, OccupancyGrid]:
    """A side × side free OccupancyGrid whose corner (side-1, side-1) is walled off (100)."""
    geometry = MapGeometry(height=side, width=side, resolution=0.5, origin_x=0.0, origin_y=0.0)
    values = np.zeros((side, side), np.int8)
    values[side - 3, side - 3 :] = 100
    values[side - 3 :, side - 3] = 100
    return geometry, occupancy_grid_msg(header(), geometry, values)


def goal_between(geometry: MapGeometry, start: tuple[int, int], to: tuple[int, int]) -> Any:
    """A goal from cell ``start`` to cell ``to`` (row, col) of ``geometry``."""
    poses = PoseStamped(), PoseStamped()
    for msg, (row, col) in zip(poses, (start, to), strict=True):
        msg.header.frame_id = 'map'
        msg.pose.position.x, msg.pose.position.y = cell_centre(geometry, row, col)
    return goal(poses[1], poses[0])


def test_a_long_search_times_out_a_cancelled_one_stops_and_sigint_stops_it(
    probe: Probe, processes: Processes
) -> None:
    # 2000 × 2000 cells searched whole before NO_VALID_PATH: about a second here.
    side = 2000
    node = processes.ros2_run(
        'planner_node', '--ros-args', '-p', 'map_source:=grid', '-p', 'max_planning_time:=0.05'
    )
    client = ActionClient(probe.node, ComputePathToPose, '/compute_path_to_pose')
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
    grid_pub = probe.node.create_publisher(OccupancyGrid, '/risk_costmap', MAP_QOS)
    geometry, grid = walled_off_grid(side)
    probe.wait_for_subscriber(grid_pub, node)
    grid_pub.publish(grid)
    request = goal_between(geometry, (0, 0), (side - 1, side - 1))
    results: list[Any] = []

    def planned_on_the_grid() -> bool:
        results.append(send(probe, client, request, node).result)
        return bool(results[-1].error_code != Result.NO_MAP)

    probe.spin_until(planned_on_the_grid, 30, 'the grid', node)
    timed_out = results[-1]
    assert timed_out.error_code == Result.TIMEOUT, timed_out.error_msg
    assert seconds(timed_out.planning_time) >= 0.05

    assert set_parameters(probe, node, 'planner_node', max_planning_time=600.0)[0].successful
    sent = client.send_goal_async(request)
    probe.spin_until(sent.done, 20, 'the goal accepted', node)
    handle = sent.result()
    cancelling = handle.cancel_goal_async()
    probe.spin_until(cancelling.done, 20, 'the cancel answered', node)
    assert len(cancelling.result().goals_canceling) == 1
    done = handle.get_result_async()
    probe.spin_until(done.done, 60, 'the result of the cancelled goal', node)
    assert done.result().status == GoalStatus.STATUS_CANCELED
    assert done.result().result.error_code == Result.CANCELLED
    assert not done.result().result.path.poses

    def counted(key: str) -> str:
        return diagnostics_of(diagnostics, 'planner_node').get(key, '')

    probe.spin_until(
        lambda: (counted('plans_failed_TIMEOUT'), counted('last_failure')) == ('1', 'CANCELLED'),
        20,
        'the timeout and the cancel in /diagnostics',
        node,
    )
    # the search itself was stopped (by the goal's stop flag), not run to its end
    assert counted('plans_failed_NO_VALID_PATH') == '0'

    # a newer goal preempts the one being planned
    sent = client.send_goal_async(request)
    probe.spin_until(sent.done, 20, 'the goal to preempt accepted', node)
    older = sent.result().get_result_async()
    newer = send(probe, client, goal_between(geometry, (0, 0), (0, 5)), node)
    assert newer.status == GoalStatus.STATUS_SUCCEEDED and len(newer.result.path.poses) == 6
    probe.spin_until(older.done, 60, 'the result of the preempted goal', node)
    assert older.result().status == GoalStatus.STATUS_ABORTED
    assert older.result().result.error_code == Result.CANCELLED

    # SIGINT while a goal plans: the search is stopped and the node exits cleanly
    sent = client.send_goal_async(request)
    probe.spin_until(sent.done, 20, 'the last goal accepted', node)
    assert node.stop(signal.SIGINT, timeout=30) == 0
    assert 'Traceback' not in node.output


@pytest.mark.parametrize(
    ('source', 'topic', 'kind'),
    [('odometry', 'ugv/odom', Odometry), ('pose', 'ugv/pose', PoseStamped)],
)
def test_the_start_comes_from_a_best_effort_ugv_pose_and_bad_poses_are_refused(
    probe: Probe, processes: Processes, source: str, topic: str, kind: type
) -> None:
    node = processes.ros2_run(
        'planner_node', '--ros-args', '-p', 'map_source:=full', '-p', f'start_source:={source}'
    )
    odometry = probe.node.create_publisher(kind, f'/{topic}', qos_profile_sensor_data)
    full_pub = probe.node.create_publisher(RiskCostMap, '/risk_costmap/full', MAP_QOS)
    client = ActionClient(probe.node, ComputePathToPose, '/compute_path_to_pose')
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
    probe.wait_for_subscriber(full_pub, node)
    full_pub.publish(full_map(wall_map()))
    probe.wait_for_subscriber(odometry, node)

    def odom(row: int, col: int, frame: str = 'map') -> Any:
        msg = kind()
        msg.header.frame_id = frame
        if kind is Odometry:
            msg.pose.pose = pose(row, col).pose
        else:
            msg.pose = pose(row, col).pose
        return msg

    def position(msg: Any) -> Any:
        return msg.pose.pose.position if kind is Odometry else msg.pose.position

    def plan_from_current_start() -> Any:
        return send(probe, client, goal(pose(2, 27)), node).result

    def first_cell() -> tuple[float, float] | None:
        result = plan_from_current_start()
        if result.error_code != Result.NONE:
            return None
        p = result.path.poses[0].pose.position
        return (p.x, p.y)

    def published_and_taken() -> bool:
        odometry.publish(odom(3, 4))  # best effort: the first ones may go before discovery
        return first_cell() == cell_centre(GEOMETRY, 3, 4)

    probe.spin_until(published_and_taken, 30, 'a plan from the odometry start', node)
    nan = odom(5, 5)
    position(nan).x = math.nan
    far = odom(5, 5)
    position(far).x = 100.0
    refusals = {
        f'refusing {topic}: point (nan,': nan,
        f"refusing {topic}: frame 'odom' is not the map's 'map'": odom(5, 5, frame='odom'),
        f'refusing {topic}: point (100.000': far,
    }
    for line, msg in refusals.items():

        def published_and_refused(line: str = line, msg: Any = msg) -> bool:
            odometry.publish(msg)
            return line in node.output

        probe.spin_until(published_and_refused, 20, line, node)
    assert first_cell() == cell_centre(GEOMETRY, 3, 4), 'the last good start was not kept'
    assert 'keeping the last good start' in node.output
    probe.spin_until(
        lambda: int(diagnostics_of(diagnostics, 'planner_node').get('refused_starts', 0)) >= 3,
        20,
        'the refused starts counted',
        node,
    )
    assert diagnostics_of(diagnostics, 'planner_node')['start_source'] == source
