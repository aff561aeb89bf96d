"""Sensor inputs match best-effort publishers (MAVROS, camera drivers) as well as reliable ones."""

from __future__ import annotations

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo
from test_mapping_node import NORTH_UP, diagnostics_of, pose_msg

from ros_harness import Probe, Processes

PUBLISHERS = {
    'best effort (sensor data)': qos_profile_sensor_data,
    'reliable': QoSProfile(depth=10),
}


@pytest.mark.parametrize('qos', PUBLISHERS.values(), ids=PUBLISHERS.keys())
def test_segmentation_node_takes_camera_info_of_either_reliability(
    probe: Probe, processes: Processes, qos: QoSProfile
) -> None:
    publisher = probe.node.create_publisher(CameraInfo, '/uav/camera/camera_info', qos)
    node = processes.ros2_run('segmentation_node', '--ros-args', '-p', 'method:=deterministic')
    probe.wait_for_subscriber(publisher, node, timeout=60)


@pytest.mark.parametrize('qos', PUBLISHERS.values(), ids=PUBLISHERS.keys())
@pytest.mark.parametrize(
    ('pose_source', 'topic', 'kind'),
    [('pose', '/uav/camera/pose', PoseStamped), ('odometry', '/uav/odom', Odometry)],
)
def test_mapping_node_takes_poses_odometry_and_camera_info_of_either_reliability(
    probe: Probe, processes: Processes, qos: QoSProfile, pose_source: str, topic: str, kind: type
) -> None:
    poses = probe.node.create_publisher(kind, topic, qos)
    infos = probe.node.create_publisher(CameraInfo, '/uav/camera/camera_info', qos)
    node = processes.ros2_run('mapping_node', '--ros-args', '-p', f'pose_source:={pose_source}')
    probe.wait_for_subscriber(poses, node)
    probe.wait_for_subscriber(infos, node)


@pytest.mark.parametrize('qos', PUBLISHERS.values(), ids=PUBLISHERS.keys())
def test_mapping_node_counts_each_pose_once_from_either_kind_of_publisher(
    probe: Probe, processes: Processes, qos: QoSProfile
) -> None:
    # A reliable publisher reaches both of the node's subscriptions; the copy is dropped.
    poses = probe.node.create_publisher(PoseStamped, '/uav/camera/pose', qos)
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
    node = processes.ros2_run('mapping_node')
    probe.wait_for_subscriber(poses, node)
    sent = 0

    def counted() -> int:
        return int(diagnostics_of(diagnostics).get('poses', 0)) if diagnostics else 0

    def publish_until_counted() -> bool:
        nonlocal sent
        if counted() == 0:  # best effort may drop the first ones, before discovery completes
            sent += 1
            poses.publish(pose_msg(sent, (0.0, 0.0, 30.0), NORTH_UP))
        return counted() > 0

    probe.spin_until(publish_until_counted, 30, 'a pose counted', node)
    later = len(diagnostics) + 2  # two more reports: every pose sent has been handled
    probe.spin_until(lambda: len(diagnostics) >= later, 10, 'two more /diagnostics', node)
    assert 1 <= counted() <= sent  # each pose counted once at most
