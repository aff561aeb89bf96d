"""Publish one known RiskCostMap on /risk_costmap/full (map QoS) until stopped."""

from __future__ import annotations

import math

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from riskaware_nav.msg import RiskCostMap


def known_costmap() -> RiskCostMap:
    """A 3×2 map whose every field has a distinctive value."""
    msg = RiskCostMap()
    msg.header.frame_id = 'map'
    msg.header.stamp.sec = 12
    msg.header.stamp.nanosec = 345
    msg.info.resolution = 0.5
    msg.info.width = 3
    msg.info.height = 2
    msg.info.origin.position.x = -1.5
    msg.method = 'dropout'
    msg.uncertainty_measure = 'cost_std'
    msg.num_samples = 7
    msg.risk_weight = 8.0
    msg.class_cost = [1.0, 5.0, 20.0, 90.0, 110.0, 150.0]
    msg.uncertainty = [0.0, 0.25, 1.5, 3.0, 0.125, 2.0]
    msg.cost = [1.0, 7.0, 32.0, 114.0, 111.0, math.inf]
    msg.labels = [10, 9, 0, 3, 8, 11]
    msg.class_names = ['Background', 'Road']
    msg.class_costs = [20.0, 1.0]
    msg.inference_ms = 42.5
    return msg


def main() -> None:
    """Publish the known map once a second."""
    rclpy.init()
    executor = SingleThreadedExecutor()  # before publishing: see riskaware_nav/nodes/_main.py
    node = rclpy.create_node('costmap_publisher')
    executor.add_node(node)
    qos = QoSProfile(
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    publisher = node.create_publisher(RiskCostMap, '/risk_costmap/full', qos)
    node.create_timer(1.0, lambda: publisher.publish(known_costmap()))
    try:  # a test may stop this process at once, while the first map is still being written
        publisher.publish(known_costmap())
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
