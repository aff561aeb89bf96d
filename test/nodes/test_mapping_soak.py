"""mapping_node's memory stays flat while 20 Hz frames land on refused poses (issue 23).

A short version of bench/bench_mapping_soak.py: every frame is matched to a pose that was
refused as a jump. Each refusal once kept its frame's arrays alive (about 1 MB a frame here).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from riskaware_nav.msg import RiskCostMap
from sensor_msgs.msg import CameraInfo
from test_mapping_node import (
    NORTH_UP,
    camera_info,
    diagnostics_of,
    header,
    mapping_params,
    pose_msg,
    publish_counted,
)

from riskaware_nav.maps.grid import MapGeometry
from riskaware_nav.nodes.cdr import risk_costmap_cdr
from riskaware_nav.nodes.messages import MAP_QOS
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES, DEFAULT_CLASS_COSTS
from ros_harness import Probe, Processes, rss_mb

HEIGHT, WIDTH = 180, 240
RATE = 20.0
WARM_UP, MEASURED = 40, 200
"""Frames skipped before the first RSS reading, and between it and the last."""
MAX_GROWTH_MB = 50.0


def big_frame(sec: float) -> bytes:
    labels = np.full((HEIGHT, WIDTH), 10, np.uint8)
    costs = np.asarray(DEFAULT_CLASS_COSTS, np.float32)
    class_cost = costs[labels]
    return risk_costmap_cdr(
        header(sec),
        MapGeometry(HEIGHT, WIDTH, 0.1, 0.0, 0.0),
        method='dropout',
        measure='cost_std',
        num_samples=5,
        risk_weight=8.0,
        class_cost=class_cost,
        uncertainty=np.ones_like(class_cost),
        cost=class_cost + 8.0,
        labels=labels,
        class_names=AEROSCAPES_CLASSES,
        class_costs=costs,
        inference_ms=1.0,
    )


def test_frames_on_refused_poses_do_not_grow_the_node(
    probe: Probe, processes: Processes, tmp_path: Path
) -> None:
    node = processes.ros2_run(
        'mapping_node', '--ros-args', '--params-file', str(mapping_params(tmp_path))
    )
    frames = probe.node.create_publisher(RiskCostMap, '/risk_costmap/full', MAP_QOS)
    poses = probe.node.create_publisher(PoseStamped, '/uav/camera/pose', 100)
    infos = probe.node.create_publisher(CameraInfo, '/uav/camera/camera_info', 1)
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
    for publisher in (frames, poses, infos):
        probe.wait_for_subscriber(publisher, node)
    publish_counted(
        probe, node, diagnostics, infos, camera_info(HEIGHT, WIDTH, 150.0), 'camera_infos'
    )
    # The one accepted pose, taken before the jumps (else the first jump would be the reference).
    publish_counted(
        probe, node, diagnostics, poses, pose_msg(100.0, (20.0, 20.0, 30.0), NORTH_UP), 'poses'
    )
    sent = [0]
    started = time.monotonic()

    def skipped(count: int) -> bool:
        """Send the next pose (1 km away: a jump) and frame when due; whether ``count`` skipped."""
        if time.monotonic() >= started + sent[0] / RATE:
            sent[0] += 1
            sec = 100.0 + sent[0] / RATE
            poses.publish(pose_msg(sec, (1020.0, 20.0, 30.0), NORTH_UP))
            frames.publish(big_frame(sec))
        return int(diagnostics_of(diagnostics).get('skipped_pose_jump', 0)) >= count

    probe.spin_until(lambda: skipped(WARM_UP), 60, f'{WARM_UP} frames skipped', node)
    before = rss_mb(node.process.pid)
    probe.spin_until(
        lambda: skipped(WARM_UP + MEASURED), 120, f'{WARM_UP + MEASURED} frames skipped', node
    )
    growth = rss_mb(node.process.pid) - before
    assert growth < MAX_GROWTH_MB, f'RSS grew {growth:.0f} MB over {MEASURED} skipped frames'
    assert node.alive()
