"""``riskaware-nav graph``: all three nodes in one process."""

from __future__ import annotations

import shutil
from pathlib import Path

import yaml
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path as PathMsg
from sensor_msgs.msg import Image
from std_msgs.msg import Header
from test_segmentation_node import scene

from riskaware_nav.nodes.messages import image_msg, image_qos
from ros_harness import Probe, Processes

START, GOAL = (1.0, 1.0), (28.0, 20.0)  # metres, on a 48×64 map at 0.5 m per cell


def test_graph_command_turns_an_image_into_a_path_in_one_process(
    probe: Probe, processes: Processes, segmentation_params: Path, tmp_path: Path
) -> None:
    params = yaml.safe_load(segmentation_params.read_text())
    params['planner_node'] = {'ros__parameters': {'start': list(START)}}
    params_file = tmp_path / 'graph.yaml'
    params_file.write_text(yaml.safe_dump(params))
    cli = shutil.which('riskaware-nav')
    assert cli is not None
    graph = processes.python(Path(cli), 'graph', '--params-file', str(params_file))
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
    path = next(p for p in plans if p.header.stamp.sec == 42)
    assert path.header.frame_id == 'map'
    first, last = path.poses[0].pose.position, path.poses[-1].pose.position
    assert abs(first.x - START[0]) <= 0.5 and abs(first.y - START[1]) <= 0.5
    assert abs(last.x - GOAL[0]) <= 0.5 and abs(last.y - GOAL[1]) <= 0.5
    assert graph.alive()
