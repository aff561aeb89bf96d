"""Issue 23, round 2: lying image headers, zlib bombs, start-up signals and callback bugs."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
import yaml
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path as PathMsg
from rclpy.serialization import deserialize_message
from riskaware_nav.msg import CompactRiskCostMap
from sensor_msgs.msg import CompressedImage
from std_msgs.msg import Header
from test_segmentation_node import Graph, image_msg, scene, start

from conftest import TINY_INPUT
from riskaware_nav.maps.grid import MapGeometry, cell_centre
from riskaware_nav.nodes.cdr import compact_risk_costmap_cdr
from riskaware_nav.nodes.messages import MAP_QOS
from riskaware_nav.nodes.tables import MAX_NUM_BOOTSTRAPS
from riskaware_nav.perception.checkpoint import ModelMeta, save_checkpoint
from ros_harness import NodeProcess, Probe, Processes, ros_env
from test_compact import zlib_bomb
from test_images import lying_jpeg

GEOMETRY = MapGeometry(height=20, width=30, resolution=0.5, origin_x=0.0, origin_y=0.0)


def diagnostic_counts(diagnostics: list[DiagnosticArray]) -> dict[str, int]:
    """The counts of the last segmentation_node status received."""
    statuses = [s for d in diagnostics for s in d.status if s.name.endswith('segmentation_node')]
    if not statuses:
        return {}
    return {kv.key: int(kv.value) for kv in statuses[-1].values if kv.key != 'inference_ms'}


def test_segmentation_node_refuses_a_jpeg_that_lies_past_its_header(
    probe: Probe, processes: Processes, segmentation_params: Path
) -> None:
    graph = Graph(probe, start(processes, segmentation_params))
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
    for sec, size in ((1, 60000), (2, 16000)):
        msg = CompressedImage(format='jpeg', data=lying_jpeg(size, size))
        msg.header.stamp = Time(sec=sec)
        graph.compressed.publish(msg)
    good = graph.result(lambda: graph.images.publish(image_msg(scene(), 'rgb8', 9)), 9)
    assert (good.info.height, good.info.width) == (48, 64)
    probe.spin_until(
        lambda: diagnostic_counts(diagnostics).get('bad_input_image', 0) >= 2,
        10,
        'diagnostics: 2 bad images',
        graph.node,
    )
    lines = [line for line in graph.node.output.splitlines() if 'skipping frame at' in line]
    assert any('is 60000×60000 = 3600000000 pixels, more than' in line for line in lines)
    assert any('is 16000×16000 = 256000000 pixels, more than' in line for line in lines)
    assert {m.header.stamp.sec for m in graph.maps} == {9}


def compact_map(sec: int, labels: bytes | None = None) -> CompactRiskCostMap:
    """A 20×30 CompactRiskCostMap of cheap ground (its labels replaced when given)."""
    header = Header(frame_id='map')
    header.stamp.sec = sec
    data = compact_risk_costmap_cdr(
        header,
        GEOMETRY,
        method='ground_truth',
        measure='cost_std',
        num_samples=1,
        risk_weight=0.0,
        uncertainty=np.zeros((20, 30), np.float32),
        labels=np.ones((20, 30), np.uint8),
        class_names=['Construction', 'Road'],
        class_costs=np.array([110.0, 1.0], dtype=np.float32),
        compression='zlib',
        inference_ms=0.0,
    )
    msg = deserialize_message(data, CompactRiskCostMap)
    if labels is not None:
        msg.labels = labels
    return msg


def test_planner_node_refuses_a_zlib_bomb_and_plans_on_the_next_map(
    probe: Probe, processes: Processes
) -> None:
    maps = probe.node.create_publisher(CompactRiskCostMap, '/risk_costmap/compact', MAP_QOS)
    goals = probe.node.create_publisher(PoseStamped, '/goal_pose', 10)
    paths = probe.collect(PathMsg, '/plan')
    node = processes.ros2_run(
        'planner_node', '--ros-args', '-p', 'map_source:=compact', '-p', 'start:=[0.25, 0.25]'
    )
    probe.wait_for_subscriber(maps, node)
    probe.wait_for_subscriber(goals, node)
    maps.publish(compact_map(1, zlib_bomb(256 << 20)))  # 256 MiB of labels in 260 kB
    probe.spin_until(lambda: 'refusing' in node.output or 'ignoring' in node.output, 20, '', node)
    maps.publish(compact_map(2))
    goal = PoseStamped()
    goal.header.frame_id = 'map'
    goal.pose.position.x, goal.pose.position.y = cell_centre(GEOMETRY, 2, 27)
    goal.pose.orientation.w = 1.0
    # One goal: the planner plans when the goal comes and again when a map comes after it,
    # so whichever of map 2 and the goal arrives last brings the plan on map 2.
    goals.publish(goal)
    probe.spin_until(
        lambda: any(p.header.stamp.sec == 2 for p in paths),
        20,
        'a plan on the good map after the bomb',
        node,
    )
    (line,) = [line for line in node.output.splitlines() if 'CompactRiskCostMap' in line]
    assert 'labels inflates to more than 30 × 20 cells' in line


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_the_models_load_ends_segmentation_node(
    probe: Probe, tiny_weights: dict[str, Any], tmp_path: Path, sig: signal.Signals
) -> None:
    torch.manual_seed(0)
    meta = ModelMeta(arch='segnet', width=1 / 2, input_size=TINY_INPUT, training={'seed': 0})
    save_checkpoint(tmp_path / 'wide.pt', meta.build(), meta)  # 7 M parameters
    members = [str(tmp_path / 'wide.pt')] * MAX_NUM_BOOTSTRAPS  # seconds of loading
    params = {**tiny_weights, 'bootstrap_checkpoints': members, 'num_bootstraps': 1}
    path = tmp_path / 'params.yaml'
    path.write_text(yaml.safe_dump({'segmentation_node': {'ros__parameters': params}}))
    node = NodeProcess.ros2_run('segmentation_node', '--ros-args', '--params-file', str(path))
    try:
        probe.wait_for_node('segmentation_node', node, timeout=60)  # made, now loading
        node.process.send_signal(sig)
        status = node.process.wait(15)
    finally:
        node.stop(signal.SIGKILL)
    assert 'ready' not in node.output, 'the models loaded before the signal: no test'
    assert status == 0, node.output
    assert 'Traceback' not in node.output


CALLBACK_BUG = """
    import sys

    from rclpy.node import Node

    from riskaware_nav.nodes._main import run_node
    from riskaware_nav.nodes.counts import Counts


    class Buggy(Node):
        def __init__(self) -> None:
            super().__init__('buggy_node')
            if sys.argv[1] == 'bad-parameter':
                raise ValueError('rate must be > 0 Hz, got -1')
            if sys.argv[1] == 'bug-at-start':
                raise RuntimeError('a bug while the node is made')
            self.counts = Counts(('errors',))
            self.ticks = 0
            self.create_timer(0.05, self.tick)

        def tick(self) -> None:
            self.ticks += 1
            if self.ticks == 2:
                raise ValueError('a bug in a callback')
            errors = self.counts.snapshot()['errors']
            self.get_logger().info(f'tick {self.ticks}, {errors} error(s)')


    sys.exit(run_node(Buggy, sys.argv))
"""


def test_a_callback_bug_is_logged_with_its_traceback_and_the_node_goes_on(
    probe: Probe, tmp_path: Path
) -> None:
    script = tmp_path / 'buggy_node.py'
    script.write_text(textwrap.dedent(CALLBACK_BUG))
    node = NodeProcess('buggy_node', [sys.executable, str(script), 'spin'])
    try:
        probe.spin_until(lambda: 'tick 4, 1 error(s)' in node.output, 30, 'tick 4', node)
    finally:
        status = node.stop()
    assert status == 0, node.output
    (error,) = [line for line in node.output.splitlines() if 'a callback failed' in line]
    assert '[ERROR]' in error and 'unexpected ValueError: a bug in a callback' in error
    assert 'Traceback (most recent call last)' in node.output and 'in tick' in node.output
    for mode, line, traceback in (
        ('bad-parameter', 'Buggy: error: rate must be > 0 Hz, got -1', False),
        ('bug-at-start', 'RuntimeError: a bug while the node is made', True),
    ):
        result = subprocess.run(
            [sys.executable, str(script), mode],
            env=ros_env(),
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert result.returncode == 1, result
        assert line in result.stderr
        assert ('Traceback' in result.stderr) == traceback, result.stderr


def test_every_skipped_frame_s_reason_reaches_the_log_with_a_count(
    probe: Probe, processes: Processes, segmentation_params: Path
) -> None:
    graph = Graph(probe, start(processes, segmentation_params))
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
    wrong_encoding = image_msg(scene(), 'rgb8', 1)
    wrong_encoding.encoding = '16UC1'
    short = image_msg(scene(), 'rgb8', 2)
    short.data = short.data[:-5]
    huge = CompressedImage(format='jpeg', data=lying_jpeg(60000, 60000))
    for msg in (wrong_encoding, short):
        graph.images.publish(msg)
    graph.compressed.publish(huge)
    graph.result(lambda: graph.images.publish(image_msg(scene(), 'rgb8', 9)), 9)
    out = graph.node.output
    assert "unsupported image encoding '16UC1'" in out  # three reasons of one kind, each logged
    assert 'expected step × height' in out
    assert '60000×60000' in out

    def repeated() -> bool:
        """Send the frame again, once the last one is counted, until the count is logged."""
        bad = diagnostic_counts(diagnostics).get('bad_input_image', 0)
        graph.images.publish(wrong_encoding)  # the same reason: counted, logged once per 2 s
        probe.spin_until(
            lambda: diagnostic_counts(diagnostics).get('bad_input_image', 0) > bad,
            10,
            'the repeated frame counted',
            graph.node,
        )
        return 'more like it not logged)' in graph.node.output

    probe.spin_until(repeated, 20, 'a repeated reason logged with its count', graph.node)
    probe.spin_until(
        lambda: diagnostic_counts(diagnostics).get('bad_input_image', 0) >= 4,
        10,
        'diagnostics: the bad images counted',
        graph.node,
    )
