"""``riskaware-nav graph``: all three nodes in one process."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from lifecycle_msgs.msg import Transition
from nav_msgs.msg import Path as PathMsg
from riskaware_nav.msg import RiskCostMap
from sensor_msgs.msg import Image
from std_msgs.msg import Header
from test_lifecycle import Managed
from test_segmentation_node import scene

from riskaware_nav.nodes.messages import MAP_QOS, image_msg, image_qos
from ros_harness import NodeProcess, Probe, Processes, diagnostics_of

START, GOAL = (1.0, 1.0), (28.0, 20.0)  # metres, on a 48×64 map at 0.5 m per cell


def start_graph(
    processes: Processes, segmentation_params: Path, tmp_path: Path, **planner: object
) -> NodeProcess:
    """``riskaware-nav graph`` with the tiny weights and a planner starting at START."""
    params = yaml.safe_load(segmentation_params.read_text())
    params['planner_node'] = {'ros__parameters': {'start': list(START), **planner}}
    params_file = tmp_path / 'graph.yaml'
    params_file.write_text(yaml.safe_dump(params))
    cli = shutil.which('riskaware-nav')
    assert cli is not None
    return processes.python(Path(cli), 'graph', '--params-file', str(params_file))


def plan_one_frame(probe: Probe, graph: NodeProcess) -> PathMsg:
    """The /plan to GOAL made from one image (stamp 42) sent to the graph."""
    probe.wait_for_node('segmentation_node', graph, timeout=60)
    probe.wait_for_node('planner_node', graph)
    plans = probe.collect(PathMsg, '/plan')
    goals = probe.node.create_publisher(PoseStamped, '/goal_pose', 10)
    images = probe.node.create_publisher(Image, '/uav/camera/image_raw', image_qos('reliable'))
    probe.wait_for_subscriber(goals, graph)
    probe.wait_for_subscriber(images, graph)
    goal = PoseStamped()
    goal.header.frame_id = 'map'
    goal.pose.position.x, goal.pose.position.y = GOAL
    goals.publish(goal)
    probe.spin_until(  # the goal first (planned on no map yet): the map then brings the plan
        lambda: 'cannot plan: no map received yet' in graph.output, 20, 'the goal taken', graph
    )
    header = Header(frame_id='camera')
    header.stamp.sec = 42
    images.publish(image_msg(header, scene(), 'rgb8'))
    probe.spin_until(lambda: any(p.header.stamp.sec == 42 for p in plans), 60, '/plan', graph)
    return next(p for p in plans if p.header.stamp.sec == 42)


def test_graph_command_turns_an_image_into_a_path_in_one_process(
    probe: Probe, processes: Processes, segmentation_params: Path, tmp_path: Path
) -> None:
    graph = start_graph(processes, segmentation_params, tmp_path)
    path = plan_one_frame(probe, graph)
    assert path.header.frame_id == 'map'
    first, last = path.poses[0].pose.position, path.poses[-1].pose.position
    assert abs(first.x - START[0]) <= 0.5 and abs(first.y - START[1]) <= 0.5
    assert abs(last.x - GOAL[0]) <= 0.5 and abs(last.y - GOAL[1]) <= 0.5
    assert graph.alive()


@pytest.mark.parametrize('intra_process', [True, False])
def test_the_planner_takes_the_full_map_in_the_process_not_over_dds(
    probe: Probe,
    processes: Processes,
    segmentation_params: Path,
    tmp_path: Path,
    intra_process: bool,
) -> None:
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
    graph = start_graph(
        processes,
        segmentation_params,
        tmp_path,
        map_source='full',
        use_intra_process_comms=intra_process,
    )
    path = plan_one_frame(probe, graph)
    assert len(path.poses) > 1
    told = 'risk_costmap/full: from this process, not over DDS' in graph.output
    assert told == intra_process, graph.output

    def full_bytes() -> int:
        return int(diagnostics_of(diagnostics, 'segmentation_node').get('bytes_full', -1))

    probe.spin_until(lambda: full_bytes() >= 0, 10, "segmentation_node's /diagnostics", graph)
    # In the process the planner's map was never serialized: nobody subscribed over DDS.
    probe.spin_until(lambda: (full_bytes() == 0) == intra_process, 10, 'bytes_full', graph)
    # A subscriber in another process still gets it over DDS (the kept map, once subscribed).
    maps = probe.collect(RiskCostMap, '/risk_costmap/full', MAP_QOS)
    probe.spin_until(lambda: any(m.header.stamp.sec == 42 for m in maps), 20, 'the map', graph)
    assert graph.alive()


def test_a_deactivated_planner_takes_no_map_in_the_process_and_again_once_active(
    probe: Probe, processes: Processes, segmentation_params: Path, tmp_path: Path
) -> None:
    graph = start_graph(processes, segmentation_params, tmp_path, map_source='full')
    assert plan_one_frame(probe, graph).header.stamp.sec == 42
    planner = Managed(probe, graph, 'planner_node')
    planner.go(Transition.TRANSITION_DEACTIVATE, 'inactive')
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
    images = probe.node.create_publisher(Image, '/uav/camera/image_raw', image_qos('reliable'))
    probe.wait_for_subscriber(images, graph)

    def send(sec: int) -> None:
        header = Header(frame_id='camera')
        header.stamp.sec = sec
        images.publish(image_msg(header, scene(), 'rgb8'))

    def processed() -> int:
        return int(diagnostics_of(diagnostics, 'segmentation_node').get('processed', 0))

    send(43)
    probe.spin_until(lambda: processed() >= 2, 30, 'frame 43 segmented', graph)
    planner.go(Transition.TRANSITION_ACTIVATE, 'active')
    # A new goal plans on the planner's map: frame 42's, as frame 43 came while inactive.
    plans = probe.collect(PathMsg, '/plan')
    goals = probe.node.create_publisher(PoseStamped, '/goal_pose', 10)
    probe.wait_for_subscriber(goals, graph)
    goal = PoseStamped()
    goal.header.frame_id = 'map'
    goal.pose.position.x, goal.pose.position.y = GOAL
    goals.publish(goal)
    probe.spin_until(lambda: bool(plans), 20, 'a plan for the new goal', graph)
    assert plans[0].header.stamp.sec == 42
    send(44)  # and the map of the next frame again, in the process
    probe.spin_until(lambda: any(p.header.stamp.sec == 44 for p in plans), 30, 'plan 44', graph)
    assert 'risk_costmap/full: from this process' in graph.output
