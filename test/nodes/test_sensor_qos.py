"""Sensor inputs match best-effort publishers (MAVROS, camera drivers) as well as reliable ones."""

from __future__ import annotations

import pytest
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
