"""Chaos: a node of the running segmentation → planner graph is SIGKILLed and restarted."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest
import yaml
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path as PathMsg
from riskaware_nav.msg import RiskCostMap
from sensor_msgs.msg import Image
from std_msgs.msg import Header
from test_graph import GOAL, START
from test_segmentation_node import scene

from riskaware_nav.nodes.messages import MAP_QOS, image_msg, image_qos
from ros_harness import NodeProcess, Probe, Processes

NS = '/chaos'
FRAME_PERIOD_S = 0.5
"""The camera's frame period while the test waits for maps and plans."""


class Camera:
    """The probe's camera and goal, and the maps and plans it receives."""

    def __init__(self, probe: Probe) -> None:
        self.probe = probe
        self.images = probe.node.create_publisher(
            Image, f'{NS}/uav/camera/image_raw', image_qos('reliable')
        )
        self.goals = probe.node.create_publisher(PoseStamped, f'{NS}/goal_pose', 10)
        self.maps = probe.collect(RiskCostMap, f'{NS}/risk_costmap/full', MAP_QOS)
        self.plans = probe.collect(PathMsg, f'{NS}/plan')
        self.stamp = 0
        self._sent = 0.0

    def send_goal(self) -> None:
        """Publish the goal (a restarted planner has none)."""
        goal = PoseStamped()
        goal.header.frame_id = 'map'
        goal.pose.position.x, goal.pose.position.y = GOAL
        self.goals.publish(goal)

    def _frame(self, goal: bool) -> None:
        """Publish the next frame (and the goal) once a frame period has passed."""
        if time.monotonic() - self._sent >= FRAME_PERIOD_S:
            if goal:
                self.send_goal()
            self.stamp += 1
            header = Header(frame_id='camera')
            header.stamp.sec = self.stamp
            self.images.publish(image_msg(header, scene(), 'rgb8'))
            self._sent = time.monotonic()

    def wait_for_map_and_plan(self, after: int, *nodes: NodeProcess, goal: bool = False) -> None:
        """Send frames (and the goal) until a frame newer than ``after`` gives a map and a plan."""

        def planned() -> bool:
            self._frame(goal)
            mapped = {m.header.stamp.sec for m in self.maps if m.header.stamp.sec > after}
            return any(p.header.stamp.sec in mapped and p.poses for p in self.plans)

        self.probe.spin_until(planned, 120, f'a map and a plan of a frame after {after}', *nodes)


def arguments(name: str, params: Path) -> list[str]:
    """The ROS arguments of one node of the graph, in the test's namespace."""
    args = ['--ros-args', '-r', f'__ns:={NS}']
    if name == 'segmentation_node':
        return [*args, '--params-file', str(params)]
    return [*args, '-p', f'start:={list(START)}']


@pytest.mark.parametrize('victim', ['segmentation_node', 'planner_node'])
def test_the_graph_recovers_when_a_node_is_killed_and_restarted(
    probe: Probe, processes: Processes, segmentation_params: Path, tmp_path: Path, victim: str
) -> None:
    params = tmp_path / 'chaos.yaml'  # keyed by the namespaced node name
    (node_params,) = yaml.safe_load(segmentation_params.read_text()).values()
    params.write_text(yaml.safe_dump({f'{NS}/segmentation_node': node_params}))
    survivor = 'planner_node' if victim == 'segmentation_node' else 'segmentation_node'
    alive = processes.ros2_run(survivor, *arguments(survivor, params))
    killed = NodeProcess.ros2_run(victim, *arguments(victim, params))  # exits -9, not cleanly
    camera = Camera(probe)
    try:
        probe.wait_for_subscriber(camera.images, alive, killed, timeout=60)
        probe.wait_for_subscriber(camera.goals, alive, killed)
        camera.wait_for_map_and_plan(0, alive, killed, goal=True)
        killed.process.send_signal(signal.SIGKILL)
        assert killed.process.wait(timeout=10) == -signal.SIGKILL
    finally:
        killed.stop()
    before = camera.stamp
    restarted = processes.ros2_run(victim, *arguments(victim, params))
    # A restarted planner needs the goal again; its map comes from the transient-local topic.
    camera.wait_for_map_and_plan(before, alive, restarted, goal=victim == 'planner_node')
    assert alive.alive() and restarted.alive()
