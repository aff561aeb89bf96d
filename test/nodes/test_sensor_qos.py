"""Sensor inputs match best-effort publishers (MAVROS, camera drivers) as well as reliable ones."""

from __future__ import annotations

import pytest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo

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
